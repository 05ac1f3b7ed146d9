"""Reproduce paper 1 (Nakanishi, Rawlik, Vijayakumar, IROS 2011), Sec. III-A: the single pendulum.

* III-A-1, temporal optimisation: track ``y = 0.5 sin(omega t)`` over one period with
  ``Q = diag(1000, 1000)``, ``R = 0.1``, ``P_T = 0``, ``d = 0.01``, starting on the reference; optimise
  ``omega`` from 1.0 by gradient descent through the time scaling (Algorithm 1, eq. 19); the curve
  ``J*(omega)`` on a grid. Paper: ``omega -> 3.083`` (natural frequency 3.132), J 35.598 -> 0.001787.
* III-A-2, stiffness optimisation: VSA pendulum ``tau = -k q + u`` with ``k`` in the state (eq. 32),
  ``y = 1.5 sin(2 pi t)``, ``R = diag(0.1, 1e-4)``, ``k(0) = 20``. Paper: k tends to ``omega^2 - g = 29.7``,
  J = 0.8130 vs 83.348 with constant k = 20.
* III-A-3, nonlinear spring ``kbar q^3`` (eq. 33): time-varying stiffness vs the constant-optimal
  stiffness (gradient descent on k with iLQR inside). Paper: J = 0.4421 vs 2.219. The paper does not
  give ``kbar``; we use ``kbar = 10`` N m/rad^3 (see ``KBAR``).

The iLQR uses the discrete RK4 map (``--euler`` switches to explicit Euler). Run
``python scripts/reproduce_paper1_pendulum.py [--fast] [--json PATH] [--out DIR]``.
"""

from __future__ import annotations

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
    write_json,
)
from planners import ILQRResult, solve, tracking_problem
from planners.stiffness import optimize_constant_stiffness, solve_stiffness
from planners.temporal import TemporalOptions, optimize_frequency
from vsa_envs.envs.pendulum import PAPER1_KBAR, pendulum_stiffness_tasks, pendulum_temporal_task
from vsa_envs.models import Pendulum, PendulumParams, VSAPendulum

PAPER = {
    "omega_opt": 3.083,
    "omega_nat": 3.132,
    "iterations": 74,
    "J_omega1": 35.598,
    "J_opt": 0.001787,
    "k_target": 29.7,
    "J_vsa": 0.8130,
    "J_k20": 83.348,
    "J_tv": 0.4421,
    "J_const_opt": 2.219,
}
#: the cubic spring of eq. (33), our choice (the paper gives none): see vsa_envs.envs.pendulum.PAPER1_KBAR
KBAR = PAPER1_KBAR
temporal_task = pendulum_temporal_task  # III-A-1, in the library
stiffness_tasks = pendulum_stiffness_tasks  # III-A-2/3, in the library


def temporal(fast: bool, integrator: str):
    n_steps = 204 if fast else 628
    task = temporal_task(n_steps)
    model = Pendulum()
    opt = TemporalOptions(max_iter=200)
    fr = optimize_frequency(model, task, options=opt, integrator=integrator)
    J1, Jopt = float(fr.cost_history[0]), fr.cost
    settings = f"{integrator.upper()}, N = {n_steps} steps per period, GD on beta = omega'/omega, central FD"
    recs = [
        record("III-A-1 temporal", "omega*", PAPER["omega_opt"], fr.omega, f"{settings}, {fr.status}"),
        record(
            "III-A-1 temporal", "natural frequency sqrt(g/l)", PAPER["omega_nat"], model.params.natural_frequency, ""
        ),
        record("III-A-1 temporal", "J(omega = 1)", PAPER["J_omega1"], J1, settings),
        record("III-A-1 temporal", "J(omega*)", PAPER["J_opt"], Jopt, settings),
        record(
            "III-A-1 temporal", "J(1) / J(omega*)", PAPER["J_omega1"] / PAPER["J_opt"], J1 / Jopt, "ratio: scale-free"
        ),
        record("III-A-1 temporal", "gradient steps", PAPER["iterations"], fr.iterations, "adaptive learning rate"),
        record("III-A-1 temporal", "J_paper / J_ours at omega = 1", None, PAPER["J_omega1"] / J1, "2 pi = 6.283"),
        record("III-A-1 temporal", "J_paper / J_ours at omega*", None, PAPER["J_opt"] / Jopt, "2 pi = 6.283"),
    ]
    grid = np.linspace(1.0, 4.0, 13 if fast else 61)
    curve = []
    prev: ILQRResult | None = None
    for om in progress(grid, desc="J*(omega) on the grid"):
        t = task.with_frequency(om)
        prev = solve(tracking_problem(model, t, integrator=integrator), u_init=prev)
        curve.append(prev.cost)
    curve = np.asarray(curve)
    i = int(np.clip(np.argmin(curve), 1, grid.size - 2))
    c2, c1, _ = np.polyfit(grid[i - 1 : i + 2], np.log(curve[i - 1 : i + 2]), 2)  # parabola in log J
    recs.append(
        record(
            "III-A-1 temporal",
            "argmin of J*(omega) on the grid",
            PAPER["omega_opt"],
            -c1 / (2 * c2),
            f"{grid.size} points in [1, 4], parabola through the 3 lowest (log J)",
        )
    )
    # snapshots along the descent (paper Fig. 2: initial, iterations 5, 10, 20, 40, final)
    snaps = {}
    for it in (0, 5, 10, 15):
        if it < fr.omega_history.size - 1:
            om = float(fr.omega_history[it])
            t = task.with_frequency(om)
            snaps[f"iteration {it}, omega = {om:.3f}"] = solve(tracking_problem(model, t, integrator=integrator))
    snaps[f"optimised, omega = {fr.omega:.3f}"] = fr.result
    return recs, {"grid": grid, "curve": curve, "path": (fr.omega_history, fr.cost_history), "snaps": snaps}


def stiffness(fast: bool, integrator: str):
    aug, plain = stiffness_tasks()
    recs = []
    # III-A-2: time-varying k by state augmentation vs constant k = 20
    vsa = solve_stiffness(VSAPendulum(), aug, k0=20.0, integrator=integrator)
    k20 = solve(tracking_problem(Pendulum(PendulumParams(stiffness=20.0)), plain, integrator=integrator))
    k = vsa.x[:, 2]
    half = k[k.size // 2 :]
    s = f"{integrator.upper()}, dt = 0.01, N = {vsa.problem.n_steps}, k(0) = 20"
    recs += [
        record("III-A-2 stiffness", "J, optimised k(t)", PAPER["J_vsa"], vsa.cost, s),
        record("III-A-2 stiffness", "J, constant k = 20", PAPER["J_k20"], k20.cost, s),
        record(
            "III-A-2 stiffness", "J(k = 20) / J(k(t))", PAPER["J_k20"] / PAPER["J_vsa"], k20.cost / vsa.cost, "ratio"
        ),
        record("III-A-2 stiffness", "k(T)", PAPER["k_target"], k[-1], "paper: k 'approaches' omega^2 - g"),
        record("III-A-2 stiffness", "mean k over 2nd half", PAPER["k_target"], half.mean(), ""),
        record("III-A-2 stiffness", "J_paper / J_ours, k(t)", None, PAPER["J_vsa"] / vsa.cost, "not a constant factor"),
        record("III-A-2 stiffness", "J_paper / J_ours, k = 20", None, PAPER["J_k20"] / k20.cost, ""),
    ]
    topt = TemporalOptions(max_iter=60 if fast else 200)
    const0 = optimize_constant_stiffness(PendulumParams(), plain, 20.0, integrator, topt)
    recs.append(
        record("III-A-2 stiffness", "constant-optimal k (kbar = 0)", PAPER["k_target"], const0.k, f"{s}, GD on k")
    )
    data = {"vsa": vsa, "k20": k20}
    # III-A-3: nonlinear spring, time-varying vs constant-optimal stiffness
    sweep = (KBAR,) if fast else (5.0, KBAR, 15.0)
    for kbar in progress(sweep, desc="III-A-3, kbar"):
        p = PendulumParams(cubic_stiffness=kbar)
        tv = solve_stiffness(VSAPendulum(p), aug, k0=20.0, integrator=integrator)
        co = optimize_constant_stiffness(p, plain, 20.0, integrator, topt)
        tag = "" if kbar == KBAR else " (sensitivity)"
        s3 = f"{integrator.upper()}, kbar = {kbar:g}, k(0) = 20; constant k by GD from 20 ({co.status}), k > 0 enforced"
        recs += [
            record(f"III-A-3 kbar = {kbar:g}{tag}", "J, time-varying k(t)", PAPER["J_tv"], tv.cost, s3),
            record(f"III-A-3 kbar = {kbar:g}{tag}", "J, constant-optimal k", PAPER["J_const_opt"], co.cost, s3),
            record(
                f"III-A-3 kbar = {kbar:g}{tag}",
                "J(const) / J(k(t))",
                PAPER["J_const_opt"] / PAPER["J_tv"],
                co.cost / tv.cost,
                "ratio",
            ),
            record(f"III-A-3 kbar = {kbar:g}{tag}", "constant-optimal k", None, co.k, "not given in the paper"),
        ]
        if kbar == KBAR:
            data["tv"], data["const"] = tv, co
    return recs, data


def run(fast: bool = False, integrator: str = "rk4"):
    r1, d1 = temporal(fast, integrator)
    r2, d2 = stiffness(fast, integrator)
    return r1 + r2, {"temporal": d1, "stiffness": d2}


FIGURES = """figures written to --out (default outputs/):
  paper1_fig2_temporal.png    paper 1 Fig. 2: joint angle q and torque u along the descent on omega
                              (initial, iterations 5, 10, 15, optimised)
  paper1_J_of_omega.png       optimal cost J*(omega) on a grid of omega, the gradient-descent iterates,
                              and the paper's and our omega*
  paper1_fig3_stiffness.png   paper 1 Fig. 3: (a) q, (b) optimised k(t) and u (III-A-2), (c) u and
                              (d) k of the nonlinear spring (III-A-3, kbar = 10)
"""


def figures(data, out: Path) -> list[Path]:
    plt = pyplot()
    out = figure_dir(out)
    paths = []
    d = data["temporal"]
    styles = [dict(ls=ls, lw=lw) for ls, lw in ((":", 1.5), ("-.", 1.3), ("--", 1.3), ((0, (5, 1, 1, 1)), 1.3))]
    # Fig. 2: q and u before, during and after the optimisation of omega
    fig, ax = plt.subplots(1, 2, figsize=(12, 3.9))
    for i, (name, res) in enumerate(d["snaps"].items()):
        # the optimum as a wide light band under the iterations, so that the last ones (on it) stay visible
        last = i == len(d["snaps"]) - 1
        band = dict(ls="-", lw=6, color="0.72", solid_capstyle="butt", zorder=1)
        st = band if last else dict(styles[i % 4], zorder=2)
        if last:
            name += " (grey band)"
        ax[0].plot(res.t, res.x[:, 0], label=name, **st)
        ax[1].plot(res.t[:-1], res.u[:, 0], label=name, **st)
    ax[0].set_ylabel("joint angle q (rad)")
    ax[1].set_ylabel("torque u (N m)")
    ax[0].set_title("Joint angle along the optimisation of omega")
    ax[1].set_title("Torque along the optimisation of omega")
    for a in ax:
        a.set_xlabel("time t (s; one period, shorter as omega grows)")
        a.grid(alpha=0.3)
    ax[1].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    paths.append(out / "paper1_fig2_temporal.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    # J*(omega) on the grid and the descent path
    fig, ax = plt.subplots(figsize=(8.5, 4.0))
    step = float(d["grid"][1] - d["grid"][0])
    ax.semilogy(d["grid"], d["curve"], "-", marker=".", label=f"J*(omega): iLQR at grid points {step:.2g} rad/s apart")
    om, J = d["path"]
    ax.semilogy(om, J, "o", ms=4, mfc="none", color="tab:orange", label="gradient-descent iterates on omega")
    ax.semilogy(om[-1], J[-1], "*", ms=12, color="tab:red", label=f"our omega* = {om[-1]:.4f}")
    ax.axvline(PAPER["omega_opt"], color="k", ls=":", lw=1, label="paper omega* = 3.083")
    ax.set_xlabel("frequency omega (rad/s)")
    ax.set_ylabel("optimal cost J* (log scale)")
    ax.set_title("Optimal cost vs movement frequency (III-A-1)")
    ax.text(
        1.03,
        0.02,
        "The valley around omega* is narrower\nthan the grid spacing: the grid's\n"
        "lowest point lies above the optimum,\nwhich falls between grid points.",
        transform=ax.transAxes,
        fontsize=8,
        va="bottom",
    )
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    paths.append(out / "paper1_J_of_omega.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    # Fig. 3: stiffness optimisation
    s = data["stiffness"]
    fig, ax = plt.subplots(2, 2, figsize=(12, 8.2))
    vsa, k20, tv, co = s["vsa"], s["k20"], s["tv"], s["const"]
    ref = vsa.problem.phases[0].running_cost.reference(vsa.t)
    ax[0, 0].plot(vsa.t, ref[:, 0], color="0.75", lw=6, solid_capstyle="butt", label="reference 1.5 sin(2 pi t)")
    ax[0, 0].plot(vsa.t, vsa.x[:, 0], lw=1.6, label=f"optimised k(t), J = {vsa.cost:.3g}")
    ax[0, 0].plot(k20.t, k20.x[:, 0], ls="--", lw=1.4, label=f"constant k = 20, J = {k20.cost:.3g}")
    ax[0, 0].set_ylabel("joint angle q (rad)")
    ax[0, 0].set_title("(a) III-A-2: joint trajectory")
    ax[0, 1].plot(vsa.t, vsa.x[:, 2], lw=1.6, label="stiffness k(t) (left axis)")
    ax[0, 1].axhline((2 * np.pi) ** 2 - 9.80665, color="k", ls=":", lw=1, label="omega^2 - g = 29.7 N m/rad")
    ax[0, 1].set_ylabel("stiffness k (N m/rad)")
    ax01 = ax[0, 1].twinx()
    ax01.plot(vsa.t[:-1], vsa.u[:, 0], color="tab:red", ls="--", lw=1.2, label="torque u (right axis)")
    ax01.set_ylabel("torque u (N m)", color="tab:red")
    ax[0, 1].set_title("(b) III-A-2: optimised stiffness k and torque u")
    ax[1, 0].plot(tv.t[:-1], tv.u[:, 0], lw=1.6, label=f"time-varying k(t), J = {tv.cost:.3g}")
    label = f"constant-optimal k = {co.k:.2f}, J = {co.cost:.3g}"
    ax[1, 0].plot(co.result.t[:-1], co.result.u[:, 0], ls="--", lw=1.4, label=label)
    ax[1, 0].set_ylabel("torque u (N m)")
    ax[1, 0].set_title(f"(c) III-A-3 (cubic spring, kbar = {KBAR:g} N m/rad^3): torque u")
    ax[1, 1].plot(tv.t, tv.x[:, 2], lw=1.6, label="time-varying k(t)")
    ax[1, 1].axhline(co.k, color="tab:orange", ls="--", lw=1.4, label=f"constant-optimal k = {co.k:.2f}")
    ax[1, 1].set_ylabel("stiffness k (N m/rad)")
    ax[1, 1].set_title("(d) III-A-3: stiffness profiles")
    for a in ax.flat:
        a.set_xlabel("time t (s)")
        a.grid(alpha=0.3)
    below = dict(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.17), ncol=2, frameon=False)
    for a in (ax[0, 0], ax[1, 0], ax[1, 1]):
        a.legend(**below)
    h0, l0 = ax[0, 1].get_legend_handles_labels()
    h1, l1 = ax01.get_legend_handles_labels()
    ax[0, 1].legend(h0 + h1, l0 + l1, **below)
    fig.tight_layout()
    paths.append(out / "paper1_fig3_stiffness.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)
    return paths

def main(argv=None) -> int:
    p = parser(
        __doc__.splitlines()[0],
        epilog=FIGURES,
        fast_help="204 steps per period instead of 628, a 13-point omega grid, no kbar sensitivity sweep",
    )
    p.add_argument("--euler", action="store_true", help="explicit Euler instead of the RK4 map")
    args = p.parse_args(argv)
    recs, data = run(fast=args.fast, integrator="euler" if args.euler else "rk4")
    print_table(recs, "Paper 1, Sec. III-A: single pendulum (temporal and stiffness optimisation)")
    write_json(recs, args.json)
    if not args.no_figures:
        figures_or_note(lambda: figures(data, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
