"""One implementation of the episode rules: the single env is the native vector env's row.

Property test: for every registered id and two plug-in robots (the README's sliding block and a bouncing ball with
an impact self-transition), the native vector env with 1, 3 and 64 rows gives exactly the transitions of
Gymnasium's ``SyncVectorEnv`` over the single env (observations, rewards, terminations, truncations, costs,
failures, successes, events), under random actions, reset-time parameter overrides, randomised parameters
(``param_ranges``), autoresets, pushes (the disturbance) and failures. Also: every guard leaving the current mode is
watched in every phase (an unplanned impact ends the episode as ``"unexpected_event"``), and a parameter reset of
the vector env changes the plant it steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pytest

import vsa_envs
from vsa_envs.costs import QuadraticRunningCost, QuadraticStateCost
from vsa_envs.envs.base import HybridTaskEnv, HybridTaskVectorEnv, make_params
from vsa_envs.models.hybrid import HybridModel, Transition
from vsa_envs.tasks import MultiPhaseTask, TaskPhase


# ---------------------------------------------------------------------------------------------- a plug-in ball
@dataclass(frozen=True)
class BallParams:
    mass: float = 1.0  # kg
    restitution: float = 0.8
    gravity: float = 9.81  # m/s^2


class BouncingBall(HybridModel):
    """A ball over the ground ``y = 0`` (the README's recipe, plain numpy methods): ``m y'' = u - m g``, one mode and
    an impact self-transition ``v+ = -e v-`` when ``y`` falls through 0."""

    state_names, control_names, mode_names = ("y", "v"), ("force",), ("air",)
    transitions = (Transition("impact", source=0, target=0, direction=-1),)
    disturbance_names = ("push",)

    def __init__(self, params: BallParams | None = None) -> None:
        self.params = params or BallParams()

    def f(self, mode, x, u):
        p = self.params
        return np.stack(np.broadcast_arrays(x[..., 1], u[..., 0] / p.mass - p.gravity), axis=-1)

    def jacobians(self, mode, x, u):
        batch = np.broadcast_shapes(np.shape(x)[:-1], np.shape(u)[:-1])
        return (np.broadcast_to([[0.0, 1.0], [0.0, 0.0]], batch + (2, 2)),
                np.broadcast_to([[0.0], [1.0 / self.params.mass]], batch + (2, 1)))

    def disturbance_field(self, mode, x, w):
        return np.stack(np.broadcast_arrays(0.0 * w[..., 0], w[..., 0] / self.params.mass), axis=-1)

    def guard(self, transition, x):
        return np.asarray(x)[..., 0]

    def jump(self, transition, x):
        x = np.array(x, dtype=np.float64)
        x[..., 1] *= -self.params.restitution
        return x

    def jump_jacobian(self, transition, x):
        return np.broadcast_to(np.diag([1.0, -self.params.restitution]), np.shape(x)[:-1] + (2, 2))


def ball_task(dt: float = 0.01) -> MultiPhaseTask:
    """Drop from 1 m: the first bounce ends phase 0, planned at 0.5 s on the ground (a via cost ``1000 y^2`` at the
    impact: the plan brakes the fall, 0.45 s free), then 0.5 s in the air (the next impact would come 0.72 s after
    the first). A via cost on the impact speed alone (as before) let the time-based plan "bounce" in the air at 0.5 s
    while the env's ball hit the ground at 0.644 s: +67 % between the plan's J and the closed loop's."""
    effort = QuadraticRunningCost(np.zeros((2, 2)), 0.01)
    phases = (TaskPhase(0, 0.5, effort, QuadraticStateCost(np.diag([1000.0, 0.0]), [0.0, 0.0]), transition=0),
              TaskPhase(0, 0.5, effort))
    final = QuadraticStateCost(np.diag([1.0, 0.0]), [0.5, 0.0])
    return MultiPhaseTask(phases, x0=[1.0, 0.0], dt=dt, terminal_cost=final)


class BallEnv(HybridTaskEnv):
    metadata = {"render_modes": [], "render_fps": 100}

    def __init__(self, render_mode=None, params=None, param_ranges=None, max_force=5.0):
        super().__init__(BouncingBall(make_params(BallParams(), params)), ball_task(), control_scale=(max_force,),
                         render_mode=render_mode, param_ranges=param_ranges, state_bound=1e3)


class BallVectorEnv(HybridTaskVectorEnv):
    env_class = BallEnv


gym.register("test_robots/Ball-v0", entry_point=BallEnv, vector_entry_point=BallVectorEnv, max_episode_steps=200)


# ---------------------------------------------------------------------------------------------- the property
#: id -> (kwargs, a parameter override (reset option), param_ranges)
CASES: dict[str, tuple[dict, dict, dict]] = {
    "vsa_envs/PendulumTrack-v0": ({}, {"mass": 1.3}, {"mass": (0.8, 1.2)}),
    "vsa_envs/PendulumVSA-v0": ({}, {"damping": 0.05}, {"damping": (0.0, 0.1)}),
    "vsa_envs/LinearSwitching-v0": ({}, {}, {}),
    "vsa_envs/Brachiation-v0": ({"n_bars": 2}, {"arm": {"m1": 3.3}}, {}),
    "vsa_envs/BrachiationSwingUp-v0": ({}, {"arm": {"m2": 3.3}}, {}),
    "vsa_envs/BrachiationVSA-v0": ({}, {"alpha": (25.0, 25.0)}, {}),
    "vsa_envs/HopperVSA-v0": ({"n_hops": 2}, {"M": 6.5}, {}),
    "test_robots/Ball-v0": ({}, {"restitution": 0.7}, {"restitution": (0.6, 0.9)}),
}


def _compare(native, sync, B: int, steps: int, rng: np.random.Generator, push: float) -> int:
    """Step both with the same random actions (and a push on every 7th step); assert equal; count episode ends."""
    ends = 0
    n_w = native.disturbance.shape[1]
    for k in range(steps):
        a = rng.uniform(-1.2, 1.2, size=(B, *native.single_action_space.shape))
        if k % 7 == 3 and n_w:
            w = rng.normal(0.0, push, size=(B, n_w))
            native.disturbance = w
            for b, e in enumerate(sync.envs):
                e.unwrapped.disturbance = w[b]
        out_n, out_s = native.step(a), sync.step(a)
        np.testing.assert_array_equal(out_n[0], out_s[0])
        np.testing.assert_array_equal(out_n[1], out_s[1])
        np.testing.assert_array_equal(out_n[2], out_s[2])
        np.testing.assert_array_equal(out_n[3], out_s[3])
        info_n, info_s = out_n[4], out_s[4]
        assert sorted(info_n) == sorted(info_s), (sorted(info_n), sorted(info_s))
        for key in info_s:
            if key == "events":
                for en, es in zip(info_n[key], info_s[key], strict=True):
                    assert (en is None) == (es is None) or (not en and not es)
                    for a_, b_ in zip(en or [], es or [], strict=True):
                        assert (a_.time, a_.transition, a_.mode_before) == (b_.time, b_.transition, b_.mode_before)
                        np.testing.assert_array_equal(a_.state_after, b_.state_after)
            else:
                np.testing.assert_array_equal(np.asarray(info_n[key]), np.asarray(info_s[key]), err_msg=key)
        ends += int((out_n[2] | out_n[3]).sum())
    return ends


@pytest.mark.parametrize("B", [1, 3, 64])
@pytest.mark.parametrize("env_id", list(CASES))
def test_native_vector_env_is_rows_of_the_single_env(env_id: str, B: int) -> None:
    """Identical transitions: nominal episodes, then a reset with a parameter override, then randomised parameters,
    each with random actions, pushes, failures and autoresets."""
    kwargs, override, ranges = CASES[env_id]
    steps = 35 if B == 64 else 100
    push_for = gym.make(env_id, **kwargs).unwrapped.push_inertia * 5.0 / 0.01  # a 5 rad/s (m/s) kick over one step
    rng = np.random.default_rng(B)
    ends = 0
    for options, kw in ((None, kwargs), ({"params": override}, kwargs), (None, {**kwargs, "param_ranges": ranges})):
        if kw.get("param_ranges") == {}:
            continue
        kw = {**kw, "max_episode_steps": 25}  # time limits too, so every run has autoresets
        native = gym.make_vec(env_id, num_envs=B, vectorization_mode="vector_entry_point", **kw)
        sync = gym.make_vec(env_id, num_envs=B, vectorization_mode="sync", **kw)
        obs_n, _ = native.reset(seed=11, options=options)
        obs_s, _ = sync.reset(seed=11, options=options)
        np.testing.assert_array_equal(obs_n, obs_s)
        ends += _compare(native, sync, B, steps, rng, push_for)
    assert ends > 0  # the runs included episode ends, so autoresets were compared too


def test_vector_reset_with_new_params_steps_the_new_plant() -> None:
    """A second reset with other parameters steps with them (it once kept the first reset's compiled constants)."""
    single = gym.make("vsa_envs/PendulumTrack-v0").unwrapped
    vec = gym.make_vec("vsa_envs/PendulumTrack-v0", num_envs=2, vectorization_mode="vector_entry_point")
    a = np.full((2, 1), 0.3)
    for mass in (2.0, 0.5):
        single.reset(seed=0, options={"params": {"mass": mass}})
        vec.reset(seed=0, options={"params": {"mass": mass}})
        for _ in range(5):
            o1 = single.step(a[0])[0]
            o2 = vec.step(a)[0]
        np.testing.assert_array_equal(o1, o2[0])
        assert vec.unwrapped.models[0].params.mass == mass


def test_param_ranges_keep_one_model_per_row() -> None:
    vec = gym.make_vec("vsa_envs/PendulumTrack-v0", num_envs=3, vectorization_mode="vector_entry_point",
                       param_ranges={"mass": (0.5, 1.5)}, max_episode_steps=3)
    vec.reset(seed=0)
    for _ in range(40):  # 10 episodes per row
        vec.step(np.zeros((3, 1)))
    models = vec.unwrapped.models
    assert len(models) == 3 and len({m.params.mass for m in models}) == 3


# ---------------------------------------------------------------------------------------------- every guard
def _ball_run(env: BallEnv, push_from: float | None) -> tuple[dict, float]:
    env.reset(seed=0)
    info, y_min = {}, np.inf
    for _ in range(300):
        if push_from is not None and env.t >= push_from:
            env.disturbance = np.array([-80.0])
        _, _, terminated, truncated, info = env.step(np.zeros(1))
        y_min = min(y_min, float(env.state[0]))
        if terminated or truncated:
            break
    return info, y_min


def test_an_unplanned_impact_ends_the_episode() -> None:
    """The ball bounces once as planned and flies to the end of the last phase: a success; pushed down in the last
    phase it hits the ground again, which the task does not expect: ``unexpected_event`` with the impact in
    ``info["events"]``, and it never passes through the ground."""
    env = BallEnv()
    assert not env.compiled  # a plug-in robot of plain numpy methods runs the same step as Python on its methods
    info, y_min = _ball_run(env, None)
    assert info["success"] and y_min > 0.0
    info, y_min = _ball_run(env, 0.6)
    assert info["success"] is False and info["failure"] == "unexpected_event"
    assert [e.name for e in info["events"]] == ["impact"] and y_min >= -1e-9


def test_an_allowed_event_is_reported_and_the_phase_goes_on() -> None:
    task = ball_task()
    phases = (task.phases[0], TaskPhase(0, 0.5, task.phases[1].running_cost, allowed=(0,)))
    env = HybridTaskEnv(BouncingBall(), MultiPhaseTask(phases, x0=[1.0, 0.0], dt=0.01), control_scale=(5.0,))
    env.reset(seed=0)
    events = []
    for _ in range(200):
        env.disturbance = np.array([-80.0]) if env.t >= 0.6 else np.zeros(1)
        _, _, terminated, _, info = env.step(np.zeros(1))
        events += [e.name for e in info["events"]]
        if terminated:
            break
    assert info["success"] and events.count("impact") >= 2


def test_ladder_phases_ignore_the_other_bars_grasps() -> None:
    """A ladder's swing watches its own grasp and ignores those of the other bars (the same guard, other bars)."""
    env = gym.make("vsa_envs/Brachiation-v0", n_bars=3).unwrapped
    for j, ph in enumerate(env.task.phases):
        assert set(ph.ignored) == {0, 1, 2} - {j}
    assert vsa_envs  # registered ids imported


def test_several_events_in_one_step_in_the_single_and_the_vector_env() -> None:
    """A ball dropped from 1 cm with restitution 0.5 and a 0.1 s control step bounces twice within the first step:
    the planned impact ends phase 0, the second (not planned) ends the episode as ``unexpected_event``; with the
    last phase allowing impacts both are reported and the episode goes on; the single and the vector env agree."""
    effort = QuadraticRunningCost(np.zeros((2, 2)), 0.01)
    for allowed, failure in (((), "unexpected_event"), ((0,), None)):
        phases = (TaskPhase(0, 0.1, effort, transition=0), TaskPhase(0, 0.5, effort, allowed=allowed))
        task = MultiPhaseTask(phases, x0=[0.01, 0.0], dt=0.1)
        env = HybridTaskEnv(BouncingBall(BallParams(restitution=0.5)), task, control_scale=(1.0,), substeps=4)

        class Vec(HybridTaskVectorEnv):
            env_class = type("OneBall", (HybridTaskEnv,), {"__init__": lambda self, render_mode=None, _t=task: (
                HybridTaskEnv.__init__(self, BouncingBall(BallParams(restitution=0.5)), _t, control_scale=(1.0,),
                                       substeps=4))})

        vec = Vec(num_envs=2)
        env.reset(seed=0)
        vec.reset(seed=0)
        _, r, terminated, _, info = env.step(np.zeros(1))
        _, rv, term_v, _, info_v = vec.step(np.zeros((2, 1)))
        names = [e.name for e in info["events"]]
        assert names[:2] == ["impact", "impact"] and len(names) >= 2
        assert info.get("failure") == failure and terminated == (failure is not None)
        assert [e.time for e in info_v["events"][0]] == [e.time for e in info["events"]]
        assert rv[0] == r and term_v[0] == terminated


def test_rows_without_events_report_one_read_only_empty_list() -> None:
    """The rows of a step without events report ``[]``, in the single and the vector env alike: one shared list that
    cannot be changed (a step of many rows makes no lists); a copy or an unpickled one is a plain list."""
    import copy
    import pickle

    envs = gym.make_vec("vsa_envs/PendulumVSA-v0", num_envs=3, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)
    events = envs.step(np.zeros((3, 2), dtype=np.float32))[-1]["events"]
    env = gym.make("vsa_envs/PendulumVSA-v0").unwrapped
    env.reset(seed=0)
    single = env.step(np.zeros(2, dtype=np.float32))[-1]["events"]
    for e in (*events, single):
        assert e == [] and isinstance(e, list)
        with pytest.raises(TypeError):
            e.append(None)
        assert type(copy.copy(e)) is list and type(pickle.loads(pickle.dumps(e))) is list
        assert list(e) == [] and type(list(e)) is list
