"""Reproduce paper 2 (Nakanishi, Radulescu, Vijayakumar, IROS 2013), Sec. IV-B, Figs. 4-5: MACCEPA brachiation.

The robot (paper 2 eqs. 6-11, 34-38; models.md §3: C1's robot, servo bandwidth alpha = 20 1/s assumed) swings up
from hanging at rest to a bar 0.45 m away, then on to bars 0.40, 0.42 and 0.44 m further, with the composite cost
of eq. (39) (:func:`vsa_envs.envs.brachiation.maccepa_brachiation_task`)::

    J = sum_j (y(T_j^-) - y_j*)^T Q (y(T_j^-) - y_j*) + int_0^T_f (u^T R1 u + R2 F^2) dt + w_T T_1

Cases (the paper's two, plus what separates them):

* *sequential individual, fixed times* (paper: J = 94.65 at T = 2.0, 2.6, 3.1, 3.75 s): each swing optimised
  alone from where the previous one ended, with only its own via-point (or terminal) cost (paper 2 eqs. 13-14,
  :func:`planners.individual.solve_individually`); J = the sum plus ``w_T T_1``;
* *complete, fixed times*: one hybrid iLQR over the four swings at the same times;
* *complete, time opt* (paper: T = 2.073, 2.852, 3.463, 4.230 s, J = 33.10): paper 2 Algorithm 1
  (:func:`planners.temporal.optimize_times`, gradient descent on the per-phase time scalings with the time cost
  ``w_T T_1``), started from the complete solution at the fixed times;
* *complete, paper's times*: the complete optimisation at the paper's optimised times; and the ratio of the two J.

Then the complete plan at the fixed times runs closed loop with the OC agent (:class:`planners.agent.OCAgent`,
built from the env and warm-started from the script's plan: the same problem, the agent's re-plan lowers J by
~1e-4) on ``vsa_envs/BrachiationVSA-v0`` (dt 0.01 s, the env's default): with ``switching="time"`` and
``substeps=1`` the env scores the agent's plan; with grasp events (the truth: closest approach inside the 2 cm
capture disc, 0.5 m/s grasp speed limit, the env's default 2 RK4 substeps) it reports the bars reached, the
gripper's miss and speed at each grasp and ``|J_env - J_plan| / J_plan``. ``--fast`` (dt 0.05 s) checks the
event grasps with the plan's integrator only (``substeps=1``): at dt 0.05 the env's 2 substeps resolve the 20
rad/s elbow mode differently from the plan's one RK4 step (39 cm off at ``T_1``), so only dt 0.01 checks physics.

Initial guess (models.md §3.2, the optimiser trap): at the hanging rest state with zero pretension ``u = 0`` is a
stationary point of the swing-up, so the first swing starts from :func:`planners.initial_guess.pumping_controls`:
full pretension ``u2 = pi/2`` and ``u1 = 1.0 sin(5.7 t)`` rad (the arm's first natural frequency), clipped to the
command box; the later swings of the individual optimisation start from ``u = (0, pi/2)``; the complete
optimisation starts from the individual solution (pumping start included).

Settings not in the paper (assumed, models.md §3.4): ``Q = diag(1e4, 1e4, 1e2, 1e2)`` at every grasp,
``R1 = 1e-4 I``, ``R2 = 1e-3``, ``w_T = 10``; the step (0.01 s, 0.05 s with ``--fast``) and the integrator (RK4;
paper 2 uses explicit Euler, eq. 17, whose growth factor ``|1 + i omega dt|`` per step blows the 20 rad/s elbow
mode up at these steps). What moves the times: ``w_T`` only prices ``T_1`` (a larger ``w_T`` shortens the
swing-up); the later durations trade the via-point costs (arriving at rest needs the swing's natural half period)
against the spring cost ``R2 F^2`` (a longer swing pays more ``F^2``); so ``T_2 - T_1 .. T_f - T_3`` move with
``R2 / Q`` and with the servo bandwidth.

Convergence (full run, dt 0.01): every iLQR runs to its tolerance (``tol_cost = 1e-6``, caps of 3000 never
reached). From the pumping start alone the dt-0.01 swing-up converges to a local minimum 4.3 cm off the bar
(J_1 = 24.33, 547 iterations even at tol 1e-10); solved at dt 0.05 first and refined at dt 0.01 it ends close to
the bar. J_ind = 40.43 (1344 iterations). The complete problem at fixed times from it converges in 320
iterations to J = 32.46, arriving inside the capture disc below the grasp speed limit at every bar. Closed loop
with time switching the env scores it to 1e-9 (substeps 1). With grasp events (default 2 substeps) it reaches
**4 of 4 bars**, J_env = 49.94 against 32.46 (+54 %: the grasps fire at the closest approach inside the disc,
where the via-point cost differs from the planned arrival's; bar 3 is reached at 0.42 m/s against the plan's
0.26). That needs the held servo command mirrored with the grasp's coordinate flip (``qm1 -> -qm1``;
``MACCEPABrachiator.control_jump``): without it the env drove servo 1 to the mirror of its target for the rest
of the grasp's step and reached 2 of 4. ``BrachiationVSA-v0``'s own plan (``OCAgent.from_env``, the recipe's
approach cost slowing the arm down on the bars) runs within 0.3 % of its J on the same env.

The temporal optimisation (every switching time and T_f, paper 2 Algorithm 1) runs to convergence: 93 gradient
steps, 186 inner solves, each polished on from its iteration limit until it converges or beats the current
optimum (``TemporalOptions.polish``; without it a half-converged trial lost to the converged optimum and the
loop stopped at J = 21.94 with |dJ/dbeta| = 11), 2.7 min (2.8 min for the whole run on an otherwise idle 2-core
machine; 3.1 and 3.3 min beside a training). It ends at T = (1.608, 2.296, 2.847, 3.530) s,
J = 17.45, |dJ/dbeta| = 0.15, the grasps 0.02-0.7 mm off at under 5 mm/s; the paper's T = (2.073, 2.852,
3.463, 4.230) s, J = 33.10, are up to 0.70 s longer. With models.md's weights every swing is shorter: ``w_T``
prices the swing-up (T_1 1.61 s), and the spring cost ``R2 F^2`` the later swings (0.55-0.69 s against the
paper's 0.61-0.78 s). At the paper's times the complete iLQR (from the fixed times' solution resampled) converges
to J = 136.8, 4 and 6 cm off bars 1 and 4: a local optimum, not the paper's plan. These numbers moved with the
compiled rollout (issue 20: the same steps to round-off, which took the non-convex swings to other local optima):
41.11 / 32.33 / 44.25 with the Newton rollout, 37.07 / 33.93 / 41.98 before the compiled Jacobians.
Paper 2's values do not reproduce with models.md's weights (individual 40.43 vs 94.65). Run
``python scripts/reproduce_paper2_brachiation.py [--fast] [--json PATH] [--out DIR] [--no-figures]``.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from baselines.reporting import (
    progress,
    pyplot,
    record,
    reproduction_main,
    save_figure,
)
from planners import ILQROptions, multiphase_problem, solve
from planners.initial_guess import resample_controls
from planners.recipes import SwingRecipe
from planners.temporal import TemporalOptions, optimize_times
from vsa_envs.envs.brachiation import maccepa_brachiation_task
from vsa_envs.models.brachiation import MACCEPABrachiator, MACCEPABrachiatorParams

PAPER = {
    "complete_time": {"J": 33.10, "times": (2.073, 2.852, 3.463, 4.230)},
    "individual": {"J": 94.65, "times": (2.0, 2.6, 3.1, 3.75)},
}
TIME_NAMES = ("T1", "T2", "T3", "Tf")
PUMP = {"amplitude": 1.0, "omega": 5.7, "pretension": math.pi / 2}
#: line-search steps: fewer than the default 12 halvings (each failed step is a full rollout)
ALPHAS = (1.0, 0.5, 0.25, 0.1, 0.03, 0.01)


def make_model() -> MACCEPABrachiator:
    """The env's model: C1's robot, alpha = 20 1/s, grasp at the closest approach inside the capture disc."""
    return MACCEPABrachiator(MACCEPABrachiatorParams(grasp_rule="closest"))


def settings(fast: bool) -> dict:
    """``coarse_dt``: the swing-up is first solved at this step from the pumping start, then refined at ``dt``
    (at dt 0.01 the pumping start alone converges to a local minimum 4.3 cm off the bar, J_1 = 24.33);
    ``substeps``: the event-based env's RK4 substeps (1 = the plan's integrator, the only check --fast can make)."""
    if fast:
        return {"dt": 0.05, "ilqr_iter": 40, "temporal_iter": 1, "inner_iter": 25, "inner_tol": 1e-3,
                "temporal_tol": 1e-5, "polish": 0, "coarse_dt": None, "substeps": 1}  # fmt: skip
    return {"dt": 0.01, "ilqr_iter": 3000, "temporal_iter": 300, "inner_iter": 200, "inner_tol": 1e-7,
            "temporal_tol": 1e-7, "polish": 10, "coarse_dt": 0.05, "substeps": 2}  # fmt: skip


def _bounds(model):
    return np.array(model.params.u_low), np.array(model.params.u_high)


def grasp_misses(model, task, xs) -> list[tuple[float, float]]:
    """``(miss (m), speed (m/s))`` of the free gripper at each planned grasp, ``xs`` the states ``x(T_j^-)``."""
    out = []
    for j, x in enumerate(xs):
        tr = task.phases[j].transition if j < task.n_phases - 1 else task.final_transition
        y = model.gripper(task.phases[j].mode, x)
        out.append((float(np.hypot(*(y[:2] - model.bar_position(tr)))), float(np.hypot(y[2], y[3]))))
    return out


def sequential_individual(model, times, dt, opt, coarse_dt=None):
    """Paper 2 eqs. 13-14 (:func:`planners.individual.solve_individually`) from the pumping start on the first
    swing (solved at ``coarse_dt`` first, if given, and resampled onto ``dt``) and ``u = (0, pi/2)`` on the others:
    the env's recipe (:class:`planners.recipes.SwingRecipe`, what ``OCAgent.from_env`` runs on BrachiationVSA-v0)
    with this script's iLQR settings. Returns ``(J incl. w_T T_1, results, task, iterations, wall times)`` (the
    first swing's incl. the coarse solve)."""
    task = maccepa_brachiation_task(model, times=times, dt=dt)
    lo, hi = _bounds(model)
    recipe = SwingRecipe(pump_amplitude=PUMP["amplitude"], pump_omega=PUMP["omega"], pretension=PUMP["pretension"],
                         later=(0.0, PUMP["pretension"]), coarse_dt=coarse_dt, max_iter=opt.max_iter,
                         tol_cost=opt.tol_cost, alphas=opt.alphas)  # fmt: skip
    assert recipe.options() == opt
    ind, n_coarse, coarse_wall = recipe.individual_swings(model, task, lo, hi)
    its = [r.iterations for r in ind.results]
    walls = [r.solve_time for r in ind.results]
    its[0] += n_coarse
    walls[0] += coarse_wall
    return ind.cost + task.time_cost(task.durations), list(ind.results), task, its, walls


def complete_problem(model, times, dt, steps=None):
    task = maccepa_brachiation_task(model, times=times, dt=dt)
    lo, hi = _bounds(model)
    return multiphase_problem(model, task, integrator="rk4", u_min=lo, u_max=hi, steps_per_phase=steps), task


def run_env(times, u_plan, starts_plan, dt, switching, substeps, opt):
    """The OC agent on BrachiationVSA-v0 at ``times`` (on the env's grid), its plan warm-started from ``u_plan``
    (phase starts ``starts_plan``). Returns a dict of the episode (and the agent's plan controls, ``"u"``)."""
    import gymnasium as gym

    import vsa_envs  # noqa: F401  (registers the ids)
    from planners.agent import OCAgent

    env = gym.make("vsa_envs/BrachiationVSA-v0", times=tuple(times), dt=dt, switching=switching, substeps=substeps)
    base = env.unwrapped
    starts = np.concatenate([[0], np.cumsum(base.task.phase_steps)])
    agent = OCAgent.from_env(env, u_init=resample_controls(u_plan, starts_plan, starts), solver_options=opt)
    obs, _ = env.reset(seed=0)
    J, done, grasps, info = 0.0, False, [], {}
    while not done:
        obs, reward, terminated, truncated, info = env.step(agent.predict(obs)[0])
        J -= reward
        grasps += [ev for ev in info.get("events", ()) if ev.transition is not None]
        done = terminated or truncated
    plan_J = agent.plan.cost  # w_T T_1 included
    model = base.model
    misses = []
    for ev in grasps:
        y = model.gripper(ev.mode_before, ev.state_before)
        misses.append((float(np.hypot(*(y[:2] - model.bar_position(ev.transition)))), float(np.hypot(y[2], y[3]))))
    env.close()
    return {
        "misses": misses,
        "J": J,
        "plan_J": plan_J,
        "grasps": len(grasps),
        "grasp_times": [float(e.time) for e in grasps],
        "success": bool(info.get("success", False)),
        "failure": info.get("failure"),
        "converged": agent.plan.converged,
        "u": agent.plan.u,
        "starts": starts,
    }


def _miss_text(misses) -> str:
    return "; ".join(f"bar {j + 1}: {1e3 * m:.2f} mm at {v:.3f} m/s" for j, (m, v) in enumerate(misses))


def run(fast: bool = False):
    """Compute the table. Returns ``(records, data for the figures)``."""
    s = settings(fast)
    dt = s["dt"]
    model = make_model()
    opt = ILQROptions(max_iter=s["ilqr_iter"], tol_cost=1e-6, alphas=ALPHAS)
    inner = ILQROptions(max_iter=s["inner_iter"], tol_cost=s["inner_tol"], alphas=ALPHAS)
    base = f"RK4, dt {dt:g} s, iLQR tol 1e-6 <= {s['ilqr_iter']} it"
    recs, data = [], {}
    bar = progress(total=6, desc="paper 2 brachiation")
    t_start = time.perf_counter()

    def step(what):
        bar.update()
        bar.set_postfix_str(what)

    def grasp_records(case, misses, how):
        for j, (m, v) in enumerate(misses):
            recs.append(record(case, f"bar {j + 1} miss (mm)", None, 1e3 * m, how))
            recs.append(record(case, f"bar {j + 1} speed (m/s)", None, v, how))

    # 1. sequential individual optimisation at the fixed times
    T_ind = PAPER["individual"]["times"]
    J_ind, res_ind, task_ind, its, walls = sequential_individual(model, T_ind, dt, opt, s["coarse_dt"])
    start = "pumping start (u1 = 1.0 sin 5.7t, u2 = pi/2)" + (
        f" solved at dt {s['coarse_dt']:g} first" if s["coarse_dt"] else "")
    per = zip(res_ind, its, walls, strict=True)
    ind_set = (f"{base}; {start}; incl. w_T T1 = {10 * T_ind[0]:g}; per swing "
               + ", ".join(f"J {r.cost:.4g} {n} it {r.status} {w:.0f} s" for r, n, w in per))
    recs.append(record("individual, fixed times", "J", PAPER["individual"]["J"], J_ind, ind_set))
    recs.append(record("individual, fixed times", "iterations", None, float(sum(its)), ind_set))
    recs.append(record("individual, fixed times", "wall (s)", None, float(sum(walls)), ind_set))
    m_ind = grasp_misses(model, task_ind, [r.x[-1] for r in res_ind])
    grasp_records("individual, fixed times", m_ind, "gripper at each swing's end; " + _miss_text(m_ind))
    data["individual"] = res_ind
    step("individual")

    # 2. complete optimisation at the same fixed times, from the individual solution
    prob0, task0 = complete_problem(model, T_ind, dt)
    u0 = np.concatenate([r.u for r in res_ind])
    tic = time.perf_counter()
    r_fix = solve(prob0, u_init=u0, options=opt)
    w_fix = time.perf_counter() - tic
    J_fix = r_fix.cost + task0.time_cost(prob0.durations)
    fix_set = f"{base}; from the individual solution; {r_fix.iterations} it, {r_fix.status}, {w_fix:.0f} s"
    recs.append(record("complete, fixed times", "J", None, J_fix, fix_set))
    recs.append(record("complete, fixed times", "iterations", None, float(r_fix.iterations), fix_set))
    recs.append(record("complete, fixed times", "wall (s)", None, w_fix, fix_set))
    m_fix = grasp_misses(model, task0, [r_fix.x_minus[j] for j in range(3)] + [r_fix.x[-1]])
    grasp_records("complete, fixed times", m_fix, "gripper at x(T_j^-); " + _miss_text(m_fix))
    step("complete, fixed times")

    # 3. the complete plan at the fixed times closed loop on the env: time-based switching with the plan's
    # integrator (scores the plan), then grasp events (capture disc 2 cm, closest approach)
    for switching, substeps in (("time", 1), ("event", s["substeps"])):
        ep = run_env(T_ind, r_fix.u, r_fix.phase_starts, dt, switching, substeps, opt)
        case = f"OC agent, env switching={switching}"
        es = (
            f"BrachiationVSA-v0 times = (2, 2.6, 3.1, 3.75), dt {dt:g}, substeps {substeps}"
            + (" (the plan's integrator: --fast cannot check the env's physics)" if fast and switching == "event"
               else "")
            + f"; the complete plan at the fixed times, closed loop; {ep['grasps']} grasp events"
            + (f" at {', '.join(f'{v:.4f}' for v in ep['grasp_times'])} s ({_miss_text(ep['misses'])})"
               if ep["grasps"] else "")
            + ("; success" if ep["success"] else f"; failure: {ep['failure']}")
        )
        reached = ep["grasps"] if switching == "event" else 4 * ep["success"]
        recs.append(record(case, "bars reached (of 4)", 4, float(reached), es))
        recs.append(record(case, "J (env)", None, ep["J"], es))
        recs.append(record(case, "J (agent's plan)", None, ep["plan_J"],
                           f"the agent's plan of the env's task from the script's plan; converged {ep['converged']}"))
        recs.append(record(case, "|J env - J plan| / J plan", 0.0, abs(ep["J"] - ep["plan_J"]) / ep["plan_J"], es))
        if switching == "event":
            grasp_records(case, ep["misses"], "gripper at each grasp event (closest approach); " + es)
        step(f"env {switching}")

    # 4. complete optimisation with temporal optimisation (paper 2 Algorithm 1)
    # (every switching time and T_f; the full run to convergence: tol_cost 1e-7 on the outer loop, each inner solve
    # polished on from its iteration limit until it converges or beats the current optimum, TemporalOptions.polish)
    topt = TemporalOptions(time_weights=task0.time_weights, max_iter=s["temporal_iter"], tol_cost=s["temporal_tol"],
                           max_step=0.05, ilqr=inner, polish=s["polish"])  # fmt: skip
    tic = time.perf_counter()
    # the inner solves must converge for the descent to go on: polish the start with the inner tolerance
    r_pol = solve(prob0, u_init=r_fix, options=inner)
    tr = optimize_times(prob0, u_init=r_pol, options=topt)
    w_t = time.perf_counter() - tic
    T_opt = np.r_[tr.switch_times, tr.t_final]
    t_set = (
        f"{base}; GD on beta from T = (2, 2.6, 3.1, 3.75), {tr.iterations} steps of <= 5 %, {tr.status} "
        f"(|dJ/dbeta| {float(np.abs(tr.gradient).max()):.3g}), inner iLQR tol {s['inner_tol']:g} <= "
        f"{s['inner_iter']} it (polished {s['polish']}x), {tr.solves} solves, {w_t:.0f} s; "
        f"time cost w_T T1 = {10 * T_opt[0]:.3f}"
    )
    for name, p, o in zip(TIME_NAMES, PAPER["complete_time"]["times"], T_opt, strict=True):
        recs.append(record("complete, time opt", name, p, o, t_set))
    recs.append(record("complete, time opt", "J", PAPER["complete_time"]["J"], tr.cost, t_set))
    recs.append(record("complete, time opt", "max |T - T_paper| (s)", 0.0,
                       float(np.abs(T_opt - np.asarray(PAPER["complete_time"]["times"])).max()), t_set))
    m_t = grasp_misses(model, task0, [tr.result.x_minus[j] for j in range(3)] + [tr.result.x[-1]])
    grasp_records("complete, time opt", m_t, "gripper at x(T_j^-); " + _miss_text(m_t))

    # 5. the complete optimisation at the paper's optimised times (its step counts on the dt grid), from the fixed
    # times' solution resampled onto them: what our weights charge for the paper's schedule
    T_pap = PAPER["complete_time"]["times"]
    prob_p, task_p = complete_problem(model, T_pap, dt)
    tic = time.perf_counter()
    r_pap = solve(prob_p, u_init=resample_controls(r_fix.u, r_fix.phase_starts, prob_p.phase_starts), options=opt)
    w_p = time.perf_counter() - tic
    J_pap = r_pap.cost + task_p.time_cost(prob_p.durations)
    p_set = (f"{base}; T = {tuple(T_pap)} (the paper's optimised times) from the fixed times' solution resampled; "
             f"{r_pap.iterations} it, {r_pap.status}, {w_p:.0f} s; time cost w_T T1 = {10 * T_pap[0]:.3f}")
    recs.append(record("complete, paper's times", "J", PAPER["complete_time"]["J"], J_pap, p_set))
    m_p = grasp_misses(model, task_p, [r_pap.x_minus[j] for j in range(3)] + [r_pap.x[-1]])
    grasp_records("complete, paper's times", m_p, "gripper at x(T_j^-); " + _miss_text(m_p))
    ratio = J_ind / tr.cost
    recs.append(
        record(
            "ratio",
            "J individual / J complete time opt",
            PAPER["individual"]["J"] / PAPER["complete_time"]["J"],
            ratio,
            "the two J above",
        )
    )
    data["complete"] = tr.result
    step("temporal optimisation")
    step("the paper's times")
    bar.close()
    data["settings"] = s
    data["wall"] = time.perf_counter() - t_start
    data["model"] = model
    return recs, data


FIGURES = """figures written to --out (default outputs/):
  paper2_fig4a_brachiation_robot.png   paper 2 Fig. 4 (a): stroboscopic robot of the complete optimisation
                                       with temporal optimisation, over the five bars
  paper2_fig4b_brachiation_joints.png  paper 2 Fig. 4 (b): joint angles q1, q2, servo positions qm1, qm2 and
                                       the joint stiffness K (signed, eq. 9: negative past the spring torque's
                                       peak), complete + time opt (thick blue) vs individual
                                       at fixed times (thin gray); switches as vertical lines
  paper2_fig5_brachiation_cost.png     paper 2 Fig. 5: cumulative running cost int (u^T R1 u + R2 F^2) dt
"""


def _series(model, results):
    """Time, states, controls, stiffness and running cost rate of a list of ILQRResults (one per phase or one)."""
    t, x, K, h, u, starts = [], [], [], [], [], []
    for res in results:
        prob = res.problem
        for j, sl in enumerate(prob.phase_slices()):
            mode = prob.phases[j].mode
            xs = res.x[sl.start : sl.stop + 1].copy()
            if j < prob.n_phases - 1:
                xs[-1] = res.x_minus[j]
            us = res.u[sl]
            cost = prob.phases[j].running_cost
            rate = np.array([cost.cost(xs[k], us[k], res.t[sl.start + k]) for k in range(len(us))])
            starts.append(res.t[sl.start])
            t.append(res.t[sl.start : sl.stop + 1])
            x.append(xs)
            K.append(model.stiffness(mode, xs))
            h.append(np.r_[rate * prob.phases[j].dt, np.nan])
            u.append(np.vstack([us, us[-1:]]))
    return t, x, K, h, u, starts[1:]


def figures(data, out: Path) -> list[Path]:
    plt = pyplot()
    model = data["model"]
    comp = _series(model, [data["complete"]])
    ind = _series(model, data["individual"])
    paths = []

    # Fig. 4 (a): stroboscopic robot in world coordinates, bar after bar
    fig, ax = plt.subplots(figsize=(11, 3.6))
    res = data["complete"]
    prob = res.problem
    bar_x, bars = 0.0, [0.0]
    for j, sl in enumerate(prob.phase_slices()):
        arm = model.arm(prob.phases[j].mode)
        xs = res.x[sl.start : sl.stop + 1].copy()
        if j < prob.n_phases - 1:
            xs[-1] = res.x_minus[j]
        p = arm.params
        for k in range(0, len(xs), max(1, len(xs) // 8)):
            q1, q2 = xs[k, 0], xs[k, 1]
            e = np.array([bar_x + p.l1 * math.sin(q1), -p.l1 * math.cos(q1)])
            g = e + [p.l2 * math.sin(q1 + q2), -p.l2 * math.cos(q1 + q2)]
            ax.plot([bar_x, e[0], g[0]], [0, e[1], g[1]], "-", color=plt.cm.viridis(j / 4), lw=1.2, alpha=0.8)
        bar_x += model.params.bars[j]
        bars.append(bar_x)
    ax.plot(bars, np.zeros(len(bars)), "ks", ms=6, label="bars")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Complete optimisation with temporal optimisation (colour: swing 1-4)", fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(save_figure(fig, out, "paper2_fig4a_brachiation_robot.png"))

    # Fig. 4 (b): joints, servos, stiffness
    labels = (("q1 (rad)", 0), ("q2 (rad)", 1), ("qm1 (rad)", 4), ("qm2 (rad)", 5))
    fig, axes = plt.subplots(5, 1, figsize=(8, 11), sharex=True)
    for series, style in ((ind, {"color": "0.55", "lw": 0.9}), (comp, {"color": "tab:blue", "lw": 2.2})):
        t, x, K, _, _, starts = series
        for i, (lab, col) in enumerate(labels):
            for tj, xj in zip(t, x, strict=True):
                axes[i].plot(tj, xj[:, col], **style)
            axes[i].set_ylabel(lab)
        for tj, Kj in zip(t, K, strict=True):
            axes[4].plot(tj, Kj, **style)
        for ax in axes:
            for s in starts:
                ax.axvline(s, color=style["color"], lw=0.6, ls="--")
    axes[4].set_ylabel("stiffness K = -dtau/dq2 (N m/rad)", fontsize=9)
    axes[4].axhline(0.0, color="k", lw=0.6)
    # K is signed (eq. 9): past the MACCEPA torque's peak over the lever deflection qm1 - q2 the torque falls as the
    # deflection grows, so K < 0 there; say where that happens in this run
    a_neg = [np.abs(xj[:, 4] - xj[:, 1])[Kj < 0] for series in (ind, comp) for xj, Kj in zip(series[1], series[2],
                                                                                             strict=True)]  # fmt: skip
    a_neg = np.concatenate(a_neg) if a_neg else np.zeros(0)
    if a_neg.size:
        axes[4].set_title(f"K < 0 (the sign of eq. 9) only where the deflection |qm1 - q2| > {a_neg.min():.2f} rad: "
                          "past the spring\ntorque's peak, where the torque falls as the deflection grows", fontsize=8)
    axes[4].set_xlabel("time t (s)")
    axes[0].set_title("Thick blue: complete + time opt; thin gray: individual, fixed times", fontsize=10)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(save_figure(fig, out, "paper2_fig4b_brachiation_joints.png"))

    # Fig. 5: cumulative running cost
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for series, style, lab in (
        (ind, {"color": "0.55", "lw": 1.2}, "individual, fixed times"),
        (comp, {"color": "tab:blue", "lw": 2.2}, "complete, time opt"),
    ):
        t, _, _, h, _, _ = series
        tt = np.concatenate(t)
        hh = np.nan_to_num(np.concatenate(h))
        ax.plot(tt, np.concatenate([[0.0], np.cumsum(hh)[:-1]]), label=lab, **style)
    ax.set_xlabel("time t (s)")
    ax.set_ylabel("cumulative running cost")
    ax.set_title("Cumulative running cost int (u^T R1 u + R2 F^2) dt", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(save_figure(fig, out, "paper2_fig5_brachiation_cost.png"))
    return paths


def main(argv=None) -> int:
    fast_help = (
        "dt 0.05 s instead of 0.01, <= 40 iLQR iterations (not converged), event grasps checked with "
        "the plan's integrator (substeps 1)"
    )
    title = lambda data: f"Paper 2, Sec. IV-B: four swings of the MACCEPA brachiator ({data['wall']:.0f} s)"
    return reproduction_main(__doc__, FIGURES, fast_help, run, figures, title, argv)


if __name__ == "__main__":
    raise SystemExit(main())
