"""The pendulum envs: determinism, vector env == single env, return == -J, rendering, errors.

Every test runs over both pendulum ids (the generic, every-id tests are in ``test_hybrid_env.py``).
The references are independent of the env code:
the cost is recomputed with the paper's weights and a hand-written reference, the trajectory with the
model and :func:`rk4`, the single env is the reference of the vector env.
"""

from __future__ import annotations

import importlib
import warnings

import gymnasium as gym
import numpy as np
import pytest

import vsa_envs
from vsa_envs.models import PendulumParams
from vsa_envs.registration import ENV_SPECS, register_envs
from vsa_envs.sim.integrators import rk4

pygame = pytest.importorskip("pygame")

ENV_IDS = ["vsa_envs/PendulumTrack-v0", "vsa_envs/PendulumVSA-v0"]
# what the papers specify for each task (paper 1 Sec. III-A): reference amplitude and frequency, weights
PAPER = {
    "vsa_envs/PendulumTrack-v0": dict(amplitude=0.5, omega=1.0, Q=(1000.0, 1000.0), R=(0.1,), n=2, steps=628),
    "vsa_envs/PendulumVSA-v0": dict(amplitude=1.5, omega=2 * np.pi, Q=(1000.0, 1000.0), R=(0.1, 1e-4), n=3, steps=100),
}


@pytest.fixture(autouse=True)
def _headless(monkeypatch: pytest.MonkeyPatch) -> None:
    """``human`` rendering (gymnasium's check_env tries it) opens its window on SDL's dummy driver."""
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("SDL_AUDIODRIVER", "dummy")


def _actions(env: gym.Env | gym.spaces.Box, n: int, seed: int) -> np.ndarray:
    """``n`` random actions of an env (or action space), some beyond the [-1, 1] box (the env clips them)."""
    shape = (env if isinstance(env, gym.spaces.Box) else env.action_space).shape
    return np.random.default_rng(seed).uniform(-1.3, 1.3, size=(n, *shape)).astype(np.float32)


def test_every_env_is_registered() -> None:
    assert sorted(ENV_SPECS) == sorted(vsa_envs.ENV_IDS) == sorted(k for k in gym.registry if k.startswith("vsa_envs/"))
    assert set(PAPER) <= set(ENV_SPECS)
    for env_id in ENV_IDS:
        spec = gym.spec(env_id)
        assert isinstance(spec.entry_point, str) and isinstance(spec.vector_entry_point, str)
        # gym.make's TimeLimit is one period of the default reference, the env's own horizon
        assert spec.max_episode_steps == PAPER[env_id]["steps"] == spec.make().unwrapped.task.n_steps
        assert spec.max_episode_steps == spec.make().unwrapped.default_max_episode_steps


def test_registration_is_idempotent() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        register_envs()
        register_envs()
        importlib.reload(vsa_envs)
    assert sorted(k for k in gym.registry if k.startswith("vsa_envs/")) == sorted(ENV_SPECS)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_env_checker(env_id: str) -> None:
    from gymnasium.utils.env_checker import check_env

    env = gym.make(env_id)
    assert isinstance(env, gym.wrappers.TimeLimit)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)  # also makes the env in each render mode and renders it


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_env_checker(env_id: str) -> None:
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(env_id), warn=True)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_starts_on_the_reference(env_id: str) -> None:
    p = PAPER[env_id]
    env = gym.make(env_id)
    obs, info = env.reset(seed=0)
    x_ref0 = [0.0, p["amplitude"] * p["omega"]]  # y = r sin(omega t): y(0) = 0, y'(0) = r omega
    np.testing.assert_allclose(env.unwrapped.state[:2], x_ref0, atol=1e-12)
    np.testing.assert_allclose(obs[:2], x_ref0, rtol=1e-6)
    np.testing.assert_allclose(obs[p["n"] :], [0.0, 1.0, *x_ref0], rtol=1e-6, atol=1e-7)  # sin, cos, y, y'
    if p["n"] == 3:
        assert env.unwrapped.state[2] == 20.0  # paper 1: the stiffness starts at k = 20
    assert env.unwrapped.t == 0.0 and env.unwrapped.step_index == 0 and env.unwrapped.mode == 0
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_return_is_minus_the_papers_cost(env_id: str) -> None:
    """Sum of rewards == -J, J = sum_k h(x_k, u_k, t_k) dt, with x_k from the model and rk4 alone and h
    written out with the paper's weights."""
    p = PAPER[env_id]
    env = gym.make(env_id)
    base = env.unwrapped
    dt, substeps, model = 0.01, 2, base.model
    actions = _actions(env, p["steps"], seed=1)
    scale = np.array([40.0, 100.0]) if p["n"] == 3 else np.array([10.0])
    env.reset(seed=0)
    x = base.state
    total, J, costs = 0.0, 0.0, []
    for k, a in enumerate(actions):
        obs, r, terminated, truncated, info = env.step(a)
        total += r
        costs.append(info["cost"])
        t = k * dt
        u = np.clip(a.astype(np.float64), -1, 1) * scale
        e = x[:2] - [p["amplitude"] * np.sin(p["omega"] * t), p["amplitude"] * p["omega"] * np.cos(p["omega"] * t)]
        J += (e @ np.diag(p["Q"]) @ e + u @ np.diag(p["R"]) @ u) * dt
        for _ in range(substeps):
            x = rk4(model, 0, x, u, dt / substeps)
        if p["n"] == 3:
            x[2] = min(max(x[2], 0.0), 100.0)
        np.testing.assert_allclose(base.state, x, rtol=1e-12, atol=1e-12)
        assert not terminated and truncated == (k == p["steps"] - 1)
        assert isinstance(r, float) and isinstance(terminated, bool) and isinstance(truncated, bool)
    assert info["time"] == pytest.approx(p["steps"] * dt)
    assert total == pytest.approx(-J, rel=1e-10)
    # stepping on past the end: still truncated, the reference goes on
    obs, _, _, truncated, info = env.step(actions[0])
    ref = base.task.reference
    np.testing.assert_allclose(obs[p["n"] + 2 :], ref.x_ref(info["time"]), rtol=1e-6, atol=1e-6)
    assert truncated
    assert sum(costs) == pytest.approx(J, rel=1e-10)
    assert info["cost"] == pytest.approx(info["cost_tracking"] + info["cost_control"], rel=1e-12)
    assert info["events"] == []


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_seeded_runs_are_identical(env_id: str) -> None:
    runs = []
    for _ in range(2):
        env = gym.make(env_id)
        obs, _ = env.reset(seed=123)
        env.action_space.seed(123)
        out = [obs, env.unwrapped.np_random.random()]
        for _ in range(30):
            obs, r, *_ = env.step(env.action_space.sample())
            out += [obs, r]
        runs.append(out)
    for a, b in zip(*runs, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_env_matches_single_env(env_id: str) -> None:
    """Same initial states and actions: the same observations, rewards, costs, and NEXT_STEP autoreset."""
    B = 3
    envs = gym.make_vec(env_id, num_envs=B, vectorization_mode="vector_entry_point")
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    single = gym.make(env_id)
    N = single.unwrapped.max_episode_steps
    x0 = np.tile(single.unwrapped.initial_state, (B, 1))
    x0[:, 0] += [0.0, 0.2, -0.3]
    x0[:, 1] += [0.0, -1.0, 0.5]
    actions = _actions(single, (N + 2) * B, seed=2).reshape(N + 2, B, -1)
    obs_v, _ = envs.reset(seed=5, options={"state": x0})
    obs_s = [single.reset(seed=5 + b, options={"state": x0[b]})[0] for b in range(B)]
    np.testing.assert_array_equal(obs_v, np.stack(obs_s))
    singles = [gym.make(env_id) for _ in range(B)]
    for b, env in enumerate(singles):
        env.reset(options={"state": x0[b]})
    for k in range(N):
        obs_v, r_v, term_v, trunc_v, info_v = envs.step(actions[k])
        for b, env in enumerate(singles):
            obs, r, term, trunc, info = env.step(actions[k, b])
            np.testing.assert_allclose(obs_v[b], obs, rtol=1e-6, atol=1e-6)
            np.testing.assert_allclose(envs.unwrapped.state[b], env.unwrapped.state, rtol=1e-9, atol=1e-9)
            assert r_v[b] == pytest.approx(r, rel=1e-9, abs=1e-12)
            assert info_v["cost_control"][b] == pytest.approx(info["cost_control"], rel=1e-9, abs=1e-12)
            assert (term_v[b], trunc_v[b]) == (term, trunc)
    assert trunc_v.all() and not term_v.any()
    # the next step resets every sub-env (its action ignored) ...
    obs_v, r_v, term_v, trunc_v, info_v = envs.step(actions[N])
    first = singles[0].reset()[0]
    np.testing.assert_array_equal(obs_v, np.tile(first, (B, 1)))
    assert not r_v.any() and not term_v.any() and not trunc_v.any() and info_v == {}  # as SyncVectorEnv
    # ... and the one after steps again from the default initial state
    obs_v, r_v, *_ = envs.step(actions[N + 1])
    obs, r, *_ = singles[0].step(actions[N + 1, 0])
    np.testing.assert_allclose(obs_v[0], obs, rtol=1e-6, atol=1e-6)
    assert r_v[0] == pytest.approx(r, rel=1e-9)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_env_matches_sync_vector_env(env_id: str) -> None:
    """Gymnasium's SyncVectorEnv of the single env is the reference of the autoreset semantics."""
    B, N = 2, gym.spec(env_id).make().unwrapped.max_episode_steps
    native = gym.make_vec(env_id, num_envs=B, vectorization_mode="vector_entry_point")
    sync = gym.make_vec(env_id, num_envs=B, vectorization_mode="sync")
    actions = _actions(native.single_action_space, 2 * N + 3, seed=3)
    np.testing.assert_array_equal(native.reset(seed=0)[0], sync.reset(seed=0)[0])
    for k in range(2 * N + 3):
        a = np.stack([actions[k], -actions[k]])
        out_n, out_s = native.step(a), sync.step(a)
        np.testing.assert_allclose(out_n[0], out_s[0], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(out_n[1], out_s[1], rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(out_n[2], out_s[2])
        np.testing.assert_array_equal(out_n[3], out_s[3])
        mask = out_s[4].get("_cost", np.zeros(B, dtype=bool))
        np.testing.assert_array_equal(out_n[4].get("_cost", np.zeros(B, dtype=bool)), mask)
        if mask.any():
            np.testing.assert_allclose(out_n[4]["cost"][mask], out_s[4]["cost"][mask], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_vector_env_api(env_id: str) -> None:
    envs = gym.make_vec(env_id, num_envs=64, vectorization_mode="vector_entry_point", render_mode="rgb_array")
    obs, info = envs.reset(seed=7)
    assert obs.shape == (64, *envs.single_observation_space.shape) and obs.dtype == np.float32
    assert envs.observation_space.contains(obs)
    # per-env seeding as SyncVectorEnv: sub-env i gets seed + i
    single = gym.make(env_id)
    single.reset(seed=7 + 5)
    assert envs.unwrapped.np_randoms[5].random() == single.unwrapped.np_random.random()
    obs, rew, term, trunc, info = envs.step(envs.action_space.sample())
    assert rew.shape == term.shape == trunc.shape == info["cost"].shape == (64,)
    assert envs.unwrapped.model is envs.unwrapped.template.model and envs.unwrapped.task.dt == 0.01
    frames = envs.render()
    assert len(frames) == 64 and frames[0].shape[2] == 3 and frames[0].dtype == np.uint8
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros(envs.single_action_space.shape))
    with pytest.raises(ValueError, match="finite"):
        envs.step(np.full(envs.action_space.shape, np.nan))
    envs.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_rendering(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    a = env.render()
    for _ in range(25):
        env.step(np.ones(env.action_space.shape, dtype=np.float32))
    b = env.render()
    assert a.shape == b.shape and a.ndim == 3 and a.shape[2] == 3 and a.dtype == np.uint8
    assert np.any(a != b)
    assert not pygame.display.get_init()  # an rgb_array frame opens no display
    # Gymnasium's wrappers that record frames run on it
    rec = gym.wrappers.RenderCollection(gym.make(env_id, render_mode="rgb_array"))
    rec.reset(seed=0)
    rec.step(rec.action_space.sample())
    frames = rec.render()
    assert len(frames) == 2 and all(f.shape == a.shape for f in frames)
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_record_video(env_id: str, tmp_path) -> None:
    pytest.importorskip("moviepy")
    folder = tmp_path / "videos"  # a new folder: RecordVideo warns when it overwrites an existing one
    env = gym.wrappers.RecordVideo(gym.make(env_id, render_mode="rgb_array"), str(folder), disable_logger=True)
    env.reset(seed=0)
    for _ in range(10):
        env.step(env.action_space.sample())
    env.close()
    assert list(folder.glob("*.mp4"))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_human_rendering(env_id: str) -> None:
    env = gym.make(env_id, render_mode="human")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    assert env.render() is None and pygame.display.get_init()
    env.close()
    assert not pygame.display.get_init()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_bad_inputs_raise_clear_errors(env_id: str) -> None:
    env = gym.make(env_id)
    env.reset(seed=0)
    m, n = env.action_space.shape[0], env.unwrapped.model.state_dim
    for bad in (np.zeros(m + 1), np.zeros((1, m)), 0.0):
        with pytest.raises(ValueError, match="shape"):
            env.step(bad)
    for value in (np.nan, np.inf, -np.inf):
        with pytest.raises(ValueError, match="finite"):
            env.step(np.full(m, value))
    for name in ("mass", "length"):
        with pytest.raises(ValueError, match=name):
            env.reset(options={"params": {name: -1.0}})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"noise": 0.1})
    with pytest.raises(ValueError, match="unknown parameter"):
        env.reset(options={"params": {"massss": 1.0}})
    with pytest.raises(ValueError, match="state"):
        env.reset(options={"state": np.zeros(n + 1)})
    with pytest.raises(ValueError, match="state"):
        env.reset(options={"state": np.full(n, np.nan)})
    with pytest.raises(ValueError):
        gym.make(env_id, max_torque=-1.0)
    with pytest.warns(UserWarning, match="render_mode"), pytest.raises(ValueError, match="render_mode"):
        gym.make(env_id, render_mode="rgb")


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_params_override_is_per_episode(env_id: str) -> None:
    env = gym.make(env_id)
    base = env.unwrapped
    nominal = base.model
    env.reset(options={"params": {"mass": 1.1, "damping": 0.02}})
    assert base.model.params.mass == 1.1 and base.model.params.damping == 0.02
    assert base.model.params.length == nominal.params.length and base.simulator.model is base.model
    x_heavy = env.step(np.full(env.action_space.shape, 0.5))[0]
    env.reset()
    assert base.model is nominal and base.simulator.model is nominal
    x_nominal = env.step(np.full(env.action_space.shape, 0.5))[0]
    assert np.any(x_heavy != x_nominal)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_constructor_arguments(env_id: str) -> None:
    env = gym.make(env_id, omega=2.0, amplitude=0.3, offset=0.1, harmonics=(0.0, 0.5, 0.0, 1.0, 0.2), n_periods=2.0,
                   dt=0.02, substeps=3, mass=1.5, length=0.8, damping=0.05, Q=(10.0, 1.0), max_torque=5.0)
    base = env.unwrapped
    ref = base.task.reference
    assert (ref.omega, ref.amplitude, ref.offset, ref.n_harmonics) == (2.0, 0.3, 0.1, 2)
    assert base.max_episode_steps == round(2 * 2 * np.pi / 2.0 / 0.02) and base.simulator.substeps == 3
    assert (base.model.params.mass, base.model.params.length, base.model.params.damping) == (1.5, 0.8, 0.05)
    assert base.control_scale[0] == 5.0 and base.metadata["render_fps"] == 50
    np.testing.assert_array_equal(base.task.Q, np.diag([10.0, 1.0]))
    obs, _ = env.reset()
    assert env.observation_space.contains(obs)
    np.testing.assert_allclose(base.state[:2], ref.x_ref(0.0))
    # a params dataclass, with single fields overriding it
    env = gym.make(env_id, params=PendulumParams(gravity=3.0, mass=2.0), mass=0.5)
    assert (env.unwrapped.model.params.gravity, env.unwrapped.model.params.mass) == (3.0, 0.5)
    # or a dict of its fields (JSON-safe: the spec round trip works)
    env = gym.make(env_id, params={"mass": 2.0, "gravity": 3.0})
    assert (env.unwrapped.model.params.gravity, env.unwrapped.model.params.mass) == (3.0, 2.0)
    with pytest.raises(TypeError, match="PendulumParams"):
        gym.make(env_id, params=[1.0])


def test_vsa_options() -> None:
    env = gym.make("vsa_envs/PendulumVSA-v0", cubic_stiffness=5.0, k0=29.7, stiffness_range=(10.0, 50.0))
    base = env.unwrapped
    assert base.model.params.cubic_stiffness == 5.0 and base.initial_state[2] == 29.7
    env.reset()
    for _ in range(30):  # the stiffness rate at its limit: k is clamped at the top of the range
        obs, *_ = env.step(np.array([0.0, 1.0], dtype=np.float32))
    assert base.state[2] == 50.0 and obs[2] == 50.0
    with pytest.raises(ValueError, match="actuator limits"):
        env.reset(options={"state": [0.0, 0.0, 60.0]})
    with pytest.raises(ValueError, match="k0"):
        gym.make("vsa_envs/PendulumVSA-v0", k0=200.0)
    with pytest.raises(ValueError, match="stiffness"):  # the VSA model carries k in its state
        env.reset(options={"params": {"stiffness": 1.0}})


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_action_maps_and_disturbance(env_id: str) -> None:
    env = gym.make(env_id)
    base = env.unwrapped
    m = env.action_space.shape[0]
    a = np.linspace(-2, 2, 5 * m).reshape(5, m)
    u = base.action_to_control(a)
    np.testing.assert_array_equal(u, np.clip(a, -1, 1) * base.control_scale)
    np.testing.assert_allclose(base.control_to_action(u), np.clip(a, -1, 1))
    np.testing.assert_allclose(base.control_to_action(2 * base.control_scale), 2.0)  # affine, not clipped
    # a disturbance moves the plant but is not in the cost of the step
    action = np.full(m, 0.2, dtype=np.float32)
    env.reset()
    _, r0, *_ = env.step(action)
    x0 = base.state
    env.reset()
    assert base.model.disturbance_names == ("tau_ext",)  # a generalised force on q, not a control
    base.disturbance = np.array([50.0])  # beyond the actuator limit
    _, r1, *_ = env.step(action)
    assert r1 == r0 and base.state[1] > x0[1] + 0.1
    env.reset()
    assert not base.disturbance.any()
    with pytest.raises(ValueError, match="disturbance"):
        base.disturbance = np.zeros(2)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_observation_is_clipped_to_its_bounds(env_id: str) -> None:
    env = gym.make(env_id)
    n = env.unwrapped.model.state_dim
    state = env.unwrapped.initial_state
    state[:2] = [100.0, -100.0]
    obs, _ = env.reset(options={"state": state})
    assert env.observation_space.contains(obs)
    assert obs[0] == env.observation_space.high[0] and obs[1] == env.observation_space.low[1]
    assert env.unwrapped.state[0] == 100.0  # the state itself is not clipped
    assert env.unwrapped.observation_names[:n] == env.unwrapped.model.state_names


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_task_start_is_the_env_start(env_id):
    """A planner that builds its problem from env.unwrapped.task starts where the env starts (k0 included)."""
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    np.testing.assert_allclose(env.unwrapped.task.initial_state(), env.unwrapped.state)
    env.close()
