"""Aggregate statistics of the benchmark: the interquartile mean (IQM) and stratified bootstrap confidence intervals.

The method is rliable's (Agarwal et al., "Deep RL at the edge of the statistical precipice", NeurIPS 2021,
``rliable.library.get_interval_estimates`` with ``rliable.metrics.aggregate_iqm``):

* the scores of one (agent, env, condition) are a matrix ``(n_runs, n_strata)``: one row per seed, one column per
  episode slot of a seed (the benchmark's episode ``i`` of every seed starts from the same kind of state: the env's
  nominal start for ``i = 0``, a seeded perturbed start after);
* the IQM is the 25 % trimmed mean over all the entries (:func:`iqm`, ``scipy.stats.trim_mean(x, 0.25)``);
* a bootstrap replicate resamples the runs (seeds) with replacement independently within each column (a stratified
  bootstrap over seeds); the 95 % interval is the 2.5 and 97.5 percentiles of the replicates' IQM (the percentile
  method, :func:`stratified_bootstrap_ci`).

This module is a small numpy implementation (seeded, vectorised: a few ms for 2,000 replicates); with a
:class:`numpy.random.RandomState` it draws exactly rliable's resamples (``tests/test_benchmark.py`` checks that
both give the same interval when rliable is installed, ``pip install -e ".[stats]"``), and :func:`rliable_ci`
calls rliable itself (about 1 s per interval: ``vsa-benchmark --stats rliable``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["Estimate", "estimate", "intervals_overlap", "iqm", "rliable_ci", "stratified_bootstrap_ci"]

#: a statistic of a score matrix ``(n_runs, n_strata)``, or of a stack of them ``(reps, n_runs, n_strata)`` along the
#: last two axes (the vectorised bootstrap calls it once on all the replicates)
Statistic = Callable[[np.ndarray], np.ndarray]


def iqm(scores: np.ndarray, axis: tuple[int, ...] | int | None = None) -> np.ndarray | float:
    """Interquartile mean: the mean of the entries left after dropping ``floor(n / 4)`` of the ``n`` entries at each
    end (over ``axis``, all entries by default), as ``scipy.stats.trim_mean(scores, 0.25)`` and rliable's
    ``aggregate_iqm`` compute it. ``axis`` may be a tuple (the bootstrap: the last two axes of a stack)."""
    x = np.asarray(scores, dtype=np.float64)
    if axis is None:
        x, axis = x.reshape(-1), 0
    if isinstance(axis, tuple):
        axes = tuple(a % x.ndim for a in axis)
        rest = [a for a in range(x.ndim) if a not in axes]
        x = np.transpose(x, (*rest, *axes)).reshape(*(x.shape[a] for a in rest), -1)
        axis = -1
    x = np.sort(np.moveaxis(x, axis, -1), axis=-1)
    n = x.shape[-1]
    if n == 0:
        raise ValueError("the IQM of no scores")
    k = int(0.25 * n)
    out = x[..., k : n - k].mean(axis=-1)
    return float(out) if out.ndim == 0 else out


def _iqm_stack(samples: np.ndarray) -> np.ndarray:
    return np.asarray(iqm(samples, axis=(-2, -1)))


def stratified_bootstrap_ci(
    scores: np.ndarray,
    statistic: Statistic = _iqm_stack,
    reps: int = 2000,
    confidence: float = 0.95,
    seed: int | np.random.Generator | np.random.RandomState = 0,
) -> tuple[float, float]:
    """Percentile bootstrap interval of ``statistic`` for ``scores`` ``(n_runs, n_strata)``: each replicate draws, for
    every entry ``(i, j)``, a run index uniformly with replacement and takes that run's score in column ``j``.

    ``seed``: an int or a :class:`numpy.random.Generator` (vectorised draws), or a
    :class:`numpy.random.RandomState`, with which the draws are rliable's own (one
    ``choice(n_runs, (n_runs, n_strata))`` per replicate, in order): ``np.random.seed(s)`` before
    :func:`rliable_ci` and ``RandomState(s)`` here resample the same runs.
    A 1-D ``scores`` is one stratum ``(n_runs, 1)``."""
    x = np.asarray(scores, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] == 0:
        raise ValueError(f"scores must be (n_runs, n_strata) with n_runs >= 1, got shape {x.shape}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    n, m = x.shape
    cols = np.arange(m)
    if isinstance(seed, np.random.RandomState):
        draws = (x[seed.choice(n, (n, m), replace=True), cols] for _ in range(reps))
        stats = np.array([float(np.asarray(statistic(d))) for d in draws])
    else:
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        stats = np.empty(reps)
        chunk = max(1, 2_000_000 // (n * m))  # replicates per vectorised batch: ~16 MB of indices at most
        for s in range(0, reps, chunk):
            idx = rng.integers(0, n, size=(min(chunk, reps - s), n, m))
            stats[s : s + len(idx)] = statistic(x[idx, cols])
    alpha = (1.0 - confidence) / 2
    lo, hi = np.percentile(stats, [100 * alpha, 100 * (1 - alpha)])
    return float(lo), float(hi)


def rliable_ci(scores: np.ndarray, reps: int = 2000, confidence: float = 0.95, seed: int = 0) -> tuple[float, float]:
    """rliable's own interval for the IQM of ``scores`` ``(n_runs, n_strata)`` (``get_interval_estimates``, percentile
    method). rliable draws its resamples from numpy's global random state: it is seeded with ``seed`` here and
    restored after. Needs ``pip install -e ".[stats]"``."""
    import warnings

    from rliable import library, metrics

    x = np.asarray(scores, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    state = np.random.get_state()  # noqa: NPY002  (rliable draws from the global state)
    np.random.seed(seed)  # noqa: NPY002
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, ci = library.get_interval_estimates(
                {"s": x},
                lambda s: np.array([metrics.aggregate_iqm(s)]),
                reps=reps,
                confidence_interval_size=confidence,
            )
    finally:
        np.random.set_state(state)  # noqa: NPY002
    return float(ci["s"][0, 0]), float(ci["s"][1, 0])


@dataclass(frozen=True)
class Estimate:
    """The IQM of a score matrix and its bootstrap interval, with the runs (seeds) and the episodes behind it."""

    iqm: float
    low: float
    high: float
    seeds: int
    episodes: int  #: all the episodes (over all the seeds)

    def overlaps(self, other: Estimate) -> bool:
        return intervals_overlap((self.low, self.high), (other.low, other.high))


def estimate(
    scores: np.ndarray, reps: int = 2000, confidence: float = 0.95, seed: int = 0, backend: str = "numpy"
) -> Estimate:
    """:class:`Estimate` of ``scores`` ``(n_seeds, n_episodes)``; ``backend``: ``numpy``
    (:func:`stratified_bootstrap_ci`) or ``rliable`` (:func:`rliable_ci`)."""
    x = np.asarray(scores, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if backend == "numpy":
        lo, hi = stratified_bootstrap_ci(x, reps=reps, confidence=confidence, seed=seed)
    elif backend == "rliable":
        lo, hi = rliable_ci(x, reps=reps, confidence=confidence, seed=seed)
    else:
        raise ValueError(f"unknown backend {backend!r}: numpy or rliable")
    return Estimate(float(iqm(x)), lo, hi, seeds=x.shape[0], episodes=x.size)


def intervals_overlap(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Whether the closed intervals ``a`` and ``b`` share a point."""
    return a[0] <= b[1] and b[0] <= a[1]
