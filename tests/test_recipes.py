"""Planning recipes and the shipped plans (issue 19 item 1): ``OCAgent.from_env`` on a registered id with a recipe
loads the shipped plan (seconds, no planning) and its closed loop succeeds from the nominal start; a plan for
other parameters, another task or other code is not loaded. After a change of the planner or the model code the
first two tests fail until the plans are rebuilt: ``python -m planners.recipes --rebuild``."""

from __future__ import annotations

import json
import shutil
import time

import gymnasium as gym
import numpy as np
import pytest

import vsa_envs  # noqa: F401  (registers the ids)
from planners import recipes
from planners.agent import OCAgent, _load_shipped
from vsa_envs.tasks import MultiPhaseTask

BRACH = "vsa_envs/BrachiationVSA-v0"
HOP = "vsa_envs/HopperVSA-v0"
REBUILD = "stale or missing shipped plan: run python -m planners.recipes --rebuild"


def _episode(agent, env):
    obs, _ = env.reset(seed=0)
    J, grasps, info = 0.0, 0, {}
    while True:
        obs, r, terminated, truncated, info = env.step(agent.predict(obs)[0])
        J -= float(r)
        grasps += sum(ev.transition is not None for ev in info.get("events", ()))
        if terminated or truncated:
            return J, grasps, info


def _loaded(env):
    tic = time.perf_counter()
    agent = OCAgent.from_env(env)
    wall = time.perf_counter() - tic
    assert agent.plan_source == "shipped", REBUILD
    assert wall < 15.0  # well under a second on an idle machine: no planning
    return agent


def test_recipes_of_the_registered_ids():
    assert isinstance(recipes.recipe_for(gym.make(BRACH)), recipes.SwingRecipe)
    assert isinstance(recipes.recipe_for(gym.make(HOP)), recipes.CycleRecipe)
    assert isinstance(recipes.recipe_for(gym.make("vsa_envs/Brachiation-v0")), recipes.ArrivalRecipe)
    assert recipes.recipe_for(gym.make("vsa_envs/LinearSwitching-v0")) is None
    for env_id in (BRACH, HOP):
        assert recipes.shipped_plan_path(gym.make(env_id)).is_file()


def test_goal_scaled_problem_scales_the_terminal_and_via_point_weights_only():
    from planners.problem import task_problem

    base = gym.make("vsa_envs/Brachiation-v0", n_bars=2).unwrapped
    problem = task_problem(base.model, base.task)
    scaled = recipes.goal_scaled_problem(problem, 3.0)
    np.testing.assert_array_equal(scaled.terminal_cost.W, 3.0 * problem.terminal_cost.W)
    np.testing.assert_array_equal(scaled.phases[0].via_cost.W, 3.0 * problem.phases[0].via_cost.W)
    assert scaled.phases[0].running_cost is problem.phases[0].running_cost and scaled.phases[1].via_cost is None
    with pytest.raises(ValueError, match="goal_scale"):
        recipes.ArrivalRecipe(goal_scale=0.0)


def test_arrival_recipe_reports_the_tasks_J_and_plans_the_task_optimum_on_a_timed_env():
    """The event-based env's plan is solved with the grasp weighted 3 times and scored with the task's cost (above
    the task optimum, 0.006933); with ``switching="time"`` (the swing ends at T) the recipe is the task optimum."""
    from planners.ilqr import solve
    from planners.problem import task_problem

    base = gym.make("vsa_envs/Brachiation-v0").unwrapped
    problem = task_problem(base.model, base.task)
    optimum = solve(problem).cost
    agent = OCAgent.from_env(gym.make("vsa_envs/Brachiation-v0"))
    timed = OCAgent.from_env(gym.make("vsa_envs/Brachiation-v0", switching="time"))
    assert timed.plan.cost == pytest.approx(optimum, rel=1e-12) and optimum == pytest.approx(0.0069333, rel=1e-4)
    assert agent.plan.cost == pytest.approx(0.0070210, rel=1e-4)
    plan = agent.plan
    J_task = problem.terminal_cost.cost(plan.x[-1]) + base.dt * np.sum(
        problem.phases[0].running_cost.cost(plan.x[:-1], plan.u, plan.t[:-1]))
    assert agent.plan.cost == pytest.approx(J_task, rel=1e-9)


def test_brachiation_vsa_from_env_loads_the_shipped_plan_and_grasps_all_bars():
    env = gym.make(BRACH)
    agent = _loaded(env)
    assert agent.plan.converged and agent.plan.status == "converged"
    J, grasps, info = _episode(agent, env)
    assert info["success"], info.get("failure")
    assert grasps == 4
    # the grasps fire at the closest approach inside the capture disc; the plan arrives slowly (its approach cost)
    # on the env's grid: J 22.06 against the plan's 21.96 (w_T T_1 = 20.2 included) when the plans were built
    assert J == pytest.approx(agent.plan.cost, rel=0.0075)


def test_hopper_vsa_from_env_loads_the_shipped_plan_and_hops_on():
    """The shipped plan is of one cycle: it loads for any number of hops (10 here; 100 in the slow test)."""
    env = gym.make(HOP, n_hops=10)
    agent = _loaded(env)
    assert agent.cycle == 2 and agent.plan.n_phases == 2
    J, _, info = _episode(agent, env)
    assert info["success"], info.get("failure")
    assert info["hops"] == 10
    assert J == pytest.approx(10 * agent.plan.cost, rel=0.1)  # +3.7 % (10 hops), +4.2 % over 100 hops when built


@pytest.mark.parametrize("scale", [0.1, 0.25, 0.5, 1.0])
def test_hopper_vsa_from_env_hops_on_through_paper2s_pushes(scale):
    """Paper 2 Fig. 7 (issue 19 item 5): +150 N at 1 s and -250 N at 2 s, 0.05 s each, and the same scaled down; the
    shipped plan's periodic gains (planners.gains.feedback_gains with closing) keep all 10 hops (the one-cycle gains
    fell after 2 or 3 hops at every scale)."""
    from vsa_envs.envs.hopper import PAPER2_PUSHES

    env = gym.make(HOP, n_hops=10, push_schedule=tuple((t, scale * f, d) for t, f, d in PAPER2_PUSHES))
    agent = _loaded(env)
    J, _, info = _episode(agent, env)
    assert info["success"] and info["hops"] == 10, info.get("failure")
    assert J == pytest.approx({0.1: 0.312117, 0.25: 1.486476, 0.5: 5.301763, 1.0: 22.336404}[scale], rel=1e-5)


@pytest.mark.parametrize(("family", "size", "J_built"), [("nominal", 0.0, 22.417739), ("mass", -0.1, 36.899492),
                                                         ("length", 0.02, 30.857852), ("push", 1.0, 23.106662)])
def test_brachiation_vsa_from_env_grasps_every_bar_under_perturbations(family, size, J_built):
    """The shipped plan's feedback gains, designed without the command box and with R x 3e4
    (:func:`planners.gains.feedback_gains`, SwingRecipe.gain_r_scale): the closed loop grasps all four bars with the
    plant's masses 10 % low, its links 2 % long, or a 1 rad/s push (the benchmark's perturbations); with the solver's
    box-constrained gains it grasped none of them (tests/test_feedback_gains.py)."""
    from baselines.compare import condition

    c = condition(gym.make(BRACH), family, size)
    env = c.wrap(gym.make(BRACH, **c.kwargs))
    J, grasps, info = _episode(_loaded(env), env)
    assert info["success"] and grasps == 4, info.get("failure")
    assert J == pytest.approx(J_built, rel=1e-5)


@pytest.mark.slow
def test_hopper_vsa_all_100_hops_at_nominal():
    env = gym.make(HOP)
    agent = _loaded(env)
    J, _, info = _episode(agent, env)
    assert info["success"] and info["hops"] == 100, info.get("failure")


@pytest.mark.parametrize(
    ("env_id", "kwargs"),
    [
        (BRACH, {"params": {"kappa": 700.0}}),  # the model
        (BRACH, {"R2": 2e-3}),  # the task's weights
        (HOP, {"params": {"k_leg": 21000.0}}),
        (HOP, {"Q_T1": (1e3, 10.0)}),
    ],
)
def test_a_changed_model_or_task_does_not_load_the_shipped_plan(env_id, kwargs):
    env = gym.make(env_id, **kwargs)
    base = env.unwrapped
    key = recipes.plan_key(base, recipes.recipe_for(env), base.initial_state)
    assert _load_shipped(env, key, mode="closed_loop") is None  # from_env would run the recipe
    with pytest.raises(ValueError, match="differ"):
        OCAgent.load(recipes.shipped_plan_path(env), env)


def test_another_initial_state_is_another_key():
    env = gym.make(BRACH)
    base = env.unwrapped
    recipe = recipes.recipe_for(env)
    x0 = np.array(base.initial_state)
    assert recipes.plan_key(base, recipe, x0) == recipes.plan_key(gym.make(BRACH).unwrapped, recipe, x0.copy())
    x0[0] += 0.01
    assert recipes.plan_key(base, recipe, x0) != recipes.plan_key(base, recipe, base.initial_state)


def test_the_loader_rejects_a_stale_code_fingerprint(tmp_path):
    env = gym.make(BRACH)
    src = recipes.shipped_plan_path(env)
    with np.load(src, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["meta"]))
    meta["code_fingerprint"] = "0" * 20
    meta["plan_key"]["code"] = "0" * 20
    arrays["meta"] = np.array(json.dumps(meta))
    stale = tmp_path / "stale.npz"
    np.savez(stale, **arrays)
    with pytest.raises(ValueError, match="stale"):
        OCAgent.load(stale, env)
    assert OCAgent.load(stale, env, check_code=False).plan.n_steps == OCAgent.load(src, env).plan.n_steps
    # from_env compares the whole key (the code's fingerprint in it): a shipped file of other code is not loaded
    shipped_dir = tmp_path / "plans"
    shipped_dir.mkdir()
    shutil.copy(stale, shipped_dir / src.name)
    key = recipes.plan_key(env.unwrapped, recipes.recipe_for(env), env.unwrapped.initial_state)
    assert key["code"] == recipes.code_fingerprint(env.unwrapped.model) != meta["code_fingerprint"]
    original = recipes.PLANS_DIR
    try:
        recipes.PLANS_DIR = shipped_dir
        assert _load_shipped(env, key, mode="closed_loop") is None
        shutil.copy(src, shipped_dir / src.name)
        assert _load_shipped(env, key, mode="closed_loop").plan_source == "shipped"
    finally:
        recipes.PLANS_DIR = original


def test_code_fingerprint_ignores_docstrings_and_comments(tmp_path):
    a = tmp_path / "a.py"
    b = tmp_path / "b.py"
    a.write_text('"""doc"""\n\ndef f(x):\n    """doc"""\n    return x + 1  # note\n')
    b.write_text("def f(x):\n\n    return x + 1\n")
    assert recipes._normalised_source(a) == recipes._normalised_source(b)
    b.write_text("def f(x):\n    return x + 2\n")
    assert recipes._normalised_source(a) != recipes._normalised_source(b)


def test_explicit_settings_plan_as_asked_without_the_recipe():
    """u_init (or solver options) asks for one solve: no recipe, no shipped plan (the pre-recipe behaviour)."""
    from planners import ILQROptions

    env = gym.make(BRACH, times=(0.5, 0.8, 1.1, 1.4), dt=0.05)
    agent = OCAgent.from_env(env, solver_options=ILQROptions(max_iter=1))
    assert agent.plan_source == "solve"
    assert isinstance(env.unwrapped.task, MultiPhaseTask)


def test_the_code_fingerprint_does_not_depend_on_where_the_checkout_lives():
    """The shipped plans must load in every clone and installation (a fingerprint over absolute paths did not)."""
    from planners.recipes import _package_path

    assert _package_path("/tmp/ci/planners/core.py") == "planners/core.py"
    assert _package_path("/site-packages/vsa_envs/models/hopper.py") == "vsa_envs/models/hopper.py"
    assert _package_path("/home/me/my_robot.py") == "my_robot.py"
