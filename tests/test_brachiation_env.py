"""The brachiation envs on the generic base: the planner's problem of each task is what the env scores with
time-based switching; with event-based grasps the grasp ends the swing (paper 1's Fig. 4 optimum as the case).

The every-id checks (env checkers, vector == SyncVectorEnv, spec round trip, ...) are in test_hybrid_env.py.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import vsa_envs  # noqa: F401
from planners import solve, task_problem
from planners.agent import OCAgent

IDS = ("vsa_envs/Brachiation-v0", "vsa_envs/BrachiationSwingUp-v0", "vsa_envs/BrachiationVSA-v0")


def _episode(env, policy):
    obs, _ = env.reset(seed=0)
    ret, infos, done = 0.0, [], False
    while not done:
        obs, r, term, trunc, info = env.step(policy(obs))
        ret += r
        infos.append(info)
        done = term or trunc
    return -ret, infos


@pytest.mark.parametrize("env_id", IDS)
def test_observation_layout_and_features(env_id: str) -> None:
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    base = env.unwrapped
    names = base.observation_names
    x = base.state
    np.testing.assert_allclose(obs[: x.size], x, rtol=1e-6, atol=1e-7)
    i = names.index("sin_q1")
    np.testing.assert_allclose(obs[i : i + 4], [np.sin(x[0]), np.cos(x[0]), np.sin(x[1]), np.cos(x[1])], atol=1e-6)
    j = names.index("gripper_dx")
    r = base.model.gripper(base.mode, x)[:2] - base.model.bar_position(0)
    np.testing.assert_allclose(obs[j : j + 2], r, atol=1e-6)
    assert base.observation_layout.phase == names.index("phase")


def test_paper1_locomotion_plan_is_scored_exactly_with_time_switching() -> None:
    """Paper 1 Fig. 4's optimum, T = 1.421 s: the env with the plan's discretisation (one RK4 step per dt) scores
    the planned J (paper: 0.0067 with its own, unstated weights; ours 0.00693 with models.md's)."""
    env = gym.make("vsa_envs/Brachiation-v0", switching="time", substeps=1)
    base = env.unwrapped
    result = solve(task_problem(base.model, base.task))
    assert result.converged and result.cost == pytest.approx(0.0067, rel=0.05)
    actions = iter(result.u / base.control_scale)
    J, infos = _episode(env, lambda obs: next(actions))
    assert infos[-1]["success"] and J == pytest.approx(result.cost, rel=1e-10)
    agent = OCAgent.from_env(env)
    J, infos = _episode(env, lambda obs: agent.predict(obs)[0])
    assert J == pytest.approx(result.cost, rel=1e-6)


def test_paper1_locomotion_grasps_the_bar_on_the_event_based_env() -> None:
    """The grasp fires at the gripper's closest approach inside the capture disc, within a step of the planned
    T; the return is exactly the running cost plus the gripper cost on the state at the grasp (measured: env J
    0.0070206 vs the planned 0.0070210, planned with the grasp weighted 3 times, ``ArrivalRecipe``; 0.006863 vs
    0.006933 with the task's own weights)."""
    env = gym.make("vsa_envs/Brachiation-v0")
    base = env.unwrapped
    agent = OCAgent.from_env(env)
    J, infos = _episode(env, lambda obs: agent.predict(obs)[0])
    events = [e for i in infos for e in i["events"]]
    assert infos[-1]["success"] and [e.name for e in events] == ["grasp_1"]
    ev = events[0]
    assert abs(ev.time - 1.421) < base.dt
    y = base.model.gripper(0, ev.state_before)
    assert np.hypot(y[0] - 1.2, y[1]) < 1e-3 and abs((y[0] - 1.2) * y[2] + y[1] * y[3]) < 1e-9  # closest approach
    running = sum(i["cost_control"] for i in infos)
    assert J == pytest.approx(running + base.task.terminal_cost.cost(ev.state_before), rel=1e-9)
    assert J == pytest.approx(agent.plan.cost, rel=8e-5)


def test_closest_approach_guard_gradient_matches_finite_differences() -> None:
    from vsa_envs.models.brachiation import TorqueBrachiator, TorqueBrachiatorParams

    model = TorqueBrachiator(TorqueBrachiatorParams(grasp_rule="closest"))
    rng = np.random.default_rng(0)
    for x in (np.array([0.6, 1.8, 0.3, -0.2]), np.array([0.64, 1.85, 0.01, 0.02]), *rng.normal(size=(3, 4))):
        h, g = 1e-6, np.zeros(4)
        for i in range(4):
            e = np.zeros(4)
            e[i] = h
            g[i] = (model.guard(0, x + e) - model.guard(0, x - e)) / (2 * h)
        np.testing.assert_allclose(model.guard_gradient(0, x), g, rtol=1e-6, atol=1e-7)
    assert model.transitions[0].direction == 1


def test_a_grasp_too_fast_is_a_failure() -> None:
    env = gym.make("vsa_envs/Brachiation-v0", params={"max_grasp_speed": 1e-4})
    agent = OCAgent.from_env(env)
    J, infos = _episode(env, lambda obs: agent.predict(obs)[0])
    assert infos[-1]["failure"] == "grasp_too_fast" and J > agent.plan.cost


def test_ladder_of_bars_rebases_on_each_grasp() -> None:
    env = gym.make("vsa_envs/Brachiation-v0", n_bars=3, switching="time", substeps=1)
    base = env.unwrapped
    assert base.task.n_phases == 3 and len(base.model.transitions) == 3
    result = solve(task_problem(base.model, base.task))
    actions = iter(result.u / base.control_scale)
    J, infos = _episode(env, lambda obs: next(actions))
    events = [e for i in infos for e in i["events"]]
    assert [e.name for e in events] == ["grasp_1", "grasp_2"] and infos[-1]["success"]
    assert J == pytest.approx(result.cost, rel=1e-9)
    np.testing.assert_allclose(events[0].state_after[2:], 0.0)  # the grasp absorbs the velocity


def test_ladder_with_event_grasps_arms_one_bar_at_a_time() -> None:
    """Every grasp_j guard of the ladder is the same test in the same mode; each swing ignores the grasps of the
    other bars (``TaskPhase.ignored``), so the events are grasp_1, grasp_2, grasp_3 (not grasp_1 three times), in the
    single and the native vector env."""
    env = gym.make("vsa_envs/Brachiation-v0", n_bars=3)
    agent = OCAgent.from_env(env)
    _, infos = _episode(env, lambda obs: agent.predict(obs)[0])
    names = [e.name for i in infos for e in i["events"]]
    assert names == ["grasp_1", "grasp_2", "grasp_3"] and infos[-1]["success"]
    vec = gym.make_vec("vsa_envs/Brachiation-v0", num_envs=2, vectorization_mode="vector_entry_point", n_bars=3)
    assert [ph.ignored for ph in vec.unwrapped.task.phases] == [(1, 2), (0, 2), (0, 1)]
    obs, _ = vec.reset(seed=0)
    seen = []
    for _ in range(len(infos)):
        obs, _, term, trunc, info = vec.step(agent.predict(obs)[0])
        seen += [e.name for e in (info.get("events", [None])[0] or [])]
        if term[0] or trunc[0]:
            break
    assert seen == names
