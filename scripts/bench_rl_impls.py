"""Training throughput of the RL implementations on this package's envs (issue 22 item 2): Stable-Baselines3 (torch)
against SBX (JAX: SAC, TQC, CrossQ, PPO) and sb3-contrib (TQC, CrossQ), one thread each, the same training env
(:func:`baselines.train.make_train_env`: the registered env with the training wrappers) and network sizes.

Each row trains one algorithm for ``--steps`` env steps after a warm-up (JAX's compile, SB3's first updates) and
prints env-steps/s of process time (CPU seconds, so other load on the machine counts less). Implementations that
are not installed are listed as such: ``pip install sbx-rl sb3-contrib`` (SBX pulls JAX).

    python scripts/bench_rl_impls.py --fast
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

# one thread for torch and for XLA (set before either is imported)
os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: (label, module, class, kind, extra keywords): kind picks the hyperparameters (``sac`` or ``ppo``)
IMPLEMENTATIONS = (
    ("SB3 SAC", "stable_baselines3", "SAC", "sac", {}),
    ("SBX SAC", "sbx", "SAC", "sac", {}),
    ("sb3-contrib TQC", "sb3_contrib", "TQC", "sac", {}),
    ("SBX TQC", "sbx", "TQC", "sac", {}),
    ("sb3-contrib CrossQ", "sb3_contrib", "CrossQ", "crossq", {}),
    ("SBX CrossQ", "sbx", "CrossQ", "crossq", {}),
    ("SB3 PPO", "stable_baselines3", "PPO", "ppo", {}),
    ("SBX PPO", "sbx", "PPO", "ppo", {}),
)
ENVS = ("vsa_envs/PendulumVSA-v0", "vsa_envs/Brachiation-v0", "vsa_envs/HopperVSA-v0")


def _keywords(cfg, kind: str) -> dict:
    """The SB3 keywords of ``cfg`` that every implementation of its family takes (no gSDE, no policy kwargs
    beyond the net)."""
    kw = cfg.sb3_kwargs()
    kw.pop("use_sde", None)
    kw.pop("sde_sample_freq", None)
    if kind == "crossq":  # CrossQ has no target network (tau) and its own defaults for the rest
        kw = {k: kw[k] for k in ("learning_rate", "buffer_size", "batch_size", "gamma", "learning_starts",
                                 "train_freq", "gradient_steps", "ent_coef")}
    return kw


def measure(label: str, module: str, cls_name: str, kind: str, env_id: str, steps: int, warmup: int,
            net_arch: list[int] | None = None, n_envs: int | None = None) -> dict:
    import importlib

    from baselines.hyperparams import config_for
    from baselines.train import make_train_env

    try:
        cls = getattr(importlib.import_module(module), cls_name)
    except (ImportError, AttributeError) as e:
        return {"impl": label, "env": env_id, "status": f"not installed ({e.__class__.__name__})"}
    cfg = config_for(env_id, "ppo" if kind == "ppo" else "sac")
    if net_arch:
        cfg = replace(cfg, net_arch=tuple(net_arch))
    if n_envs:
        cfg = replace(cfg, n_envs=int(n_envs))
    if kind != "ppo":
        cfg = replace(cfg, learning_starts=min(cfg.learning_starts, warmup // 2))
    env = make_train_env(env_id, cfg, 0)
    kw = _keywords(cfg, kind)
    if kind == "ppo":
        kw["n_steps"] = min(kw["n_steps"], max(64, steps // (4 * cfg.n_envs)))
    model = cls("MlpPolicy", env, seed=0, verbose=0, **kw, **({"device": "cpu"} if module != "sbx" else {}))
    model.learn(warmup)  # compiles (JAX), fills the first batch
    t0, w0 = time.process_time(), time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    cpu, wall = time.process_time() - t0, time.perf_counter() - w0
    env.close()
    done = steps
    return {"impl": label, "env": env_id, "status": "ok", "steps": done, "cpu_s": round(cpu, 2),
            "wall_s": round(wall, 2), "steps_per_cpu_s": round(done / cpu, 1)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="scripts/bench_rl_impls.py", description=__doc__.split("\n")[0])
    parser.add_argument("--fast", action="store_true", help="fewer steps (a smoke run: 300 off-policy, 2048 PPO)")
    parser.add_argument("--steps", type=int, default=None, help="measured steps (default 2000 off-policy, 16384 PPO)")
    parser.add_argument("--envs", nargs="+", default=list(ENVS), metavar="ID", help="env ids")
    parser.add_argument("--impls", nargs="+", default=None, metavar="LABEL", help="implementations (labels above)")
    parser.add_argument("--net-arch", default=None, metavar="W,W", help="hidden layers of the SAC, TQC and PPO "
                        "networks (CrossQ keeps its own; default: baselines.hyperparams': SAC [256, 256], PPO "
                        "[64, 64]), e.g. 64,64")  # fmt: skip
    parser.add_argument("--n-envs", type=int, default=None, help="training envs of every row (default: "
                        "baselines.hyperparams': SAC 1, PPO 4 or 16); an off-policy row makes one gradient step per "
                        "N env steps")  # fmt: skip
    parser.add_argument("--json", default=None, metavar="PATH", help="also write the rows as JSON")
    parser.add_argument("--out", default="outputs/bench", metavar="DIR",
                        help="folder for the figures (default: outputs/bench; none written: a table)")
    parser.add_argument("--no-figures", action="store_true", help="accepted for uniformity: no figures")
    args = parser.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    import vsa_envs  # noqa: F401

    rows = []
    print(f"{'implementation':20s} {'env':26s} {'env-steps/s (CPU)':>18s}")
    for env_id in args.envs:
        for label, module, cls_name, kind, _ in IMPLEMENTATIONS:
            if args.impls and label not in args.impls:
                continue
            off = kind != "ppo"
            steps = args.steps or ((300 if off else 2048) if args.fast else (2000 if off else 16384))
            warmup = 400 if off else 1024 * 4
            arch = [int(w) for w in args.net_arch.split(",")] if args.net_arch else None
            r = measure(label, module, cls_name, kind, env_id, steps, warmup, arch, args.n_envs)
            rows.append(r)
            rate = f"{r['steps_per_cpu_s']:>18.0f}" if r["status"] == "ok" else f"{r['status']:>18s}"
            print(f"{label:20s} {env_id.split('/')[-1]:26s} {rate}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
