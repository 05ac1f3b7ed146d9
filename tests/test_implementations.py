"""``baselines.implementations``: the class of each algorithm per library, and SBX's SAC shipped as SB3's."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import vsa_envs  # noqa: F401  (registers the envs)

pytest.importorskip("stable_baselines3")

from baselines.implementations import algorithm_class, sb3_sac_from_params  # noqa: E402


def _relu_mlp_action(params: dict, obs: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """The deterministic SAC action by hand, in float32 as the network: ReLU layers, the mean head, tanh, unscaled
    to the box."""
    x = obs.astype(np.float32)
    for p in params["actor"][:-2]:
        x = np.maximum(x @ p["weight"].T + p["bias"], 0.0)
    mean = x @ params["actor"][-2]["weight"].T + params["actor"][-2]["bias"]
    return low + 0.5 * (np.tanh(mean) + 1.0) * (high - low)


def _random_params(rng: np.random.Generator, sizes: list[int], n_out: int) -> list[dict[str, np.ndarray]]:
    """Layers of weights of std 1 / sqrt(fan_in) (pre-activations of order 1, as in a trained network)."""
    return [{"weight": rng.normal(0, i**-0.5, (o, i)).astype(np.float32),
             "bias": rng.normal(0, 0.1, o).astype(np.float32)} for i, o in zip(sizes[:-1], sizes[1:], strict=True)] + [
        {"weight": rng.normal(0, sizes[-1] ** -0.5, (n_out, sizes[-1])).astype(np.float32),
         "bias": rng.normal(0, 0.1, n_out).astype(np.float32)}]  # fmt: skip


def test_sb3_sac_from_params_acts_as_the_network_it_is_given() -> None:
    """Weights in torch's layout go into SB3's actor (and both critics, and the targets): its deterministic action
    is the hand-computed one to float32 rounding, and the critics hold what they were given."""
    import torch

    env = gym.make("vsa_envs/PendulumVSA-v0")
    n_obs, n_act = env.observation_space.shape[0], env.action_space.shape[0]
    rng = np.random.default_rng(0)
    actor = _random_params(rng, [n_obs, 64, 32], n_act)
    head = rng.normal(0, 32**-0.5, (n_act, 32)).astype(np.float32)
    actor.append({"weight": head, "bias": np.zeros(n_act, np.float32)})
    critics = [_random_params(rng, [n_obs + n_act, 64, 32], 1) for _ in range(2)]
    params = {"actor": actor, "critics": critics, "critics_target": critics[::-1], "log_ent_coef": -1.5}
    model = sb3_sac_from_params(params, env, learning_starts=10, buffer_size=100)
    obs = rng.normal(0, 2.0, (64, n_obs)).astype(np.float32)
    act, _ = model.predict(obs, deterministic=True)
    low, high = env.action_space.low, env.action_space.high
    np.testing.assert_allclose(act, _relu_mlp_action(params, obs, low, high), rtol=0, atol=5e-7)
    q0 = model.policy.critic.q_networks[0]
    np.testing.assert_array_equal(q0[0].weight.detach().numpy(), critics[0][0]["weight"])
    np.testing.assert_array_equal(model.policy.critic_target.q_networks[0][-1].bias.detach().numpy(),
                                  critics[1][-1]["bias"])  # fmt: skip
    assert float(model.log_ent_coef.detach()) == -1.5 and isinstance(model.policy.actor.mu, torch.nn.Linear)
    with pytest.raises(ValueError, match="layers"):
        sb3_sac_from_params({**params, "critics": [c[:-1] for c in critics]}, env, buffer_size=100)


def test_the_implementations_name_their_classes() -> None:
    from stable_baselines3 import PPO, SAC

    import baselines

    assert baselines.trained_with(baselines.shipped_model_path("vsa_envs/PendulumVSA-v0", "sac")) == "sb3"
    assert algorithm_class("sac") is SAC and algorithm_class("PPO", "sb3") is PPO
    with pytest.raises(ValueError, match="impl"):
        algorithm_class("sac", "jax")
    with pytest.raises(ValueError, match="algo"):
        algorithm_class("td3")


def test_an_sbx_sac_run_ships_as_the_same_policy_in_sb3(tmp_path) -> None:
    """A short SBX SAC long run, shipped: the zip is SB3's SAC and acts as the SBX checkpoint does, to float32
    rounding (2.4e-7 measured on the action box [-1, 1])."""
    sbx = pytest.importorskip("sbx")
    from stable_baselines3 import SAC

    from baselines.long_run import run, run_dir, ship

    kw = dict(out=tmp_path / "runs", eval_every=150, eval_episodes=1, say=lambda s: None, impl="sbx",
              net_arch=[32, 32], learning_starts=100, batch_size=32)  # fmt: skip
    run("vsa_envs/PendulumVSA-v0", "sac", 0, 300, **kw)
    folder = run_dir(tmp_path / "runs", "vsa_envs/PendulumVSA-v0", "sac", 0)
    rec = ship(folder, tmp_path / "models", eval_episodes=1)
    assert rec["trained_with"] == "sbx"
    shipped = SAC.load(tmp_path / "models" / rec["file"], device="cpu")
    trained = sbx.SAC.load(folder / "best.zip", device="cpu")
    env = gym.make("vsa_envs/PendulumVSA-v0")
    obs = np.random.default_rng(1).normal(0, 2.0, (128, env.observation_space.shape[0])).astype(np.float32)
    a, _ = shipped.predict(obs, deterministic=True)
    b, _ = trained.predict(obs, deterministic=True)
    np.testing.assert_allclose(a, b, rtol=0, atol=5e-7)
    import baselines

    assert baselines.trained_with(folder / "best.zip") == "sbx"
    assert baselines.trained_with(tmp_path / "models" / rec["file"]) == "sb3"
    assert isinstance(baselines.load("vsa_envs/PendulumVSA-v0", "sac", folder / "best.zip"), sbx.SAC)
