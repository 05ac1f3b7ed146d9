"""Optimal cost as a function of a movement duration: ``J*(T)`` on a grid, and its slope.

For a one-phase problem (paper 1 Sec. III-B: a swing of ``T`` seconds) the temporal optimisation of
:func:`planners.temporal.optimize_times` finds a stationary point of ``J*(T) + w_T T``; a sweep of the re-optimised
cost over a grid of ``T`` shows the landscape around it (paper 1 Fig. 4-5 overlay the fixed-``T`` solutions), and
the slope ``dJ*/dT`` at a given ``T`` is the time weight that would make that ``T`` stationary
(``w_T = -dJ*/dT``).

``make_problem(T)`` builds the problem of duration ``T``; keep its step count fixed (``dt = T / N``) so that the
sweep and the temporal optimisation (which scales ``dt`` and keeps ``N``) discretise alike.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from planners.ilqr import ILQROptions, ILQRResult, solve
from planners.problem import HybridProblem
from planners.temporal import time_cost
from vsa_envs.models.hybrid import Array

__all__ = ["DurationSweep", "cost_slope", "duration_sweep"]


@dataclass(frozen=True, eq=False)
class DurationSweep:
    """Outcome of :func:`duration_sweep`.

    Attributes:
        durations: the grid ``T`` (s), as given.
        cost: ``J*(T) + time cost`` per ``T``; ilqr_cost: ``J*(T)`` alone.
        converged: per ``T``, whether the iLQR converged.
        results: the iLQR solutions.
    """

    durations: Array
    cost: Array
    ilqr_cost: Array
    converged: Array
    results: tuple[ILQRResult, ...]

    def best(self) -> int:
        """Index of the lowest ``cost`` among the converged solves."""
        c = np.where(self.converged, self.cost, np.inf)
        return int(np.argmin(c))


def duration_sweep(
    make_problem: Callable[[float], HybridProblem],
    durations: Sequence[float],
    time_weight: float | Sequence[float] = 0.0,
    options: ILQROptions | None = None,
    u_init: Array | ILQRResult | None = None,
    callback: Callable[[int, float, ILQRResult], None] | None = None,
) -> DurationSweep:
    """Solve ``make_problem(T)`` for each ``T`` in ``durations``, each from ``u_init`` (default zeros, paper 1's
    ILQG initialisation; no warm start from the neighbours, so that every point is the solve a fixed-``T`` run
    would give).

    Args:
        make_problem: ``T -> HybridProblem``.
        durations: the grid (s).
        time_weight: ``w`` of the time cost added to ``cost`` (see :func:`planners.temporal.time_cost`).
        options: iLQR options.
        u_init: initial controls of every solve (shape of the problem's controls) or ``None``.
        callback: ``callback(i, T, result)`` after each solve (a progress bar).
    """
    Ts = np.asarray(durations, dtype=np.float64).reshape(-1)
    results, cost, ilqr_cost, conv = [], [], [], []
    for i, T in enumerate(Ts):
        problem = make_problem(float(T))
        res = solve(problem, u_init, options)
        results.append(res)
        ilqr_cost.append(res.cost)
        cost.append(res.cost + time_cost(problem, time_weight))
        conv.append(bool(res.converged))
        if callback is not None:
            callback(i, float(T), res)
    return DurationSweep(Ts, np.asarray(cost), np.asarray(ilqr_cost), np.asarray(conv), tuple(results))


def cost_slope(
    make_problem: Callable[[float], HybridProblem],
    T: float,
    h: float = 1e-3,
    options: ILQROptions | None = None,
    result: ILQRResult | None = None,
) -> float:
    """``dJ*/dT`` at ``T`` (without any time cost) by a central difference of re-optimised costs at ``T +- h``,
    each warm-started from the solution at ``T`` (``result``, solved here if not given), so that both stay on the
    same local optimum. ``-cost_slope(...)`` is the time weight ``w_T`` for which ``T`` is stationary."""
    if h <= 0:
        raise ValueError("h must be positive")
    if result is None:
        result = solve(make_problem(float(T)), None, options)
    hi = solve(make_problem(float(T) + h), result, options).cost
    lo = solve(make_problem(float(T) - h), result, options).cost
    return float((hi - lo) / (2.0 * h))
