"""Feedback gains for the periodic orbit (:func:`planners.periodic.periodic_gains`, issue 19 item 5): the recursion is
the solver's backward pass (one cycle of it from ``S_0 = 0`` gives the solver's one-cycle gains), its fixed point
stabilises the hopper's linearised cycle, and with those gains the hopper's closed loop runs through paper 2's pushes
(``tests/test_recipes.py``) where the one-cycle gains pull the foot off the ground."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import vsa_envs  # noqa: F401  (registers the ids)
from planners import recipes
from planners.agent import OCAgent, _control_box
from planners.periodic import periodic_gains
from planners.problem import task_problem
from vsa_envs.envs.hopper import PAPER2_PUSHES

HOP = "vsa_envs/HopperVSA-v0"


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
    pg = periodic_gains(problem, plan.x, plan.u, closing, r_scale=1.0, closing_weight=1.0, max_iter=1)
    scale = np.maximum(1.0, np.abs(plan.L).max(axis=(1, 2)))
    assert (np.abs(pg.L - plan.L).max(axis=(1, 2)) / scale).max() < 1e-11  # 3.6e-12 measured (max |L| 6.1e6)


def test_the_periodic_design_converges_and_stabilises_the_cycle(cycle_plan):
    agent, problem, closing = cycle_plan
    plan = agent.plan
    rec = recipes.RECIPES["HopperVSAEnv"]
    pg = periodic_gains(problem, plan.x, plan.u, closing, r_scale=rec.gain_r_scale,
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


def test_periodic_gains_checks_its_arguments(cycle_plan):
    agent, problem, closing = cycle_plan
    plan = agent.plan
    with pytest.raises(ValueError, match="r_scale"):
        periodic_gains(problem, plan.x, plan.u, closing, r_scale=0.0)
    with pytest.raises(ValueError, match="closing_weight"):
        periodic_gains(problem, plan.x, plan.u, closing, closing_weight=-1.0)
    with pytest.raises(ValueError, match="must be"):
        periodic_gains(problem, plan.x[:-1], plan.u, closing)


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
