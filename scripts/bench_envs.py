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
for vector envs. Goals (from the project's issues): a single ``PendulumVSA-v0`` step at most 1.5x a
``Pendulum-v1`` step and a vector env at 1024 envs at least 1M env-steps/s (issue 2, the package's
foundation); issue 11 tightens these to 1.0x and 3M env-steps/s for the pendulums.

A second table splits the single env's step into its parts: the task's running cost
(``task.running_cost.terms``), the physics (``simulator.step``, RK4 with ``substeps`` sub-steps), and the
rest (the env's own code: action checks, observation, info). When the parts, timed alone, add up to
more than the whole step (timing noise), the rest is shown as 0 with a note, never as a negative time.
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
SINGLE_GOAL_RATIO = 1.5  # issue 2: at most this many Pendulum-v1 steps per PendulumVSA-v0 step
VECTOR_GOAL = 1e6  # issue 2: env-steps/s at 1024 envs
GOAL_SOURCE = (
    "goals: issue 2 (the package's foundation): a PendulumVSA-v0 step <= 1.5x a Pendulum-v1 step, >= 1M "
    "env-steps/s at 1024 envs; issue 11 (speed) tightens them to <= 1.0x and >= 3M for the pendulums"
)
FIGURES = """figures written to --out (default outputs/bench):
  bench_envs.png    left: microseconds per single-env step, with the 1.5x Pendulum-v1 goal;
                    right: env-steps/s of the vector envs at 64 and 1024 envs, with the 1M goal
"""


#: the clock of every timing: this process's CPU time (time other processes take on the cores is not
#: counted) or wall-clock time; set by ``--clock``
CLOCK = time.process_time


#: each robot's peer among Gymnasium's envs, the step-time goal as a multiple of the peer's, and its issue
PEERS = {
    "vsa_envs/Brachiation-v0": ("Acrobot-v1", 1.0, "issue 9"),
    "vsa_envs/HopperVSA-v0": ("Hopper-v5", 0.5, "issue 10; MuJoCo, the bench extra"),
}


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
            "us_per_call": seconds / steps * 1e6, "env_steps_per_s": steps / seconds}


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
    """Microseconds per single-env step: the whole step, its running cost and its physics, timed in
    turn in each repeat (so that other load on the machine hits all three alike), best of ``repeat``."""
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    x, u = env.state, env.action_to_control(np.full(env.action_space.shape, 0.3))
    a = np.full(env.action_space.shape, 0.3, dtype=np.float32)
    cost, sim, dt, mode = env.task.phases[0].running_cost, env.simulator, env.dt, env.mode

    def run_step() -> None:
        env.reset()
        for _ in range(steps):
            if any(env.step(a)[2:4]):
                env.reset()

    def run_cost() -> None:
        for k in range(steps):
            cost.terms(x, u, k * dt)

    def run_sim() -> None:
        for k in range(steps):
            sim.step(x, mode, u, k * dt)

    best = {"step_us": np.inf, "cost_us": np.inf, "physics_us": np.inf}
    for _ in range(repeat):
        for key, fn in (("step_us", run_step), ("cost_us", run_cost), ("physics_us", run_sim)):
            best[key] = min(best[key], _best_time(fn, 1) / steps * 1e6)
    rest = best["step_us"] - best["cost_us"] - best["physics_us"]
    # the parts are timed alone: their sum can exceed the whole step by timing noise; no negative time
    return {"env": env_id, **best, "env_code_us": max(rest, 0.0), "env_code_clamped": rest < 0}


def figures(records: list[dict], out: Path) -> list[Path]:
    """``bench_envs.png``: single-env step times and vector-env throughput, with the goals."""
    plt = pyplot()
    single = [r for r in records if r["mode"] == "single"]
    vector = [r for r in records if r["mode"] == "vector"]
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(12, 3.6))
    names = [r["env"].removeprefix("vsa_envs/") for r in single]
    a0.barh(names, [r["us_per_call"] for r in single], color=["0.6"] + ["tab:blue"] * (len(single) - 1))
    a0.axvline(SINGLE_GOAL_RATIO * single[0]["us_per_call"], color="tab:red", ls="--", lw=1.2,
               label=f"goal: {SINGLE_GOAL_RATIO}x {SINGLE_BASELINE} (issue 2)")
    a0.set_xlabel("time per step() (microseconds, unwrapped env)")
    a0.set_title("Single env: time per step (lower is better)")
    a0.invert_yaxis()
    a0.legend(fontsize=8, loc="upper left", bbox_to_anchor=(0, -0.22), frameon=False)
    labels = [f"{r['env'].removeprefix('vsa_envs/')}, {r['num_envs']} envs" for r in vector]
    colors = ["0.6" if r["env"] == VECTOR_BASELINE else "tab:green" for r in vector]
    a1.barh(labels, [r["env_steps_per_s"] for r in vector], color=colors)
    a1.axvline(VECTOR_GOAL, color="tab:red", ls="--", lw=1.2, label="goal at 1024 envs: 1M env-steps/s (issue 2)")
    a1.set_xscale("log")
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
    jobs += [(breakdown, (env_id, steps_per_episode, 2 * repeat)) for env_id in OUR_IDS]
    results = [fn(*a) for fn, a in progress(jobs, desc="benchmarks")]
    records = [r for r in results if "mode" in r]
    parts = {r["env"]: r for r in results if "mode" not in r}

    base_single = records[0]["us_per_call"]
    base_vector = {r["num_envs"]: r["env_steps_per_s"] for r in records if r["env"] == VECTOR_BASELINE}
    for r in records:
        if r["mode"] == "single":
            r["baseline"], r["ratio"] = SINGLE_BASELINE, r["us_per_call"] / base_single
            r["ratio_meaning"] = "step time / Pendulum-v1 step time"
            if r["env"] == "vsa_envs/PendulumVSA-v0":
                r["goal"], r["goal_met"] = f"ratio <= {SINGLE_GOAL_RATIO} (issue 2)", r["ratio"] <= SINGLE_GOAL_RATIO
            peer = PEERS.get(r["env"])
            if peer is not None and any(q["env"] == peer[0] for q in records):
                t_peer = next(q["us_per_call"] for q in records if q["env"] == peer[0])
                r["goal"] = f"<= {peer[1]:g}x {peer[0]} ({r['us_per_call'] / t_peer:.2f}x) ({peer[2]})"
                r["goal_met"] = r["us_per_call"] <= peer[1] * t_peer
            elif peer is not None:
                r["goal"], r["goal_met"] = f"vs {peer[0]}: not measured (pip install -e \".[bench]\")", False
        else:
            r["baseline"], r["ratio"] = VECTOR_BASELINE, r["env_steps_per_s"] / base_vector[r["num_envs"]]
            r["ratio_meaning"] = "env-steps/s / CartPole-v1 vector env-steps/s"
            if r["env"] in OUR_IDS and r["num_envs"] == 1024:
                r["goal"], r["goal_met"] = ">= 1e6 env-steps/s (issues 2, 9, 10)", r["env_steps_per_s"] >= VECTOR_GOAL
        if r["env"] in parts and r["mode"] == "single":
            r["breakdown_us"] = {k: v for k, v in parts[r["env"]].items() if k != "env"}

    print(f"step() of unwrapped envs, best of {repeat}, {args.clock} time; numpy {np.__version__}, "
          f"gymnasium {gym.__version__}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    print(f"anchors: {SINGLE_BASELINE} (single) and {VECTOR_BASELINE}'s native vector env, measured in this run "
          "on this machine")
    print(GOAL_SOURCE)
    head = f"{'env':28s} {'mode':6s} {'envs':>5s} {'us/call':>9s} {'env-steps/s':>12s} {'ratio':>7s}  vs / goal"
    print(head)
    print("-" * len(head))
    for r in records:
        note = "anchor (baseline)" if r["env"] in (SINGLE_BASELINE, VECTOR_BASELINE) else r["ratio_meaning"]
        if "goal" in r:
            note += f"; goal {r['goal']}: {'met' if r['goal_met'] else 'NOT met'}"
        print(f"{r['env']:28s} {r['mode']:6s} {r['num_envs']:5d} {r['us_per_call']:9.2f} {r['env_steps_per_s']:12,.0f} "
              f"{r['ratio']:7.2f}  {note}")
    print("\nsingle-env step, where the time goes (us per step, measured in turn, one episode per run):")
    print(f"{'env':28s} {'step':>8s} {'cost':>8s} {'physics':>8s} {'env code':>9s}")
    clamped = False
    for q in parts.values():
        star = "*" if q["env_code_clamped"] else " "
        clamped |= q["env_code_clamped"]
        print(f"{q['env']:28s} {q['step_us']:8.2f} {q['cost_us']:8.2f} {q['physics_us']:8.2f} "
              f"{q['env_code_us']:8.2f}{star}")
    if clamped:
        print("* cost + physics, timed alone, came out above the whole step (timing noise): env code shown as 0")
    write_json(records, args.json)
    if not args.no_figures:
        figures_or_note(lambda: figures(records, args.out))
    return records


if __name__ == "__main__":
    main()
