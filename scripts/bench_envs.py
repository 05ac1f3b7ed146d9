"""Steps per second of this package's envs, single and vectorised, against Gymnasium's own, in one run.

    python scripts/bench_envs.py            # full run (about 30 s on 2 cores)
    python scripts/bench_envs.py --quick    # a few seconds
    python scripts/bench_envs.py --json outputs/bench_envs.json

What is timed: ``step`` of *unwrapped* envs (no ``OrderEnforcing`` / ``PassiveEnvChecker`` wrappers,
which add a few microseconds per step to any env), with actions drawn beforehand; a single env is reset
when its episode ends, inside the timed loop; vector envs autoreset themselves. The clock is this
process's CPU time (``--clock wall`` for wall-clock time), so that other processes sharing the cores
count less; each figure is the best of ``--repeat`` runs. Baselines, measured in the same run:
Gymnasium's ``Pendulum-v1`` for single envs, ``CartPole-v1``'s native vector env
(``gym.make_vec(..., vectorization_mode="vector_entry_point")``) for vector envs. Goals: a single
``PendulumVSA-v0`` step at most 1.5x a ``Pendulum-v1`` step; a vector env at 1024 envs at least 1M
env-steps/s.

A second table splits the single env's step into its parts: the task's running cost
(``task.running_cost.terms``), the physics (``simulator.step``, RK4 with ``substeps`` sub-steps), and the
rest (the env's own code: action checks, observation, info).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import vsa_envs  # noqa: E402  (registers the envs)

OUR_IDS = vsa_envs.ENV_IDS
SINGLE_BASELINE = "Pendulum-v1"
VECTOR_BASELINE = "CartPole-v1"
SINGLE_GOAL_RATIO = 1.5  # at most this many Pendulum-v1 steps per PendulumVSA-v0 step
VECTOR_GOAL = 1e6  # env-steps/s at 1024 envs


#: the clock of every timing: this process's CPU time (time other processes take on the cores is not
#: counted) or wall-clock time; set by ``--clock``
CLOCK = time.process_time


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
    actions = np.random.default_rng(0).uniform(-1, 1, size=(steps, *env.action_space.shape)).astype(np.float32)

    def run() -> None:
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()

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
    cost, sim, dt = env.task.running_cost, env.simulator, env.dt

    def run_step() -> None:
        env.reset()
        for _ in range(steps):
            env.step(a)

    def run_cost() -> None:
        for k in range(steps):
            cost.terms(x, u, k * dt)

    def run_sim() -> None:
        for k in range(steps):
            sim.step(x, 0, u, k * dt)

    best = {"step_us": np.inf, "cost_us": np.inf, "physics_us": np.inf}
    for _ in range(repeat):
        for key, fn in (("step_us", run_step), ("cost_us", run_cost), ("physics_us", run_sim)):
            best[key] = min(best[key], _best_time(fn, 1) / steps * 1e6)
    return {"env": env_id, **best, "env_code_us": best["step_us"] - best["cost_us"] - best["physics_us"]}


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="a short run (fewer steps and repeats)")
    parser.add_argument("--json", type=Path, help="write the records to this file")
    parser.add_argument("--repeat", type=int, default=None, help="runs per figure, the best is kept")
    parser.add_argument("--clock", choices=("process", "wall"), default="process",
                        help="time this process's CPU time (default; robust to other load) or wall-clock time")
    args = parser.parse_args(argv)
    global CLOCK
    CLOCK = time.process_time if args.clock == "process" else time.perf_counter
    # many short runs, the best kept: robust to other processes sharing the cores
    single_steps, calls = (1000, {64: 100, 1024: 20}) if args.quick else (2000, {64: 200, 1024: 30})
    repeat = args.repeat or (3 if args.quick else 15)

    records = [bench_single(SINGLE_BASELINE, single_steps, repeat)]
    records += [bench_single(env_id, single_steps, repeat) for env_id in OUR_IDS]
    for n, c in calls.items():
        records.append(bench_vector(VECTOR_BASELINE, n, c, repeat))
        records += [bench_vector(env_id, n, c, repeat) for env_id in OUR_IDS]
    steps_per_episode = min(gym.make(env_id).unwrapped.max_episode_steps for env_id in OUR_IDS)
    parts = {r["env"]: r for r in (breakdown(env_id, steps_per_episode, 2 * repeat) for env_id in OUR_IDS)}

    base_single = records[0]["us_per_call"]
    base_vector = {r["num_envs"]: r["env_steps_per_s"] for r in records if r["env"] == VECTOR_BASELINE}
    for r in records:
        if r["mode"] == "single":
            r["baseline"], r["ratio"] = SINGLE_BASELINE, r["us_per_call"] / base_single
            r["ratio_meaning"] = "step time / Pendulum-v1 step time"
            if r["env"] == "vsa_envs/PendulumVSA-v0":
                r["goal"], r["goal_met"] = f"ratio <= {SINGLE_GOAL_RATIO}", r["ratio"] <= SINGLE_GOAL_RATIO
        else:
            r["baseline"], r["ratio"] = VECTOR_BASELINE, r["env_steps_per_s"] / base_vector[r["num_envs"]]
            r["ratio_meaning"] = "env-steps/s / CartPole-v1 vector env-steps/s"
            if r["env"] in OUR_IDS and r["num_envs"] == 1024:
                r["goal"], r["goal_met"] = ">= 1e6 env-steps/s", r["env_steps_per_s"] >= VECTOR_GOAL
        if r["env"] in parts and r["mode"] == "single":
            r["breakdown_us"] = {k: v for k, v in parts[r["env"]].items() if k != "env"}

    print(f"step() of unwrapped envs, best of {repeat}, {args.clock} time; numpy {np.__version__}, "
          f"gymnasium {gym.__version__}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    head = f"{'env':28s} {'mode':6s} {'envs':>5s} {'us/call':>9s} {'env-steps/s':>12s} {'ratio':>7s}  vs / goal"
    print(head)
    print("-" * len(head))
    for r in records:
        note = "baseline" if r["env"] in (SINGLE_BASELINE, VECTOR_BASELINE) else r["ratio_meaning"]
        if "goal" in r:
            note += f"; goal {r['goal']}: {'met' if r['goal_met'] else 'NOT met'}"
        print(f"{r['env']:28s} {r['mode']:6s} {r['num_envs']:5d} {r['us_per_call']:9.2f} {r['env_steps_per_s']:12,.0f} "
              f"{r['ratio']:7.2f}  {note}")
    print("\nsingle-env step, where the time goes (us per step, measured in turn, one episode per run):")
    print(f"{'env':28s} {'step':>8s} {'cost':>8s} {'physics':>8s} {'env code':>9s}")
    for p in parts.values():
        print(f"{p['env']:28s} {p['step_us']:8.2f} {p['cost_us']:8.2f} {p['physics_us']:8.2f} {p['env_code_us']:9.2f}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(records, indent=2))
        print(f"\nwrote {args.json}")
    return records


if __name__ == "__main__":
    main()
