"""Hyperparameter search for the RL baselines with Optuna, as RL Baselines3 Zoo does it: TPE sampling, median
pruning on intermediate evaluations, a stated trial budget; the search space and every trial are saved.

Usage::

    python -m baselines.tune --env vsa_envs/PendulumVSA-v0 --algo sac --trials 10 --timesteps 8000 \
        [--evaluations 4] [--eval-episodes 5] [--timeout S] [--seed 0] [--out outputs/tuning] [--storage URL] \
        [--seeds-per-trial 2] [--vec-env native] [--set n_envs=16 ...]

A trial trains ``algo`` on ``env`` for ``--timesteps`` steps with :func:`baselines.hyperparams.config_for`'s
settings updated by the trial's sample (:data:`SEARCH_SPACES`), evaluates the true cost ``J = -return`` of
``--eval-episodes`` deterministic episodes (:func:`baselines.train.evaluate_cost`, starts of seed
:data:`TUNE_EVAL_SEED`, disjoint from the final evaluation's and the learning curves') ``--evaluations`` times
during training, and reports them to Optuna's median pruner; its value is the last evaluation's mean J (to
minimise). Trial 0 is the hand-set configuration of :mod:`baselines.hyperparams`, so the study shows whether the
search beat it at the same budget. The study lives in an SQLite file (``--storage``, default
``outputs/tuning/<EnvName>_<algo>.db``, untracked): rerunning the command adds trials up to ``--trials`` in all.

Written to ``--out`` (default ``outputs/tuning/``, untracked; the shipped studies are in :data:`SHIPPED`,
``baselines/tuning/``, which ``--out baselines/tuning`` updates): ``<EnvName>_<algo>.json`` (the command, the
budget, the search space, the best trial, every trial with its parameters, state, value, intermediate values and
time) and ``summary.md`` (one row per study in the folder). ``--seeds-per-trial K`` trains each trial on K training
seeds (its value: the mean of their last evaluations; issue 22 asks for 2 or more on the hybrid envs, at 30 % or
more of the final budget: the default ``--timesteps`` is a third of it); ``--set`` fixes a field in every trial (the
long runs' ``n_envs=16``, a curriculum's ``capture_radius``, ``impl=sbx``). A trial's budget is a fraction of the
final one, so the best trial is validated: trained at the final budget, it is adopted only if it beats the hand-set
configuration there (:func:`select` records the choice and the evidence in the study's JSON). The adopted parameters
are copied by hand into :data:`baselines.hyperparams.OVERRIDES` with a pointer to the study (``tests/test_tune.py``
checks that they agree).
"""

from __future__ import annotations

import json
import os
import platform
import shlex
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from baselines.hyperparams import ALGOS, config_for, parse_settings

__all__ = ["SEARCH_SPACES", "TUNE_EVAL_SEED", "adopted_overrides", "main", "sample", "select", "to_overrides", "tune"]

#: the evaluation seed of tuning (the final evaluation uses 1000, the learning curves 3000)
TUNE_EVAL_SEED = 2000
#: the shipped studies (tracked): written only when asked for, ``--out baselines/tuning``
SHIPPED = Path(__file__).resolve().parent / "tuning"
DEFAULT_STORAGE_DIR = Path("outputs/tuning")
#: where a run writes its study record and summary by default (untracked, beside the SQLite study)
DEFAULT_OUT = DEFAULT_STORAGE_DIR

#: the search space of each algorithm: ``{name: ("categorical", choices) | ("log", low, high)}``. Names are
#: :class:`baselines.hyperparams.SACConfig` / ``PPOConfig`` fields, except ``net_arch`` (``"small"`` = (64, 64),
#: ``"medium"`` = (256, 256)) and SAC's ``train_freq`` (``gradient_steps`` follows it, as in the zoo). Narrowed
#: from the zoo's ``sample_ppo_params`` / ``sample_sac_params`` to what a few-minute trial can tell apart; the
#: reward scale is ours (the envs' returns span 1e-1 to 1e4, :mod:`baselines.hyperparams`).
SEARCH_SPACES: dict[str, dict[str, tuple[Any, ...]]] = {
    "ppo": {
        "learning_rate": ("log", 1e-4, 3e-3),
        "n_steps": ("categorical", (256, 512, 1024, 2048)),
        "batch_size": ("categorical", (64, 128, 256)),
        "gamma": ("categorical", (0.95, 0.98, 0.99, 0.995, 0.998)),
        "gae_lambda": ("categorical", (0.9, 0.95, 0.98)),
        "n_epochs": ("categorical", (5, 10, 20)),
        "clip_range": ("categorical", (0.1, 0.2, 0.3)),
        "ent_coef": ("categorical", (0.0, 1e-4, 1e-3, 1e-2)),
        "net_arch": ("categorical", ("small", "medium")),
        "reward_scale": ("categorical", (0.001, 0.01, 0.1)),
    },
    "sac": {
        "learning_rate": ("log", 1e-4, 3e-3),
        "batch_size": ("categorical", (64, 128, 256)),
        "gamma": ("categorical", (0.95, 0.98, 0.99, 0.995, 0.998)),
        "tau": ("categorical", (0.005, 0.01, 0.02)),
        "train_freq": ("categorical", (1, 4, 8)),
        "learning_starts": ("categorical", (500, 1000)),
        "net_arch": ("categorical", ("small", "medium")),
        "reward_scale": ("categorical", (0.01, 0.1, 1.0)),
    },
}
_NET_ARCH = {"small": (64, 64), "medium": (256, 256)}


def to_overrides(algo: str, params: dict[str, Any]) -> dict[str, Any]:
    """A trial's parameters as :func:`baselines.hyperparams.config_for` keywords (``net_arch`` as a tuple,
    SAC's ``gradient_steps = train_freq``)."""
    out = dict(params)
    if "net_arch" in out:
        out["net_arch"] = _NET_ARCH[out["net_arch"]]
    if algo == "sac" and "train_freq" in out:
        out["gradient_steps"] = out["train_freq"]
    if algo == "ppo" and "n_steps" in out and "batch_size" in out:  # a minibatch never exceeds the rollout
        out["batch_size"] = min(out["batch_size"], out["n_steps"] * config_for("", "ppo").n_envs)
    return out


def _defaults_as_params(env_id: str, algo: str) -> dict[str, Any]:
    """The hand-set configuration as a point of the search space (trial 0). A field off the space's grid is
    left out, so the sampler would draw it; every shipped config lies on the grid (``tests/test_tune.py``)."""
    cfg = config_for(env_id, algo)
    point: dict[str, Any] = {}
    for name, spec in SEARCH_SPACES[algo].items():
        value = getattr(cfg, name)
        if name == "net_arch":
            value = next((k for k, v in _NET_ARCH.items() if v == tuple(value)), None)
        if spec[0] == "categorical" and value not in spec[1]:
            continue
        if spec[0] == "log" and not spec[1] <= value <= spec[2]:
            continue
        point[name] = value
    return point


def sample(trial: Any, algo: str) -> dict[str, Any]:
    """One point of :data:`SEARCH_SPACES` ``[algo]`` drawn by an Optuna ``trial``."""
    params: dict[str, Any] = {}
    for name, spec in SEARCH_SPACES[algo].items():
        if spec[0] == "log":
            params[name] = trial.suggest_float(name, spec[1], spec[2], log=True)
        else:
            params[name] = trial.suggest_categorical(name, list(spec[1]))
    return params


def _objective(env_id: str, algo: str, timesteps: int, evaluations: int, episodes: int, seed: int, seeds: int = 1,
               vec_env: str = "dummy", fixed: dict[str, Any] | None = None):  # fmt: skip
    import optuna
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from baselines.implementations import algorithm_class
    from baselines.train import evaluate_cost, make_train_env

    torch.set_num_threads(1)

    class _Report(BaseCallback):
        """Evaluates ``evaluations`` times during one training and reports each to the trial at step ``first + k``
        (``k = 1 .. evaluations``; a trial's ``i``-th training seed reports at ``i * evaluations + k``)."""

        def __init__(self, trial: Any, first: int, final: bool) -> None:
            super().__init__()
            self.trial, self.first, self.final = trial, first, final
            self.at = [round(timesteps * k / evaluations) for k in range(1, evaluations + 1)]
            self.last = float("nan")
            self.pruned = False

        def _on_step(self) -> bool:
            if self.at and self.num_timesteps >= self.at[0]:
                while self.at and self.num_timesteps >= self.at[0]:
                    self.at.pop(0)
                self.last, _ = evaluate_cost(self.model, env_id, episodes, seed=TUNE_EVAL_SEED)
                self.trial.report(self.last, self.first + evaluations - len(self.at))
                if (self.at or not self.final) and self.trial.should_prune():  # (not at the trial's last report)
                    self.pruned = True
                    return False
            return True

    def objective(trial: Any) -> float:
        params = sample(trial, algo)
        cfg = config_for(env_id, algo, total_timesteps=timesteps, **{**(fixed or {}), **to_overrides(algo, params)})
        cls = algorithm_class(algo, cfg.impl)
        values, t0 = [], time.perf_counter()
        for i in range(seeds):  # the trial's training seeds, one after the other
            env = make_train_env(env_id, cfg, seed + i, vec_env)
            model = cls("MlpPolicy", env, seed=seed + i, verbose=0, device="cpu", **cfg.sb3_kwargs())
            report = _Report(trial, i * evaluations, i == seeds - 1)
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=".*rich is experimental.*")
                try:
                    model.learn(total_timesteps=timesteps, callback=report)
                except (ValueError, FloatingPointError) as exc:  # a diverged update (NaN in the policy)
                    trial.set_user_attr("error", str(exc)[:200])
                    env.close()
                    return float("inf")
            env.close()
            if report.pruned:
                trial.set_user_attr("train_s", round(time.perf_counter() - t0, 1))
                raise optuna.TrialPruned()
            if report.at:  # learn() ended before the last evaluation (a rollout longer than the remainder)
                report.last, _ = evaluate_cost(model, env_id, episodes, seed=TUNE_EVAL_SEED)
            values.append(float(report.last))
        trial.set_user_attr("train_s", round(time.perf_counter() - t0, 1))
        if seeds > 1:
            trial.set_user_attr("seed_values", values)
        return float(np.mean(values))

    return objective


def tune(
    env_id: str,
    algo: str,
    trials: int,
    timesteps: int,
    evaluations: int = 4,
    episodes: int = 5,
    timeout: float | None = None,
    seed: int = 0,
    storage: str | None = None,
    seeds: int = 1,
    vec_env: str = "dummy",
    fixed: dict[str, Any] | None = None,
) -> Any:
    """Run (or resume) the study of ``algo`` on ``env_id`` until it has ``trials`` finished trials (or
    ``timeout`` seconds pass); returns the ``optuna.Study``. Trial 0 is the hand-set configuration. Each trial
    trains ``seeds`` times (training seeds ``seed, seed + 1, ...``; its value is the mean of their last
    evaluations, each seed's evaluations reported in turn to the pruner), on ``vec_env``
    (:func:`baselines.train.make_train_env`), with ``fixed`` (``config_for`` keywords: e.g. ``n_envs``, a training
    aid such as ``capture_radius``, ``impl``) set in every trial under the sampled values."""
    import optuna

    name = f"{env_id.split('/')[-1]}_{algo}"
    if storage is None:
        DEFAULT_STORAGE_DIR.mkdir(parents=True, exist_ok=True)
        storage = f"sqlite:///{DEFAULT_STORAGE_DIR / (name + '.db')}"
    sampler = optuna.samplers.TPESampler(seed=seed, n_startup_trials=min(5, max(1, trials // 3)))
    pruner = optuna.pruners.MedianPruner(n_startup_trials=3, n_warmup_steps=1)
    study = optuna.create_study(
        study_name=name, storage=storage, sampler=sampler, pruner=pruner, direction="minimize", load_if_exists=True
    )
    if not study.trials:
        study.enqueue_trial(_defaults_as_params(env_id, algo), user_attrs={"hand_set": True})
    done = sum(t.state.is_finished() for t in study.trials)
    if trials > done:
        objective = _objective(env_id, algo, timesteps, evaluations, episodes, seed, seeds, vec_env, fixed)
        study.optimize(objective, n_trials=trials - done, timeout=timeout, gc_after_trial=True)
    return study


def study_record(study: Any, env_id: str, algo: str, budget: dict[str, Any]) -> dict[str, Any]:
    """The JSON record of a study: budget, search space, best trial, every trial."""
    trials = []
    for t in study.trials:
        trials.append(
            {
                "number": t.number,
                "state": t.state.name,
                "value": t.value,
                "params": t.params,
                "intermediate": {str(k): v for k, v in sorted(t.intermediate_values.items())},
                "duration_s": round(t.duration.total_seconds(), 1) if t.duration else None,
                **({k: v for k, v in t.user_attrs.items()}),
            }
        )
    complete = [t for t in study.trials if t.state.name == "COMPLETE"]
    best = min(complete, key=lambda t: t.value) if complete else None
    hand = next((t for t in trials if t.get("hand_set")), None)
    return {
        "env": env_id,
        "algo": algo,
        "budget": budget,
        "search_space": {k: list(v) if not isinstance(v[1], tuple) else [v[0], list(v[1])]
                         for k, v in SEARCH_SPACES[algo].items()},
        "best": None if best is None else {
            "number": best.number, "value": best.value, "params": best.params,
            "overrides": {k: list(v) if isinstance(v, tuple) else v
                          for k, v in to_overrides(algo, best.params).items()},
        },
        "hand_set_value": None if hand is None else hand["value"],
        "trials": trials,
    }  # fmt: skip


def select(path: str | os.PathLike, adopted: str, reason: str, validation: list[dict[str, Any]]) -> dict[str, Any]:
    """Record in a study's JSON which configuration :mod:`baselines.hyperparams` adopts, ``"best"`` (the best
    trial) or ``"hand_set"`` (trial 0), with the evidence: ``validation``, trainings at the final budget (their
    manifest records: seed, steps, eval J). A trial's budget is a fraction of the final one, so the best trial is
    adopted only if it also wins there."""
    if adopted not in ("best", "hand_set"):
        raise ValueError(f"adopted must be 'best' or 'hand_set', got {adopted!r}")
    path = Path(path)
    record = json.loads(path.read_text())
    record["selection"] = {"adopted": adopted, "reason": reason, "validation": validation}
    path.write_text(json.dumps(record, indent=2) + "\n")
    write_summary(path.parent)
    return record


def adopted_overrides(record: dict[str, Any]) -> dict[str, Any]:
    """The config_for keywords of the configuration a study record adopts (the best trial's without a
    selection)."""
    choice = record.get("selection", {}).get("adopted", "best")
    if choice == "best":
        return record["best"]["overrides"]
    hand = next(t for t in record["trials"] if t.get("hand_set"))
    return {k: list(v) if isinstance(v, tuple) else v for k, v in to_overrides(record["algo"], hand["params"]).items()}


def write_summary(out: Path) -> Path:
    """``<out>/summary.md``: one row per study record in ``out``."""
    rows = [
        "# Hyperparameter searches",
        "",
        "Written by `python -m baselines.tune` (one JSON per study here: budget, search space, every trial). J is "
        "the true cost of the last evaluation of a trial (mean of its episodes, deterministic policy), at the "
        "trial's budget, which is below the final training budget. Trial 0 is the hand-set configuration of "
        "baselines/hyperparams.py.",
        "",
        "| study | trials (complete / pruned / failed) | steps per trial | eval episodes | hand-set J | best J "
        "(trial) | adopted | wall (s) | command |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for path in sorted(out.glob("*.json")):
        r = json.loads(path.read_text())
        states = [t["state"] for t in r["trials"]]
        n = (states.count("COMPLETE"), states.count("PRUNED"), states.count("FAIL"))
        b = r["budget"]
        hand = "-" if r["hand_set_value"] is None else f"{r['hand_set_value']:.4g}"
        best = "-" if r["best"] is None else f"{r['best']['value']:.4g} ({r['best']['number']})"
        sel = r.get("selection")
        adopted = "best trial (no validation)" if sel is None else sel["adopted"].replace("_", "-")
        rows.append(
            f"| {path.stem} | {n[0]} / {n[1]} / {n[2]} | {b['timesteps']} | {b['eval_episodes']} | {hand} | {best} "
            f"| {adopted} | {b['wall_s']} | `{b['command']}` |"
        )
    sels = [(p.stem, json.loads(p.read_text()).get("selection")) for p in sorted(out.glob("*.json"))]
    if any(s for _, s in sels):
        rows += ["", "## Validation at the final budget", ""]
        for stem, sel in sels:
            if sel:
                runs = "; ".join(
                    f"seed {v['seed']}, {v['total_timesteps']} steps: J {v['eval_cost_mean']:.4g} "
                    f"± {v['eval_cost_std']:.2g}" for v in sel["validation"]
                )
                rows.append(f"- **{stem}**: adopted {sel['adopted'].replace('_', '-')}. {sel['reason']} Best trial's "
                            f"config at the final budget: {runs}.")  # fmt: skip
    path = out / "summary.md"
    path.write_text("\n".join(rows) + "\n")
    return path


def main(argv: list[str] | None = None) -> int:
    from baselines.reporting import parser as common_parser
    from baselines.reporting import require

    parser = common_parser(
        __doc__.split("\n")[0], prog="python -m baselines.tune", out_default=DEFAULT_OUT,
        fast_help="a smoke run: 2 trials of 500 steps, 2 evaluations of 1 episode",
        out_help=f"folder of the study's JSON record and summary.md (default {DEFAULT_OUT}; the shipped studies: "
                 "baselines/tuning)",
    )  # fmt: skip
    parser.set_defaults(out=DEFAULT_OUT)
    parser.add_argument("--env", required=True, metavar="ID", help="registered id, e.g. vsa_envs/PendulumVSA-v0")
    parser.add_argument("--algo", required=True, choices=ALGOS)
    parser.add_argument("--trials", type=int, default=10, help="finished trials the study should have (default 10)")
    parser.add_argument("--timesteps", type=int, default=None, help="training steps per trial (default: 1/3 of "
                        "the final budget of baselines.hyperparams)")  # fmt: skip
    parser.add_argument("--evaluations", type=int, default=4, help="evaluations per trial, for pruning (default 4)")
    parser.add_argument("--eval-episodes", type=int, default=5, help="episodes per evaluation (default 5)")
    parser.add_argument("--timeout", type=float, default=None, help="stop starting trials after S seconds")
    parser.add_argument("--seed", type=int, default=0, help="seed of the sampler and of every trial's training")
    parser.add_argument("--storage", default=None, help="Optuna storage URL (default sqlite under outputs/tuning/)")
    parser.add_argument("--seeds-per-trial", type=int, default=1, help="training seeds per trial (--seed, --seed + "
                        "1, ...); a trial's value is the mean of their last evaluations (default 1)")  # fmt: skip
    parser.add_argument("--vec-env", choices=("dummy", "subproc", "native"), default="dummy",
                        help="the trials' training VecEnv (baselines.train.make_train_env)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a baselines.hyperparams field (JSON value) fixed in every trial, e.g. n_envs=16")
    args = parser.parse_args(argv)
    if args.seeds_per_trial < 1:
        parser.error("--seeds-per-trial must be at least 1")
    try:
        fixed = parse_settings(args.set)
    except ValueError as e:
        parser.error(str(e))
    clash = sorted(set(fixed) & set(SEARCH_SPACES[args.algo]))
    if clash:
        parser.error(f"--set {clash} would be overridden by the search (they are in its space)")
    require("optuna", "tuning")
    require("stable_baselines3", "tuning")
    if args.fast:
        args.trials, args.timesteps, args.evaluations, args.eval_episodes = 2, args.timesteps or 500, 2, 1
    timesteps = args.timesteps or max(1, config_for(args.env, args.algo).total_timesteps // 3)
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    t0 = time.perf_counter()
    study = tune(args.env, args.algo, args.trials, timesteps, args.evaluations, args.eval_episodes, args.timeout,
                 args.seed, args.storage, args.seeds_per_trial, args.vec_env, fixed)  # fmt: skip
    wall = time.perf_counter() - t0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{args.env.split('/')[-1]}_{args.algo}.json"
    old = json.loads(path.read_text()) if path.exists() else {}
    budget = {
        "trials": args.trials, "timesteps": timesteps, "evaluations": args.evaluations,
        "eval_episodes": args.eval_episodes, "timeout_s": args.timeout, "seed": args.seed,
        **({"seeds_per_trial": args.seeds_per_trial} if args.seeds_per_trial > 1 else {}),
        **({"vec_env": args.vec_env} if args.vec_env != "dummy" else {}), **({"fixed": fixed} if fixed else {}),
        "wall_s": round(wall + old.get("budget", {}).get("wall_s", 0.0), 1),
        "command": "python -m baselines.tune " + shlex.join(sys.argv[1:] if argv is None else list(argv)),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, torch threads 1",
    }  # fmt: skip
    record = study_record(study, args.env, args.algo, budget)
    if "selection" in old:  # the validation at the final budget (:func:`select`) stays with the study
        record["selection"] = old["selection"]
    path.write_text(json.dumps(record, indent=2) + "\n")
    write_summary(out)
    best = record["best"]
    if best is None:
        print(f"{path.stem}: {len(study.trials)} trials, none complete")
    else:
        print(f"{path.stem}: {len(study.trials)} trials, hand-set J {record['hand_set_value']}, best J "
              f"{best['value']:.6g} (trial {best['number']}): {best['overrides']}")  # fmt: skip
    print(f"wrote {path} and {out / 'summary.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
