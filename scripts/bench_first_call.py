"""First-call times in fresh interpreters: every env's first ``gym.make(id).reset(); step()`` and the first
``planners.solve``, with an empty numba cache (a fresh clone) and with the cache filled (a later process).

    python scripts/bench_first_call.py            # every registered env id and the planner (~5 CPU minutes, compiling)
    python scripts/bench_first_call.py --fast     # PendulumVSA-v0 and the planner only
    python scripts/bench_first_call.py --json outputs/bench_first_call.json

What is timed: each target (one env id of ``vsa_envs.ENV_IDS``, or the planner) runs in a fresh interpreter
(``python -c``) twice, one after the other: first with ``NUMBA_CACHE_DIR`` set to a new, empty folder of its
own (a fresh clone: numba compiles whatever the call needs; no target profits from another's compile),
then with that same folder, now filled by the first run (a later process). In each run the child times, on
its own CPU clock (``time.process_time``; wall-clock time alongside): the imports (``import gymnasium,
vsa_envs``; for the planner ``import planners`` and the modules of the problem), then the first call (env:
``gym.make(id)``, ``reset(seed=0)``, one ``step``; planner: ``planners.solve`` of paper 1's pendulum tracking
problem, RK4, N = 204, the problem of ``scripts/bench_planners.py``), then a second call (a second ``step``
/ ``solve``: the call without any compiling, for reference). CPU time is the figure because other work
shares these cores; numba compiles on one thread, so on an idle machine wall time is about the same.

Goals (issue 11, part 3): the first call under 10 s with an empty cache and under 1 s with the cache filled;
checked on the call alone and on import + call (what a user waits for from ``python my_script.py`` to the
call's return, less the interpreter's own start). The "told" column says whether the run said on stderr
that it was compiling (issue 11: "say in the output when compiling is what the user is waiting for"; the
planners log ``planners: compiling the numba kernels ...``, see :mod:`planners._kernels`): ``yes`` when a
line of its stderr mentions compiling; it should be ``yes`` in a cold run that compiles and ``no`` in a warm
one. The import is most of a warm run: the goals on import + call show it. Python's bytecode cache
(``__pycache__/*.pyc``) is left as it is: a fresh clone also compiles those, a few tenths of a second.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from baselines.reporting import figure_dir, figures_or_note, parser, progress, pyplot, write_json

ROOT = Path(__file__).resolve().parents[1]
COLD_GOAL_S = 10.0  # issue 11: a fresh clone's first call
WARM_GOAL_S = 1.0  # issue 11: later processes
PLANNER = "planners.solve"
FIGURES = """figures written to --out (default outputs/bench):
  bench_first_call.png  import + first call per target (CPU seconds, log scale), empty and filled numba
                        cache, with the 10 s and 1 s goals
"""

_CLOCKS = """
import json, sys, time
def now():
    return time.process_time(), time.perf_counter()
marks = [now()]
"""

_ENV_CHILD = _CLOCKS + """
import gymnasium as gym
import vsa_envs  # noqa: F401 (registers the envs)
marks.append(now())
env = gym.make(sys.argv[1])
env.reset(seed=0)
env.step(env.action_space.sample())
marks.append(now())
env.step(env.action_space.sample())
marks.append(now())
print(json.dumps(marks))
"""

_PLANNER_CHILD = _CLOCKS + """
import numpy as np
from planners import solve, tracking_problem
from vsa_envs.models import Pendulum
from vsa_envs.primitives import PeriodicPrimitive
from vsa_envs.tasks import PeriodicTrackingTask
marks.append(now())
def problem():
    task = PeriodicTrackingTask(PeriodicPrimitive.sine(0.5, 2 * np.pi / 2.04), Q=np.diag([1000.0, 1000.0]),
                                R=np.array([[0.1]]), state_dim=2, dt=0.01)
    return tracking_problem(Pendulum(), task, integrator="rk4")
solve(problem())
marks.append(now())
solve(problem())
marks.append(now())
print(json.dumps(marks))
"""


def child(target: str, cache_dir: str, timeout: float = 600.0) -> dict:
    """One fresh interpreter for ``target`` with ``NUMBA_CACHE_DIR=cache_dir``: ``{"import", "call", "again"}``
    as ``(cpu_s, wall_s)`` pairs, the child's stderr and, if it failed, ``"error"``."""
    code, args = (_PLANNER_CHILD, []) if target == PLANNER else (_ENV_CHILD, [target])
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    try:
        out = subprocess.run([sys.executable, "-c", code, *args], cwd=ROOT, env=env, capture_output=True, text=True,
                             timeout=timeout)  # fmt: skip
    except subprocess.TimeoutExpired:
        return {"error": f"no answer within {timeout:.0f} s", "stderr": ""}
    if out.returncode != 0:
        tail = out.stderr.strip().splitlines()[-1:] or [f"exit status {out.returncode}"]
        return {"error": tail[0], "stderr": out.stderr}
    marks = json.loads(out.stdout.strip().splitlines()[-1])
    diff = [(b[0] - a[0], b[1] - a[1]) for a, b in zip(marks, marks[1:], strict=False)]
    return {"import": diff[0], "call": diff[1], "again": diff[2], "stderr": out.stderr}


def measure(target: str) -> dict:
    """The cold run (a new empty numba cache) and the warm run (the same cache, filled) of ``target``."""
    with tempfile.TemporaryDirectory(prefix="numba-cache-") as tmp:
        cold = child(target, tmp)
        warm = child(target, tmp)
    def told(run: dict) -> bool:
        return any("compiling" in line.lower() for line in run.get("stderr", "").splitlines())

    row = {"target": target, "told": told(cold), "told_warm": told(warm)}
    for name, run in (("cold", cold), ("warm", warm)):
        if "error" in run:
            row[name] = {"error": run["error"]}
            continue
        row[name] = {k: {"cpu_s": run[k][0], "wall_s": run[k][1]} for k in ("import", "call", "again")}
        call, total = run["call"][0], run["import"][0] + run["call"][0]
        goal = COLD_GOAL_S if name == "cold" else WARM_GOAL_S
        row[name].update(goal_s=goal, call_met=call < goal, total_met=total < goal)
    row["compile_message"] = [line for line in cold.get("stderr", "").splitlines() if "compiling" in line.lower()]
    return row


def _verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def print_table(rows: list[dict]) -> None:
    print("\nFirst call in a fresh interpreter: CPU seconds (wall-clock in parentheses); cold = empty numba cache "
          "(a fresh clone), warm = the cache the cold run filled (a later process)\n")
    w = max(len("target"), *(len(r["target"]) for r in rows))
    head = (f"{'target':{w}s} {'cache':5s} {'import':>15s} {'first call':>15s} {'2nd call':>8s} {'told':>5s}  "
            "goal: call / import + call")  # fmt: skip
    print(head)
    print("-" * len(head))
    for r in rows:
        for name in ("cold", "warm"):
            run = r[name]
            told = "yes" if r["told" if name == "cold" else "told_warm"] else "no"
            if "error" in run:
                print(f"{r['target']:{w}s} {name:5s} failed: {run['error']}")
                continue
            imp, call, again = run["import"], run["call"], run["again"]
            print(f"{r['target']:{w}s} {name:5s} {imp['cpu_s']:6.2f} ({imp['wall_s']:6.2f}) "
                  f"{call['cpu_s']:6.2f} ({call['wall_s']:6.2f}) {again['cpu_s']:8.3f} {told:>5s}  "
                  f"< {run['goal_s']:g} s: {_verdict(run['call_met'])} / {_verdict(run['total_met'])}")  # fmt: skip
    print()
    messages = sorted({m for r in rows for m in r["compile_message"]})
    if messages:
        print("what the cold runs said on stderr about compiling:")
        for m in messages:
            print(f"  {m}")
        print()
    silent = [r["target"] for r in rows if not r["told"] and "error" not in r["cold"]
              and r["cold"]["call"]["cpu_s"] >= WARM_GOAL_S]  # fmt: skip
    if silent:
        print(f"cold first calls of {WARM_GOAL_S:g} s or more with nothing said about compiling: {', '.join(silent)}\n")
    false = [r["target"] for r in rows if r["told_warm"]]
    if false:
        print(f"warm runs that still said they were compiling (a stale or unwritable cache?): {', '.join(false)}\n")


def goals(rows: list[dict]) -> list[dict]:
    """One goal record per target and cache state (issue 11, part 3), judged on import + first call."""
    out = []
    for r in rows:
        for name in ("cold", "warm"):
            run = r[name]
            what = f"{r['target']}: first call, {'empty' if name == 'cold' else 'filled'} numba cache"
            if "error" in run:
                out.append({"goal": what, "met": False, "detail": f"failed: {run['error']}"})
                continue
            out.append({"goal": what, "target_s": run["goal_s"], "call_cpu_s": run["call"]["cpu_s"],
                        "import_plus_call_cpu_s": run["import"]["cpu_s"] + run["call"]["cpu_s"],
                        "met_call": run["call_met"], "met": run["total_met"]})  # fmt: skip
    return out


def figures(rows: list[dict], out: Path) -> list[Path]:
    """``bench_first_call.png``: import + first call per target, empty and filled cache, with the goals."""
    plt = pyplot()
    import numpy as np

    labels = [r["target"].removeprefix("vsa_envs/") for r in rows]
    fig, ax = plt.subplots(figsize=(9, 0.55 * len(rows) + 1.8))
    y = np.arange(len(rows))
    for j, (name, color) in enumerate((("cold", "tab:red"), ("warm", "tab:green"))):
        vals = [np.nan if "error" in r[name] else r[name]["import"]["cpu_s"] + r[name]["call"]["cpu_s"] for r in rows]
        ax.barh(y + (j - 0.5) * 0.38, vals, height=0.38, color=color,
                label=f"{'empty' if name == 'cold' else 'filled'} numba cache")  # fmt: skip
    ax.axvline(COLD_GOAL_S, color="tab:red", ls="--", lw=1.2, label=f"goal, empty cache: {COLD_GOAL_S:g} s")
    ax.axvline(WARM_GOAL_S, color="tab:green", ls="--", lw=1.2, label=f"goal, filled cache: {WARM_GOAL_S:g} s")
    ax.set_yticks(y, labels, fontsize=8)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlabel("import + first call (CPU seconds, log scale)")
    ax.set_title("First call in a fresh interpreter (lower is better)")
    ax.grid(axis="x", alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    path = figure_dir(out) / "bench_first_call.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


def run(fast: bool = False, targets: list[str] | None = None) -> list[dict]:
    """A :func:`measure` row per target: the env ids (``--fast``: ``PendulumVSA-v0``) and the planner."""
    if targets is None:
        import vsa_envs

        targets = (["vsa_envs/PendulumVSA-v0"] if fast else list(vsa_envs.ENV_IDS)) + [PLANNER]
    bar = progress(total=len(targets), desc="first calls (2 fresh interpreters each)")
    rows = []
    for target in targets:
        bar.set_postfix_str(target, refresh=False)
        rows.append(measure(target))
        bar.update(1)
    bar.close()
    return rows


def main(argv: list[str] | None = None) -> int:
    p = parser(__doc__.split("\n\n")[0], epilog=FIGURES, out_default="outputs/bench",
               fast_help="PendulumVSA-v0 and the planner only (about 4 fresh interpreters)")  # fmt: skip
    p.add_argument("--targets", nargs="+", default=None, metavar="ID",
                   help=f"env ids and/or {PLANNER!r} to measure instead (default: every env id and the planner)")
    args = p.parse_args(argv)
    rows = run(fast=args.fast, targets=args.targets)
    print_table(rows)
    gs = goals(rows)
    print(f"goals (issue 11, part 3), on import + first call (CPU time): < {COLD_GOAL_S:g} s with an empty numba "
          f"cache, < {WARM_GOAL_S:g} s with it filled")  # fmt: skip
    for g in gs:
        value = g.get("detail") or f"{g['import_plus_call_cpu_s']:.2f} s (the call alone {g['call_cpu_s']:.2f} s)"
        print(f"  {g['goal']}: {value}: {_verdict(g['met'])}")
    print()
    write_json({"rows": rows, "goals": gs}, args.json)
    if not args.no_figures:
        figures_or_note(lambda: figures(rows, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
