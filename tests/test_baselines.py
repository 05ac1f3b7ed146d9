"""SB3 baselines: hyperparameters for every env, smoke runs of SAC and PPO, the shipped models load."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import baselines  # noqa: E402
from baselines.hyperparams import ALGOS, PPOConfig, SACConfig, config_for, registered_env_ids  # noqa: E402
from baselines.train import main as train_main  # noqa: E402
from baselines.train import train  # noqa: E402

ENV_IDS = registered_env_ids()
SHIPPED = ("vsa_envs/PendulumTrack-v0", "vsa_envs/PendulumVSA-v0")

pytestmark = pytest.mark.skipif(not ENV_IDS, reason="no vsa_envs/ env registered")


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("algo", ALGOS)
def test_every_env_has_a_config(env_id, algo):
    cfg = config_for(env_id, algo)
    assert isinstance(cfg, SACConfig if algo == "sac" else PPOConfig)
    assert cfg.total_timesteps > 0 and 0 < cfg.gamma < 1 and cfg.reward_scale > 0
    assert config_for(env_id, algo, total_timesteps=7).total_timesteps == 7


def _smoke_env():
    """PendulumTrack-v0: its SAC and PPO configs train on SB3 (PendulumVSA-v0's SAC on SBX, an extra)."""
    return SHIPPED[0] if SHIPPED[0] in ENV_IDS else ENV_IDS[0]


def test_smoke_sac_cli_saves_and_records(tmp_path):
    env_id = _smoke_env()
    argv = ["--env", env_id, "--algo", "sac", "--timesteps", "300", "--out", str(tmp_path), "--eval-episodes", "1"]
    assert train_main(argv) == 0
    name = f"{env_id.split('/')[-1]}_sac.zip"
    rec = json.loads((tmp_path / "manifest.json").read_text())[name]
    assert rec["total_timesteps"] == 300 and np.isfinite(rec["eval_cost_mean"])
    assert rec["command"] == "python -m baselines.train " + " ".join(argv)
    assert (tmp_path / "manifest.md").exists()
    model = baselines.load(env_id, "sac", tmp_path / name)
    env = gym.make(env_id)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert action.shape == env.action_space.shape


@pytest.mark.parametrize(
    "algo,kwargs",
    [
        ("sac", {"learning_starts": 50}),  # 200 gradient steps
        ("ppo", {"n_steps": 32, "batch_size": 32, "n_epochs": 1}),  # 2 updates of 4 x 32 steps
    ],
)
def test_smoke_trains(tmp_path, algo, kwargs):
    env_id = _smoke_env()
    model, rec = train(env_id, algo, 256, out=tmp_path, eval_episodes=1, **kwargs)
    assert model.num_timesteps >= 256 and np.isfinite(rec["eval_cost_mean"])
    assert (tmp_path / f"{env_id.split('/')[-1]}_{algo}.zip").exists()


@pytest.mark.parametrize("env_id", SHIPPED)
@pytest.mark.parametrize("algo", ALGOS)
def test_shipped_model_loads_and_acts(env_id, algo):
    if env_id not in ENV_IDS:
        pytest.skip(f"{env_id} not registered")
    path = baselines.shipped_model_path(env_id, algo)
    assert path.exists(), f"missing shipped model {path}"
    manifest = json.loads((baselines.MODELS_DIR / "manifest.json").read_text())
    assert path.name in manifest and manifest[path.name]["command"].startswith(
        ("python -m baselines.train", "python -m baselines.long_run"))
    model = baselines.load(env_id, algo)
    env = gym.make(env_id)
    assert model.observation_space.shape == env.observation_space.shape
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(np.stack([obs, obs]), deterministic=True)
    assert action.shape == (2, *env.action_space.shape)
    assert np.all(np.abs(action) <= 1.0 + 1e-6)


def _returns_until_the_end(env: gym.Env, shaped: gym.Env, m: int, seed: int) -> tuple[float, float]:
    """The env's and the shaped env's returns of one episode under the same random actions ``(m,)``; the episode
    must terminate (then ``Phi(s_T) = 0``), not be cut by a time limit."""
    rng = np.random.default_rng(seed)
    ret, ret_shaped, done = 0.0, 0.0, False
    while not done:
        a = rng.uniform(-1, 1, size=m).astype(np.float32)
        _, r1, term, trunc, _ = env.step(a)
        _, r2, *_ = shaped.step(a)
        ret, ret_shaped, done = ret + r1, ret_shaped + r2, term or trunc
    assert term  # the episode ended (a miss, a grasp, a missed switch)
    return ret, ret_shaped


def test_gripper_shaping_is_potential_based():
    """With gamma = 1 the shaped return is the env's return minus Phi(s0) (Phi = 0 after the end), for any
    actions: the shaping changes no policy's ranking."""
    from baselines.train import GripperShaping

    env = gym.make("vsa_envs/Brachiation-v0")
    shaped = GripperShaping(gym.make("vsa_envs/Brachiation-v0"), weight=1000.0, gamma=1.0)
    o1, _ = env.reset(seed=0)
    o2, _ = shaped.reset(seed=0)
    phi0 = shaped._potential(o2)
    assert phi0 == pytest.approx(-1000.0 * np.hypot(*o1[[8, 9]]), rel=1e-6)  # gripper_dx, gripper_dy
    ret, ret_shaped = _returns_until_the_end(env, shaped, 1, 0)
    assert ret_shaped == pytest.approx(ret - phi0, rel=1e-9)


def test_energy_shaping_is_potential_based():
    """The same telescoping sum with the energy term on (``PotentialShaping``, the gripper and the energy terms), on
    the MACCEPA arm's swing-up from rest (random actions: the episode ends in a missed switch)."""
    from baselines.train import PotentialShaping

    env_id = "vsa_envs/BrachiationVSA-v0"
    env = gym.make(env_id)
    shaped = PotentialShaping(gym.make(env_id), gamma=1.0, gripper_weight=1000.0, energy_weight=1000.0)
    env.reset(seed=0)
    o2, _ = shaped.reset(seed=0)
    phi0 = shaped._potential(o2)
    names = list(env.unwrapped.observation_names)
    assert shaped.potential.energy_term(o2[None])[0] == 0.0  # hanging at rest
    assert phi0 == -1000.0 * float(np.hypot(o2[names.index("gripper_dx")], o2[names.index("gripper_dy")]))
    ret, ret_shaped = _returns_until_the_end(env, shaped, 2, 1)
    assert ret_shaped == pytest.approx(ret - phi0, rel=1e-9)
