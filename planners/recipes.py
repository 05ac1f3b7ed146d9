"""How each registered task is planned, and the converged plans that ship with the package (issue 19 item 1).

A *recipe* says what it takes to plan a task well, beyond one iLQR solve from zero controls: the initial
controls (the MACCEPA arm's pumping start, the hopper's passive command), a continuation in ``dt``, which phases
are solved alone first, which switching times are optimised, and the iteration budgets.
:meth:`planners.agent.OCAgent.from_env` runs :func:`recipe_for` ``(env)`` by default (an env without a recipe:
one solve from zero controls, as before).

Recipes:

* ``BrachiationEnv`` (:class:`ArrivalRecipe`): one solve from zero controls with the grasp cost weighted 3 times
  in the planner, so that the plan reaches the bar slowly and the env's grasp at the closest approach costs what
  the plan says (-5e-5 against -1.01 % with the task's own weights; issue 19 item 3).
* ``BrachiationVSAEnv`` (:class:`SwingRecipe`): ``u = 0`` at the hanging rest with zero pretension is a saddle of
  the swing-up (models.md §3.2), so the first swing starts from :func:`planners.initial_guess.pumping_controls`
  (``u1 = 1.0 sin(5.7 t)``, ``u2 = pi/2``), solved alone at ``coarse_dt = 0.05`` s and resampled onto the task's
  grid (at dt 0.01 the pumping start alone ends 4.3 cm off the bar); then every swing alone from where the last
  ended (paper 2 eqs. 13-14, the later ones from ``u = (0, pi/2)``), then the complete problem from that, all at
  paper 2's fixed times (2.0, 2.6, 3.1, 3.75) s: paper 2 reproduction's ``sequential_individual`` and its
  complete solve (``scripts/reproduce_paper2_brachiation.py``). Then a continuation in the times: the complete
  problem along the line to the task's times (the env's default: paper 2's optimised 2.073, 2.852, 3.463, 4.230),
  each from the last, the plan the one of the lowest J (``w_T T_1`` included) on the way: with the assumed weights
  the arm cannot reach bars 2 and 4 at the paper's swing durations (0.779 s, 0.767 s: 10 and 6 cm off, J 137), while
  a quarter of the way (2.018, 2.663, 3.191, 3.870) every grasp is under 0.5 mm off (J 1.55 + w_T T_1 20.2).
  The event-based env switches at the grasps, so the plan's own times serve it.
* ``HopperVSAEnv`` (:class:`CycleRecipe`): one cycle from the passive command ``u = [0, 0, k_hip, k_leg]`` at the
  task's times, then paper 2 Algorithm 1 on the cycle's times (the stance duration alone, then both: the
  touchdown cost makes J far stiffer in ``T_1`` than in the stance), the optimised times rounded to the task's
  grid and the cycle solved there (0.410 + 0.080 s from the env's 0.410 + 0.077 s; a plan of the env's 77 ms stance
  against the passive gait's 80.4 ms falls after a few hops); its feedback gains are designed for the periodic orbit
  (:func:`planners.gains.feedback_gains`, issue 19 item 5: the one-cycle problem's own gains are almost deadbeat
  and pull the foot off the ground after a push of 2 % of paper 2's). The agent runs that cycle hop after hop; the
  env's task stays the env's (its phases end at the events).

Shipped plans: ``planners/plans/<env id>.npz`` (:meth:`OCAgent.save`), the converged plan of each registered id
with a recipe at its default parameters, with a key: the model's class and parameters, a digest of the task that
was planned (its phases, costs, weights and initial state; one cycle of a repeating task), the recipe, the env's
state limits, and a fingerprint of the code that computes a plan (the planner modules, the recipe's class and the
model's, tasks', costs' and integrators' modules, read as syntax trees without docstrings: comments, docstrings and
formatting do not change it). ``from_env`` loads the shipped plan when its key is the env's (well under a second)
and runs the recipe otherwise (minutes: the four-swing brachiation is about 0.4 s an iteration). Rebuild them all with::

    python -m planners.recipes --rebuild [ID ...]

and see what ``from_env`` gets with ``python -m planners.recipes --check``.
"""

from __future__ import annotations

import argparse
import ast
import functools
import hashlib
import inspect
import math
import sys
import time
from dataclasses import dataclass, fields, is_dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from planners.gains import feedback_gains
from planners.ilqr import ILQROptions, solve
from planners.individual import phase_problem, solve_individually
from planners.initial_guess import MACCEPA_PUMP_FREQUENCY, pumping_controls, resample_controls
from planners.problem import planned_task, task_problem
from planners.temporal import TemporalOptions, optimize_times
from vsa_envs.models.hybrid import Array
from vsa_envs.tasks import MultiPhaseTask

__all__ = [
    "PLANS_DIR",
    "RECIPES",
    "ArrivalRecipe",
    "CycleRecipe",
    "SingleSolve",
    "SwingRecipe",
    "approach_problem",
    "code_fingerprint",
    "goal_scaled_problem",
    "plan_key",
    "recipe_for",
    "shipped_plan_path",
    "task_digest",
]

#: where the shipped plans live (package data)
PLANS_DIR = Path(__file__).resolve().parent / "plans"

#: line-search steps of the MACCEPA swings: fewer than the default 12 halvings (each failed step is a full rollout)
SWING_ALPHAS = (1.0, 0.5, 0.25, 0.1, 0.03, 0.01)


@dataclass(frozen=True)
class SingleSolve:
    """One iLQR solve of the task from zero controls (or ``u_init``): what ``from_env`` did before recipes, and
    what it does for an env without one."""

    name: str = "single_solve"

    def plan(self, base: Any, model: Any, task: Any, x0: Array | None, u_lo: Array, u_hi: Array,
             integrator: str = "rk4", verbose: bool = False) -> tuple[Any, float]:  # fmt: skip
        from planners.agent import _plan

        planned = planned_task(task)
        problem = task_problem(model, planned, x0=x0, integrator=integrator, u_min=u_lo, u_max=u_hi)
        return _plan(problem, base, None, None)


@dataclass(frozen=True)
class ArrivalRecipe:
    """One solve with the grasp weighted ``goal_scale`` times in the planner: the terminal cost's and every
    via-point cost's ``W`` scaled (:func:`goal_scaled_problem`; a planner-side term, the plan's J stays the task's).

    Paper 1's brachiator plans a fixed-time arrival (the gripper cost at ``T``), while the event-based env grasps at
    the gripper's closest approach inside the capture disc (``grasp_rule="closest"``), within a step of ``T``. At the
    top of the swing the gripper decelerates at several m/s^2, so its speed at the grasp is not its speed at ``T``:
    the task-optimal plan (J 0.006933) reaches the bar at 1.2 mm/s and the closed loop, grasping 0.2 ms early at 0.7
    mm/s, paid 0.006863, -1.01 % (issue 19 item 3: within 1 %). Planned with the grasp weighted 3 times the plan
    reaches the bar 4 times slower; its task J is 0.007021 and the closed loop pays 0.0070206 (-5e-5). Measured at
    scales 1.5, 2, 2.5, 10, 100: -0.49 %, -0.22 %, -0.08 %, +0.05 %, -3e-6 (the plan's J 0.006946 to 0.007416);
    the speed block of ``P_T`` alone at 3: -0.04 %. A ladder (``n_bars=3``) is +4.7 % at scale 1 and +5.2 % at 3:
    its gap is at the intermediate grasps, not the arrival (not solved here). With ``switching="time"`` the swing
    ends at ``T``, where the plan is charged: the task's own weights, the task-optimal plan."""

    name: str = "arrival"
    goal_scale: float = 3.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.goal_scale) and self.goal_scale > 0):
            raise ValueError(f"goal_scale must be positive and finite, got {self.goal_scale!r}")

    def plan(self, base: Any, model: Any, task: Any, x0: Array | None, u_lo: Array, u_hi: Array,
             integrator: str = "rk4", verbose: bool = False) -> tuple[Any, float]:  # fmt: skip
        from planners.agent import _plan

        planned = planned_task(task)
        problem = task_problem(model, planned, x0=x0, integrator=integrator, u_min=u_lo, u_max=u_hi)
        if self.goal_scale == 1.0 or getattr(base, "switching", "event") == "time":  # the swing ends at T
            return _plan(problem, base, None, None)
        return _plan(goal_scaled_problem(problem, self.goal_scale), base, None, None, scored=problem)


def goal_scaled_problem(problem: Any, scale: float) -> Any:
    """``problem`` with the weight ``W`` of its terminal cost and of every phase's via-point cost times ``scale``."""

    def scaled(cost: Any) -> Any:
        if cost is None:
            return None
        if not hasattr(cost, "W"):
            raise TypeError(f"{type(cost).__name__} has no weight W to scale")
        return replace(cost, W=np.asarray(cost.W, dtype=np.float64) * float(scale))

    phases = tuple(replace(ph, via_cost=scaled(ph.via_cost)) for ph in problem.phases)
    return replace(problem, terminal_cost=scaled(problem.terminal_cost), phases=phases)


@dataclass(frozen=True)
class SwingRecipe:
    """A multi-phase task whose first phase starts at a stationary point (the MACCEPA swing-up).

    Attributes:
        pump_amplitude, pump_omega, pretension: the first phase's start, :func:`pumping_controls`
            ``u = [amplitude sin(omega t), pretension]``, clipped to the command box.
        later: the later phases' start, a constant control.
        coarse_dt: the first phase is solved alone at this step first, then resampled onto the task's (``None``: no
            continuation).
        individual: solve every phase alone (paper 2 eqs. 13-14) before the complete problem.
        start_times: the schedule ``(T_1, ..., T_f)`` the swings are first solved at (paper 2's fixed times, where
            every swing of the MACCEPA arm ends near its bar); ``None``, or a task with another number of phases:
            the task's own.
        time_path: the complete problem is then solved along the line from ``start_times`` to the task's times, at
            these fractions of the way rounded to the task's step ``dt`` (the env's control grid), each from the
            last (resampled); the plan is the one of the lowest J
            (``w_T T_1`` included) on the way, which stops where J rises. An event-based env switches at the
            grasps, whatever the plan's times: the task's times are the schedule that ends a swing as missed
            (``GRASP_GRACE`` times its duration), and with the assumed weights the arm reaches the bars 0.40 m
            and 0.44 m off at paper 2's optimised durations (0.779 s, 0.767 s) only 10 and 6 cm off.
        approach_window, approach_weight: the plan is solved once more, warm-started, with the gripper's speed
            squared weighted ``approach_weight`` (s/m^2, per second) over the last ``approach_window`` s of each
            grasped swing (:func:`approach_problem`, a planner-side term: the plan's J stays the task's). Without
            it the plan reached bar 3 at 5.2 m/s 15 mm before it and stopped there in the last 10 ms, so the
            event-based grasp (the closest approach inside the capture disc) fired 6.6 ms early at 0.47 m/s and the
            closed loop paid 45.6 against the plan's 21.7 (planned off the env's grid, too); with it, on the grid,
            the plan's J is 22.36 and the closed loop's 22.43, +0.32 % (``tests/test_plan_cost.py``).
            ``approach_weight = 0``: none.
        gain_r_scale, gain_box: the plan's feedback gains are designed apart (:func:`planners.gains.feedback_gains`)
            with the task's control weight times ``gain_r_scale`` and, with ``gain_box = False``, without the command
            box (``gain_r_scale = 1`` and ``gain_box = True``: the solver's own gains). The plan rides the servo
            command box 85 % of the time, where the box-constrained gains are zero, and its free rows reach 5e3
            rad/rad: the solver's law survived 2 of 21 perturbed conditions of the benchmark (a 0.25 rad/s push and
            the nominal), the designed one 12 (mass -10 %, length +-2 %, damping -10 %, servos x1.5, pushes of
            0.25-1 rad/s, action noise 0.02, observation noise 0.01, a 0.01 s actuator lag; at the nominal the same
            J to 1e-4); R x 1e3: 4, x 1e4: 11, x 1e5: 12 (another set). Measured by replaying the closed loop under
            :func:`baselines.compare.condition`'s perturbations from the nominal start.
        max_iter, tol_cost, alphas: the iLQR settings of every solve.
    """

    name: str = "swing"
    pump_amplitude: float = 1.0
    pump_omega: float = MACCEPA_PUMP_FREQUENCY
    pretension: float = math.pi / 2
    later: tuple[float, ...] = (0.0, math.pi / 2)
    coarse_dt: float | None = 0.05
    individual: bool = True
    start_times: tuple[float, ...] | None = (2.0, 2.6, 3.1, 3.75)
    time_path: tuple[float, ...] = (0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875, 1.0)
    approach_window: float = 0.05
    approach_weight: float = 10.0
    gain_r_scale: float = 3e4
    gain_box: bool = False
    max_iter: int = 3000
    tol_cost: float = 1e-6
    alphas: tuple[float, ...] = SWING_ALPHAS

    def options(self) -> ILQROptions:
        return ILQROptions(max_iter=self.max_iter, tol_cost=self.tol_cost, alphas=self.alphas)

    def pump(self, t: Array, lo: Array, hi: Array) -> Array:
        return pumping_controls(t, amplitude=self.pump_amplitude, omega=self.pump_omega, pretension=self.pretension,
                                u_min=lo, u_max=hi)  # fmt: skip

    def individual_swings(self, model: Any, task: MultiPhaseTask, lo: Array, hi: Array, integrator: str = "rk4",
                          x0: Array | None = None) -> tuple[Any, int, float]:  # fmt: skip
        """Every phase alone from the pumping start (the first one by the ``dt`` continuation): ``(IndividualResult,
        the coarse solve's iterations, its wall time (s))`` (paper 2 reproduction's ``sequential_individual``)."""
        from dataclasses import replace

        opt = self.options()
        if x0 is not None and not np.array_equal(np.asarray(x0, dtype=np.float64), task.x0):
            task = replace(task, x0=np.asarray(x0, dtype=np.float64))
        x0 = task.initial_state()
        tic = time.perf_counter()
        first = phase_problem(model, task, 0, x0, 0.0, None, integrator, lo, hi)
        u0, n_coarse = self.pump(first.times()[:-1], lo, hi), 0
        if self.coarse_dt is not None:
            task_c = replace(task, dt=float(self.coarse_dt))
            prob_c = phase_problem(model, task_c, 0, x0, 0.0, None, integrator, lo, hi)
            res_c = solve(prob_c, u_init=self.pump(prob_c.times()[:-1], lo, hi), options=opt)
            n_coarse = res_c.iterations
            u0 = resample_controls(res_c.u, [0, prob_c.n_steps], [0, first.n_steps])
        coarse_wall = time.perf_counter() - tic
        later = [np.tile(np.asarray(self.later, dtype=np.float64), (n, 1)) for n in task.phase_steps[1:]]
        ind = solve_individually(model, task, integrator=integrator, u_min=lo, u_max=hi, u_init=[u0, *later],
                                 options=opt)  # fmt: skip
        return ind, n_coarse, coarse_wall

    def plan(self, base: Any, model: Any, task: Any, x0: Array | None, u_lo: Array, u_hi: Array,
             integrator: str = "rk4", verbose: bool = False) -> tuple[Any, float]:  # fmt: skip
        from planners.agent import _plan

        if not isinstance(task, MultiPhaseTask):
            raise TypeError("SwingRecipe plans a multi-phase task")
        target = task.first_cycle()
        t_task = np.cumsum(target.durations)
        t_start = t_task if self.start_times is None or len(self.start_times) != target.n_phases \
            else np.asarray(self.start_times, dtype=np.float64)  # fmt: skip
        t_start = _on_grid(t_start, target.dt)
        planned = target.with_switch_times(t_start)
        problem = task_problem(model, planned, x0=x0, integrator=integrator, u_min=u_lo, u_max=u_hi)
        if self.individual:
            ind, n_coarse, _ = self.individual_swings(model, planned, u_lo, u_hi, integrator, x0)
            u0 = np.concatenate([r.u for r in ind.results])
            if verbose:
                its = [r.iterations for r in ind.results]
                print(f"  individual: J {ind.cost:.6g}, iterations {n_coarse} (coarse) + {its}", flush=True)
        else:
            u0 = self.pump(problem.times()[:-1], u_lo, u_hi)
        opt = self.options()
        res = solve(problem, u_init=u0, options=opt)
        J = lambda r, p: float(r.cost) + target.time_cost(p.durations)
        best = (J(res, problem), problem, res)
        if verbose:
            print(f"  complete at {np.round(t_start, 4)}: J {best[0]:.6g}, {res.iterations} it, {res.status}",
                  flush=True)  # fmt: skip
        if not np.allclose(t_start, t_task):
            tried = {tuple(t_start)}
            for s in self.time_path:
                times = _on_grid(t_task if s >= 1.0 else t_start + s * (t_task - t_start), target.dt)
                if tuple(times) in tried:
                    continue
                tried.add(tuple(times))
                p = task_problem(model, target.with_switch_times(times), x0=x0, integrator=integrator, u_min=u_lo,
                                 u_max=u_hi)  # fmt: skip
                res = solve(p, u_init=resample_controls(res.u, res.phase_starts, p.phase_starts), options=opt)
                if verbose:
                    print(f"  complete at {np.round(times, 4)}: J {J(res, p):.6g}, {res.iterations} it, {res.status}",
                          flush=True)  # fmt: skip
                if J(res, p) >= best[0]:
                    break
                best = (J(res, p), p, res)
        _, problem, res = best
        plan, weight = _plan(problem, base, res.u, opt)
        if self.approach_weight > 0:  # from the converged plan (from res.u the swings end in another optimum,
            # J 22.27, whose bar-3 grasp is too fast)
            problem = approach_problem(problem, model, self.approach_window, self.approach_weight)
            plan, weight = _plan(problem, base, plan.u, opt, scored=best[1])
        if self.gain_r_scale != 1.0 or not self.gain_box:
            gains = feedback_gains(problem, plan.x, plan.u, r_scale=self.gain_r_scale, box=self.gain_box)
            plan = replace(plan, L=gains.L)
        return plan, weight


def _on_grid(times: Array, dt: float) -> Array:
    """Switching times rounded to the env's control grid: a plan whose phases step at ``dt_j != dt`` (a phase of
    0.779 s in 78 steps of 9.987 ms) runs on the env's steps of ``dt`` out of time (the recipe's time path planned
    off the grid until issue 19 item 3; its bar-3 grasp came 6.6 ms early)."""
    return np.round(np.asarray(times, dtype=np.float64) / dt) * dt


def approach_problem(problem: Any, model: Any, window: float, weight: float) -> Any:
    """``problem`` with the gripper's speed squared, ``weight |dy/dt|^2`` (per second), added to the running cost
    of the last ``window`` s of every phase that ends in a switch (:class:`vsa_envs.costs.WindowedRunningCost` on
    the model's ``gripper`` output of the phase's mode): the brachiator arrives slowly on each bar it grasps."""
    import functools
    from dataclasses import replace

    from vsa_envs.costs import TaskSpaceStateCost, WindowedRunningCost

    W = np.diag([0.0, 0.0, float(weight), float(weight)])  # gripper (y_x, y_y, y_x', y_y'): the speed only
    ends = problem.t0 + np.cumsum(problem.durations)
    phases = list(problem.phases)
    for j, ph in enumerate(phases[:-1]):
        speed = TaskSpaceStateCost(functools.partial(model.gripper, ph.mode),
                                   functools.partial(model.gripper_jacobian, ph.mode), W, np.zeros(4))  # fmt: skip
        t_end = float(ends[j])
        # the window's nodes: those of the phase's last `window` s (its end node is the next phase's first)
        phases[j] = replace(ph, running_cost=WindowedRunningCost(ph.running_cost, speed, t_end - window - 1e-9 * ph.dt,
                                                                 t_end - 0.5 * ph.dt))  # fmt: skip
    return replace(problem, phases=tuple(phases))


@dataclass(frozen=True)
class CycleRecipe:
    """A repeating task (a gait) planned one cycle at a time, with the cycle's times optimised.

    Attributes:
        start: the initial controls, ``"nominal"`` (the model's ``params.u_nominal``, the hopper's passive
            command) or ``"zeros"``.
        stages: the temporal optimisation's stages in order, each the ``optimize`` mask of
            :class:`planners.temporal.TemporalOptions` over the cycle's phase durations (paper 2 Algorithm 1).
        temporal_iter, temporal_tol: each stage's step limit and cost tolerance; inner_tol: its iLQR's tolerance.
        on_grid: round the optimised times to the task's step and solve the cycle there (the agent's plan).
        gains: the plan's feedback gains: ``"periodic"`` (:func:`planners.gains.feedback_gains` with ``closing``: the
            infinite horizon of the cycle repeated, closed by the task's ``final_transition``) or ``"cycle"`` (the
            solver's gains of the one-cycle problem, whose horizon ends at the cycle's end: almost deadbeat; the
            hopper's closed loop falls after 2 hops under 10 % of paper 2's pushes, issue 19 item 5).
        gain_r_scale, gain_closing_weight: the periodic design's control weight (the task's ``R`` times this) and the
            weight of the periodicity cost at every closing switch (1: the env's cost, which charges it at every
            lift-off). Measured on the hopper (issue 19 item 5; 10 hops, closed loop): with the task's ``R`` (scale
            1) the periodic law falls at nominal (after 7 hops), at 1e2 and 1e4 under paper 2's pushes (after 4 and
            2), at 3e4 it runs the nominal 10 hops at J 0.1244 (the one-cycle gains': 0.1228) and all 10 under the
            paper's pushes (J 22.3), at 1e5 at J 0.1286 and 34.6.
    """

    name: str = "cycle"
    start: str = "nominal"
    stages: tuple[tuple[bool, ...], ...] = ((False, True), (True, True))
    temporal_iter: int = 15
    temporal_tol: float = 1e-7
    inner_tol: float = 1e-8
    on_grid: bool = True
    gains: str = "periodic"
    gain_r_scale: float = 3e4
    gain_closing_weight: float = 1.0

    def __post_init__(self) -> None:
        if self.gains not in ("periodic", "cycle"):
            raise ValueError(f"gains must be 'periodic' or 'cycle', got {self.gains!r}")

    def plan(self, base: Any, model: Any, task: Any, x0: Array | None, u_lo: Array, u_hi: Array,
             integrator: str = "rk4", verbose: bool = False) -> tuple[Any, float]:  # fmt: skip
        from planners.agent import _plan

        if not isinstance(task, MultiPhaseTask):
            raise TypeError("CycleRecipe plans a multi-phase task")
        cycle = task.first_cycle()
        problem = task_problem(model, cycle, x0=x0, integrator=integrator, u_min=u_lo, u_max=u_hi)
        if self.start == "nominal":
            u0 = np.tile(np.asarray(model.params.u_nominal, dtype=np.float64), (problem.n_steps, 1))
        else:
            u0 = np.zeros((problem.n_steps, model.control_dim))
        res = solve(problem, u_init=u0)
        inner = ILQROptions(tol_cost=self.inner_tol)
        prob = problem
        for mask in self.stages:
            out = optimize_times(prob, u_init=res, options=TemporalOptions(
                max_iter=self.temporal_iter, tol_cost=self.temporal_tol, optimize=mask, ilqr=inner))  # fmt: skip
            prob, res = out.problem, out.result
            if verbose:
                print(f"  times {mask}: {np.round(np.r_[out.switch_times, out.t_final], 6)}, J {out.cost:.6g}, "
                      f"{out.iterations} steps, {out.status}", flush=True)
        times = np.cumsum(prob.durations)
        if self.on_grid:
            times = _on_grid(times, cycle.dt)
        on = cycle.with_switch_times(times)
        final = task_problem(model, on, x0=x0, integrator=integrator, u_min=u_lo, u_max=u_hi)
        u_init = resample_controls(res.u, res.phase_starts, final.phase_starts)
        plan, weight = _plan(final, base, u_init, None)
        if self.gains == "periodic":
            if task.final_transition is None:
                raise ValueError("periodic gains need the task's final_transition (the switch that closes the cycle)")
            pg = feedback_gains(final, plan.x, plan.u, r_scale=self.gain_r_scale, closing=task.final_transition,
                                closing_weight=self.gain_closing_weight)  # fmt: skip
            if not pg.converged:
                raise RuntimeError(f"feedback_gains did not converge ({pg.iterations} cycles, change {pg.change:.3g})")
            plan = replace(plan, L=pg.L)
        return plan, weight


#: env class name -> its recipe
RECIPES: dict[str, Any] = {
    "BrachiationEnv": ArrivalRecipe(),
    "BrachiationVSAEnv": SwingRecipe(),
    "HopperVSAEnv": CycleRecipe(),
}

#: env class name -> the registered id whose default plan ships
SHIPPED_IDS: dict[str, str] = {
    "BrachiationVSAEnv": "vsa_envs/BrachiationVSA-v0",
    "HopperVSAEnv": "vsa_envs/HopperVSA-v0",
}


def recipe_for(env: Any) -> Any:
    """The recipe of ``env`` (wrapped or not, an env class or an env of this package), ``None`` without one."""
    if isinstance(env, type):
        name = env.__name__
    else:
        from planners.agent import _base_env

        name = type(_base_env(env)).__name__
    return RECIPES.get(name)


def shipped_plan_path(env: Any) -> Path | None:
    """Where ``env``'s shipped plan would be (its class's registered id), ``None`` for a class without one."""
    from planners.agent import _base_env

    env_id = SHIPPED_IDS.get(type(_base_env(env)).__name__)
    return None if env_id is None else PLANS_DIR / (env_id.split("/")[-1] + ".npz")


# ---------------------------------------------------------------------------------------------- the key
def _walk(obj: Any, h: Any, depth: int = 0, seen: set[int] | None = None) -> None:
    """Feed ``obj``'s numbers, arrays, strings and structure into the hash ``h``: dataclasses by field, objects by
    their public attributes, callables by name (a bound method by its class and name: the model's parameters are
    keyed on their own), arrays by dtype, shape and bytes."""
    seen = set() if seen is None else seen
    put = lambda s: h.update(s.encode() + b"\x00")
    if depth > 12:
        put("<deep>")
        return
    if obj is None or isinstance(obj, (bool, str)):
        put(repr(obj))
    elif isinstance(obj, (int, np.integer)):
        put(f"i{int(obj)}")
    elif isinstance(obj, (float, np.floating)):
        put(f"f{float(obj).hex()}")
    elif isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        put(f"a{a.dtype.str}{a.shape}")
        h.update(a.tobytes())
    elif isinstance(obj, (tuple, list)):
        put(f"{type(obj).__name__}[{len(obj)}")
        for v in obj:
            _walk(v, h, depth + 1, seen)
        put("]")
    elif isinstance(obj, dict):
        put(f"dict[{len(obj)}")
        for k in sorted(obj, key=str):
            put(str(k))
            _walk(obj[k], h, depth + 1, seen)
        put("]")
    elif isinstance(obj, functools.partial):
        put("partial")
        _walk(obj.func, h, depth + 1, seen)
        _walk(obj.args, h, depth + 1, seen)
        _walk(dict(obj.keywords), h, depth + 1, seen)
    elif inspect.ismethod(obj):
        put(f"method {type(obj.__self__).__qualname__}.{obj.__func__.__name__}")
    elif callable(obj) and not is_dataclass(obj) and hasattr(obj, "__qualname__"):
        put(f"callable {getattr(obj, '__module__', '')}.{obj.__qualname__}")
    else:
        if id(obj) in seen:
            put("<seen>")
            return
        seen.add(id(obj))
        put(f"obj {type(obj).__qualname__}")
        if is_dataclass(obj):
            items = [(f.name, getattr(obj, f.name)) for f in fields(obj)]
        elif hasattr(obj, "__dict__"):
            items = sorted((k, v) for k, v in vars(obj).items() if not k.startswith("_"))
        elif hasattr(obj, "__slots__"):
            items = [(k, getattr(obj, k)) for k in obj.__slots__ if not k.startswith("_") and hasattr(obj, k)]
        else:
            items = [("repr", repr(obj))]
        for k, v in items:
            put(k)
            _walk(v, h, depth + 1, seen)


def task_digest(task: Any) -> str:
    """A digest of what a planner reads off ``task`` (its phases' modes, durations, costs, transitions, the weights,
    ``x0``, ``dt``): two tasks with the same digest give the same problem."""
    h = hashlib.sha256()
    _walk(task, h)
    return h.hexdigest()[:20]


def _normalised_source(path: Path) -> str:
    """``path``'s syntax tree without docstrings (comments and formatting are not in it)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    _strip_docstrings(tree)
    return ast.dump(tree, include_attributes=False)


def _strip_docstrings(tree: Any) -> None:
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr) \
                and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):  # fmt: skip
            node.body = body[1:] or [ast.Pass()]


#: the planner modules whose code computes a plan (planners/...; and every private module planners/_*.py)
_PLANNER_FILES = ("ilqr.py", "core.py", "_kernels.py", "problem.py", "constraints.py", "temporal.py", "individual.py",
                  "initial_guess.py", "gains.py")  # fmt: skip
#: vsa_envs modules every model's plan reads
_MODEL_FILES = ("costs.py", "tasks.py", "models/hybrid.py", "models/constants.py", "sim/integrators.py",
                "sim/saltation.py")  # fmt: skip


@functools.lru_cache(maxsize=16)
def _package_path(path: str) -> str:
    """``path`` from its package down (``vsa_envs/models/hopper.py``), so that a fingerprint is the same in every
    checkout and installation; a file outside the packages by its name."""
    parts = Path(path).parts
    for i in range(len(parts) - 1, -1, -1):
        if parts[i] in ("planners", "vsa_envs"):
            return "/".join(parts[i:])
    return parts[-1]


def _fingerprint_of(paths: tuple[str, ...], extra: str) -> str:
    h = hashlib.sha256()
    for p in paths:
        h.update(_package_path(p).encode() + b"\x00")
        h.update(_normalised_source(Path(p)).encode())
    h.update(extra.encode())
    return h.hexdigest()[:20]


def code_fingerprint(model: Any) -> str:
    """A fingerprint of the code that computes a plan of ``model``: the planner modules, the agent's solve
    (``planners.agent._plan``), the model's own module and the shared model, task, cost and integrator modules,
    each read as a syntax tree without docstrings (so comments, docstrings and formatting leave it as it is)."""
    import vsa_envs
    from planners import agent

    here = Path(__file__).resolve().parent
    root = Path(vsa_envs.__file__).resolve().parent
    try:
        model_file = inspect.getsourcefile(type(model))
    except TypeError:  # a class without a source file
        model_file = None
    private = sorted(f.name for f in here.glob("_*.py") if f.name != "__init__.py")  # the kernels
    paths = [str(here / f) for f in dict.fromkeys((*_PLANNER_FILES, *private))] + [str(root / f) for f in _MODEL_FILES]
    if model_file is not None:
        paths.append(str(Path(model_file).resolve()))
    try:
        tree = ast.parse(inspect.getsource(agent._plan))
    except (OSError, SyntaxError):  # the file changed under a running process (its old line numbers): the bytecode
        extra = repr((agent._plan.__code__.co_code, agent._plan.__code__.co_consts))  # (no shipped plan matches it)
    else:
        _strip_docstrings(tree)
        extra = ast.dump(tree, include_attributes=False)
    return _fingerprint_of(tuple(paths), extra)


@functools.lru_cache(maxsize=16)
def _recipe_code(cls: type) -> str:
    """The recipe class's code (its syntax tree without docstrings)."""
    tree = ast.parse(inspect.getsource(cls))
    _strip_docstrings(tree)
    return hashlib.sha256(ast.dump(tree, include_attributes=False).encode()).hexdigest()[:12]


def plan_key(base: Any, recipe: Any, x0: Array | None, integrator: str = "rk4") -> dict[str, Any]:
    """What a plan of ``recipe`` for the env ``base`` depends on, beside the model's class and parameters (which
    :meth:`OCAgent.load` compares): the task planned (one cycle of a repeating task), the initial state, the env's
    state limits and action map, the recipe and the code. A shipped plan loads when its key is this."""
    from planners.agent import _affine_action_map

    task = base.task
    planned = planned_task(task)
    h = hashlib.sha256()
    x0 = None if x0 is None else np.asarray(x0, dtype=np.float64)
    limits = (getattr(base, "state_low", None), getattr(base, "state_high", None))
    _walk([x0, limits, _affine_action_map(base, base.model.control_dim), integrator], h)
    return {
        "task": task_digest(planned),
        "setup": h.hexdigest()[:20],
        "recipe": f"{type(recipe).__name__}:{task_digest(recipe)}:{_recipe_code(type(recipe))}",
        "code": code_fingerprint(base.model),
    }


# ---------------------------------------------------------------------------------------------- the command
def _episode(agent: Any, env: Any) -> dict[str, Any]:
    obs, _ = env.reset(seed=0)
    J, info, n, events = 0.0, {}, 0, 0
    while True:
        obs, r, terminated, truncated, info = env.step(agent.predict(obs)[0])
        J -= float(r)
        n += 1
        events += sum(getattr(ev, "transition", None) is not None for ev in info.get("events", ()))
        if terminated or truncated:
            break
    return {"J": J, "success": bool(info.get("success", False)), "failure": info.get("failure"),
            "hops": info.get("hops"), "steps": n, "events": events}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """``python -m planners.recipes --rebuild [ID ...]``: run each id's recipe at default parameters and write its
    shipped plan; ``--check``: say for each id whether ``from_env`` loads the shipped plan and how long it takes;
    ``--episode``: run the closed loop from the nominal start, plan J beside env J."""
    import gymnasium as gym

    import vsa_envs  # noqa: F401  (registers the ids)
    from planners.agent import OCAgent

    ap = argparse.ArgumentParser(prog="python -m planners.recipes", description=main.__doc__)
    ap.add_argument("ids", nargs="*", help=f"env ids (default: {', '.join(SHIPPED_IDS.values())})")
    ap.add_argument("--rebuild", action="store_true", help="run the recipes and write planners/plans/*.npz")
    ap.add_argument("--check", action="store_true", help="whether from_env loads the shipped plan, and its time")
    ap.add_argument("--episode", action="store_true", help="the closed loop from the nominal start: plan J, env J")
    args = ap.parse_args(argv)
    ids = args.ids or list(SHIPPED_IDS.values())
    if not (args.rebuild or args.check or args.episode):
        ap.print_help()
        return 2
    for env_id in ids:
        env = gym.make(env_id)
        path = shipped_plan_path(env)
        if path is None:
            print(f"{env_id}: no recipe", flush=True)
            continue
        if args.rebuild:
            print(f"{env_id}: running {recipe_for(env)!r}", flush=True)
            tic = time.perf_counter()
            agent = OCAgent.from_env(env, shipped=False)
            PLANS_DIR.mkdir(exist_ok=True)
            agent.save(path)
            saved = path if path.suffix == ".npz" else path.with_suffix(path.suffix + ".npz")
            print(f"{env_id}: plan J {agent.plan.cost:.6g} ({agent.plan.status}), {time.perf_counter() - tic:.0f} s "
                  f"-> {saved.relative_to(PLANS_DIR.parent.parent)}", flush=True)  # fmt: skip
        if args.check or args.episode:
            tic = time.perf_counter()
            agent = OCAgent.from_env(env)
            wall = time.perf_counter() - tic
            src = "shipped plan" if getattr(agent, "plan_source", "") == "shipped" else "recipe run"
            print(f"{env_id}: from_env {wall:.2f} s ({src}); plan J {agent.plan.cost:.6g}, {agent.plan.status}",
                  flush=True)  # fmt: skip
            if args.episode:
                ep = _episode(agent, env)
                tic = time.perf_counter() - tic - wall
                hops = "" if ep["hops"] is None else f", hops {ep['hops']}"
                per = f"per cycle, x {ep['hops']} hops = {ep['hops'] * agent.plan.cost:.6g}" if ep["hops"] else ""
                print(f"{env_id}: closed loop J {ep['J']:.6g} against the plan's {agent.plan.cost:.6g} {per} "
                      f"(incl. its time cost), success {ep['success']}, failure {ep['failure']}, "
                      f"{ep['events']} events{hops}, {ep['steps']} steps in {tic:.0f} s", flush=True)  # fmt: skip
        env.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
