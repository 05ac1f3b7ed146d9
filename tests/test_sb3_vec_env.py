"""The SB3 adapter of the native vector envs (:mod:`baselines.vec_env`) against SB3's ``DummyVecEnv``.

The reference: ``DummyVecEnv`` over ``gym.make(id)`` on the same seeds and actions (SB3's own autoreset, seeding
and ``info`` conventions); the native vector env is itself tested equal to ``SyncVectorEnv`` in
``tests/test_hybrid_env.py``. Short episodes (small time limits, a short brachiation swing that misses, a hopper
that falls) so that every comparison crosses several episode ends.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor  # noqa: E402

import vsa_envs  # noqa: E402, F401  (registers the envs)
from baselines.hyperparams import config_for  # noqa: E402
from baselines.shaping import ShapingPotential  # noqa: E402
from baselines.train import GripperShaping, PotentialShaping, make_train_env, train  # noqa: E402
from baselines.vec_env import NativeVecEnv, VecGripperShaping, VecPotentialShaping  # noqa: E402

PENDULUM = "vsa_envs/PendulumVSA-v0"
BRACHIATION = "vsa_envs/Brachiation-v0"
HOPPER = "vsa_envs/HopperVSA-v0"


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    import torch

    torch.set_num_threads(1)


def _pair(env_id: str, n: int, seed: int, **kwargs) -> tuple[NativeVecEnv, DummyVecEnv]:
    native = NativeVecEnv.make(env_id, n, seed, info_keys=None, **kwargs)
    dummy = DummyVecEnv([lambda: gym.make(env_id, **kwargs) for _ in range(n)])
    dummy.seed(seed)
    return native, dummy


def _flatten_info(info: dict) -> tuple[list, list[float]]:
    """An info dict as (its keys and non-numeric values, its numeric values): compared at the end of a run, in one
    ``assert_allclose`` (one per step and key costs more than the envs' steps)."""
    exact: list = sorted(info)
    numbers: list[float] = []
    for key in exact[:]:
        v = info[key]
        if key == "events":
            exact.append([(e.name, e.mode_before, e.mode_after) for e in v])
            numbers += [e.time for e in v]
        elif key == "terminal_observation":
            assert v.dtype == np.float32
            numbers += v.tolist()
        elif isinstance(v, (str, bool, type(None))):
            exact.append((key, v))
        else:
            numbers.append(float(v))
    return exact, numbers


def _compare(
    env_id: str, n: int, steps: int, policy, seed: int = 3, steps2: int | None = None, **kwargs
) -> dict[str, int]:
    """Step the adapter and ``DummyVecEnv`` side by side for ``steps``, then reseed, reset and step ``steps2``
    more (default ``steps // 3``): the same observations, rewards, dones and info dicts (every key, the terminal
    observations, ``TimeLimit.truncated``). Returns counts of the episode ends seen: ``{"terminated": ...,
    "truncated": ...}`` (``TimeLimit.truncated`` False / True)."""
    native, dummy = _pair(env_id, n, seed, **kwargs)
    counts = {"terminated": 0, "truncated": 0}
    rng = np.random.default_rng(0)
    trace: dict[str, list] = {k: [] for k in ("obs_n", "obs_d", "rew_n", "rew_d", "num_n", "num_d")}
    for rep in range(2):
        if rep:
            native.seed(seed + 10)
            dummy.seed(seed + 10)
        o_n, o_d = native.reset(), dummy.reset()
        assert o_n.dtype == o_d.dtype == np.float32
        np.testing.assert_array_equal(o_n, o_d)
        for k in range(steps if rep == 0 else steps // 3 if steps2 is None else steps2):
            a = policy(k, rng, (n, *native.action_space.shape))
            o_n, r_n, d_n, i_n = native.step(a)
            o_d, r_d, d_d, i_d = dummy.step(a)
            assert r_n.dtype == r_d.dtype == np.float32 and o_n.dtype == np.float32
            assert d_n.tolist() == d_d.tolist(), k
            assert len(i_n) == len(i_d) == n
            for name, value in (("obs_n", o_n), ("obs_d", o_d), ("rew_n", r_n), ("rew_d", r_d)):
                trace[name].append(value)
            for info_n, info_d in zip(i_n, i_d, strict=True):
                (exact_n, num_n), (exact_d, num_d) = _flatten_info(info_n), _flatten_info(info_d)
                assert exact_n == exact_d, k
                trace["num_n"] += num_n
                trace["num_d"] += num_d
                if "terminal_observation" in info_d:
                    counts["truncated" if info_d["TimeLimit.truncated"] else "terminated"] += 1
    np.testing.assert_array_equal(np.stack(trace["obs_n"]), np.stack(trace["obs_d"]))
    np.testing.assert_array_equal(np.stack(trace["rew_n"]), np.stack(trace["rew_d"]))
    np.testing.assert_array_equal(trace["num_n"], trace["num_d"])
    native.close()
    dummy.close()
    return counts


def _random(k, rng, shape):
    return rng.uniform(-1.2, 1.2, size=shape).astype(np.float32)


def test_pendulum_equals_dummy_vec_env_with_randomised_parameters() -> None:
    """Time-limit ends every 7 steps; the damping drawn at each autoreset from the sub-env's generator."""
    counts = _compare(PENDULUM, 3, 30, _random, max_episode_steps=7, param_ranges={"damping": (0.0, 0.05)})
    assert counts["truncated"] >= 9


def test_brachiation_equals_dummy_vec_env_across_misses() -> None:
    """A 0.2 s swing that misses (``missed_switch`` after ``GRASP_GRACE`` T, a failure): terminations; a time
    limit at that very step: terminated and truncated at once, ``TimeLimit.truncated = False``."""
    assert _compare(BRACHIATION, 2, 85, _random, T=0.2)["terminated"] >= 4
    env = gym.make(BRACHIATION, T=0.2)
    env.reset(seed=0)
    n = 1
    while not env.step(np.zeros(1, dtype=np.float32))[2]:  # the step of the miss, with zero action
        n += 1
    assert n == 26  # 1.25 T = 0.25 s of swing, then the miss
    env = gym.make(BRACHIATION, T=0.2, max_episode_steps=n)
    env.reset(seed=0)
    assert [env.step(np.zeros(1, dtype=np.float32))[2:4] for _ in range(n)][-1] == (True, True)
    assert _compare(BRACHIATION, 2, n + 4, _random, T=0.2, max_episode_steps=n) == {"terminated": 2, "truncated": 0}


def test_hopper_equals_dummy_vec_env_across_falls_events_and_the_limit() -> None:
    """Sub-env 0 falls (``leg_angle_out_of_range``) twice, sub-env 1 touches down (a mode switch) before the
    time limit cuts it: the restarted episodes go back to flight, phase 0."""

    def policy(k, rng, shape):
        a = np.zeros(shape, dtype=np.float32)
        a[0] = -1.0
        return a

    counts = _compare(HOPPER, 2, 430, policy, steps2=10, max_episode_steps=425)
    assert counts == {"terminated": 2, "truncated": 1}


def test_reset_options_apply_per_sub_env_at_reset_only() -> None:
    native, dummy = _pair(PENDULUM, 2, 0, max_episode_steps=5)
    x0 = np.array(native.venv.initial_state)
    options = [{"state": x0 + 0.1, "params": {"damping": 0.02}}, {"state": x0 - 0.1, "params": {"damping": 0.02}}]
    for env in (native, dummy):
        env.set_options(options)
    np.testing.assert_array_equal(native.reset(), dummy.reset())
    a = np.full((2, *native.action_space.shape), 0.3, dtype=np.float32)
    for _ in range(8):  # past the reset at step 5: the default start, nominal parameters
        o_n, r_n, d_n, _ = native.step(a)
        o_d, r_d, d_d, _ = dummy.step(a)
        np.testing.assert_array_equal(o_n, o_d)
        np.testing.assert_array_equal(r_n, r_d)
    native.set_options([{"params": {"damping": 0.02}}, {"params": {"damping": 0.03}}])
    with pytest.raises(ValueError, match="one value for every sub-env"):
        native.reset()


def test_vec_monitor_logs_the_episode_returns_of_monitor() -> None:
    native = VecMonitor(NativeVecEnv.make(PENDULUM, 2, 1, max_episode_steps=6))
    dummy = DummyVecEnv([lambda: Monitor(gym.make(PENDULUM, max_episode_steps=6)) for _ in range(2)])
    dummy.seed(1)
    native.reset(), dummy.reset()
    rng = np.random.default_rng(1)
    episodes = 0
    for _ in range(13):
        a = _random(0, rng, (2, 2))
        *_, i_n = native.step(a)
        *_, i_d = dummy.step(a)
        for info_n, info_d in zip(i_n, i_d, strict=True):
            assert ("episode" in info_n) == ("episode" in info_d)
            if "episode" in info_d:
                assert info_n["episode"]["l"] == info_d["episode"]["l"] == 6
                assert info_n["episode"]["r"] == pytest.approx(info_d["episode"]["r"], rel=1e-5)
                episodes += 1
    assert episodes == 4


def _same_shaped_steps(native, dummy, rng: np.random.Generator, steps: int, m: int) -> list[np.ndarray]:
    """Step both with the same random actions; each step's observations, float32 rewards (bit for bit: the shaping in
    float64, one float32 cast) and dones must be equal. Returns the observations."""
    dummy.seed(0)
    np.testing.assert_array_equal(native.reset(), dummy.reset())
    seen = []
    for _ in range(steps):
        a = _random(0, rng, (2, m))
        o_n, r_n, d_n, _ = native.step(a)
        o_d, r_d, d_d, _ = dummy.step(a)
        np.testing.assert_array_equal(o_n, o_d)
        np.testing.assert_array_equal(r_n, r_d)
        np.testing.assert_array_equal(d_n, d_d)
        seen.append((o_n, d_n))
    return seen


@pytest.mark.parametrize("limit", [None, 25])
def test_vec_gripper_shaping_equals_the_single_env_wrapper(limit) -> None:
    """Terminations (``Phi(s') = 0``) without a limit, truncations (``Phi`` of the terminal observation) at 25."""
    kwargs = {"T": 0.2} if limit is None else {"T": 0.2, "max_episode_steps": limit}
    native = VecGripperShaping(NativeVecEnv.make(BRACHIATION, 2, 0, **kwargs), 1000.0, 0.99)
    dummy = DummyVecEnv([lambda: GripperShaping(gym.make(BRACHIATION, **kwargs), 1000.0, 0.99) for _ in range(2)])
    seen = _same_shaped_steps(native, dummy, np.random.default_rng(0), 55, 1)
    assert sum(int(d.sum()) for _, d in seen) >= 2


@pytest.mark.parametrize("limit", [None, 25])
def test_vec_energy_shaping_equals_the_single_env_wrapper(limit) -> None:
    """The gripper and the energy terms together (:mod:`baselines.shaping`) on the swing-up, which starts at rest:
    the same float32 rewards in the native adapter and in ``DummyVecEnv``, across terminations and truncations."""
    env_id = "vsa_envs/BrachiationSwingUp-v0"
    kwargs = {"T": 0.2} if limit is None else {"T": 0.2, "max_episode_steps": limit}
    venv = NativeVecEnv.make(env_id, 2, 0, **kwargs)
    potential = ShapingPotential.of(venv.venv.template, 1000.0, 500.0)
    native = VecPotentialShaping(venv, potential, 0.99)
    dummy = DummyVecEnv([lambda: PotentialShaping(gym.make(env_id, **kwargs), 0.99, 1000.0, 500.0)
                         for _ in range(2)])  # fmt: skip
    seen = _same_shaped_steps(native, dummy, np.random.default_rng(3), 45, 1)
    assert sum(int(d.sum()) for _, d in seen) >= 2
    assert max(float(potential.energy_term(o).max()) for o, _ in seen) > 1.0  # it moved (0 at the hanging start)


def test_train_env_native_equals_dummy_with_perturbed_starts() -> None:
    """``baselines.train``'s training env: start noise, ``Monitor`` / ``VecMonitor`` and reward scale alike."""
    cfg = config_for(PENDULUM, "ppo", n_envs=2)
    native, dummy = make_train_env(PENDULUM, cfg, 4, "native"), make_train_env(PENDULUM, cfg, 4)
    o_n, o_d = native.reset(), dummy.reset()
    np.testing.assert_array_equal(o_n, o_d)
    assert not np.array_equal(o_n[0], o_n[1])  # the starts are perturbed, per sub-env
    rng = np.random.default_rng(2)
    episodes = 0
    for _ in range(210):
        a = _random(0, rng, (2, 2))
        o_n, r_n, d_n, i_n = native.step(a)
        o_d, r_d, d_d, i_d = dummy.step(a)
        np.testing.assert_array_equal(o_n, o_d)
        np.testing.assert_array_equal(r_n, r_d)
        for info_n, info_d in zip(i_n, i_d, strict=True):
            if "episode" in info_d:
                assert info_n["episode"]["r"] == pytest.approx(info_d["episode"]["r"], rel=1e-5)
                episodes += 1
    assert episodes == 4


def test_ppo_learns_on_the_adapter_and_logs_episodes() -> None:
    env = VecMonitor(NativeVecEnv.make(PENDULUM, 4, 0, max_episode_steps=16))
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert model.num_timesteps == 256
    assert len(model.ep_info_buffer) >= 8 and all(ep["l"] == 16 and ep["r"] < 0 for ep in model.ep_info_buffer)


def test_training_with_native_equals_training_with_dummy() -> None:
    """Same seed, same hyperparameters: PPO on ``--vec-env native`` ends where it ends on ``DummyVecEnv``."""
    kw = {"n_steps": 32, "batch_size": 64, "n_epochs": 1}
    runs = {v: train(PENDULUM, "ppo", 256, out=None, eval_episodes=0, vec_env=v, **kw) for v in ("dummy", "native")}
    (m_d, rec_d), (m_n, rec_n) = runs["dummy"], runs["native"]
    for p_d, p_n in zip(m_d.policy.parameters(), m_n.policy.parameters(), strict=True):
        np.testing.assert_array_equal(p_n.detach().numpy(), p_d.detach().numpy())
    assert rec_n["total_timesteps"] == rec_d["total_timesteps"] == 256


def test_attributes_methods_and_errors() -> None:
    env = NativeVecEnv.make(PENDULUM, 3, 0)
    env.reset()
    assert env.get_attr("observation_names", [1]) == [env.venv.template.observation_names]
    assert env.get_attr("dt") == [env.venv.dt] * 3
    np.testing.assert_array_equal(env.get_attr("state", [2])[0], env.venv.state[2])
    assert env.get_attr("np_random", [1])[0] is env.venv.np_randoms[1]
    assert env.has_attr("coordinate_indices") and not env.has_attr("no_such_attribute")
    env.set_attr("disturbance", 0.5, [1])
    np.testing.assert_array_equal(env.venv.disturbance[:, 0], [0.0, 0.5, 0.0])
    with pytest.raises(ValueError, match="indices=None"):
        env.set_attr("switching", "time", [0])
    a = np.zeros((2, *env.action_space.shape))
    np.testing.assert_array_equal(env.env_method("action_to_control", a)[0], env.venv.action_to_control(a))
    with pytest.raises(AttributeError, match="NativeVecEnv.reset"):
        env.env_method("reset")
    assert env.env_is_wrapped(Monitor) == [False] * 3
    assert env.spec is not None and env.spec.id == PENDULUM
    with pytest.raises(TypeError, match="HybridTaskVectorEnv"):
        NativeVecEnv(gym.make_vec(PENDULUM, num_envs=2, vectorization_mode="sync"))
    env.close()


def _train_stacks(env_id: str, cfg, seed: int, **env_kwargs):
    """:func:`baselines.train.make_train_env`'s two training envs (``DummyVecEnv`` of ``PerturbInitialState``,
    ``Monitor``, ``GripperShaping``, ``ScaleReward``; the native adapter with their vector twins) on an env made
    with ``env_kwargs``; the native one copies every ``info`` key and logs ``Monitor``'s episode returns."""
    from stable_baselines3.common.env_util import make_vec_env

    from baselines.train import PerturbInitialState, ScaleReward
    from baselines.vec_env import PerturbedStart, VecEpisodeMonitor, VecScaleReward

    def wrap(env):
        env = Monitor(PerturbInitialState(env, cfg.init_q_std, cfg.init_qdot_std))
        return ScaleReward(GripperShaping(env, cfg.gripper_shaping, cfg.gamma), cfg.reward_scale)

    dummy = make_vec_env(env_id, n_envs=cfg.n_envs, seed=seed, wrapper_class=wrap, env_kwargs=env_kwargs)
    venv = gym.make_vec(env_id, num_envs=cfg.n_envs, vectorization_mode="vector_entry_point", **env_kwargs)
    start = PerturbedStart(cfg.init_q_std, cfg.init_qdot_std, venv.template.coordinate_indices)
    native = NativeVecEnv(venv, initial_state=start, info_keys=None)
    native.seed(seed)
    env = VecGripperShaping(VecEpisodeMonitor(native), cfg.gripper_shaping, cfg.gamma)
    return VecScaleReward(env, cfg.reward_scale), dummy


def _step_both(native, dummy, steps: int, seed: int, full_info: bool) -> dict[str, int]:
    """Step both with the same random actions: bit-for-bit equal observations, rewards (float32), dones and infos
    (every key where ``full_info``, else those the native adapter copies; the episode's return and length, not its
    wall time). Returns the episode ends seen by kind."""
    o_n, o_d = native.reset(), dummy.reset()
    np.testing.assert_array_equal(o_n, o_d)
    rng = np.random.default_rng(seed)
    counts = {"terminated": 0, "truncated": 0}
    for k in range(steps):
        a = rng.uniform(-1, 1, size=(native.num_envs, *native.action_space.shape)).astype(np.float32)
        o_n, r_n, d_n, i_n = native.step(a)
        o_d, r_d, d_d, i_d = dummy.step(a)
        assert o_n.dtype == o_d.dtype == r_n.dtype == r_d.dtype == np.float32
        np.testing.assert_array_equal(o_n, o_d, err_msg=f"step {k}")
        np.testing.assert_array_equal(r_n, r_d, err_msg=f"step {k}")
        np.testing.assert_array_equal(d_n, d_d, err_msg=f"step {k}")
        for info_n, info_d in zip(i_n, i_d, strict=True):
            info_n, info_d = dict(info_n), dict(info_d)
            ep_n, ep_d = info_n.pop("episode", None), info_d.pop("episode", None)
            assert (ep_n is None) == (ep_d is None), k
            if ep_d is not None and full_info:
                assert (ep_n["r"], ep_n["l"]) == (ep_d["r"], ep_d["l"]), k
            if not full_info:
                info_d = {key: v for key, v in info_d.items() if key in info_n}
            assert sorted(info_n) == sorted(info_d), k
            for key, v in info_d.items():
                if isinstance(v, np.ndarray):
                    assert v.dtype == info_n[key].dtype and np.array_equal(v, info_n[key]), (k, key)
                elif key == "events":
                    assert [vars(e) for e in v] == [vars(e) for e in info_n[key]], k
                else:
                    assert type(v) is type(info_n[key]) and v == info_n[key], (k, key, v, info_n[key])
            if "terminal_observation" in info_d:
                counts["truncated" if info_d["TimeLimit.truncated"] else "terminated"] += 1
    native.close()
    dummy.close()
    return counts


def test_shaped_training_env_native_equals_dummy_bit_for_bit() -> None:
    """Brachiation-v0's PPO training env (start noise, ``GripperShaping`` 1000 at gamma 0.995, reward scale 0.01):
    a short swing (terminations at the missed switch) and a time limit before it (truncations, where the shaping
    takes ``Phi`` of the terminal observation), autoresets in both. Before the fix the native shaped rewards were
    rounded to float32 twice (the env's reward, then the shaped one) and differed by up to 7.6e-6."""
    cfg = config_for(BRACHIATION, "ppo", n_envs=3)
    assert cfg.gripper_shaping and cfg.reward_scale != 1.0 and cfg.init_q_std
    counts = _step_both(*_train_stacks(BRACHIATION, cfg, 5, T=0.2), 130, 0, True)
    assert counts["terminated"] >= 6
    counts = _step_both(*_train_stacks(BRACHIATION, cfg, 6, T=0.2, max_episode_steps=25), 80, 1, True)
    assert counts["truncated"] >= 6


def test_make_train_env_native_equals_dummy_bit_for_bit() -> None:
    """``make_train_env(..., "native")`` itself (SB3's ``VecMonitor``, the default ``info`` keys) on the registered
    Brachiation-v0: what PPO sees is ``DummyVecEnv``'s bit for bit."""
    from baselines.train import make_train_env

    cfg = config_for(BRACHIATION, "ppo", n_envs=4)
    counts = _step_both(make_train_env(BRACHIATION, cfg, 7, "native"), make_train_env(BRACHIATION, cfg, 7), 330,
                        2, False)  # fmt: skip
    assert sum(counts.values()) >= 4


def test_ppo_on_native_trains_the_model_of_dummy_bit_for_bit() -> None:
    """``train(..., vec_env="native")`` and ``vec_env="dummy"`` from the same seed, Brachiation-v0 with its shaping:
    the same parameters, bit for bit (a float32 ulp of one shaped reward moved them by 3e-8 before)."""
    kw = {"n_steps": 64, "batch_size": 64, "n_epochs": 2, "n_envs": 4}
    runs = {v: train(BRACHIATION, "ppo", 512, out=None, eval_episodes=0, vec_env=v, **kw) for v in ("dummy", "native")}
    (m_d, _), (m_n, _) = runs["dummy"], runs["native"]
    for p_d, p_n in zip(m_d.policy.parameters(), m_n.policy.parameters(), strict=True):
        np.testing.assert_array_equal(p_n.detach().numpy(), p_d.detach().numpy())


def test_unrounded_rewards_fall_back_when_a_wrapper_between_changed_them() -> None:
    from stable_baselines3.common.vec_env import VecNormalize

    from baselines.vec_env import VecScaleReward, unrounded_rewards

    native = NativeVecEnv.make(PENDULUM, 2, 0)
    env = VecScaleReward(VecNormalize(native, norm_obs=False), 2.0)
    env.reset()
    _, r, *_ = env.step(np.full((2, 2), 0.8, dtype=np.float32))
    assert (native.unrounded_rewards < 0).all()
    assert native.unrounded_rewards.dtype == np.float64
    assert unrounded_rewards(env.venv, r) is not native.unrounded_rewards  # VecNormalize scaled them
    assert unrounded_rewards(native, native.unrounded_rewards.astype(np.float32)) is native.unrounded_rewards
    env.close()


def test_plan_starts_native_equals_dummy_bit_for_bit() -> None:
    """The reverse curriculum (:mod:`baselines.starts`): training episodes start along the OC agent's episode, at
    its states, phases and clocks, drawn alike by ``SampledStart`` in ``DummyVecEnv`` and by the native adapter's
    start sampler (the first reset and every autoreset), on the hopper (falls under random actions: many
    restarts)."""
    from baselines.train import make_train_env, plan_start_sampler

    cfg = config_for(HOPPER, "ppo", n_envs=3, n_hops=2, plan_starts=1.0)
    sampler = plan_start_sampler(HOPPER, cfg)
    assert sampler.first == 0 and len(sampler.demo) > 900 and sampler.demo.success
    native, dummy = make_train_env(HOPPER, cfg, 7, "native"), make_train_env(HOPPER, cfg, 7)
    obs = native.reset()
    np.testing.assert_array_equal(obs, dummy.reset())
    phase = gym.make(HOPPER, n_hops=2).unwrapped.observation_layout.phase
    assert len(set(obs[:, phase].tolist())) > 1  # the three starts are in different phases
    counts = _step_both(native, dummy, 800, 2, False)
    assert counts["terminated"] >= 8  # restarts along the demonstration too
