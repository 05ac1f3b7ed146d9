"""The generic hybrid-task env on every registered id, and LinearSwitching-v0 as its exact test case.

References independent of the env code: the planner's problem of the same task (an LQ-exact iLQR), the
env's own single instances (for the native vector env) and Gymnasium's ``SyncVectorEnv`` (for autoreset,
seeding and the ``info`` layout), and closed forms for the events.
"""

from __future__ import annotations

import copy
import json
import pickle
import warnings
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest

import vsa_envs
from planners import multiphase_problem, solve
from planners.agent import OCAgent
from vsa_envs.envs.base import HybridTaskEnv
from vsa_envs.envs.linear_switching import linear_switching_task
from vsa_envs.models import LinearSwitchingSystem
from vsa_envs.models.hybrid import HybridModel, Transition
from vsa_envs.primitives import PeriodicPrimitive
from vsa_envs.tasks import PeriodicTrackingTask

ENV_IDS = list(vsa_envs.ENV_IDS)
LS = "vsa_envs/LinearSwitching-v0"
#: per id: (a parameter override, JSON-safe), (a randomised parameter range or None), (the control-limit kwarg)
PER_ID = {
    "vsa_envs/PendulumTrack-v0": ({"damping": 0.03}, {"damping": (0.0, 0.05)}, "max_torque"),
    "vsa_envs/PendulumVSA-v0": ({"damping": 0.03}, {"damping": (0.0, 0.05)}, "max_torque"),
    LS: ({"stiffnesses": [1.0, 2.2, 5.0]}, None, "max_force"),
    "vsa_envs/Brachiation-v0": ({"arm": {"d1": 0.04}, "capture_radius": 0.04}, {"capture_radius": (0.03, 0.06)},
                                "max_torque"),
    "vsa_envs/BrachiationSwingUp-v0": ({"arm": {"m1": 3.1}}, None, "max_torque"),
    "vsa_envs/BrachiationVSA-v0": ({"kappa": 760.0, "alpha": [30.0, 30.0]}, {"kappa": (700.0, 800.0)}, None),
    "vsa_envs/HopperVSA-v0": ({"J": 0.55}, {"M": (11.5, 12.5)}, None),
}


@pytest.fixture(autouse=True)
def _headless(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("SDL_AUDIODRIVER", "dummy")


@pytest.fixture(scope="module")
def ls_agent() -> OCAgent:
    """The complete solution at Table I's times (the env's default schedule), closed loop."""
    return OCAgent.from_env(gym.make(LS))


def _run(env, policy, seed=0, options=None):
    """One episode; returns (return, list of infos, last obs)."""
    obs, _ = env.reset(seed=seed, options=options)
    ret, infos, done = 0.0, [], False
    while not done:
        obs, r, term, trunc, info = env.step(policy(obs))
        ret += r
        infos.append(info)
        done = term or trunc
    return ret, infos, obs


# ---------------------------------------------------------------------------------------------- every id
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_env_checkers(env_id: str) -> None:
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(env_id).unwrapped)
        sb3_check_env(gym.make(env_id), warn=True)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_step_before_reset_raises(env_id: str) -> None:
    env = gym.make(env_id).unwrapped
    with pytest.raises(gym.error.ResetNeeded):
        env.step(env.action_space.sample())
    vec = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(gym.error.ResetNeeded):
        vec.step(vec.action_space.sample())


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_spec_json_round_trip_with_params(env_id: str) -> None:
    params = PER_ID[env_id][0]
    env = gym.make(env_id, params=params)
    assert env.unwrapped.model.params != gym.make(env_id).unwrapped.model.params
    spec = gym.envs.registration.EnvSpec.from_json(env.spec.to_json())
    again = spec.make()
    assert again.unwrapped.model.params == env.unwrapped.model.params
    assert json.loads(env.spec.to_json())["kwargs"]["params"] == params


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_pickle_and_deepcopy_after_render(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    for clone in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env)):
        assert clone.unwrapped.step_index == 1
        np.testing.assert_array_equal(clone.unwrapped.state, env.unwrapped.state)
        np.testing.assert_array_equal(clone.render(), frame)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_time_limit_from_gym_make_longer_and_shorter(env_id: str) -> None:
    n = gym.spec(env_id).max_episode_steps
    for limit in (5, n + 7) if "Pendulum" in env_id else (5,):
        env = gym.make(env_id, max_episode_steps=limit)
        env.reset(seed=0)
        zero = np.zeros(env.action_space.shape, dtype=np.float32)
        ends = [any(env.step(zero)[2:4]) for _ in range(limit)]
        assert ends == [False] * (limit - 1) + [True], limit


def test_own_horizon_when_the_task_horizon_is_not_the_default() -> None:
    env = gym.make("vsa_envs/PendulumTrack-v0", omega=3.083)  # 204 steps a period, not 628
    env.reset(seed=0)
    n = env.unwrapped.task.n_steps
    ends = [env.step(np.zeros(1, dtype=np.float32))[3] for _ in range(n)]
    assert n == 204 and ends[-1] and not any(ends[:-1])
    vec = gym.make_vec("vsa_envs/PendulumTrack-v0", num_envs=2, vectorization_mode="vector_entry_point", omega=3.083)
    assert vec.unwrapped.max_episode_steps == 204


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_bad_inputs_raise_instead_of_nan(env_id: str) -> None:
    env = gym.make(env_id)
    n = env.unwrapped.model.state_dim
    big = np.zeros(n)
    big[1] = 1e300
    with pytest.raises(ValueError, match="out of range"):
        env.reset(options={"state": big})
    scale = PER_ID[env_id][2]
    if scale is not None:
        with pytest.raises(ValueError, match="overflow"):
            gym.make(env_id, **{scale: 1e300})
    with pytest.raises(ValueError, match="unknown parameter"):
        gym.make(env_id, param_ranges={"nope": (0.0, 1.0)})
    with pytest.raises(ValueError, match="action must be real"):
        env.reset(seed=0)
        env.step(np.zeros(env.action_space.shape) + 0.5j)


#: a parameter of each robot that a huge value overflows in the parameter dataclass (a length)
HUGE = {"vsa_envs/PendulumTrack-v0": {"length": 1e300}, "vsa_envs/PendulumVSA-v0": {"length": 1e300},
        "vsa_envs/Brachiation-v0": {"arm": {"l1": 1e300}}, "vsa_envs/BrachiationSwingUp-v0": {"arm": {"l1": 1e300}},
        "vsa_envs/BrachiationVSA-v0": {"arm_sets": [{"l1": 1e300}, None]}, "vsa_envs/HopperVSA-v0": {"r0": 1e300},
        "vsa_envs/LinearSwitching-v0": None}


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_overflowing_parameters_raise_a_value_error_naming_them(env_id: str) -> None:
    """``reset(options={"params": ...})`` with a value the parameters overflow on: a ``ValueError`` naming the field
    (it was a raw ``OverflowError``)."""
    params = HUGE[env_id]
    if params is None:
        pytest.skip("no length-like parameter")
    env = gym.make(env_id).unwrapped  # (gymnasium's passive checker cannot take a reset that raised)
    with pytest.raises(ValueError, match=next(iter(params))):
        env.reset(seed=0, options={"params": params})
    env.reset(seed=0)  # the env is still usable
    env.step(env.action_space.sample())


def test_extreme_parameters_end_the_episode_as_a_failure_not_nan() -> None:
    env = gym.make("vsa_envs/PendulumTrack-v0", mass=1e-300)
    obs, _ = env.reset(seed=0)
    with warnings.catch_warnings():  # numpy warns of the overflow; the env ends the episode
        warnings.simplefilter("ignore", RuntimeWarning)
        obs, r, term, trunc, info = env.step(np.ones(1, dtype=np.float32))
    assert term and info["failure"] in ("state_out_of_range", "non_finite_state") and not info["success"]
    assert np.isfinite(obs).all() and np.isfinite(r)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_native_vector_env_equals_sync_vector_env(env_id: str, ls_agent: OCAgent) -> None:
    """Same seeds (ints and None), actions and reset options: the same observations, rewards, flags and
    ``info`` (keys, masks, values) over several autoresets, with parameter randomisation on."""
    params, ranges, _ = PER_ID[env_id]
    kwargs = {"param_ranges": ranges} if ranges else {}
    B = 3
    native = gym.make_vec(env_id, num_envs=B, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec(env_id, num_envs=B, vectorization_mode="sync", **kwargs)
    for seed in (0, [4, None, 6]):
        o_n, i_n = native.reset(seed=seed, options={"params": params})
        o_s, i_s = sync.reset(seed=seed, options={"params": params})
        if seed == 0:
            np.testing.assert_array_equal(o_n, o_s)
        assert i_n == i_s == {}
    native.reset(seed=1)
    o_s, _ = sync.reset(seed=1)
    rng = np.random.default_rng(0)
    steps = {LS: 700, "vsa_envs/PendulumTrack-v0": 1300, "vsa_envs/HopperVSA-v0": 600}.get(
        env_id, 2 * gym.spec(env_id).max_episode_steps // 3
    )
    for _ in range(steps):
        a = rng.uniform(-1.2, 1.2, size=native.action_space.shape).astype(np.float32)
        if env_id == LS:  # env 0 follows the plan (switches, success), the others act at random (misses)
            a[0] = ls_agent.predict(o_s[0])[0]
        out_n, out_s = native.step(a), sync.step(a)
        o_s = out_s[0]
        np.testing.assert_allclose(out_n[0], out_s[0], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(out_n[1], out_s[1], rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(out_n[2], out_s[2])
        np.testing.assert_array_equal(out_n[3], out_s[3])
        info_n, info_s = out_n[4], out_s[4]
        assert sorted(info_n) == sorted(info_s)
        for key, v_s in info_s.items():
            v_n = info_n[key]
            assert v_n.dtype == v_s.dtype and v_n.shape == v_s.shape, key
            if key == "events":
                for e_n, e_s in zip(v_n, v_s, strict=True):
                    assert (e_n is None) == (e_s is None)
                    if e_n is not None:
                        assert [(e.name, e.mode_before, e.mode_after) for e in e_n] == [
                            (e.name, e.mode_before, e.mode_after) for e in e_s
                        ]
                        np.testing.assert_allclose([e.time for e in e_n], [e.time for e in e_s], rtol=1e-9)
            elif v_s.dtype == object:
                assert list(v_n) == list(v_s), key
            else:
                np.testing.assert_allclose(v_n, v_s, rtol=1e-9, atol=1e-12, err_msg=key)
    if env_id == LS:
        assert native.unwrapped.mode.max() >= 1  # the planned sub-env switched


# ---------------------------------------------------------------------------------------------- LinearSwitching-v0
def test_linear_switching_time_based_env_scores_the_planned_cost_exactly() -> None:
    """``switching="time"`` integrates the planner's problem: its feedforward gives the planned J to
    round-off (float64 actions), and the closed loop from float32 observations to 1e-6."""
    env = gym.make(LS, switching="time", substeps=1)  # the planner's discretisation: one RK4 step per dt
    base = env.unwrapped
    problem = multiphase_problem(base.model, base.task)
    result = solve(problem)
    actions = iter(result.u / base.control_scale)
    ret, infos, _ = _run(env, lambda obs: next(actions))
    assert infos[-1]["success"] and len(infos) == problem.n_steps
    assert -ret == pytest.approx(result.cost, rel=1e-10)
    events = [e for info in infos for e in info["events"]]
    assert [(e.name, e.mode_before, e.mode_after) for e in events] == [("switch_1_2", 0, 1), ("switch_2_3", 1, 2)]
    np.testing.assert_allclose([e.time for e in events], base.task.switch_times, atol=1e-12)
    np.testing.assert_allclose([e.state_before for e in events], result.x_minus, rtol=1e-10, atol=1e-12)
    agent = OCAgent.from_env(env)
    ret, _, _ = _run(env, lambda obs: agent.predict(obs)[0])
    assert agent.plan.cost == pytest.approx(result.cost, rel=1e-12)
    assert -ret == pytest.approx(result.cost, rel=1e-6)
    # with the env's default 2 RK4 sub-steps the plant is integrated more finely than the plan
    env2 = gym.make(LS, switching="time")
    actions = iter(result.u / base.control_scale)
    ret2, _, _ = _run(env2, lambda obs: next(actions))
    assert -ret2 == pytest.approx(result.cost, rel=1e-8)


def test_linear_switching_event_based_closed_loop_passes_the_via_points(ls_agent: OCAgent) -> None:
    """Paper 2's protocol: plan with time-based switching, run on the event-based plant. The plan at Table I's
    times passes the three via-points and the env's J is within 1 % of the planned J."""
    env = gym.make(LS)
    ret, infos, obs = _run(env, lambda o: ls_agent.predict(o)[0])
    events = [e for info in infos for e in info["events"]]
    assert infos[-1]["success"] and [e.name for e in events] == ["switch_1_2", "switch_2_3"]
    assert events[0].state_before[0] == pytest.approx(2.0, abs=1e-9)  # the guard: x1 up through 2
    assert events[1].state_before[0] == pytest.approx(5.0, abs=0.01)  # the apex near the via-point x1 = 5
    assert events[1].state_before[1] == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(env.unwrapped.state, [-5.0, 0.0], atol=0.01)
    np.testing.assert_allclose([e.time for e in events], (1.43, 2.65), atol=0.01)
    assert -ret == pytest.approx(ls_agent.plan.cost, rel=0.01)
    # the return is minus J: running cost + via-point costs at the events + final cost
    task = env.unwrapped.task
    via = sum(float(ph.via_cost.cost(e.state_before)) for ph, e in zip(task.phases, events, strict=False))
    assert sum(i["cost_events"] for i in infos) == pytest.approx(via + task.final_cost(env.unwrapped.state, 0.0))


def test_agent_reindexes_its_plan_at_the_event(ls_agent: OCAgent) -> None:
    """After a switch the plan's next phase starts at the detected event: the index is the phase's
    start plus the time since the event, whatever the step count."""
    plan = ls_agent.plan
    starts = plan.phase_starts
    k = plan.index(np.array([1, 1, 0, 0]), np.array([0.004, 0.006, 10.0, 0.0]), 0.01)
    np.testing.assert_array_equal(k, [starts[1], starts[1] + 1, starts[1] - 1, 0])
    # an early event: phase 2 of the plan starts at it, not at the planned step count
    env = gym.make(LS, guard_levels=(1.9, 0.0))  # switch 1 fires earlier than planned
    obs, _ = env.reset(seed=0)
    k_event = None
    while True:
        obs, _, term, trunc, info = env.step(ls_agent.predict(obs)[0])
        if info["events"] and k_event is None:
            k_event, t_event = env.unwrapped.step_index, info["events"][0].time
            phase = ls_agent._phase_of(obs[None], None)[0]
            k = plan.index(np.array([phase]), obs[None, 6], 0.01)[0]
            assert phase == 1 and k == starts[1] + round((k_event * 0.01 - t_event) / 0.01)
        if term or trunc:
            break
    assert k_event < starts[1] and info["success"]
    np.testing.assert_allclose(env.unwrapped.state, [-5.0, 0.0], atol=0.05)


def test_missed_switch_is_a_failure_that_pays_the_missed_goals() -> None:
    env = gym.make(LS)
    ret, infos, _ = _run(env, lambda o: np.zeros(1, dtype=np.float32))  # never reaches x1 = 2
    last = infos[-1]
    assert last["failure"] == "missed_switch" and not last["success"]
    assert len(infos) == int(round(2 * 1.43 / 0.01)) + 1
    task = env.unwrapped.task
    x = env.unwrapped.state
    t = len(infos) * 0.01
    expected = task.failure_cost(x, 0, t)
    assert last["cost_events"] == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(500 * 4 + 500 * 25, rel=1e-12)  # the first via-point and the target, at x = 0
    base = env.unwrapped  # and the env's charge: both switches missed, and the planned T_f - t left
    assert base.n_goal_events == 2 and t < task.horizon == pytest.approx(4.05)
    charge = 2 * base.miss_cost + base.failure_rate * (task.horizon - t)
    assert last["cost_failure"] == pytest.approx(charge, rel=1e-12)
    assert ret == pytest.approx(-(expected + charge), rel=1e-12)


@dataclass(frozen=True)
class BallParams:
    gravity: float = 9.81  # m/s^2
    restitution: float = 0.5


class BouncingBall(HybridModel):
    """A ball bouncing on the floor: the classic Zeno system (bounces accumulate in finite time)."""

    state_names, control_names, transitions = ("y", "v"), ("f",), (Transition("bounce", 0, 0, -1),)

    def __init__(self, params: BallParams | None = None) -> None:
        self.params = params or BallParams()

    def f(self, mode, x, u):
        return np.stack(np.broadcast_arrays(x[..., 1], -self.params.gravity + u[..., 0]), axis=-1)

    def jacobians(self, mode, x, u):
        batch = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
        fx = np.broadcast_to([[0.0, 1.0], [0.0, 0.0]], batch + (2, 2))
        return fx, np.broadcast_to([[0.0], [1.0]], batch + (2, 1))

    def guard(self, transition, x):
        return x[..., 0]

    def jump(self, transition, x):
        return x * [1.0, -self.params.restitution]

    def jump_jacobian(self, transition, x):
        return np.broadcast_to(np.diag([1.0, -self.params.restitution]), x.shape[:-1] + (2, 2))


def test_zeno_ends_the_episode_as_a_failure() -> None:
    task = PeriodicTrackingTask(PeriodicPrimitive.sine(0.0, 1.0), Q=np.zeros(2), R=[[1e-3]], state_dim=2, dt=0.05,
                                initial_extra=(0.0, 0.0))  # fmt: skip
    env = HybridTaskEnv(BouncingBall(), task, control_scale=(1.0,), substeps=1)
    env.reset(options={"state": [1.0, 0.0]})
    bounces, info = [], {}
    for _ in range(60):
        _, r, term, trunc, info = env.step(np.zeros(1))
        bounces += info["events"]
        assert np.isfinite(r)
        if term:
            break
    assert term and info["failure"] == "zeno" and not info["success"]
    assert len(bounces) > 16 and all(e.name == "bounce" for e in bounces)
    t_inf = np.sqrt(2 / 9.81) * (1 + 2 * 0.5 / (1 - 0.5))  # the Zeno time of a ball dropped from 1 m, e = 0.5
    assert bounces[-1].time < t_inf < env.t + 0.05


def test_disturbance_is_a_generalised_force() -> None:
    env = gym.make(LS)
    base = env.unwrapped
    assert base.model.disturbance_names == ("force",) and base.disturbance.shape == (1,)
    env.reset()
    base.disturbance = np.array([3.0])
    _, r, *_ = env.step(np.zeros(1, dtype=np.float32))
    assert r == 0.0  # not in the cost
    assert base.state[1] == pytest.approx(3.0 * 0.01, rel=1e-3)  # x2' = -k x1 + u + w


def test_parameter_randomisation_is_seeded() -> None:
    env = gym.make("vsa_envs/PendulumTrack-v0", param_ranges={"mass": (0.8, 1.2), "damping": [0.0, 0.05]})
    draws = []
    for seed in (3, 3, 4):
        env.reset(seed=seed)
        draws.append((env.unwrapped.model.params.mass, env.unwrapped.model.params.damping))
    assert draws[0] == draws[1] != draws[2]
    assert 0.8 <= draws[0][0] <= 1.2
    env.reset(options={"params": {"mass": 2.0}})  # an explicit override wins over the draw
    assert env.unwrapped.model.params.mass == 2.0


# ---------------------------------------------------------------------------------------------- the agent's contract
def test_agent_from_native_vector_env_runs_the_batch(ls_agent: OCAgent) -> None:
    vec = gym.make_vec(LS, num_envs=4, vectorization_mode="vector_entry_point")
    agent = OCAgent.from_env(vec)
    np.testing.assert_allclose(agent.plan.u, ls_agent.plan.u, rtol=1e-12)
    obs, _ = vec.reset(seed=0)
    total, done = np.zeros(4), np.zeros(4, dtype=bool)
    while not done.all():
        obs, r, term, trunc, _ = vec.step(agent.predict(obs)[0])
        total += np.where(done, 0.0, r)
        done |= term | trunc
    np.testing.assert_allclose(-total, -total[0])
    assert -total[0] == pytest.approx(agent.plan.cost, rel=0.01)


def test_agent_refuses_wrappers_that_change_what_it_reads() -> None:
    from gymnasium.wrappers import NormalizeObservation, RescaleAction

    env = gym.make("vsa_envs/PendulumTrack-v0")
    for wrapped in (RescaleAction(env, np.float32(0.0), np.float32(1.0)), NormalizeObservation(env)):
        with pytest.raises(ValueError, match=type(wrapped).__name__):
            OCAgent.from_env(wrapped)


def test_agent_rejects_nan_and_bad_shapes(ls_agent: OCAgent) -> None:
    obs = np.zeros(8, dtype=np.float32)
    obs[2] = 1.0
    with pytest.raises(ValueError, match="finite"):
        ls_agent.predict(np.full(8, np.nan))
    with pytest.raises(ValueError, match=r"shape \(8,\)"):
        ls_agent.predict(np.zeros(7))
    with pytest.raises(ValueError, match="state"):
        ls_agent.predict(np.stack([obs, obs]), state=np.zeros(3, dtype=np.int64))


def test_agent_keeps_a_binding_stiffness_range() -> None:
    """The VSA optimum wants k up to ~31; with the range capped at 25 the plan keeps k <= 25 (a penalty) and
    the env, which clamps k, scores what was planned."""
    env = gym.make("vsa_envs/PendulumVSA-v0", stiffness_range=(0.0, 25.0))
    agent = OCAgent.from_env(env)
    assert agent.limit_weight > 0 and agent.plan.x[:, 2].max() <= 25.0 + 1e-3
    ret, _, _ = _run(env, lambda o: agent.predict(o)[0])
    assert -ret == pytest.approx(agent.plan.cost, rel=0.01)


def test_agent_load_checks_the_env(tmp_path, ls_agent: OCAgent) -> None:
    path = tmp_path / "plan.npz"
    ls_agent.save(path)
    loaded = OCAgent.load(path, gym.make(LS))
    obs = gym.make(LS).reset(seed=0)[0]
    np.testing.assert_array_equal(loaded.predict(obs)[0], ls_agent.predict(obs)[0])
    np.testing.assert_array_equal(loaded.plan.phase_starts, ls_agent.plan.phase_starts)
    with pytest.raises(ValueError, match="dt"):
        OCAgent.load(path, gym.make(LS, dt=0.02))
    with pytest.raises(ValueError, match="durations"):
        OCAgent.load(path, gym.make(LS, times=(1.0, 2.0, 3.0)))
    with pytest.raises(ValueError, match="stiffnesses"):
        OCAgent.load(path, gym.make(LS, params={"stiffnesses": [1.0, 3.0, 5.0]}))
    with pytest.raises(ValueError, match="LinearSwitchingSystem"):
        OCAgent.load(path, gym.make("vsa_envs/PendulumTrack-v0"))


def test_frequency_optimised_plan_loads_on_an_env_at_its_omega(tmp_path) -> None:
    from planners.temporal import TemporalOptions

    env = gym.make("vsa_envs/PendulumTrack-v0", dt=2 * np.pi / 120)
    agent = OCAgent.from_env(env, optimize_frequency=True, temporal_options=TemporalOptions(max_iter=60))
    path = tmp_path / "freq.npz"
    agent.save(path)
    at_omega = gym.make("vsa_envs/PendulumTrack-v0", dt=2 * np.pi / 120, omega=agent.omega)
    loaded = OCAgent.load(path, at_omega)
    assert loaded.dt == at_omega.unwrapped.dt and loaded.omega == agent.omega
    ret, _, _ = _run(at_omega, lambda o: loaded.predict(o)[0])
    assert -ret == pytest.approx(agent.plan.cost, rel=0.05)
    with pytest.raises(ValueError, match="omega"):
        OCAgent.load(path, env)


def test_evaluate_policy_equals_a_hand_written_loop(ls_agent: OCAgent) -> None:
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    env = gym.make(LS)
    mean, std = evaluate_policy(ls_agent, Monitor(env), n_eval_episodes=2, deterministic=True)
    ret, _, _ = _run(env, lambda o: ls_agent.predict(o)[0])
    assert mean == pytest.approx(ret, rel=1e-6) and std == pytest.approx(0.0, abs=1e-6)


def test_plug_in_env_subclass_needs_no_pendulum() -> None:
    """The base takes any model and task: the linear switching system with a shorter schedule."""
    env = HybridTaskEnv(LinearSwitchingSystem(), linear_switching_task((0.5, 1.0, 1.5)), control_scale=(30.0,))
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape == (8,)
    layout = env.observation_layout
    assert (layout.mode, layout.phase, layout.phase_time) == ((2, 3, 4), 5, 6)


def test_add_your_own_robot_example_runs() -> None:
    """The README's plug-in example (scripts/example_own_robot.py), run as a user runs it."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "scripts/example_own_robot.py"], cwd=root, capture_output=True, text=True,
                         timeout=300)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "event onto_sand" in out.stdout and "success = True" in out.stdout
    planned, env_j = (float(v) for v in (out.stdout.split("planned J = ")[1].split(",")[0],
                                         out.stdout.split("env J = ")[1].split(",")[0]))  # fmt: skip
    # measured 3.1e-4 (the event fires at 1.0002 s, planned at 1.00 s); J is printed to 4 decimals (2.6e-4 a digit)
    assert env_j == pytest.approx(planned, rel=6e-4)
    # the same robot with kernels steps compiled, the episode the same (measured: bitwise)
    line = out.stdout.split("with kernels: ")[1]
    assert line.startswith("compiled = True (the methods' env: False)")
    assert float(line.split("env J = ")[1].split(",")[0]) == env_j
    assert float(line.split("end states ")[1].split(" apart")[0]) <= 1e-12


def test_control_offset_maps_the_action_box_onto_any_control_box() -> None:
    env = HybridTaskEnv(LinearSwitchingSystem(), linear_switching_task(), control_scale=(2.0,), control_offset=(3.0,))
    actions = np.array([[-1.0], [0.0], [1.0], [5.0]])
    np.testing.assert_allclose(env.action_to_control(actions), [[1.0], [3.0], [5.0], [5.0]])
    np.testing.assert_allclose(env.control_to_action(np.array([1.0, 3.0, 5.0])), [-1.0, 0.0, 1.0])
    env.reset(seed=0)
    _, r, *_ = env.step(np.zeros(1))
    assert -r == pytest.approx(0.1 * 3.0**2 * 0.01)  # R u^2 dt with u = 3
    with pytest.raises(ValueError, match="control_offset"):
        HybridTaskEnv(LinearSwitchingSystem(), linear_switching_task(), control_scale=(2.0,), control_offset=(np.nan,))


def test_a_robot_can_reject_an_expected_event(ls_agent: OCAgent) -> None:
    from vsa_envs.envs.linear_switching import LinearSwitchingEnv

    class Fragile(LinearSwitchingEnv):  # a switch faster than 1 m/s breaks the robot
        def _event_failure(self, event, phase_start, model):
            return "too_fast" if abs(event.state_before[1]) > 1.0 else None

    env = Fragile()
    ret, infos, _ = _run(env, lambda o: ls_agent.predict(o)[0])
    assert infos[-1]["failure"] == "too_fast" and infos[-1]["events"][0].name == "switch_1_2"


@pytest.mark.parametrize(
    ("env_id", "kwargs", "goal"),
    [
        ("vsa_envs/PendulumTrack-v0", {}, 0),
        ("vsa_envs/LinearSwitching-v0", {}, 2),
        ("vsa_envs/Brachiation-v0", {"n_bars": 3}, 3),
        ("vsa_envs/BrachiationVSA-v0", {}, 4),
        ("vsa_envs/BrachiationVSA-v0", {"switching": "time"}, 3),
    ],
)
def test_goal_events_count_the_switches_to_reach(env_id, kwargs, goal):
    env = gym.make(env_id, **kwargs).unwrapped
    env.reset(seed=0)
    assert env.n_goal_events == goal
    assert env.events_reached(True) == goal and env.events_reached(False) == 0


def test_vector_env_periodicity_cost_uses_each_start():
    """A periodic task with a periodicity weight (paper 1 eq. 9): the vector env charges each sub-env's final cost
    against its own start (a reset option's state), as the single env does."""
    from vsa_envs.envs.base import HybridTaskEnv, HybridTaskVectorEnv
    from vsa_envs.models import Pendulum
    from vsa_envs.primitives import PeriodicPrimitive
    from vsa_envs.tasks import PeriodicTrackingTask

    class _PeriodicEnv(HybridTaskEnv):
        def __init__(self, render_mode=None, max_episode_steps=None):
            task = PeriodicTrackingTask(PeriodicPrimitive.sine(0.5, 2 * np.pi), Q=np.eye(2), R=np.eye(1) * 0.1,
                                        state_dim=2, dt=0.05, P_T=np.eye(2) * 100.0)
            super().__init__(Pendulum(), task, control_scale=(5.0,), render_mode=render_mode,
                             max_episode_steps=max_episode_steps)

    class _PeriodicVectorEnv(HybridTaskVectorEnv):
        env_class = _PeriodicEnv

    starts = np.array([[0.3, 0.0], [-0.2, 0.5]])
    vec = _PeriodicVectorEnv(num_envs=2)
    vec.reset(seed=0, options={"state": starts})
    singles = [_PeriodicEnv() for _ in range(2)]
    for env, x0 in zip(singles, starts, strict=True):
        env.reset(seed=0, options={"state": x0})
    a = np.full((2, 1), 0.2, dtype=np.float32)
    for _ in range(singles[0].max_episode_steps):
        _, r_vec, *_ = vec.step(a)
        r_single = [env.step(a[b])[1] for b, env in enumerate(singles)]
        np.testing.assert_allclose(r_vec, r_single, rtol=1e-12, atol=1e-12)
