"""Learning curves over training seeds: read the per-seed evaluation logs, aggregate them, plot them.

``python -m baselines.train --seeds 0 1 2 ...`` writes, per trained model,
``<models>/curves/<EnvName>_<algo>_seed<k>.csv`` with the columns ``timesteps,J_mean,J_std,episodes``: the env's
true cost ``J = -return`` (mean and std over deterministic evaluation episodes) at regular budgets during training,
the untrained policy first.

* :func:`read_curves`: every such file of a folder, grouped by ``(EnvName, algo)``, sorted by seed;
* :func:`aggregate`: one ``(env, algo)``'s seeds on a common grid -> ``(timesteps, mean, lo, hi)``;
* :func:`plot_learning_curves`: one subplot per env, one line per algo (the mean over seeds) with the spread
  shaded, the number of seeds in the legend;
* :func:`final_table`: the final cost per ``(env, algo)``, over seeds (``scripts/plot_learning_curves.py``);
* :func:`read_long_runs` / :func:`plot_long_runs`: the long runs of :mod:`baselines.long_run` (a folder per run with
  ``run.json`` and ``curve.csv``: held-out J, success and the fraction of the task reached per evaluation), one
  figure row per ``(env, algo)``: J and success against the training steps, one line per training seed.

Aggregation. The grid is the *union* of the seeds' evaluation timesteps inside the range every seed covers
(from the latest first point to the earliest last point: no seed is extrapolated); each seed's ``J_mean`` is
interpolated linearly in ``timesteps`` onto it (the seeds of one config evaluate at the same budgets, so this
is usually the identity). The line is the mean over seeds of the per-seed ``J_mean``; the spread is the *range*
over seeds, ``min .. max`` (not mean +- std: with 3-5 seeds the range is every seed, and costs spanning decades
make mean - std negative, which a log axis cannot show). With one seed, ``lo == hi == mean`` (no band is drawn).

Needs numpy; matplotlib for the figure only.
"""

from __future__ import annotations

import csv
import re
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "CURVE_RE",
    "aggregate",
    "curves_dir",
    "final_table",
    "plot_learning_curves",
    "plot_long_runs",
    "read_curve",
    "read_curves",
    "read_long_runs",
    "shipped_seeds",
]

#: ``<EnvName>_<algo>_seed<k>.csv`` (``EnvName`` without the ``vsa_envs/`` namespace)
CURVE_RE = re.compile(r"^(?P<env>.+)_(?P<algo>[A-Za-z0-9]+)_seed(?P<seed>\d+)\.csv$")
#: ``<EnvName>_<algo>_seed<k>.zip``, a per-seed model of ``<models>/seeds/``
MODEL_RE = re.compile(r"^(?P<env>.+)_(?P<algo>[A-Za-z0-9]+)_seed(?P<seed>\d+)\.zip$")

Curve = tuple[int, np.ndarray, np.ndarray]  # (seed, timesteps, J_mean)


def curves_dir(folder: str | Path) -> Path:
    """The folder of the CSVs: ``folder/curves`` if there is one (a models folder), else ``folder``."""
    folder = Path(folder)
    return folder / "curves" if (folder / "curves").is_dir() else folder


def shipped_seeds(folder: str | Path) -> dict[tuple[str, str], list[int]]:
    """The training seeds of the per-seed models in ``folder/seeds/`` (a models folder):
    ``{(EnvName, algo): [seed, ...]}``; empty where there is no such folder. A model whose curve was not logged
    has a seed here and no curve in :func:`read_curves`."""
    out: dict[tuple[str, str], list[int]] = {}
    for path in sorted((Path(folder) / "seeds").glob("*.zip")):
        m = MODEL_RE.match(path.name)
        if m is not None:
            out.setdefault((m["env"], m["algo"].lower()), []).append(int(m["seed"]))
    return {k: sorted(v) for k, v in out.items()}


def _legend(algo: str, curves: Sequence[Curve], models: Sequence[int]) -> str:
    """``PPO (5 seeds)``; where fewer curves than models ship, which: ``SAC: seed 1 of 2 shipped (no curve logged
    for seed 0)``."""
    n = len(curves)
    label = f"{algo.upper()} ({n} seed{'s' if n != 1 else ''})"
    missing = sorted(set(models) - {s for s, _, _ in curves})
    if missing:
        shipped = len(set(models) | {s for s, _, _ in curves})
        ids = ", ".join(str(s) for s, _, _ in curves)
        gone = ", ".join(map(str, missing))
        label = (f"{algo.upper()}: seed{'s' if n != 1 else ''} {ids} of {shipped} shipped\n(no curve logged for "
                 f"seed{'s' if len(missing) != 1 else ''} {gone})")  # fmt: skip
    return label


def _short(env_id: str) -> str:
    return env_id.split("/")[-1]


def read_curve(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """``(timesteps, J_mean)`` of one CSV, sorted by timesteps (rows with a non-finite ``J_mean`` dropped)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if rows and not {"timesteps", "J_mean"} <= set(rows[0]):
        raise ValueError(f"{path}: expected the columns timesteps,J_mean,J_std,episodes, got {list(rows[0])}")
    t = np.array([float(r["timesteps"]) for r in rows])
    j = np.array([float(r["J_mean"]) for r in rows])
    keep = np.isfinite(j) & np.isfinite(t)
    order = np.argsort(t[keep], kind="stable")
    return t[keep][order], j[keep][order]


def read_curves(
    folder: str | Path, env_id: str | Iterable[str] | None = None, algo: str | Iterable[str] | None = None
) -> dict[tuple[str, str], list[Curve]]:
    """The learning curves in ``folder`` (a models folder with ``curves/``, or the curves folder itself):
    ``{(EnvName, algo): [(seed, timesteps, J_mean), ...]}`` sorted by seed, keys sorted. ``env_id`` (an id with
    or without ``vsa_envs/``, or several) and ``algo`` (or several) select; files with no rows are skipped."""
    envs = None if env_id is None else {_short(e) for e in ([env_id] if isinstance(env_id, str) else env_id)}
    algos = None if algo is None else {a.lower() for a in ([algo] if isinstance(algo, str) else algo)}
    out: dict[tuple[str, str], list[Curve]] = {}
    for path in sorted(curves_dir(folder).glob("*.csv")):
        m = CURVE_RE.match(path.name)
        if m is None:
            continue
        env, alg, seed = m["env"], m["algo"].lower(), int(m["seed"])
        if (envs is not None and env not in envs) or (algos is not None and alg not in algos):
            continue
        t, j = read_curve(path)
        if len(t):
            out.setdefault((env, alg), []).append((seed, t, j))
    return {k: sorted(v, key=lambda c: c[0]) for k, v in sorted(out.items())}


def aggregate(curves: Sequence[Curve]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(timesteps, mean, lo, hi)`` of one ``(env, algo)``'s seeds (see the module docstring): the union of
    their timesteps within the range all of them cover, each seed interpolated linearly onto it; ``mean`` over
    seeds, ``lo, hi`` the min and max over seeds (equal to ``mean`` for one seed)."""
    if not curves:
        raise ValueError("aggregate: no curves")
    start = max(float(t[0]) for _, t, _ in curves)
    end = min(float(t[-1]) for _, t, _ in curves)
    if start > end:
        raise ValueError(f"aggregate: the seeds' timesteps do not overlap ({start:g} > {end:g})")
    grid = np.unique(np.concatenate([t for _, t, _ in curves]))
    grid = grid[(grid >= start) & (grid <= end)]
    ys = np.array([np.interp(grid, t, j) for _, t, j in curves])
    return grid, ys.mean(axis=0), ys.min(axis=0), ys.max(axis=0)


def final_table(curves: dict[tuple[str, str], list[Curve]]) -> list[dict[str, Any]]:
    """Per ``(env, algo)``: the number of seeds, the budget, and each seed's final ``J_mean`` (its last
    evaluation) as ``final_J_mean`` (mean over seeds), ``final_J_min``, ``final_J_max``."""
    rows = []
    for (env, algo), cs in curves.items():
        final = np.array([j[-1] for _, _, j in cs])
        rows.append({
            "env": env, "algo": algo, "seeds": len(cs), "seed_ids": [s for s, _, _ in cs],
            "timesteps": int(min(t[-1] for _, t, _ in cs)),
            "final_J_mean": float(final.mean()), "final_J_min": float(final.min()), "final_J_max": float(final.max()),
        })  # fmt: skip
    return rows


#: line colours per algo (matplotlib's default cycle otherwise)
COLORS = {"ppo": "tab:blue", "sac": "tab:orange"}


def _symlog_steps(ax: Any, linthresh: float, t_max: float) -> None:
    """A timesteps axis from 0: linear up to ``linthresh``, log above; ticks at 0 and the powers of ten."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, LogLocator

    ax.set_xscale("symlog", linthresh=linthresh, linscale=0.6)
    ax.set_xlim(0, t_max * 1.05)
    decades = [10.0**k for k in range(int(np.ceil(np.log10(linthresh))), int(np.log10(t_max)) + 1)]
    ax.xaxis.set_major_locator(FixedLocator([0.0, *decades]))
    ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: "0" if x == 0 else f"$10^{{{int(round(np.log10(x)))}}}$"))
    minor = LogLocator(subs=np.arange(2, 10)).tick_values(linthresh, t_max)
    ax.xaxis.set_minor_locator(FixedLocator([m for m in minor if linthresh <= m <= t_max * 1.05]))


def plot_learning_curves(
    folder: str | Path,
    out_png: str | Path,
    env_id: str | Iterable[str] | None = None,
    algo: str | Iterable[str] | None = None,
    curves: dict[tuple[str, str], list[Curve]] | None = None,
    ncols: int = 3,
    title: str | None = None,
    models: dict[tuple[str, str], list[int]] | None = None,
) -> Path:
    """One subplot per env, one line per algo (mean over seeds, the min..max range shaded, the seeds counted in
    the legend), log cost axis, and a symlog timesteps axis (linear up to the first evaluation after the untrained
    one, log above, so the untrained policy at 0 steps and SAC's ~30k and PPO's ~300k-500k budgets share an
    axis). ``curves``: already read ones (default: :func:`read_curves` of ``folder``). ``models``: the per-seed models
    that ship (default: :func:`shipped_seeds` of ``folder``), so that a legend says where a curve is missing.
    Writes ``out_png``."""
    from baselines.reporting import pyplot, save_figure

    plt = pyplot()
    curves = read_curves(folder, env_id, algo) if curves is None else curves
    models = shipped_seeds(folder) if models is None else models
    if not curves:
        raise FileNotFoundError(f"no learning curves (<EnvName>_<algo>_seed<k>.csv) in {curves_dir(folder)}")
    envs = sorted({env for env, _ in curves})
    ncols = max(1, min(ncols, len(envs)))
    nrows = -(-len(envs) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.6 * ncols, 3.4 * nrows), squeeze=False)
    for ax, env in zip(axes.flat, envs, strict=False):
        firsts = []
        for (e, alg), cs in curves.items():
            if e != env:
                continue
            t, mean, lo, hi = aggregate(cs)
            color = COLORS.get(alg)
            n = len(cs)
            label = _legend(alg, cs, models.get((e, alg), ()))
            (line,) = ax.plot(t, mean, "-", marker=".", ms=4, color=color, label=label)
            if n > 1:
                ax.fill_between(t, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
            positive = t[t > 0]
            if len(positive):
                firsts.append(float(positive[0]))
        ax.set_yscale("log")
        _symlog_steps(ax, min(firsts) if firsts else 1.0, max(float(t[-1]) for (e, _), cs in curves.items()
                                                              if e == env for _, t, _ in cs))  # fmt: skip
        ax.set_title(env, fontsize=10)
        ax.set_xlabel("training steps (0, then log)")
        ax.set_ylabel("eval cost J (log)")
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")  # the curves start high on the left
    for ax in list(axes.flat)[len(envs) :]:
        ax.set_visible(False)
    fig.suptitle(title or "Learning curves: mean over seeds, shaded min..max", fontsize=11)
    fig.tight_layout()
    out_png = Path(out_png)
    return save_figure(fig, out_png.parent, out_png.name)


#: one long run's curve: ``(seed, timesteps, J_mean, success, reached)``, each array (E,)
LongRun = tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def read_long_runs(folder: str | Path) -> dict[tuple[str, str], list[LongRun]]:
    """The long runs under ``folder`` (``baselines/models/long_runs``: one sub-folder per run with ``run.json`` and
    ``curve.csv``): ``{(EnvName, algo): [(seed, timesteps, J_mean, success, reached), ...]}`` sorted by seed, keys
    sorted; runs without evaluations are skipped."""
    import json

    out: dict[tuple[str, str], list[LongRun]] = {}
    for run_json in sorted(Path(folder).glob("*/run.json")):
        meta = json.loads(run_json.read_text())
        curve = run_json.parent / "curve.csv"
        if not curve.is_file():
            continue
        with open(curve, newline="") as f:
            rows = list(csv.DictReader(f))
        if not rows:
            continue
        if not {"timesteps", "J_mean", "success", "reached"} <= set(rows[0]):
            raise ValueError(f"{curve}: expected the columns timesteps,J_mean,J_std,success,reached,episodes")
        t, j, ok, reached = (np.array([float(r[c]) for r in rows]) for c in ("timesteps", "J_mean", "success",
                                                                              "reached"))  # fmt: skip
        order = np.argsort(t, kind="stable")
        key = (_short(str(meta["env"])), str(meta["algo"]).lower())
        out.setdefault(key, []).append((int(meta["seed"]), t[order], j[order], ok[order], reached[order]))
    return {k: sorted(v, key=lambda c: c[0]) for k, v in sorted(out.items())}


def plot_long_runs(folder: str | Path, out_png: str | Path, runs: dict[tuple[str, str], list[LongRun]] | None = None
                   ) -> Path:  # fmt: skip
    """One row per ``(env, algo)`` of :func:`read_long_runs`: the held-out J (log) and, beside it, the success
    fraction (solid) and the fraction of the task reached (dotted) against the training steps, one colour per
    training seed. Writes ``out_png``."""
    from baselines.reporting import pyplot, save_figure

    plt = pyplot()
    runs = read_long_runs(folder) if runs is None else runs
    if not runs:
        raise FileNotFoundError(f"no long runs (<run>/run.json and curve.csv) in {folder}")
    fig, axes = plt.subplots(len(runs), 2, figsize=(11, 2.8 * len(runs)), squeeze=False)
    for (ax_j, ax_s), ((env, alg), rs) in zip(axes, runs.items(), strict=True):
        for i, (seed, t, j, ok, reached) in enumerate(rs):
            lw = 1.0 + 2.0 * (len(rs) - 1 - i) / max(1, len(rs) - 1)  # the first seeds wider: equal curves all show
            (line,) = ax_j.plot(t / 1e6, j, "-", lw=lw, label=f"seed {seed}")
            ax_s.plot(t / 1e6, 100 * ok, "-", lw=lw, color=line.get_color(), label=f"seed {seed}")
            ax_s.plot(t / 1e6, 100 * reached, ":", lw=lw, color=line.get_color())
        ax_j.set_yscale("log")
        ax_j.set_title(f"{env} {alg.upper()}: held-out J", fontsize=10)
        ax_j.set_ylabel("J (the env's cost, mean)")
        ax_s.set_title(f"{env} {alg.upper()}: success (solid), reached (dotted)", fontsize=10)
        ax_s.set_ylabel("% of the held-out episodes")
        ax_s.set_ylim(-5, 105)
        for ax in (ax_j, ax_s):
            ax.set_xlabel("training steps (millions)")
            ax.grid(True, alpha=0.3)
        ax_s.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))  # off the data
    fig.tight_layout()
    out_png = Path(out_png)
    return save_figure(fig, out_png.parent, out_png.name, dpi=110)
