"""Feedback gains designed apart from the plan (:func:`planners.gains.feedback_gains`). For the periodic orbit
(``closing``, issue 19 item 5): the recursion is the solver's backward pass (one cycle of it from ``S_0 = 0`` gives
the solver's one-cycle gains), its fixed point stabilises the hopper's linearised cycle, and with those gains the
hopper's closed loop runs through paper 2's pushes (``tests/test_recipes.py``) where the one-cycle gains pull the
foot off the ground. Without the box and with a larger control weight (the MACCEPA brachiator's plan rides its
command box): the gains that let the closed loop grasp every bar under the benchmark's perturbations."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import vsa_envs  # noqa: F401  (registers the ids)
from planners import recipes
from planners.agent import OCAgent, _control_box
from planners.gains import feedback_gains
from planners.problem import task_problem
from vsa_envs.envs.hopper import PAPER2_PUSHES

HOP = "vsa_envs/HopperVSA-v0"
VSA = "vsa_envs/BrachiationVSA-v0"


@pytest.fixture(scope="module")
def cycle_plan():
    """The hopper's recipe plan with the solver's own (one-cycle) gains, and its one-cycle problem."""
    env = gym.make(HOP, n_hops=10)
    base = env.unwrapped
    agent = OCAgent.from_env(env, recipe=replace(recipes.RECIPES["HopperVSAEnv"], gains="cycle"))
    plan = agent.plan
    cycle = base.task.first_cycle().with_switch_times(plan.t[plan.phase_starts[1:]])
    lo, hi = _control_box(agent.action_offset, agent.action_gain)
    problem = task_problem(agent.model, cycle, x0=base.initial_state, u_min=lo, u_max=hi)
    return agent, problem, base.task.final_transition


def test_one_cycle_from_zero_is_the_solvers_backward_pass(cycle_plan):
    agent, problem, closing = cycle_plan
    plan = agent.plan
    pg = feedback_gains(problem, plan.x, plan.u, r_scale=1.0, closing=closing, closing_weight=1.0, max_iter=1)
    scale = np.maximum(1.0, np.abs(plan.L).max(axis=(1, 2)))
    assert (np.abs(pg.L - plan.L).max(axis=(1, 2)) / scale).max() < 1e-11  # 3.6e-12 measured (max |L| 6.1e6)


def test_the_periodic_design_converges_and_stabilises_the_cycle(cycle_plan):
    agent, problem, closing = cycle_plan
    plan = agent.plan
    rec = recipes.RECIPES["HopperVSAEnv"]
    pg = feedback_gains(problem, plan.x, plan.u, r_scale=rec.gain_r_scale, closing=closing,
                        closing_weight=rec.gain_closing_weight)  # fmt: skip
    assert pg.converged and pg.iterations <= 25  # 18 measured
    mods = np.abs(pg.multipliers)
    assert mods[0] == pytest.approx(1.0, abs=1e-6)  # x: the hop's advance, neither weighted nor controlled
    assert mods[1] < 0.52  # 0.514 measured (a complex pair), then 0.408
    # softer than the one-cycle law's (2.1e3, 1.1e4, 3.1e4, 6.1e6): 5.0, 3.1e3, 128, 3.45e6 measured
    peak = np.abs(pg.L).max(axis=(0, 2))
    assert np.all(peak < np.array([6.0, 3.2e3, 130.0, 3.5e6]))
    assert np.all(np.abs(plan.L).max(axis=(0, 2)) > np.array([2e3, 1.1e4, 3.1e4, 6.1e6]))
    # an input whose feedforward is on a bound has no gain (as in the box-constrained solver)
    lo, hi = problem.bounds()
    on_bound = (plan.u <= lo + 1e-9 * (hi - lo)) | (plan.u >= hi - 1e-9 * (hi - lo))
    assert on_bound[:, 3].mean() > 0.8 and np.all(pg.L[on_bound] == 0.0)


def test_feedback_gains_checks_its_arguments(cycle_plan):
    agent, problem, closing = cycle_plan
    plan = agent.plan
    with pytest.raises(ValueError, match="r_scale"):
        feedback_gains(problem, plan.x, plan.u, r_scale=0.0, closing=closing)
    with pytest.raises(ValueError, match="closing_weight"):
        feedback_gains(problem, plan.x, plan.u, closing=closing, closing_weight=-1.0)
    with pytest.raises(ValueError, match="must be"):
        feedback_gains(problem, plan.x[:-1], plan.u, closing=closing)


def test_the_one_cycle_gains_fall_under_a_tenth_of_the_papers_pushes(cycle_plan):
    """The cause of issue 19 item 5: the one-cycle problem's almost deadbeat gains (late in stance the leg force's
    feedback pulls the foot off the ground)."""
    agent = cycle_plan[0]
    env = gym.make(HOP, n_hops=10, push_schedule=tuple((t, 0.1 * f, d) for t, f, d in PAPER2_PUSHES))
    base = env.unwrapped
    law = OCAgent(agent.model, base.task, agent.plan, obs_dim=agent.obs_dim, action_offset=agent.action_offset,
                  action_gain=agent.action_gain, layout=base.observation_layout)  # fmt: skip
    obs, _ = env.reset(seed=0)
    while True:
        obs, _, terminated, truncated, info = env.step(law.predict(obs)[0])
        if terminated or truncated:
            break
    assert info["failure"] == "negative_normal_force" and info["hops"] == 2


# ---------------------------------------------------------------------------------------------- the MACCEPA brachiator
def _brachiation_law(r_scale: float, box: bool):
    """BrachiationVSA-v0's shipped plan with gains designed by :func:`feedback_gains` on the recipe's problem (its
    times on the grid, the approach shaping), and that problem."""
    env = gym.make(VSA)
    agent = OCAgent.from_env(env)
    plan = agent.plan
    rec = recipes.RECIPES["BrachiationVSAEnv"]
    times = np.cumsum(np.diff(plan.phase_starts)) * agent.dt
    lo, hi = _control_box(agent.action_offset, agent.action_gain)
    problem = task_problem(agent.model, agent.task.first_cycle().with_switch_times(times), u_min=lo, u_max=hi)
    problem = recipes.approach_problem(problem, agent.model, rec.approach_window, rec.approach_weight)
    gains = feedback_gains(problem, plan.x, plan.u, r_scale=r_scale, box=box)
    law = OCAgent(agent.model, agent.task, replace(plan, L=gains.L), obs_dim=agent.obs_dim,
                  action_offset=agent.action_offset, action_gain=agent.action_gain,
                  layout=env.unwrapped.observation_layout)  # fmt: skip
    return agent, law, gains


def _grasps(agent, family: str, size: float) -> tuple[int, str | None]:
    from baselines.compare import condition

    c = condition(gym.make(VSA), family, size)
    env = c.wrap(gym.make(VSA, **c.kwargs))
    obs, _ = env.reset(seed=0)
    grasps = 0
    while True:
        obs, _, terminated, truncated, info = env.step(agent.predict(obs)[0])
        grasps += len(info["events"])
        if terminated or truncated:
            return grasps, info.get("failure")


def test_the_brachiators_shipped_gains_are_the_recipes_design():
    agent, law, gains = _brachiation_law(recipes.RECIPES["BrachiationVSAEnv"].gain_r_scale, box=False)
    np.testing.assert_allclose(agent.plan.L, gains.L, rtol=0, atol=1e-9)
    # the plan rides the command box (85 % of the steps on a bound), where the box-constrained gains are zero
    lo, hi = _control_box(agent.action_offset, agent.action_gain)
    on_bound = np.any((agent.plan.u <= lo + 1e-9) | (agent.plan.u >= hi - 1e-9), axis=1)
    assert on_bound.mean() > 0.8
    assert np.abs(gains.L[on_bound]).max() > 1.0


def test_the_box_constrained_gains_of_the_brachiator_fail_a_ten_percent_mass_error():
    """The cause of the MACCEPA arm's fragility under the benchmark's perturbations: the box-constrained design of the
    task's own weights (the solver's gains) gives the arm no feedback where the plan is on the box and 5e3 rad/rad
    where it is not; with masses 10 % low it misses the first bar. The shipped design grasps all four
    (tests/test_recipes.py)."""
    _, law, gains = _brachiation_law(1.0, box=True)
    assert np.abs(gains.L).max() > 3e3
    grasps, failure = _grasps(law, "mass", -0.1)
    assert grasps == 0 and failure == "missed_switch"
