"""Reproduce paper 2 (Nakanishi, Radulescu, Vijayakumar, IROS 2013), Sec. IV-A, Table I and Fig. 2.

The linear switching system (eqs. 31-32) with the composite cost (eq. 33): via-points
``x1(T_1^-) = 2``, ``x1(T_2^-) = 5``, final target ``x(T_f) = (-5, 0)``, ``Q_Tj = 500``,
``Q_Tf = diag(500, 500)``, ``R = 0.1``, ``x0 = 0``, initial times ``(T_1, T_2, T_f) = (1, 2, 3)``.

* *individual* rows: each phase is optimised alone with only its own via-point (or terminal) cost,
  starting from the previous phase's end state after the jump; J is the sum of the three costs;
* *complete* rows: one hybrid iLQR over all three phases (jumps and via-points inside);
* *time opt*: per-phase time scaling ``beta`` (eq. 27) by gradient descent (eq. 28), here with a
  central-difference gradient through the converged feedback law (``planners.temporal``).

The paper's optimised times are points of a gradient descent that was stopped early (the cost is
very flat along the valley), so the table also gives J at the paper's times, and our times with
two stopping rules. Run ``python scripts/reproduce_paper2_linear.py [--fast] [--json PATH] [--out DIR]``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from baselines.reporting import (
    figure_dir,
    pyplot,
    record,
    reproduction_main,
)
from planners import HybridProblem, multiphase_problem, solve
from planners.individual import solve_individually
from planners.temporal import TemporalOptions, optimize_times
from vsa_envs.envs.linear_switching import linear_switching_task
from vsa_envs.models import LinearSwitchingSystem

PAPER = {
    "ind": {"J": 41.7, "times": (1.0, 2.0, 3.0)},
    "ind_time": {"J": 8.31, "times": (3.07, 4.57, 5.98)},
    "comp": {"J": 34.4, "times": (1.0, 2.0, 3.0)},
    "comp_time": {"J": 6.59, "times": (1.43, 2.65, 4.05)},
}
MODEL = LinearSwitchingSystem()
VIA_X1 = (2.0, 5.0)  # the via-points of eq. (33), for the figure (the task holds them)
X_FINAL = np.array([-5.0, 0.0])  # the target of eq. (33)


def complete_problem(times, steps: int = 100, integrator: str = "rk4") -> HybridProblem:
    """The three-phase problem with switches at ``times = (T_1, T_2, T_f)``, ``steps`` steps per phase
    (the library's :func:`planners.multiphase_problem` of
    :func:`vsa_envs.envs.linear_switching.linear_switching_task`)."""
    task = linear_switching_task(times)
    return multiphase_problem(MODEL, task, integrator=integrator, steps_per_phase=steps)


def individual(times, steps=100, integrator="rk4", temporal: TemporalOptions | None = None):
    """Sequential individual optimisation (:func:`planners.individual.solve_individually`); with
    ``temporal`` each phase's duration is optimised too. Returns ``(J, times, [ILQRResult per phase])``."""
    r = solve_individually(MODEL, linear_switching_task(times), steps, integrator, temporal)
    return r.cost, r.times, list(r.results)


def run(fast: bool = False):
    """Compute Table I. Returns ``(records, data for the figure)``."""
    steps = 50 if fast else 100
    integ = "rk4"
    early = TemporalOptions(tol_cost=1e-6, max_iter=600)  # stop once the decrease per step is < 1e-6 J
    base = f"RK4, {steps} steps/phase"
    recs = []
    data = {}

    J1, _, res1 = individual(PAPER["ind"]["times"], steps, integ)
    recs.append(record("(1) individual, no time opt", "J", PAPER["ind"]["J"], J1, f"{base}, T = (1, 2, 3)"))
    data["(1) individual, no time opt"] = res1

    J2, T2, res2 = individual(PAPER["ind"]["times"], steps, integ, temporal=early)
    for name, p, o in zip(("T1", "T2", "Tf"), PAPER["ind_time"]["times"], T2, strict=True):
        recs.append(record("(2) individual, time opt", name, p, o, f"{base}, GD on beta per phase, tol_cost 1e-6"))
    recs.append(record("(2) individual, time opt", "J", PAPER["ind_time"]["J"], J2, f"{base}, at our times"))
    J2p, _, _ = individual(PAPER["ind_time"]["times"], steps, integ)
    recs.append(record("(2) individual, time opt", "J at paper's times", PAPER["ind_time"]["J"], J2p, base))
    data["(2) individual, time opt"] = res2

    r3 = solve(complete_problem(PAPER["comp"]["times"], steps, integ))
    recs.append(record("(3) complete, no time opt", "J", PAPER["comp"]["J"], r3.cost, f"{base}, T = (1, 2, 3)"))
    data["(3) complete, no time opt"] = [r3]

    t4 = optimize_times(complete_problem(PAPER["comp"]["times"], steps, integ), options=early)
    times4 = (*t4.switch_times, t4.t_final)
    it4 = f"{base}, GD on beta, tol_cost 1e-6 ({t4.iterations} steps)"
    for name, p, o in zip(("T1", "T2", "Tf"), PAPER["comp_time"]["times"], times4, strict=True):
        recs.append(record("(4) complete, time opt", name, p, o, it4))
    recs.append(record("(4) complete, time opt", "J", PAPER["comp_time"]["J"], t4.cost, f"{base}, at our times"))
    r4p = solve(complete_problem(PAPER["comp_time"]["times"], steps, integ))
    recs.append(record("(4) complete, time opt", "J at paper's times", PAPER["comp_time"]["J"], r4p.cost, base))
    data["(4) complete, time opt"] = [t4.result]

    if not fast:
        strict = optimize_times(
            complete_problem(PAPER["comp"]["times"], steps, integ),
            options=TemporalOptions(tol_cost=1e-10, max_iter=5000),
        )
        s = f"{base}, GD run on to tol_cost 1e-10 ({strict.iterations} steps, {strict.status})"
        for name, p, o in zip(
            ("T1", "T2", "Tf"), PAPER["comp_time"]["times"], (*strict.switch_times, strict.t_final), strict=True
        ):
            recs.append(record("(4') complete, time opt, long GD", name, p, o, s))
        recs.append(record("(4') complete, time opt, long GD", "J", PAPER["comp_time"]["J"], strict.cost, s))
        # the descent path passes the paper's point: the closest iterate to it
        base_problem = complete_problem(PAPER["comp"]["times"], steps, integ)
        path = [base_problem.with_time_scaling(sc) for sc in strict.scale_history]
        dist = [max(np.abs(np.r_[q.switch_times, q.t_final] - PAPER["comp_time"]["times"])) for q in path]
        i = int(np.argmin(dist))
        s_near = f"{base}, GD iterate {i} of {strict.iterations}: T = " + ", ".join(
            f"{v:.3f}" for v in (*path[i].switch_times, path[i].t_final)
        )
        recs.append(
            record("(4') complete, time opt, long GD", "max |T - T_paper| on the path (s)", 0.0, dist[i], s_near)
        )
        recs.append(
            record(
                "(4') complete, time opt, long GD", "J there", PAPER["comp_time"]["J"], strict.cost_history[i], s_near
            )
        )
        for case, key, ind in (
            ("(1) individual, no time opt", "ind", True),
            ("(3) complete, no time opt", "comp", False),
        ):
            if ind:
                J = individual(PAPER[key]["times"], steps, "euler")[0]
            else:
                J = solve(complete_problem(PAPER[key]["times"], steps, "euler")).cost
            recs.append(record(case, "J (explicit Euler, eq. 17)", PAPER[key]["J"], J, f"Euler, {steps} steps/phase"))
    return recs, data


FIGURES = """figures written to --out (default outputs/):
  paper2_fig2_linear_switching.png   paper 2 Fig. 2: position x1, velocity x2 and control u of the four
                                     Table I cases, with the via-points and the final target (circles)
"""


def figures(data, out: Path) -> list[Path]:
    """Paper 2 Fig. 2: position x1, velocity x2 and control u of the four cases."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(15, 3.9))
    styles = {
        "(1) individual, no time opt": ("tab:gray", ":"),
        "(2) individual, time opt": ("tab:orange", "--"),
        "(3) complete, no time opt": ("tab:green", "-."),
        "(4) complete, time opt": ("tab:blue", "-"),
    }
    for case, results in data.items():
        color, ls = styles[case]
        for i, res in enumerate(results):
            lab = case if i == 0 else None
            axes[0].plot(res.t, res.x[:, 0], color=color, ls=ls, label=lab)
            axes[1].plot(res.t, res.x[:, 1], color=color, ls=ls)
            axes[2].step(res.t[:-1], res.u[:, 0], where="post", color=color, ls=ls)
            for j, k in enumerate(res.phase_starts[1:-1]):  # via-points of the complete solutions
                axes[0].plot(res.t[k], VIA_X1[j], "o", mfc="none", color=color)
        last = results[-1]
        axes[0].plot(last.t[-1], X_FINAL[0], "o", mfc="none", color=color)
        axes[1].plot(last.t[-1], X_FINAL[1], "o", mfc="none", color=color)
        if len(results) == 3:  # individual: via-points at each phase end
            for j in range(2):
                axes[0].plot(results[j].t[-1], VIA_X1[j], "o", mfc="none", color=color)
    titles = ("Position x1 (circles: via-points, target)", "Velocity x2 (circle: target)", "Control u")
    # the paper gives no units: x1 in its length unit L, time in s (k_i in 1/s^2)
    ylabels = ("position x1 (L)", "velocity x2 (L/s)", "control u (L/s^2)")
    for ax, title, ylab in zip(axes, titles, ylabels, strict=True):
        ax.set_xlabel("time t (s)")
        ax.set_ylabel(ylab)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
    axes[2].legend(*axes[0].get_legend_handles_labels(), fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                   frameon=False)
    fig.tight_layout()
    path = figure_dir(out) / "paper2_fig2_linear_switching.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]


def main(argv=None) -> int:
    fast_help = (
        "50 steps per phase instead of 100, no long gradient descent and no Euler rows"
    )
    title = "Paper 2, Table I: linear switching system (J and switching times)"
    return reproduction_main(__doc__, FIGURES, fast_help, run, figures, title, argv)


if __name__ == "__main__":
    raise SystemExit(main())
