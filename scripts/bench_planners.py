"""Benchmark the hybrid iLQR: time per iteration and per solve, and the numba first-call cost.

Problems:

* ``pendulum``: paper 1's tracking task at ``omega = 2 pi / 2.04`` (one period of 2.04 s in N = 204
  steps of 0.01 s, ``y = 0.5 sin(omega t)``, ``Q = diag(1000, 1000)``, ``R = 0.1``, ``x0 = x_ref(0)``,
  ``u_init = 0``): the anchor problem. Anchors (the "anchor" column; constants, not measured by this
  script): Crocoddyl's C++ FDDP at about 0.55 ms per iteration with Euler, and a straightforward numpy
  iLQR at about 7.5 ms, both measured once on the project's 2-core development machine and recorded
  in issue 3 (the planner issue); issue 11 asks for Crocoddyl to be measured in the same run instead;
* ``table1``: paper 2's complete linear switching problem (3 phases, jumps, via-points,
  T = (1, 2, 3), 100 steps per phase);
* ``brachiation 4 swings``: paper 2's complete MACCEPA brachiation problem (``BrachiationVSA-v0``'s task: swing-up
  and three swings, grasp jumps, via-points, at the paper's times, dt = 0.01 s, N = 423) from the pumping start
  of :func:`planners.initial_guess.pumping_controls` (the reproduction's), with the servo command box;
* ``hopper cycle``: paper 2's one hopping cycle (flight, touchdown impact, stance; ``hopper_task``, dt = 1 ms,
  N = 487) from the passive gait's command, with the command box.

Per solve: the median (and best) wall time of ``planners.solve`` over repeats; per iteration: that
divided by the iterations, and the steady-state iteration alone (quadratize + backward pass +
line-search rollout + cost, without the initial rollout). First call: a fresh interpreter with an
empty numba cache (compile) and with the cache filled (load). Timings are wall-clock on a shared
machine: the best-of-repeats figures are the least disturbed.

Run ``python scripts/bench_planners.py [--fast] [--json PATH] [--out DIR] [--no-figures]``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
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
from planners import ILQROptions, multiphase_problem, solve, tracking_problem
from planners import core as ilqr_core
from planners._kernels import HAVE_NUMBA
from vsa_envs.models import LinearSwitchingSystem, Pendulum
from vsa_envs.primitives import PeriodicPrimitive
from vsa_envs.tasks import PeriodicTrackingTask, linear_switching_task

CROCODDYL_MS_PER_IT = 0.55  # anchor: Crocoddyl FDDP, pendulum N = 204, Euler; issue 3, 2-core dev machine
NUMPY_MS_PER_IT = 7.5  # anchor: a straightforward numpy iLQR, same problem, same machine (issue 3)
ANCHORS = (
    "anchor column: constants from issue 3, measured once on the project's 2-core development machine, not in "
    "this run: Crocoddyl C++ FDDP 0.55 ms per iteration (pendulum, N = 204, Euler; the goal: at most 1x), a "
    "straightforward numpy iLQR 7.5 ms (for the numpy-backend rows)"
)
FIGURES = """figures written to --out (default outputs/bench):
  bench_planners.png    milliseconds per iLQR iteration (solve / iterations and the steady-state
                        iteration, best of the repeats) per case, with the Crocoddyl anchor
"""



def _table1(integrator: str):
    """Paper 2's Table I problem at (1, 2, 3), 100 steps per phase."""
    task = linear_switching_task()
    return multiphase_problem(LinearSwitchingSystem(), task, integrator=integrator, steps_per_phase=100)


def pendulum_problem(integrator: str = "euler"):
    task = PeriodicTrackingTask(
        PeriodicPrimitive.sine(0.5, 2 * np.pi / 2.04), Q=np.diag([1000.0, 1000.0]), R=np.array([[0.1]]), state_dim=2,
        dt=0.01,
    )  # fmt: skip
    return tracking_problem(Pendulum(), task, integrator=integrator)


def _times(fn, repeats: int) -> np.ndarray:
    out = np.empty(repeats)
    for i in range(repeats):
        t = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t
    return out


def steady_iteration(problem, options: ILQROptions, repeats: int) -> np.ndarray:
    """Wall time of one iLQR iteration (quadratize, backward pass, rollout at alpha = 1, cost)."""
    fast = ilqr_core.with_cached_references(problem)
    u0 = np.zeros((problem.n_steps, problem.control_dim))
    if problem.u_min is not None or problem.u_max is not None:  # zero inside the box (the hopper's stiffness)
        u0 = np.clip(u0, problem.u_min, problem.u_max)
    traj = ilqr_core.rollout(fast, u0, backend=options.backend)

    def one():
        d = ilqr_core.quadratize(fast, traj)
        l, L, dV, _ = ilqr_core.backward_pass(fast, traj, d, 0.0, options.regularization, None, options.backend)
        trial, _ = ilqr_core.rollout_policy(fast, traj, l, L, 1.0, method=options.rollout, backend=options.backend)
        ilqr_core.trajectory_cost(fast, trial.x, trial.x_minus, trial.u)

    one()
    return _times(one, repeats)


def brachiation_problem():
    """Paper 2's four-swing MACCEPA brachiation (the env's model and task) and its pumping start."""
    from planners.initial_guess import pumping_controls
    from vsa_envs.envs.brachiation import BrachiationVSAEnv

    env = BrachiationVSAEnv()
    model, task = env.nominal_model, env.task
    lo, hi = np.array(model.params.u_low), np.array(model.params.u_high)
    problem = multiphase_problem(model, task, integrator="rk4", u_min=lo, u_max=hi)
    u0 = pumping_controls(problem.times()[:-1], amplitude=1.0, pretension=np.pi / 2, u_min=lo, u_max=hi)
    return problem, u0


def hopper_problem():
    """Paper 2's one hopping cycle at the paper's times and the passive gait's command."""
    from vsa_envs.models import VSAHopper
    from vsa_envs.tasks import hopper_task

    model = VSAHopper()
    p = model.params
    problem = multiphase_problem(model, hopper_task(model), integrator="rk4", u_min=np.array(p.u_low),
                                 u_max=np.array(p.u_high))  # fmt: skip
    return problem, np.tile(p.u_nominal, (problem.n_steps, 1))


def bench_solve(name: str, problem, options: ILQROptions, repeats: int, anchor: float | None, u_init=None):
    res = solve(problem, u_init, options=options)  # warm-up (and numba compile)
    ts = _times(lambda: solve(problem, u_init, options=options), repeats)
    it = max(res.iterations, 1)
    st = steady_iteration(problem, options, repeats)
    s = (
        f"{problem.integrator}, N = {problem.n_steps}, backend {res.backend}, {options.rollout} rollout, "
        f"{res.iterations} iterations, J = {res.cost:.6g}, {repeats} repeats"
    )
    return [
        record(name, "solve, median (ms)", None, 1e3 * np.median(ts), s),
        record(name, "solve, best (ms)", None, 1e3 * ts.min(), s),
        record(name, "solve / iterations, median (ms)", anchor, 1e3 * np.median(ts) / it, s),
        record(name, "solve / iterations, best (ms)", anchor, 1e3 * ts.min() / it, s),
        record(name, "steady iteration, median (ms)", anchor, 1e3 * np.median(st), s),
        record(name, "steady iteration, best (ms)", anchor, 1e3 * st.min(), s),
    ]


_FIRST_CALL = """
import time
t0 = time.perf_counter()
import numpy as np
from planners import solve, tracking_problem
from vsa_envs.models import Pendulum
from vsa_envs.primitives import PeriodicPrimitive
from vsa_envs.tasks import PeriodicTrackingTask
t1 = time.perf_counter()
def problem():
    task = PeriodicTrackingTask(PeriodicPrimitive.sine(0.5, 2 * np.pi / 2.04), Q=np.diag([1000.0, 1000.0]),
                                R=np.array([[0.1]]), state_dim=2, dt=0.01)
    return tracking_problem(Pendulum(), task, integrator="euler")
solve(problem())
t2 = time.perf_counter()
solve(problem())
t3 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2)
"""


def first_call(cache_dir: str | None) -> tuple[float, float, float]:
    """(import, first solve, second solve) in seconds in a fresh interpreter."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    out = subprocess.run([sys.executable, "-c", _FIRST_CALL], env=env, capture_output=True, text=True, check=True)
    a, b, c = (float(v) for v in out.stdout.split())
    return a, b, c


def run(fast: bool = False):
    repeats = 20 if fast else 200
    recs = []
    cases = [
        ("pendulum, Euler", pendulum_problem("euler"), ILQROptions(), CROCODDYL_MS_PER_IT),
        ("pendulum, RK4", pendulum_problem("rk4"), ILQROptions(), CROCODDYL_MS_PER_IT),
        ("table1 complete, RK4", _table1("rk4"), ILQROptions(), None),
        ("table1 complete, Euler", _table1("euler"), ILQROptions(), None),
    ]
    if not fast:
        cases += [
            ("pendulum, Euler", pendulum_problem("euler"), ILQROptions(rollout="sequential"), CROCODDYL_MS_PER_IT),
            ("pendulum, Euler", pendulum_problem("euler"), ILQROptions(backend="numpy"), NUMPY_MS_PER_IT),
            (
                "pendulum, Euler",
                pendulum_problem("euler"),
                ILQROptions(backend="numpy", rollout="sequential"),
                NUMPY_MS_PER_IT,
            ),
        ]
    cases = [c for c in cases if not (c[2].backend == "numba" and not HAVE_NUMBA)]
    robots = [  # (name, (problem, u_init), options, repeats): solves of seconds, a few repeats
        # 10 (--fast) / 100 iterations of the pumping start: per iteration is the figure (converging takes ~250)
        ("brachiation 4 swings, RK4", brachiation_problem(), ILQROptions(max_iter=10 if fast else 100),
         1 if fast else 3),  # fmt: skip
        ("hopper cycle, RK4", hopper_problem(), ILQROptions(), 3 if fast else 20),
    ]
    say_if_compiling()
    bar = progress(total=len(cases) + len(robots) + (2 if HAVE_NUMBA else 0), desc="benchmarks")
    for name, problem, options, anchor in cases:
        bar.set_postfix_str(name, refresh=False)
        recs += bench_solve(name, problem, options, repeats if options.backend != "numpy" else repeats // 4, anchor)
        bar.update(1)
    for name, (problem, u0), options, reps in robots:
        bar.set_postfix_str(name, refresh=False)
        recs += bench_solve(name, problem, options, reps, None, u_init=u0)
        bar.update(1)
    if HAVE_NUMBA:
        bar.set_postfix_str("first call, fresh interpreters", refresh=False)
        with tempfile.TemporaryDirectory() as tmp:
            imp, cold, warm = first_call(tmp)  # empty cache: compiles every kernel
            bar.update(1)
            imp2, cached, warm2 = first_call(tmp)  # the cache just written
            bar.update(1)
    bar.close()
    if HAVE_NUMBA:
        s = "fresh interpreter, pendulum Euler solve; first solve minus a second solve"
        recs += [
            record("numba first call", "compile (empty cache) (s)", None, cold - warm, s),
            record("numba first call", "load (cache filled) (s)", None, cached - warm2, s),
            record("numba first call", "import planners (s)", None, imp2, s),
        ]
    return recs


def figures(recs, out: Path) -> list[Path]:
    """``bench_planners.png``: ms per iteration per case (best of the repeats), with the anchors."""
    plt = pyplot()
    rows = [r for r in recs if r["quantity"] in ("solve / iterations, best (ms)", "steady iteration, best (ms)")]
    labels = list(dict.fromkeys(f"{r['case']} [{r['settings'].split(', ')[2]}, {r['settings'].split(', ')[3]}]"
                                for r in rows))
    fig, ax = plt.subplots(figsize=(10, 0.5 * len(labels) + 1.8))
    y = np.arange(len(labels))
    for j, (quantity, color, name) in enumerate((
        ("solve / iterations, best (ms)", "tab:blue", "whole solve / iterations"),
        ("steady iteration, best (ms)", "tab:green", "one steady-state iteration"),
    )):
        vals = [next(r["ours"] for r in rows if r["quantity"] == quantity
                     and f"{r['case']} [{r['settings'].split(', ')[2]}, {r['settings'].split(', ')[3]}]" == lab)
                for lab in labels]
        ax.barh(y + (j - 0.5) * 0.38, vals, height=0.38, color=color, label=name)
    ax.axvline(CROCODDYL_MS_PER_IT, color="tab:red", ls="--", lw=1.2,
               label=f"anchor: Crocoddyl FDDP {CROCODDYL_MS_PER_IT} ms (issue 3, pendulum Euler)")
    ax.set_yticks(y, labels, fontsize=8)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlabel("time per iLQR iteration (ms, best of the repeats, log scale)")
    ax.set_title("Hybrid iLQR: time per iteration (lower is better)")
    ax.grid(axis="x", alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    path = figure_dir(out) / "bench_planners.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


def main(argv=None) -> int:
    p = parser(__doc__.splitlines()[0], epilog=FIGURES, out_default="outputs/bench",
               fast_help="20 repeats instead of 200 and no sequential-rollout / numpy-backend cases")
    args = p.parse_args(argv)
    recs = run(fast=args.fast)
    print_table(recs, "Hybrid iLQR timings", paper_column="anchor")
    print(ANCHORS)
    print()
    write_json(recs, args.json)
    if not args.no_figures:
        figures_or_note(lambda: figures(recs, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
