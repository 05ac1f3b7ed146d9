"""PPO training throughput on 16 envs: the native vector env (SB3 adapter) vs SB3's DummyVecEnv and SubprocVecEnv.

    python scripts/bench_training.py            # full run (a few minutes on 2 cores, most of it SubprocVecEnv)
    python scripts/bench_training.py --fast     # well under a minute
    python scripts/bench_training.py --json outputs/bench_training.json

For each env id and each ``--vec-env`` kind of ``python -m baselines.train`` (``native``:
:class:`baselines.vec_env.NativeVecEnv`, ``dummy``: ``DummyVecEnv``, ``subproc``: ``SubprocVecEnv``), the
training env of :func:`baselines.train.make_train_env` (start noise, ``Monitor`` / ``VecMonitor``, shaping, reward
scale: what training steps) with ``--n-envs`` envs, and two figures, in env-steps per second:

* **raw**: ``VecEnv.step`` with actions drawn beforehand, no learning (best of ``--repeat`` runs); for ``native``
  also the bare native vector env's ``step`` on the same actions (what the adapter and the wrappers add);
* **PPO**: ``PPO.learn`` with the env's hyperparameters of :mod:`baselines.hyperparams` but ``n_steps`` cut to
  fit the budget (``--n-steps``, ``--rollouts``; ``rollout``: the rollouts alone, the policy's forward passes
  included; ``learn``: rollouts and gradient updates, the figure a training run sees). The gradient updates
  (``learn`` minus ``rollout``) are the same work whatever the VecEnv: the last lines print their share and the
  speed-up they leave possible (dummy's learn time over native's update time).

The clock is wall-clock time (``SubprocVecEnv`` steps in other processes: this process's CPU time would flatter
it), so other load on the machine counts: the header prints the load average. ``SubprocVecEnv`` starts its
workers with ``--start-method`` (default ``fork``: SB3's default ``forkserver`` has each worker import the
package, SB3 and torch again, a minute for 16 workers on 2 cores; the start is not timed either way).
torch runs on one thread, as ``baselines.train`` sets it. The first run after a change of the env code compiles
the envs' numba kernels inside the timed loops (a line on stderr says so; cached on disk afterwards): run it again.
"""

from __future__ import annotations

import os
import time
from typing import Any

import gymnasium as gym
import numpy as np

import vsa_envs  # noqa: F401  (registers the envs)
from baselines.reporting import parser, progress, require, write_json

ENV_IDS = ("vsa_envs/PendulumVSA-v0", "vsa_envs/Brachiation-v0", "vsa_envs/HopperVSA-v0")
KINDS = ("native", "dummy", "subproc")
EPILOG = "no figures; the table on stdout, and the records with --json PATH"


def _rollout_clock() -> Any:
    """An SB3 callback that adds up the wall time of the rollouts (``rollout_s``)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class RolloutClock(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.rollout_s, self._t0 = 0.0, 0.0

        def _on_rollout_start(self) -> None:
            self._t0 = time.perf_counter()

        def _on_rollout_end(self) -> None:
            self.rollout_s += time.perf_counter() - self._t0

        def _on_step(self) -> bool:
            return True

    return RolloutClock()


def _best(fn: Any, repeat: int) -> float:
    """The least wall time of ``repeat`` calls of ``fn()`` (s)."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def bench(env_id: str, kind: str, n_envs: int, calls: int, repeat: int, n_steps: int, rollouts: int,
          start_method: str | None, seed: int = 0) -> dict[str, Any]:  # fmt: skip
    """One env id on one VecEnv kind: raw step and PPO throughputs (env-steps/s) and the times behind them."""
    from stable_baselines3 import PPO

    from baselines.hyperparams import config_for
    from baselines.train import make_train_env

    timesteps = n_envs * n_steps * rollouts
    cfg = config_for(env_id, "ppo", n_envs=n_envs, n_steps=n_steps, total_timesteps=timesteps)
    env = make_train_env(env_id, cfg, seed, kind, start_method=start_method)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, size=(calls, n_envs, *env.action_space.shape)).astype(np.float32)
    env.seed(seed)
    env.reset()
    for a in actions[:2]:  # warm-up
        env.step(a)
    raw_s = _best(lambda: [env.step(a) for a in actions], repeat)
    bare: dict[str, float] = {}
    if kind == "native":  # the native vector env alone (no adapter, no VecMonitor, no reward scale)
        venv = env.unwrapped.venv
        bare_s = _best(lambda: [venv.step(a) for a in actions], repeat)
        bare = {"venv_raw_s": bare_s, "venv_raw_env_steps_per_s": calls * n_envs / bare_s}
    model = PPO("MlpPolicy", env, seed=seed, device="cpu", **cfg.sb3_kwargs())
    clock = _rollout_clock()
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps, callback=clock)
    learn_s = time.perf_counter() - t0
    env.close()
    return {
        "env": env_id,
        "vec_env": kind,
        "num_envs": n_envs,
        "raw_calls": calls,
        "raw_s": raw_s,
        "raw_env_steps_per_s": calls * n_envs / raw_s,
        **bare,
        "ppo_timesteps": int(model.num_timesteps),
        "ppo_n_steps": n_steps,
        "ppo_n_epochs": cfg.n_epochs,
        "ppo_batch_size": cfg.batch_size,
        "ppo_rollout_s": clock.rollout_s,
        "ppo_learn_s": learn_s,
        "ppo_update_s": learn_s - clock.rollout_s,
        "ppo_rollout_env_steps_per_s": model.num_timesteps / clock.rollout_s,
        "ppo_learn_env_steps_per_s": model.num_timesteps / learn_s,
    }


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    p = parser(__doc__.split("\n\n")[0], epilog=EPILOG, out_default="outputs/bench",
               fast_help="a short run, well under a minute (fewer steps, one repeat, one rollout)")  # fmt: skip
    p.add_argument("--envs", nargs="+", default=list(ENV_IDS), metavar="ID", help="env ids")
    p.add_argument("--vec-envs", nargs="+", choices=KINDS, default=list(KINDS), help="VecEnv kinds")
    p.add_argument("--n-envs", type=int, default=16, help="envs per VecEnv")
    p.add_argument("--repeat", type=int, default=None, help="raw-step runs per figure, best kept (default 3, 1 --fast)")
    p.add_argument("--start-method", default="fork", help="SubprocVecEnv's start method ('default': SB3's)")
    p.add_argument("--n-steps", type=int, default=None, help="PPO's n_steps per env (default 128, 32 --fast)")
    p.add_argument("--rollouts", type=int, default=None, help="PPO rollouts timed (default 2, 1 --fast)")
    args = p.parse_args(argv)
    torch = require("torch", "the PPO benchmark")
    require("stable_baselines3", "the PPO benchmark")
    torch.set_num_threads(1)
    calls, n_steps, rollouts = (30, 32, 1) if args.fast else (100, 128, 2)
    n_steps, rollouts = args.n_steps or n_steps, args.rollouts or rollouts
    repeat = args.repeat or (1 if args.fast else 3)
    start_method = None if args.start_method == "default" else args.start_method

    jobs = [(env_id, kind) for env_id in args.envs for kind in args.vec_envs]
    records = [
        bench(env_id, kind, args.n_envs, calls, repeat, n_steps, rollouts, start_method)
        for env_id, kind in progress(jobs, desc="bench_training")
    ]
    for r in records:
        base = next((q for q in records if q["env"] == r["env"] and q["vec_env"] == "dummy"), None)
        if base is not None:
            r["raw_vs_dummy"] = r["raw_env_steps_per_s"] / base["raw_env_steps_per_s"]
            r["learn_vs_dummy"] = r["ppo_learn_env_steps_per_s"] / base["ppo_learn_env_steps_per_s"]

    print(f"{args.n_envs} envs per VecEnv; wall-clock time; raw: best of {repeat} x {calls} VecEnv.step calls; PPO: "
          f"{rollouts} rollout(s) of n_steps={n_steps} ({rollouts * n_steps * args.n_envs} env steps), the env's "
          f"hyperparameters otherwise; torch threads 1; numpy {np.__version__}, gymnasium {gym.__version__}, "
          f"torch {torch.__version__}; {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} (other "
          "processes on the machine count)")  # fmt: skip
    head = (f"{'env':26s} {'vec env':8s} {'raw steps/s':>12s} {'x dummy':>8s} {'PPO rollout/s':>14s} "
            f"{'PPO learn/s':>12s} {'x dummy':>8s}")  # fmt: skip
    print(head)
    print("-" * len(head))
    for r in records:
        x_raw = f"{r['raw_vs_dummy']:8.2f}" if "raw_vs_dummy" in r else f"{'-':>8s}"
        x_learn = f"{r['learn_vs_dummy']:8.2f}" if "learn_vs_dummy" in r else f"{'-':>8s}"
        print(
            f"{r['env'].removeprefix('vsa_envs/'):26s} {r['vec_env']:8s} {r['raw_env_steps_per_s']:12,.0f} {x_raw} "
            f"{r['ppo_rollout_env_steps_per_s']:14,.0f} {r['ppo_learn_env_steps_per_s']:12,.0f} {x_learn}"
        )
    bare = [r for r in records if "venv_raw_env_steps_per_s" in r]
    if bare:
        print(
            "\nraw env-steps/s of the native vector env alone (venv.step: no adapter, VecMonitor, reward scale) and "
            "through them (the native row above), same actions:"
        )
        for r in bare:
            print(
                f"  {r['env'].removeprefix('vsa_envs/'):26s} alone {r['venv_raw_env_steps_per_s']:10,.0f}   "
                f"through the adapter {r['raw_env_steps_per_s']:10,.0f}"
            )
    learn = [r for r in records if r["vec_env"] == "native" and "learn_vs_dummy" in r]
    if learn:
        print(
            "\nPPO's gradient updates (learn minus rollouts; the same work on every VecEnv kind) bound the speed-up: "
            "with the rollouts free (env steps and policy forward passes), native could reach dummy's learn time over "
            "native's update time:"
        )
        for r in learn:
            base = next(q for q in records if q["env"] == r["env"] and q["vec_env"] == "dummy")
            r["learn_bound_vs_dummy"] = bound = base["ppo_learn_s"] / r["ppo_update_s"]
            print(
                f"  {r['env'].removeprefix('vsa_envs/'):26s} updates {r['ppo_update_s']:6.2f} s of "
                f"{r['ppo_learn_s']:6.2f} s learn (native), {base['ppo_update_s']:6.2f} s of "
                f"{base['ppo_learn_s']:6.2f} s (dummy); speed-up {r['learn_vs_dummy']:.2f}x, bound {bound:.2f}x"
            )
    write_json(records, args.json)
    return records


if __name__ == "__main__":
    main()
