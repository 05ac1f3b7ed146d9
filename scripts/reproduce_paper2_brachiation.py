"""Reproduce paper 2 (Nakanishi, Radulescu, Vijayakumar, IROS 2013), Sec. IV-B, Figs. 4-5: MACCEPA brachiation.

The robot (paper 2 eqs. 6-11, 34-38; models.md §3: C1's robot, servo bandwidth alpha = 20 1/s assumed) swings up
from hanging at rest to a bar 0.45 m away, then on to bars 0.40, 0.42 and 0.44 m further, with the composite cost
of eq. (39) (:func:`vsa_envs.tasks.maccepa_brachiation_task`)::

    J = sum_j (y(T_j^-) - y_j*)^T Q (y(T_j^-) - y_j*) + int_0^T_f (u^T R1 u + R2 F^2) dt + w_T T_1

Cases (the paper's two, plus what separates them):

* *sequential individual, fixed times* (paper: J = 94.65 at T = 2.0, 2.6, 3.1, 3.75 s): each swing optimised
  alone from where the previous one ended, with only its own via-point (or terminal) cost (paper 2 eqs. 13-14,
  :func:`planners.individual.phase_problem`); J = the sum plus ``w_T T_1``;
* *complete, fixed times*: one hybrid iLQR over the four swings at the same times;
* *complete, time opt* (paper: T = 2.073, 2.852, 3.463, 4.230 s, J = 33.10): paper 2 Algorithm 1
  (:func:`planners.temporal.optimize_times`, gradient descent on the per-phase time scalings with the time cost
  ``w_T T_1``), started from the complete solution at the fixed times;
* the complete optimisation at the paper's optimised times (full run), and the ratio of the two J.

Then the planned motion runs closed loop with the OC agent (:class:`planners.agent.OCAgent`) on
``vsa_envs/BrachiationVSA-v0`` at the optimised times (rounded to the env's step): with ``switching="time"``
and ``substeps=1`` the env scores the agent's plan to ~1e-6; with grasp events (the truth, capture disc 2 cm,
RK4 substeps) it reports the bars reached and J.

Initial guess (models.md §3.2, the optimiser trap): at the hanging rest state with zero pretension ``u = 0`` is a
stationary point of the swing-up, so the first swing starts from :func:`planners.initial_guess.pumping_controls`:
full pretension ``u2 = pi/2`` and ``u1 = 1.0 sin(5.7 t)`` rad (the arm's first natural frequency), clipped to the
command box; the later swings of the individual optimisation start from ``u = (0, pi/2)``; the complete
optimisation starts from the individual solution (pumping start included).

Settings not in the paper (assumed, models.md §3.4): ``Q = diag(1e4, 1e4, 1e2, 1e2)`` at every grasp,
``R1 = 1e-4 I``, ``R2 = 1e-3``, ``w_T = 10``; the step (0.02 s, 0.05 s with ``--fast``) and the integrator (RK4;
paper 2 uses explicit Euler, eq. 17, whose growth factor ``|1 + i omega dt|`` per step blows the 20 rad/s elbow
mode up at these steps). What moves the times: ``w_T`` only prices ``T_1`` (a larger ``w_T`` shortens the
swing-up); the later durations trade the via-point costs (arriving at rest needs the swing's natural half period)
against the spring cost ``R2 F^2`` (a longer swing pays more ``F^2``); so ``T_2 - T_1 .. T_f - T_3`` move with
``R2 / Q`` and with the servo bandwidth.

What reproduces (full run, 2 cores, ~4 min): the ordering, complete + time opt < complete at fixed times <
sequential individual, and the direction of the time changes (all four instants move later, mostly the
locomotion swings). What does not: the values. With models.md's assumed weights our individual J is 66.6 (paper
94.65), the descent (8 steps of at most 5 %, still going when stopped) reaches J = 46.7 at T = (2.006, 2.627,
3.147, 3.799) s (paper 33.10 at 2.073, 2.852, 3.463, 4.230), ratio 1.43 (paper 2.86). The assumed ``Q = 1e4`` makes
a miss cheap: the optimal swing-up ends 4 cm off the bar (cost ~20), outside the env's 2 cm capture disc, so the
plan run with grasp *events* misses the first bar (reported as such); with ``switching="time"`` it reaches every
bar and the env scores the plan to 1e-10. All solutions turn the elbow through a full revolution during the
swing-up (``q2`` near ``0.9 - 2 pi`` at ``T_1``), which the model allows (the MACCEPA geometry is periodic in
``qm1 - q2``). Run ``python scripts/reproduce_paper2_brachiation.py [--fast] [--json PATH]
[--out DIR] [--no-figures]``.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from baselines.reporting import (
    figure_dir,
    figures_or_note,
    parser,
    print_table,
    progress,
    pyplot,
    record,
    say_if_compiling,
    write_json,
)
from planners import ILQROptions, multiphase_problem, solve
from planners.individual import phase_problem
from planners.initial_guess import pumping_controls
from planners.temporal import TemporalOptions, optimize_times
from vsa_envs.models.brachiation import MACCEPABrachiator, MACCEPABrachiatorParams
from vsa_envs.tasks import maccepa_brachiation_task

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
    if fast:
        return {"dt": 0.05, "ilqr_iter": 40, "temporal_iter": 1, "inner_iter": 25, "inner_tol": 1e-3}
    return {"dt": 0.02, "ilqr_iter": 100, "temporal_iter": 8, "inner_iter": 40, "inner_tol": 1e-4}


def _bounds(model):
    return np.array(model.params.u_low), np.array(model.params.u_high)


def sequential_individual(model, times, dt, opt):
    """Paper 2 eqs. 13-14 with the pumping start on the first swing. Returns ``(J incl. w_T T_1, results, task)``."""
    task = maccepa_brachiation_task(model, times=times, dt=dt)
    lo, hi = _bounds(model)
    x0, t0, J, results = task.initial_state(), 0.0, 0.0, []
    for j in range(task.n_phases):
        prob = phase_problem(model, task, j, x0, t0, None, "rk4", lo, hi)
        if j == 0:
            u0 = pumping_controls(prob.times()[:-1], **PUMP, u_min=lo, u_max=hi)
        else:
            u0 = np.tile([0.0, PUMP["pretension"]], (prob.n_steps, 1))
        res = solve(prob, u_init=u0, options=opt)
        results.append(res)
        J += float(res.cost)
        t0 = float(res.t_final)
        if j < task.n_phases - 1:
            x0 = np.asarray(model.jump(task.phases[j].transition, res.x[-1]), dtype=np.float64)
    J += task.time_cost(task.durations)
    return J, results, task


def complete_problem(model, times, dt, steps=None):
    task = maccepa_brachiation_task(model, times=times, dt=dt)
    lo, hi = _bounds(model)
    return multiphase_problem(model, task, integrator="rk4", u_min=lo, u_max=hi, steps_per_phase=steps), task


def resample(u: np.ndarray, starts_from, starts_to) -> np.ndarray:
    """Controls ``u`` of a plan with phase starts ``starts_from`` on another step count per phase
    (piecewise-linear in the phase's normalised time)."""
    out = []
    for j in range(len(starts_to) - 1):
        seg = u[starts_from[j] : starts_from[j + 1]]
        n_to = int(starts_to[j + 1] - starts_to[j])
        s_from = (np.arange(len(seg)) + 0.5) / len(seg)
        s_to = (np.arange(n_to) + 0.5) / n_to
        out.append(np.stack([np.interp(s_to, s_from, seg[:, i]) for i in range(u.shape[1])], -1))
    return np.concatenate(out)


def run_env(times, u_plan, starts_plan, dt, switching, substeps, opt):
    """The OC agent on BrachiationVSA-v0 at ``times`` (on the env's grid), its plan warm-started from ``u_plan``
    (phase starts ``starts_plan``). Returns a dict of the episode (and the agent's plan controls, ``"u"``)."""
    import gymnasium as gym

    import vsa_envs  # noqa: F401  (registers the ids)
    from planners.agent import OCAgent

    env = gym.make("vsa_envs/BrachiationVSA-v0", times=tuple(times), dt=dt, switching=switching, substeps=substeps)
    base = env.unwrapped
    starts = np.concatenate([[0], np.cumsum(base.task.phase_steps)])
    agent = OCAgent.from_env(env, u_init=resample(u_plan, starts_plan, starts), solver_options=opt)
    obs, _ = env.reset(seed=0)
    J, done, grasps, info = 0.0, False, [], {}
    while not done:
        obs, reward, terminated, truncated, info = env.step(agent.predict(obs)[0])
        J -= reward
        grasps += [ev for ev in info.get("events", ()) if ev.transition is not None]
        done = terminated or truncated
    plan_J = agent.plan.cost + base.task.time_cost(base.task.durations)
    env.close()
    return {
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


def run(fast: bool = False):
    """Compute the table. Returns ``(records, data for the figures)``."""
    s = settings(fast)
    dt = s["dt"]
    model = make_model()
    opt = ILQROptions(max_iter=s["ilqr_iter"], tol_cost=1e-6, alphas=ALPHAS)
    inner = ILQROptions(max_iter=s["inner_iter"], tol_cost=s["inner_tol"], alphas=ALPHAS)
    base = f"RK4, dt {dt:g} s, iLQR tol 1e-6 <= {s['ilqr_iter']} it"
    recs, data = [], {}
    stages = 6 if fast else 7
    bar = progress(total=stages, desc="paper 2 brachiation")
    t_start = time.perf_counter()

    def step(what):
        bar.update()
        bar.set_postfix_str(what)

    # 1. sequential individual optimisation at the fixed times
    T_ind = PAPER["individual"]["times"]
    J_ind, res_ind, task_ind = sequential_individual(model, T_ind, dt, opt)
    ind_set = f"{base}; pumping start (u1 = 1.0 sin 5.7t, u2 = pi/2); incl. w_T T1 = {10 * T_ind[0]:g}"
    recs.append(record("individual, fixed times", "J", PAPER["individual"]["J"], J_ind, ind_set))
    data["individual"] = res_ind
    step("individual")

    # 2. complete optimisation at the same fixed times, from the individual solution
    prob0, task0 = complete_problem(model, T_ind, dt)
    u0 = np.concatenate([r.u for r in res_ind])
    r_fix = solve(prob0, u_init=u0, options=opt)
    J_fix = r_fix.cost + task0.time_cost(prob0.durations)
    recs.append(
        record(
            "complete, fixed times",
            "J",
            None,
            J_fix,
            f"{base}; from the individual solution; {r_fix.iterations} it, {r_fix.status}",
        )
    )
    step("complete, fixed times")

    # 3. complete optimisation with temporal optimisation (paper 2 Algorithm 1)
    topt = TemporalOptions(
        time_weights=task0.time_weights, max_iter=s["temporal_iter"], tol_cost=1e-5, max_step=0.05, ilqr=inner
    )
    # the inner solves must converge for the descent to go on: polish the start with the inner tolerance
    r_fix = solve(prob0, u_init=r_fix, options=inner)
    tr = optimize_times(prob0, u_init=r_fix, options=topt)
    T_opt = np.r_[tr.switch_times, tr.t_final]
    t_set = (
        f"{base}; GD on beta from T = (2, 2.6, 3.1, 3.75), {tr.iterations} steps of <= 5 %, {tr.status}, "
        f"inner iLQR tol {s['inner_tol']:g} <= {s['inner_iter']} it; "
        f"time cost w_T T1 = {10 * T_opt[0]:.3f}"
    )
    for name, p, o in zip(TIME_NAMES, PAPER["complete_time"]["times"], T_opt, strict=True):
        recs.append(record("complete, time opt", name, p, o, t_set))
    recs.append(record("complete, time opt", "J", PAPER["complete_time"]["J"], tr.cost, t_set))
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

    # 4. (full) the complete optimisation at the paper's optimised times
    if not fast:
        prob_p, task_p = complete_problem(
            model, PAPER["complete_time"]["times"], dt, steps=list(prob0.phases[j].n_steps for j in range(4))
        )
        r_p = solve(prob_p, u_init=tr.result.u, options=opt)
        J_p = r_p.cost + task_p.time_cost(prob_p.durations)
        recs.append(
            record(
                "complete, at the paper's times",
                "J",
                PAPER["complete_time"]["J"],
                J_p,
                f"{base}; from our time-opt solution; {r_p.iterations} it, {r_p.status}",
            )
        )
        step("complete at the paper's times")

    # 5. closed loop on the env at the optimised times rounded to the env's step (the plan's dt)
    T_env = np.round(T_opt / dt) * dt
    u_env, starts_env = tr.result.u, tr.result.phase_starts
    for switching, substeps in (("time", 1), ("event", 2)):
        ep = run_env(T_env, u_env, starts_env, dt, switching, substeps, opt)
        u_env, starts_env = ep["u"], ep["starts"]  # the event env's agent plans the same problem: warm start
        case = f"OC agent, env switching={switching}"
        es = (
            f"BrachiationVSA-v0 times = ({', '.join(f'{v:.2f}' for v in T_env)}), dt {dt:g}, substeps {substeps}; "
            f"closed loop; {ep['grasps']} grasp events"
            + (f" at {', '.join(f'{v:.3f}' for v in ep['grasp_times'])} s" if ep["grasps"] else "")
            + ("; success" if ep["success"] else f"; failure: {ep['failure']}")
        )
        recs.append(
            record(case, "bars reached (of 4)", 4, ep["grasps"] if switching == "event" else 4 * ep["success"], es)
        )
        recs.append(record(case, "J (env)", None, ep["J"], es))
        recs.append(
            record(
                case,
                "J (agent's plan, env grid)",
                None,
                ep["plan_J"],
                f"the agent's re-plan on the env's grid; converged {ep['converged']}",
            )
        )
        if switching == "time":
            recs.append(
                record(
                    case,
                    "|J env - J plan| / J plan",
                    0.0,
                    abs(ep["J"] - ep["plan_J"]) / ep["plan_J"],
                    "should be ~1e-6 (float32 observations)",
                )
            )
        step(f"env {switching}")
    bar.close()
    data["settings"] = s
    data["wall"] = time.perf_counter() - t_start
    data["model"] = model
    return recs, data


FIGURES = """figures written to --out (default outputs/):
  paper2_fig4a_brachiation_robot.png   paper 2 Fig. 4 (a): stroboscopic robot of the complete optimisation
                                       with temporal optimisation, over the five bars
  paper2_fig4b_brachiation_joints.png  paper 2 Fig. 4 (b): joint angles q1, q2, servo positions qm1, qm2 and
                                       the joint stiffness K, complete + time opt (thick blue) vs individual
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
    path = figure_dir(out) / "paper2_fig4a_brachiation_robot.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    paths.append(path)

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
    axes[4].set_ylabel("stiffness K (N m/rad)")
    axes[4].set_xlabel("time t (s)")
    axes[0].set_title("Thick blue: complete + time opt; thin gray: individual, fixed times", fontsize=10)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path = figure_dir(out) / "paper2_fig4b_brachiation_joints.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    paths.append(path)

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
    path = figure_dir(out) / "paper2_fig5_brachiation_cost.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    paths.append(path)
    return paths


def main(argv=None) -> int:
    p = parser(
        __doc__.splitlines()[0],
        epilog=FIGURES,
        fast_help="dt 0.05 s instead of 0.02, fewer iLQR iterations and 1 temporal step, no run at the paper's times",
    )
    args = p.parse_args(argv)
    say_if_compiling()
    recs, data = run(fast=args.fast)
    print_table(recs, f"Paper 2, Sec. IV-B: four swings of the MACCEPA brachiator ({data['wall']:.0f} s)")
    write_json(recs, args.json)
    if not args.no_figures:
        figures_or_note(lambda: figures(data, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
