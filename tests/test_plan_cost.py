"""The plan's J is what the env charges (issue 19 items 3 and 4): on every registered id the closed loop of
``OCAgent.from_env`` from the nominal start pays minus its return = the plan's J (running, via-point, terminal
and time costs), to the tolerance measured for that id, and a test per id says which.

The gaps left are those of the event-based switches inside a control step (issue 19 item 3; the agent applies
the next phase's law through a switch due inside a step, :meth:`planners.agent.OCAgent._multiphase_control`):
measured when the tolerances were set (x 1.5, rounded up), the env against the plan:

| id | plan J | env J | rel. |
|---|---|---|---|
| PendulumTrack-v0 | 5.65781 | 5.65781 | 8e-9 |
| PendulumVSA-v0 | 0.144819 | 0.144818 | -2e-6 |
| LinearSwitching-v0 | 6.58992 | 6.58863 | -0.0196 % (+0.418 % holding the old phase's command through a switch) |
| Brachiation-v0 | 0.00702096 | 0.00702063 | -4.8e-5 (grasp weighted 3x: `ArrivalRecipe`) |
| BrachiationSwingUp-v0 | 60.2591 | 60.2575 | -2.6e-5 (w_T T = 44.37 of it: the plan counts it since issue 19 item 4) |
| BrachiationVSA-v0 | 22.3600 | 22.4307 | +0.32 % (+0.49 % with the Newton rollout's plan; +110 % before its recipe planned on the grid, slowly on the bars) |
| HopperVSA-v0, 10 hops | 10 x 0.0119921 | 0.124366 | +3.71 % (per cycle: the plan is one cycle, run hop after hop; +2.42 % with the one-cycle gains, before the periodic ones of issue 19 item 5) |
| the plug-in ball (`tests/test_one_implementation.py`) | 0.0124619 | 0.0124590 | -0.023 % (its impact at 0.4999 s) |
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import pytest

import vsa_envs  # noqa: F401  (registers the ids)
from planners.agent import OCAgent

#: |J env - J plan| / J plan allowed per id (measured x 1.5, see the module docstring)
REL = {
    "vsa_envs/PendulumTrack-v0": 1e-7,
    "vsa_envs/PendulumVSA-v0": 5e-6,
    "vsa_envs/LinearSwitching-v0": 3e-4,
    "vsa_envs/Brachiation-v0": 8e-5,
    "vsa_envs/BrachiationSwingUp-v0": 5e-5,
    "vsa_envs/BrachiationVSA-v0": 0.005,
    "vsa_envs/HopperVSA-v0": 0.056,
}
#: ids whose closed loop does not pay the plan's J yet, with why (strict xfails: the test fails when they start to);
#: none since BrachiationVSA-v0's recipe plans on the env's grid with an approach cost (issue 19 item 3)
KNOWN_GAP: dict[str, str] = {}


def _episode(env, agent):
    obs, _ = env.reset(seed=0)
    J, info = 0.0, {}
    while True:
        obs, r, terminated, truncated, info = env.step(agent.predict(obs)[0])
        J -= float(r)
        if terminated or truncated:
            return J, info


@pytest.mark.parametrize("env_id", sorted(REL))
def test_the_closed_loop_pays_the_plans_J(env_id: str, request: pytest.FixtureRequest) -> None:
    if env_id in KNOWN_GAP:
        request.applymarker(pytest.mark.xfail(reason=KNOWN_GAP[env_id], strict=True))
    env = gym.make(env_id, **({"n_hops": 10} if "Hopper" in env_id else {}))
    with warnings.catch_warnings():  # planning and running every id is quiet (issue 21 item 4)
        warnings.simplefilter("error", RuntimeWarning)
        agent = OCAgent.from_env(env)
        J, info = _episode(env, agent)
    assert info.get("success", True) and info.get("failure") is None, info.get("failure")
    planned = agent.plan.cost * (info["hops"] if info.get("hops") else 1)  # a hopper plan is one cycle
    assert J == pytest.approx(planned, rel=REL[env_id])


def test_a_switch_due_inside_a_step_gets_the_next_phases_law() -> None:
    """At the step that starts at a phase's planned end the agent applies the next phase's first node at the state
    the jump will give (the env switches on the guard, inside that step); a step earlier, the phase's own last
    node; the end of a plan of one cycle (the hopper's lift-off) holds its last node."""
    import numpy as np

    env = gym.make("vsa_envs/LinearSwitching-v0")
    agent = OCAgent.from_env(env)
    plan, dt, model = agent.plan, agent.dt, agent.model
    s0, e0 = int(plan.phase_starts[0]), int(plan.phase_starts[1])
    tr = agent.task.phases[0].transition
    x = plan.x[e0 - 1] + 0.01
    due = agent._multiphase_control(x[None], np.array([0]), np.array([(e0 - s0) * dt]))[0]
    want = plan.control(np.array([e0]), np.asarray(model.jump(tr, x))[None])[0]
    np.testing.assert_array_equal(due, model.control_jump(tr, want))
    before = agent._multiphase_control(x[None], np.array([0]), np.array([(e0 - 1 - s0) * dt]))[0]
    np.testing.assert_array_equal(before, plan.control(np.array([e0 - 1]), x[None])[0])

    hop = gym.make("vsa_envs/HopperVSA-v0", n_hops=2)
    agent = OCAgent.from_env(hop)
    plan = agent.plan
    s1, e1 = int(plan.phase_starts[1]), int(plan.phase_starts[2])
    x = plan.x[e1 - 1]
    held = agent._multiphase_control(x[None], np.array([1]), np.array([(e1 - s1) * agent.dt]))[0]
    np.testing.assert_array_equal(held, plan.control(np.array([e1 - 1]), x[None])[0])


def test_the_plug_in_balls_closed_loop_pays_its_plans_J() -> None:
    """The README's plug-in recipe (the bouncing ball of ``tests/test_one_implementation.py``, plain numpy methods,
    the simulator's step run as Python on them): the impact event fires at 0.4999 s against the planned 0.5 s and
    the closed loop pays the plan's J to 0.023 % (issue 19 item 3: within 1 %)."""
    from test_one_implementation import BallEnv

    env = BallEnv()
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        agent = OCAgent.from_env(env)
        J, info = _episode(env, agent)
    assert info["success"]
    assert J == pytest.approx(agent.plan.cost, rel=3.5e-4)
