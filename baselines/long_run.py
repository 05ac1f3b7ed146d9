"""Long RL trainings that survive a session: resumable, evaluated on held-out starts, best checkpoint kept.

A run trains one algorithm on one env with one training seed, in chunks of ``--eval-every`` env steps. After each
chunk it evaluates the model on the registered env's own cost (deterministic actions, ``--eval-episodes`` starts
from :func:`baselines.train.perturbed_initial_states` at the held-out seed :data:`HELD_OUT_SEED`, the nominal start
first): mean J, success rate (:func:`baselines.compare.episode_success`) and the fraction of the task's goal events
reached. It keeps the best model by (success rate, then J) as SB3's ``EvalCallback`` does by reward, saves the
latest state (model, SAC's replay buffer, the curve) so that the run resumes where it stopped when the same command
is run again, and writes ``run.json`` with the budget, the wall time and the plateau test (the best evaluation J of
the last 20 % of the budget improves on the J at 80 % by less than 5 %). A run resumed with other ``--set`` values
(a curriculum: ``--set capture_radius=0.15`` for the first million steps of a brachiator, then the env's own
disc) records each stage's settings and the step it started at in ``run.json``'s ``stages``; the evaluations are
always on the registered env's own task.

Files, under ``<out>/<EnvName>_<algo>_seed<K>/``: ``best.zip``, ``latest.zip`` (+ ``replay_buffer.pkl`` for SAC),
``curve.csv`` (``timesteps, J_mean, J_std, success, reached, episodes``) and ``run.json``. ``--out`` defaults to
``outputs/long_runs`` (untracked); copying ``best.zip`` into ``baselines/models`` ships it.

Example (a few minutes)::

    python -m baselines.long_run --env vsa_envs/Brachiation-v0 --algo ppo --seed 0 --timesteps 200000
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from baselines.hyperparams import ALGOS, config_for, parse_settings, registered_env_ids

__all__ = ["HELD_OUT_SEED", "Evaluation", "evaluate", "plateau", "replateau", "run", "run_dir", "ship"]

#: the seed of the held-out evaluation starts (the final evaluation of ``baselines.train`` uses 1000, its learning
#: curves 2000; training starts come from the training seed's generators)
HELD_OUT_SEED = 5000
DEFAULT_OUT = Path("outputs/long_runs")


@dataclass(frozen=True)
class Evaluation:
    """One evaluation of a model: after ``timesteps`` env steps, J's mean and std over ``episodes`` episodes, the
    fraction of them that succeeded and the mean fraction of the task's goal events reached (1 where none)."""

    timesteps: int
    J_mean: float
    J_std: float
    success: float
    reached: float
    episodes: int

    def better_than(self, other: Evaluation | None) -> bool:
        """More successes, or as many at a lower mean J."""
        if other is None:
            return True
        return (self.success, -self.J_mean) > (other.success, -other.J_mean)


def evaluate(model: Any, env_id: str, episodes: int, timesteps: int, seed: int = HELD_OUT_SEED) -> Evaluation:
    """:class:`Evaluation` of ``model`` on the registered ``env_id`` (its own cost, no shaping, no scaling), with the
    benchmark's episode keywords (``baselines.compare.ENV_KWARGS``: the hopper's 10 hops)."""
    from baselines.compare import ENV_KWARGS, episode_success, rollout
    from baselines.train import perturbed_initial_states

    registered_env_ids()
    env = gym.make(env_id, **ENV_KWARGS.get(env_id, {}))
    J, ok, reached = [], [], []
    for i, x0 in enumerate(perturbed_initial_states(env, episodes, seed)):
        r = rollout(env, model, x0, seed + i)
        J.append(r["J"])
        ok.append(episode_success(env, r))
        reached.append(r["reached"] / r["goal"] if r["goal"] else float(r["failure"] is None))
    env.close()
    return Evaluation(int(timesteps), float(np.mean(J)), float(np.std(J)), float(np.mean(ok)),
                      float(np.mean(reached)), int(episodes))


def plateau(curve: list[Evaluation], budget: int, window: float = 0.2, tol: float = 0.05) -> dict[str, Any]:
    """The plateau test over the last ``window`` of ``budget``, made robust to evaluation noise by averaging.

    The mean evaluation J inside the last window, ``((1 - window) budget, budget]``, against the mean inside the
    window before it, ``((1 - 2 window) budget, (1 - window) budget]``: a plateau when the relative improvement
    ``(J_before - J_last) / |J_before|`` is below ``tol`` (an increase of J is no improvement). Comparing the best
    evaluation of the window with one evaluation at its start, as this test did before, reads the noise of single
    evaluations of 10 starts (a J std of 1.5-5 on the pendulums) as progress and failed flat curves. The record
    also gives a 95 % interval of the improvement (Welch's normal approximation; each window's standard error from
    the spread of its evaluations, or from the one evaluation's ``J_std / sqrt(episodes)`` where it has one).
    A curve too coarse for a window before holds the last evaluation at or before ``(1 - window) budget`` there.
    ``plateau`` is ``None`` while the run has not reached ``budget`` or the last window holds no evaluation."""
    b0, b1 = (1.0 - 2.0 * window) * budget, (1.0 - window) * budget
    last = [e for e in curve if b1 < e.timesteps <= budget]
    before = [e for e in curve if b0 < e.timesteps <= b1] or [e for e in curve if e.timesteps <= b1][-1:]
    if not before or not last or curve[-1].timesteps < budget:
        return {"plateau": None, "window": window, "tol": tol}

    def mean_se(evs: list[Evaluation]) -> tuple[float, float]:
        J = np.array([e.J_mean for e in evs])
        if len(evs) > 1:
            return float(J.mean()), float(J.std(ddof=1) / np.sqrt(len(evs)))
        return float(J[0]), float(evs[0].J_std / np.sqrt(max(evs[0].episodes, 1)))

    (j0, s0), (j1, s1) = mean_se(before), mean_se(last)
    scale = max(abs(j0), 1e-12)
    gain, half = (j0 - j1) / scale, 1.96 * float(np.hypot(s0, s1)) / scale
    return {"plateau": bool(gain < tol), "J_mean_before": j0, "J_mean_last": j1,
            "evaluations": [len(before), len(last)], "relative_improvement": gain,
            "improvement_ci95": [gain - half, gain + half], "window": window, "tol": tol}  # fmt: skip


def replateau(folder: str | os.PathLike) -> dict[str, Any]:
    """Recompute the plateau test of the run in ``folder`` from its curve (with :func:`plateau` as it is now, for
    runs recorded under an older test), write it into its ``run.json`` and return it."""
    path = Path(folder) / "run.json"
    meta = json.loads(path.read_text())
    meta["plateau"] = plateau([Evaluation(**e) for e in meta["curve"]], int(meta["total_timesteps"]))
    path.write_text(json.dumps(meta, indent=1) + "\n")
    return meta["plateau"]


def run_dir(out: str | os.PathLike, env_id: str, algo: str, seed: int) -> Path:
    """The folder of one run."""
    return Path(out) / f"{env_id.split('/')[-1]}_{algo}_seed{int(seed)}"


def _write_curve(path: Path, curve: list[Evaluation]) -> None:
    lines = ["timesteps,J_mean,J_std,success,reached,episodes"]
    lines += [f"{e.timesteps},{e.J_mean!r},{e.J_std!r},{e.success!r},{e.reached!r},{e.episodes}" for e in curve]
    path.write_text("\n".join(lines) + "\n")


def run(env_id: str, algo: str, seed: int, timesteps: int, out: str | os.PathLike = DEFAULT_OUT,
        eval_every: int = 100_000, eval_episodes: int = 10, vec_env: str = "dummy", say: Any = print,
        **overrides: Any) -> dict[str, Any]:
    """Train (or resume) one run to ``timesteps`` env steps; returns its ``run.json`` record."""
    import torch

    from baselines.implementations import algorithm_class
    from baselines.train import make_train_env

    torch.set_num_threads(1)  # 2 threads ran SAC ~12x slower on a 2-core machine
    algo = algo.lower()
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {ALGOS}, got {algo!r}")
    if timesteps < 1 or eval_every < 1 or eval_episodes < 1:
        raise ValueError("timesteps, eval_every and eval_episodes must be positive")
    cfg = config_for(env_id, algo, total_timesteps=int(timesteps), **overrides)
    folder = run_dir(out, env_id, algo, seed)
    folder.mkdir(parents=True, exist_ok=True)
    meta_path, latest, best_path = folder / "run.json", folder / "latest.zip", folder / "best.zip"
    buffer = folder / "replay_buffer.pkl"
    meta: dict[str, Any] = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    curve = [Evaluation(**e) for e in meta.get("curve", [])]
    cls = algorithm_class(algo, cfg.impl)
    env = make_train_env(env_id, cfg, seed, vec_env)
    if latest.exists():
        # a curriculum stage may change the bounds of the observation space, never its shape (the hopper's phase
        # index runs to 2 n_hops - 1): the policy reads the same features, so the model takes the stage's space
        model = cls.load(latest, env=env, device="cpu", custom_objects={"observation_space": env.observation_space})
        if algo == "sac" and buffer.exists():
            model.load_replay_buffer(buffer)
        say(f"resuming {folder} at {model.num_timesteps} steps")
    else:
        model = cls("MlpPolicy", env, seed=seed, verbose=0, device="cpu", **cfg.sb3_kwargs())
        curve = [evaluate(model, env_id, eval_episodes, 0)]
        model.save(best_path)  # the untrained policy is the best seen so far
    best = max(curve, key=lambda e: (e.success, -e.J_mean)) if curve else None
    wall = float(meta.get("train_wall_time_s", 0.0))
    # each invocation's settings from the step it started at (a curriculum resumes with other --set values)
    stages = list(meta.get("stages", []))
    stage = {"from_timesteps": int(model.num_timesteps), "overrides": dict(overrides)}
    if not stages or stages[-1]["overrides"] != stage["overrides"]:
        stages.append(stage)
    while model.num_timesteps < cfg.total_timesteps:
        chunk = min(eval_every, cfg.total_timesteps - model.num_timesteps)
        t0 = time.perf_counter()
        model.learn(total_timesteps=chunk, reset_num_timesteps=False)
        wall += time.perf_counter() - t0
        ev = evaluate(model, env_id, eval_episodes, model.num_timesteps)
        curve.append(ev)
        if ev.better_than(best):
            best = ev
            model.save(best_path)
        model.save(latest)
        if algo == "sac":
            model.save_replay_buffer(buffer)
        meta = {
            "env": env_id, "algo": algo, "seed": seed, "total_timesteps": cfg.total_timesteps,
            "timesteps_done": int(model.num_timesteps), "train_wall_time_s": round(wall, 1),
            "steps_per_s": round(model.num_timesteps / max(wall, 1e-9), 1), "vec_env": vec_env,
            "eval_seed": HELD_OUT_SEED, "eval_episodes": eval_episodes,
            "best": vars(best), "plateau": plateau(curve, cfg.total_timesteps), "stages": stages,
            "hyperparams": {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(cfg).items()},
            "command": "python -m baselines.long_run " + shlex.join(sys.argv[1:]),
            "curve": [vars(e) for e in curve],
        }
        meta_path.write_text(json.dumps(meta, indent=1) + "\n")
        _write_curve(folder / "curve.csv", curve)
        say(f"{env_id} {algo} seed {seed}: {ev.timesteps} steps, J {ev.J_mean:.4g}, success {ev.success:.0%}, "
            f"reached {ev.reached:.0%} (best J {best.J_mean:.4g} at {best.timesteps}, success {best.success:.0%}); "
            f"{meta['steps_per_s']:.0f} steps/s")
    env.close()
    return meta


def ship(folder: str | os.PathLike, out: str | os.PathLike, eval_episodes: int = 10,
         as_seed: bool = False) -> dict[str, Any]:  # fmt: skip
    """Ship a run's best checkpoint as the env's default model: copy ``<folder>/best.zip`` to ``<out>/<EnvName>_<algo>
    .zip`` (``as_seed``: to the training seed's ``<out>/seeds/<EnvName>_<algo>_seed<K>.zip``, which the benchmark's
    cells of seed ``K`` run) and record it in ``<out>/manifest.json`` (:func:`baselines.train.update_manifest`) with
    the run's budget, wall time, stages, plateau test and best held-out evaluation, and the final evaluation of
    :func:`baselines.train.evaluate_cost` (seed 1000, as ``baselines.train`` evaluates). Returns the record."""
    import platform
    import shutil

    from baselines.implementations import algorithm_class, sb3_sac_from_sbx
    from baselines.train import evaluate_cost, model_path, update_manifest

    folder = Path(folder)
    replateau(folder)
    meta = json.loads((folder / "run.json").read_text())
    env_id, algo = meta["env"], meta["algo"]
    impl = meta["hyperparams"].get("impl", "sb3")
    dest = model_path(env_id, algo, out, int(meta["seed"]) if as_seed else None)
    dest.parent.mkdir(parents=True, exist_ok=True)
    twin = model_path(env_id, algo, out, None if as_seed else int(meta["seed"]))  # the same run's other ship
    manifest = Path(out) / "manifest.json"
    shipped = json.loads(manifest.read_text()) if manifest.exists() else {}
    twin_rec = shipped.get(twin.relative_to(Path(out)).as_posix())
    same_export = (impl != "sb3" and twin.exists() and twin_rec is not None
                   and twin_rec.get("long_run", {}).get("run") == folder.as_posix()
                   and twin_rec.get("total_timesteps") == int(meta["best"]["timesteps"]))  # fmt: skip
    if impl == "sb3":
        shutil.copyfile(folder / "best.zip", dest)
    elif same_export:  # one export per checkpoint: the default and the per-seed model are the same file
        shutil.copyfile(twin, dest)
    else:  # an SBX model ships as the same network in SB3 (baselines.implementations)
        if algo != "sac":
            raise ValueError(f"only SAC exports from {impl} to SB3, not {algo}")
        registered_env_ids()
        kw = config_for(env_id, algo, **meta["hyperparams"]).sb3_kwargs()
        env = gym.make(env_id)
        sb3_sac_from_sbx(algorithm_class(algo, impl).load(folder / "best.zip", device="cpu"), env, **kw).save(dest)
        env.close()
    model = algorithm_class(algo).load(dest, device="cpu")  # (an SB3 zip, whatever trained it)
    mean, std = evaluate_cost(model, env_id, eval_episodes)
    best = meta["best"]
    record = {
        "env": env_id, "algo": algo, "seed": meta["seed"], "total_timesteps": int(best["timesteps"]),
        "train_wall_time_s": meta["train_wall_time_s"], "steps_per_s": meta["steps_per_s"],
        "vec_env": meta.get("vec_env", "dummy"), "hyperparams": meta["hyperparams"],
        "eval_episodes": eval_episodes, "eval_cost_mean": mean, "eval_cost_std": std,
        "file": dest.relative_to(Path(out)).as_posix(), "size_kb": round(dest.stat().st_size / 1024, 1),
        "command": meta["command"], **({"trained_with": impl} if impl != "sb3" else {}),
        "long_run": {"run": folder.as_posix(), "budget": meta["total_timesteps"], "steps_done": meta["timesteps_done"],
                     "best": best, "plateau": meta["plateau"], "stages": meta.get("stages", [])},
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, torch threads 1",
    }  # fmt: skip
    update_manifest(out, record)
    return record


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m baselines.long_run", description=__doc__.split("\n")[0])
    parser.add_argument("--env", metavar="ID", help="registered id, e.g. vsa_envs/Brachiation-v0")
    parser.add_argument("--algo", choices=ALGOS)
    parser.add_argument("--seed", type=int, default=0, help="training seed")
    parser.add_argument("--timesteps", type=float, help="total budget in env steps")
    parser.add_argument("--eval-every", type=float, default=100_000, help="env steps between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=10, help="held-out starts per evaluation")
    parser.add_argument("--vec-env", choices=("dummy", "subproc", "native"), default="dummy")
    parser.add_argument("--out", default=str(DEFAULT_OUT), help=f"folder of the runs (default {DEFAULT_OUT})")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a hyperparameter of baselines.hyperparams (JSON value), e.g. n_envs=16")
    parser.add_argument("--ship", metavar="RUN", help="ship the run folder RUN's best.zip as the env's default model "
                        "into --to (and its manifest) instead of training")  # fmt: skip
    parser.add_argument("--to", default="outputs/models", help="--ship's model folder (default outputs/models; "
                        "baselines/models ships it with the package)")  # fmt: skip
    parser.add_argument("--replateau", nargs="+", metavar="RUN", help="recompute the plateau test of the run "
                        "folders RUN from their curves, write it into their run.json and print it")  # fmt: skip
    parser.add_argument("--as-seed", action="store_true", help="--ship as the training seed's model "
                        "(seeds/<EnvName>_<algo>_seed<K>.zip) instead of the default one")  # fmt: skip
    args = parser.parse_args(argv)
    from baselines.reporting import require

    require("torch", "training")
    require("stable_baselines3", "training")
    if args.replateau:
        for folder in args.replateau:
            if not (Path(folder) / "run.json").exists():
                print(f"{folder}: no run.json (not a run, or its first evaluation is not done)")
                continue
            p = replateau(folder)
            if p["plateau"] is None:
                print(f"{folder}: not at its budget yet")
                continue
            lo, hi = p["improvement_ci95"]
            print(f"{folder}: plateau {p['plateau']}, mean J {p['J_mean_before']:.4g} -> {p['J_mean_last']:.4g} "
                  f"({p['relative_improvement']:+.1%}, 95 % interval {lo:+.1%} to {hi:+.1%})")
        return 0
    if args.ship:
        rec = ship(args.ship, args.to, as_seed=args.as_seed)
        print(f"{rec['file']} in {args.to}: {rec['env']} {rec['algo']} seed {rec['seed']}, best at "
              f"{rec['total_timesteps']} steps, eval J {rec['eval_cost_mean']:.4g} +- {rec['eval_cost_std']:.2g}")
        return 0
    if args.env is None or args.algo is None or args.timesteps is None:
        parser.error("--env, --algo and --timesteps are required (or --ship RUN)")
    try:
        overrides = parse_settings(args.set)
    except ValueError as e:
        parser.error(str(e))
    run(args.env, args.algo, args.seed, int(args.timesteps), args.out, int(args.eval_every), args.eval_episodes,
        args.vec_env, say=lambda s: print(s, flush=True), **overrides)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
