"""State limits as soft constraints of a :class:`~planners.problem.HybridProblem`.

An env may enforce limits on its state (the VSA pendulum clamps its stiffness into ``stiffness_range``);
the model stays smooth for the planners, so a plan can leave them, and the env then scores a different
trajectory. :func:`with_state_limits` adds an exterior quadratic penalty to every phase's running cost::

    h'(x, u, t) = h(x, u, t) + w sum_i (max(0, x_i - hi_i)^2 + max(0, lo_i - x_i)^2)

which is zero inside the box (so a plan that stays inside has the same cost ``J``), with analytic
derivatives (a PSD, piecewise-constant Hessian), and :func:`plan_within_limits` raises ``w`` until the
plan's states lie inside the box to a tolerance.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from planners.problem import HybridProblem
from vsa_envs.costs import RunningCost, RunningDerivatives
from vsa_envs.models.hybrid import Array

__all__ = ["StateBoxPenalty", "plan_within_limits", "with_state_limits"]


@dataclass(frozen=True, eq=False)
class StateBoxPenalty:
    """``base + weight * ||max(0, x - high) + max(0, low - x)||^2``, a running cost (see the module).

    Attributes:
        base: the running cost it adds to.
        low, high: the box, shape (n,), ``-inf`` / ``inf`` where a component is free.
        weight: the penalty weight ``w`` (> 0).
    """

    base: RunningCost
    low: Array
    high: Array
    weight: float

    def _violation(self, x: Array) -> Array:
        x = np.asarray(x, dtype=np.float64)
        return np.maximum(x - self.high, 0.0) - np.maximum(self.low - x, 0.0)  # signed, 0 inside

    def penalty(self, x: Array) -> Array:
        """The penalty alone, ``(...)``."""
        v = self._violation(x)
        return self.weight * (v * v).sum(axis=-1)

    def cost(self, x: Array, u: Array, t: Array | float) -> Array:
        return self.base.cost(x, u, t) + self.penalty(x)

    def derivatives(self, x: Array, u: Array, t: Array | float) -> RunningDerivatives:
        d = self.base.derivatives(x, u, t)
        v = self._violation(x)
        active = (v != 0.0).astype(np.float64)
        n = v.shape[-1]
        lxx = d.l_xx + 2.0 * self.weight * active[..., :, None] * np.eye(n)
        return d._replace(l_x=d.l_x + 2.0 * self.weight * v, l_xx=lxx)


def with_state_limits(problem: HybridProblem, low: Array, high: Array, weight: float) -> HybridProblem:
    """``problem`` with :class:`StateBoxPenalty` on every phase's running cost."""
    lo = np.asarray(low, dtype=np.float64).reshape(-1)
    hi = np.asarray(high, dtype=np.float64).reshape(-1)
    if lo.shape != (problem.state_dim,) or hi.shape != lo.shape or np.any(lo >= hi):
        raise ValueError(f"low / high must be ({problem.state_dim},) with low < high")
    phases = tuple(replace(ph, running_cost=StateBoxPenalty(ph.running_cost, lo, hi, float(weight)))
                   for ph in problem.phases)
    return replace(problem, phases=phases)


def plan_within_limits(
    solve_fn: Callable[[HybridProblem], object],
    problem: HybridProblem,
    low: Array,
    high: Array,
    tol: float = 1e-3,
    weights: tuple[float, ...] = (1e2, 1e4, 1e6, 1e8),
) -> tuple[object, float]:
    """Solve ``problem``; if its states leave ``[low - tol, high + tol]``, solve again with the penalty
    at each of ``weights`` in turn (each warm-started from the last) until they stay inside.

    Returns ``(result, weight)`` (weight 0: the limits did not bind). Raises ``ValueError`` when the
    largest weight still leaves the box, naming the components and the worst violation.
    """
    lo = np.asarray(low, dtype=np.float64)
    hi = np.asarray(high, dtype=np.float64)

    def excess(res) -> Array:
        x = np.asarray(res.x)
        return np.maximum(np.maximum(x - hi, lo - x), 0.0).max(axis=0)

    result = solve_fn(problem)
    if excess(result).max() <= tol:
        return result, 0.0
    for w in weights:
        result = solve_fn(with_state_limits(problem, lo, hi, w), result)
        if excess(result).max() <= tol:
            return result, float(w)
    e = excess(result)
    bad = np.flatnonzero(e > tol)
    raise ValueError(
        f"the plan cannot stay within the env's state limits: components {bad.tolist()} exceed them by up to "
        f"{e.max():.3g} even with a penalty weight of {weights[-1]:g}"
    )
