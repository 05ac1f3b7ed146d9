"""Steps per second of this package's envs, single and vectorised, against Gymnasium's own, in one run.

    python scripts/bench_envs.py            # full run (about 30 s on 2 cores)
    python scripts/bench_envs.py --fast     # a few seconds
    python scripts/bench_envs.py --json outputs/bench_envs.json

What is timed: ``step`` of *unwrapped* envs (no ``OrderEnforcing`` / ``PassiveEnvChecker`` wrappers,
which add a few microseconds per step to any env), with actions drawn beforehand; a single env is reset
when its episode ends, inside the timed loop; vector envs autoreset themselves. The clock is this
process's CPU time (``--clock wall`` for wall-clock time), so that other processes sharing the cores
count less; each figure is the best of ``--repeat`` runs. Baselines (the anchors of the ratios),
measured in the same run on the same machine: Gymnasium's ``Pendulum-v1`` for single envs (with
``Acrobot-v1``, the brachiators' peer, and MuJoCo's ``Hopper-v5``, the hopper's, where ``mujoco`` is
installed: ``pip install -e ".[bench]"``),
``CartPole-v1``'s native vector env (``gym.make_vec(..., vectorization_mode="vector_entry_point")``)
for vector envs. Goals (issue 18, item 4), each printed with met / not met: single steps at most 0.5x
``Pendulum-v1`` (``PendulumTrack-v0``, ``PendulumVSA-v0``), 0.5x ``Acrobot-v1`` (``Brachiation-v0``,
``BrachiationVSA-v0``) and 0.15x ``Hopper-v5`` (``HopperVSA-v0``); native vector envs at 1024 envs at least 5M
env-steps/s for the pendulums and 1M for the others.

Our envs step with the compiled step (:mod:`vsa_envs.sim.compiled`; numba is a dependency). A second table splits
the single step: the compiled call alone (action map, running cost, physics, limits and the step's accounting:
``fns.step_batch`` through :meth:`~vsa_envs.envs.rows.RowPhysics.step`) and the rest (the env's Python: action
checks, the observation, the task's bookkeeping, ``info``).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import vsa_envs  # (registers the envs)
from baselines.reporting import figure_dir, figures_or_note, parser, progress, pyplot, write_json

OUR_IDS = vsa_envs.ENV_IDS
SINGLE_BASELINE = "Pendulum-v1"
VECTOR_BASELINE = "CartPole-v1"
GOAL_SOURCE = (
    "goals (issue 18): single step <= 0.5x Pendulum-v1 (pendulums), <= 0.5x Acrobot-v1 (Brachiation-v0, "
    "BrachiationVSA-v0), <= 0.15x Hopper-v5 (HopperVSA-v0); vector envs at 1024 envs >= 5M env-steps/s (pendulums), "
    ">= 1M (the others)"
)
FIGURES = """figures written to --out (default outputs/bench):
  bench_envs.png    left: microseconds per single-env step (compiled), with each env's goal (a red tick; a goal
                    whose peer was not measured is named at its bar);
                    right: env-steps/s of the vector envs at 64 and 1024 envs, with the goals (the axis spans them)
"""


#: the clock of every timing: this process's CPU time (time other processes take on the cores is not
#: counted) or wall-clock time; set by ``--clock``
CLOCK = time.process_time


#: each env's peer among Gymnasium's envs and its step-time goal as a multiple of the peer's (issue 18)
PEERS = {
    "vsa_envs/PendulumTrack-v0": ("Pendulum-v1", 0.5),
    "vsa_envs/PendulumVSA-v0": ("Pendulum-v1", 0.5),
    "vsa_envs/Brachiation-v0": ("Acrobot-v1", 0.5),
    "vsa_envs/BrachiationVSA-v0": ("Acrobot-v1", 0.5),
    "vsa_envs/HopperVSA-v0": ("Hopper-v5", 0.15),
}
#: env-steps/s goals of the native vector envs at 1024 envs (issue 18): 5M for the pendulums, 1M for the others
VECTOR_GOALS = {env_id: (5e6 if "Pendulum" in env_id else 1e6) for env_id in OUR_IDS}


def _have_mujoco() -> bool:
    import importlib.util

    return importlib.util.find_spec("mujoco") is not None


def _best_time(fn, repeat: int) -> float:
    fn()  # warm-up
    best = float("inf")
    for _ in range(repeat):
        t0 = CLOCK()
        fn()
        best = min(best, CLOCK() - t0)
    return best


def bench_single(env_id: str, steps: int, repeat: int) -> dict:
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    if isinstance(env.action_space, gym.spaces.Discrete):  # Acrobot-v1
        actions = [int(a) for a in rng.integers(0, env.action_space.n, size=steps)]
    else:
        actions = rng.uniform(-1, 1, size=(steps, *env.action_space.shape)).astype(np.float32)

    limit = getattr(env, "max_episode_steps", None) or gym.spec(env_id).max_episode_steps or 10**9  # no TimeLimit

    def run() -> None:
        k = 0
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            k += 1
            if terminated or truncated or k >= limit:
                env.reset()
                k = 0

    seconds = _best_time(run, repeat)
    env.close()
    return {"env": env_id, "mode": "single", "num_envs": 1, "calls": steps,
            "us_per_call": seconds / steps * 1e6, "env_steps_per_s": steps / seconds,
            "compiled": bool(getattr(env, "compiled", False))}


def bench_vector(env_id: str, num_envs: int, calls: int, repeat: int) -> dict:
    envs = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    space = envs.single_action_space
    if isinstance(space, gym.spaces.Discrete):
        actions = rng.integers(0, space.n, size=(calls, num_envs))
    else:
        actions = rng.uniform(-1, 1, size=(calls, num_envs, *space.shape)).astype(np.float32)

    def run() -> None:
        for a in actions:
            envs.step(a)

    seconds = _best_time(run, repeat)
    envs.close()
    return {"env": env_id, "mode": "vector", "num_envs": num_envs, "calls": calls,
            "us_per_call": seconds / calls * 1e6, "env_steps_per_s": calls * num_envs / seconds}


def breakdown(env_id: str, steps: int, repeat: int) -> dict:
    """Microseconds per single-env step: the step, and the physics inside it alone (the compiled call with its
    array handling, from the start state), timed in turn in each repeat (so that other load on the machine hits
    both alike), best of ``repeat``."""
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    a = np.full(env.action_space.shape, 0.3, dtype=np.float32)
    phys, rows = env.physics, env.rows
    if not phys.compiled:
        return {"env": env_id, "compiled": False}
    A = a.astype(np.float64)[None]
    x_ref = env.cost_reference
    k0 = rows.step.copy()

    def run_step() -> None:
        env.reset()
        for _ in range(steps):
            if any(env.step(a)[2:4]):
                env.reset()

    def run_call() -> None:  # the physics of one row (the compiled call and its array handling), same start
        for _ in range(steps):
            phys.step(rows, A, rows.disturbance, x_ref)
            rows.step[:] = k0  # (the step advances the clock: back to the start)

    best = {"step_us": np.inf, "call_us": np.inf}
    for _ in range(repeat):
        for key, fn in (("step_us", run_step), ("call_us", run_call)):
            best[key] = min(best[key], _best_time(fn, 1) / steps * 1e6)
    return {"env": env_id, "compiled": True, **best, "python_us": max(best["step_us"] - best["call_us"], 0.0)}


def figures(records: list[dict], out: Path) -> list[Path]:
    """``bench_envs.png``: single-env step times and vector-env throughput, with the goals."""
    plt = pyplot()
    single = [r for r in records if r["mode"] == "single"]
    vector = [r for r in records if r["mode"] == "vector"]
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(12, 3.6))
    names = [r["env"].removeprefix("vsa_envs/") for r in single]
    a0.barh(names, [r["us_per_call"] for r in single],
            color=["tab:blue" if r["env"] in OUR_IDS else "0.6" for r in single])
    labelled = False
    for i, r in enumerate(single):  # each env's goal, a red tick over its bar (above the bars, never hidden)
        if r.get("goal_us") is not None:
            a0.plot([r["goal_us"]] * 2, [i - 0.45, i + 0.45], color="tab:red", lw=2.5, zorder=5, solid_capstyle="butt",
                    label=None if labelled else "goal (issue 18)")
            labelled = True
        elif r["env"] in PEERS:  # the goal's peer was not measured: say so at the bar rather than draw nothing
            peer, factor = PEERS[r["env"]]
            a0.annotate(f" goal {factor:g}x {peer} (not measured)", (r["us_per_call"], i), va="center",
                        fontsize=7, color="tab:red", zorder=5)
    top = max([r["us_per_call"] for r in single] + [r.get("goal_us") or 0.0 for r in single])
    a0.set_xlim(0, 1.7 * top)  # room for the notes
    a0.set_xlabel("time per step() (microseconds, unwrapped env)")
    a0.set_title("Single env: time per step (lower is better)")
    a0.invert_yaxis()
    a0.legend(fontsize=8, loc="upper left", bbox_to_anchor=(0, -0.22), frameon=False)
    labels = [f"{r['env'].removeprefix('vsa_envs/')}, {r['num_envs']} envs" for r in vector]
    colors = ["0.6" if r["env"] == VECTOR_BASELINE else "tab:green" for r in vector]
    a1.barh(labels, [r["env_steps_per_s"] for r in vector], color=colors)
    goals = sorted(set(VECTOR_GOALS.values()))
    for g, ls in zip(goals, ("--", ":", "-."), strict=False):
        who = "pendulums" if g == VECTOR_GOALS["vsa_envs/PendulumVSA-v0"] else "the others"
        a1.axvline(g, color="tab:red", ls=ls, lw=1.4, zorder=5,
                   label=f"goal at 1024 envs: {g / 1e6:g}M env-steps/s ({who})")
    a1.set_xscale("log")
    rates = [r["env_steps_per_s"] for r in vector]
    a1.set_xlim(0.7 * min(rates + goals), 1.6 * max(rates + goals))  # every goal line inside the axis
    a1.set_xlabel("env-steps per second (log scale)")
    a1.set_title("Native vector envs: throughput (higher is better)")
    a1.invert_yaxis()
    a1.legend(fontsize=8, loc="upper left", bbox_to_anchor=(0, -0.22), frameon=False)
    for a in (a0, a1):
        a.grid(axis="x", alpha=0.3, which="both")
        a.tick_params(axis="y", labelsize=8)
    fig.tight_layout()
    path = figure_dir(out) / "bench_envs.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


def main(argv: list[str] | None = None) -> list[dict]:
    p = parser(__doc__.split("\n\n")[0], epilog=FIGURES, out_default="outputs/bench",
               fast_help="a short run, a few seconds (fewer steps and repeats; alias --quick)")
    p.add_argument("--quick", dest="fast", action="store_true", help="same as --fast")
    p.add_argument("--repeat", type=int, default=None, help="runs per figure, the best is kept (default 15, 3 --fast)")
    p.add_argument("--clock", choices=("process", "wall"), default="process",
                   help="time this process's CPU time (robust to other load) or wall-clock time")
    args = p.parse_args(argv)
    global CLOCK
    CLOCK = time.process_time if args.clock == "process" else time.perf_counter
    # many short runs, the best kept: robust to other processes sharing the cores
    single_steps, calls = (1000, {64: 100, 1024: 20}) if args.fast else (2000, {64: 200, 1024: 30})
    repeat = args.repeat or (3 if args.fast else 15)

    anchors = [SINGLE_BASELINE, "Acrobot-v1"] + (["Hopper-v5"] if _have_mujoco() else [])
    jobs = [(bench_single, (env_id, single_steps, repeat)) for env_id in (*anchors, *OUR_IDS)]
    for n, c in calls.items():
        jobs += [(bench_vector, (env_id, n, c, repeat)) for env_id in (VECTOR_BASELINE, *OUR_IDS)]
    steps_per_episode = min(gym.make(env_id).unwrapped.max_episode_steps for env_id in OUR_IDS)
    jobs += [(breakdown, (env_id, steps_per_episode, repeat)) for env_id in OUR_IDS]
    results = [fn(*a) for fn, a in progress(jobs, desc="benchmarks")]
    records = [r for r in results if "mode" in r]
    parts = {r["env"]: r for r in results if "mode" not in r and r["compiled"]}

    base_single = records[0]["us_per_call"]
    base_vector = {r["num_envs"]: r["env_steps_per_s"] for r in records if r["env"] == VECTOR_BASELINE}
    single_us = {r["env"]: r["us_per_call"] for r in records if r["mode"] == "single"}
    for r in records:
        if r["mode"] == "single":
            r["baseline"], r["ratio"] = SINGLE_BASELINE, r["us_per_call"] / base_single
            r["ratio_meaning"] = "step time / Pendulum-v1 step time"
            peer = PEERS.get(r["env"])
            if peer is not None and peer[0] in single_us:
                t_peer = single_us[peer[0]]
                r["goal_us"] = peer[1] * t_peer
                r["goal"] = f"<= {peer[1]:g}x {peer[0]} (is {r['us_per_call'] / t_peer:.2f}x)"
                r["goal_met"] = r["us_per_call"] <= peer[1] * t_peer
            elif peer is not None:
                r["goal"], r["goal_met"] = f"vs {peer[0]}: not measured (pip install -e \".[bench]\")", False
        else:
            r["baseline"], r["ratio"] = VECTOR_BASELINE, r["env_steps_per_s"] / base_vector[r["num_envs"]]
            r["ratio_meaning"] = "env-steps/s / CartPole-v1 vector env-steps/s"
            if r["env"] in OUR_IDS and r["num_envs"] == 1024:
                g = VECTOR_GOALS[r["env"]]
                r["goal"], r["goal_met"] = f">= {g:.0e} env-steps/s", r["env_steps_per_s"] >= g
        if r["env"] in parts and r["mode"] == "single":
            r["breakdown_us"] = {k: v for k, v in parts[r["env"]].items() if k not in ("env", "compiled")}

    print(f"step() of unwrapped envs, best of {repeat}, {args.clock} time; numpy {np.__version__}, "
          f"gymnasium {gym.__version__}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    print(f"anchors: {SINGLE_BASELINE} (single) and {VECTOR_BASELINE}'s native vector env, measured in this run "
          "on this machine")
    print(GOAL_SOURCE)
    head = f"{'env':30s} {'mode':6s} {'envs':>5s} {'us/call':>9s} {'env-steps/s':>12s} {'ratio':>7s}  goal"
    print(head)
    print("-" * len(head))
    for r in records:
        note = "anchor" if r["env"] in (SINGLE_BASELINE, VECTOR_BASELINE) else ""
        if r["env"] in ("Acrobot-v1", "Hopper-v5"):
            note = "peer"
        if "goal" in r:
            note = f"{r['goal']}: {'met' if r['goal_met'] else 'NOT met'}"
        print(f"{r['env']:30s} {r['mode']:6s} {r['num_envs']:5d} {r['us_per_call']:9.2f} "
              f"{r['env_steps_per_s']:12,.0f} {r['ratio']:7.2f}  {note}")
    print("(ratio: step time / Pendulum-v1's for single envs, env-steps/s / CartPole-v1's for vector envs)")
    if parts:
        print("\nsingle-env compiled step, where the time goes (us per step, measured in turn, one episode per run):")
        print(f"{'env':30s} {'step':>8s} {'compiled call':>14s} {'python':>8s}")
        for q in parts.values():
            print(f"{q['env']:30s} {q['step_us']:8.2f} {q['call_us']:14.2f} {q['python_us']:8.2f}")
    missing = [e for e in OUR_IDS if e not in parts]
    if missing:
        print(f"no compiled step (numba missing, VSA_ENVS_NO_NUMBA set, or no kernels): {', '.join(missing)}")
    write_json(records, args.json)
    if not args.no_figures:
        figures_or_note(lambda: figures(records, args.out))
    return records


if __name__ == "__main__":
    main()
