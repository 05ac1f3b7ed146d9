"""Cost terms shared by the envs (reward = minus the running cost increment) and the planners.

Two kinds, both batched over leading dimensions and with analytic derivatives:

* a *running cost* ``h(x, u, t)`` (paper 1 eq. 8, paper 2 eq. 12's integrand):
  ``cost(x, u, t) -> (...)`` and ``derivatives(x, u, t) -> RunningDerivatives``;
* a *state cost* ``phi(x)`` or ``psi_j(x)`` (terminal or via-point, paper 2 eq. 12):
  ``cost(x) -> (...)`` and ``derivatives(x) -> (l_x (..., n), l_xx (..., n, n))``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from vsa_envs.models.hybrid import Array

__all__ = [
    "QuadraticRunningCost",
    "QuadraticStateCost",
    "RunningCost",
    "RunningDerivatives",
    "StateCost",
]


class RunningDerivatives(NamedTuple):
    """Derivatives of ``h(x, u, t)``: ``l_x (..., n)``, ``l_u (..., m)``, ``l_xx (..., n, n)``,
    ``l_uu (..., m, m)``, ``l_ux (..., m, n)``."""

    l_x: Array
    l_u: Array
    l_xx: Array
    l_uu: Array
    l_ux: Array


@runtime_checkable
class RunningCost(Protocol):
    def cost(self, x: Array, u: Array, t: Array | float) -> Array: ...

    def derivatives(self, x: Array, u: Array, t: Array | float) -> RunningDerivatives: ...


@runtime_checkable
class StateCost(Protocol):
    def cost(self, x: Array) -> Array: ...

    def derivatives(self, x: Array) -> tuple[Array, Array]: ...


def _quad(v: Array, w: Array) -> Array:
    """``v^T W v`` over the last axis: ``(..., k), (k, k) -> (...)``."""
    return ((v @ w) * v).sum(axis=-1)


def _sym_matrix(a: Array | float, n: int, name: str) -> Array:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 0:
        a = a * np.eye(n)
    elif a.ndim == 1:
        a = np.diag(a)
    if a.shape != (n, n):
        raise ValueError(f"{name} must be ({n}, {n}), got {a.shape}")
    if not np.allclose(a, a.T):
        raise ValueError(f"{name} must be symmetric")
    if np.linalg.eigvalsh(a).min() < -1e-12 * max(1.0, np.abs(a).max()):
        raise ValueError(f"{name} must be positive semi-definite")
    return a


@dataclass(frozen=True, eq=False)
class QuadraticRunningCost:
    """``h = (x - x_ref(t))^T Q (x - x_ref(t)) + u^T R u`` (paper 1 eqs. 8, 16).

    Attributes:
        Q: state weight, (n, n) PSD (a scalar or a diagonal vector is expanded).
        R: input weight, (m, m) PSD.
        reference: ``x_ref(t) -> (..., n)``; ``None`` means zero.
    """

    Q: Array
    R: Array
    reference: Callable[[Array], Array] | None = None
    n: int = field(init=False)
    m: int = field(init=False)

    def __post_init__(self) -> None:
        q = np.asarray(self.Q, dtype=np.float64)
        r = np.asarray(self.R, dtype=np.float64)
        n = q.shape[0] if q.ndim else 1
        m = r.shape[0] if r.ndim else 1
        object.__setattr__(self, "Q", _sym_matrix(q, n, "Q"))
        object.__setattr__(self, "R", _sym_matrix(r, m, "R"))
        object.__setattr__(self, "n", n)
        object.__setattr__(self, "m", m)

    def error(self, x: Array, t: Array | float, x_ref: Array | None = None) -> Array:
        """``x - x_ref(t)``; ``x_ref`` (shape (..., n)) may be given when it is already evaluated."""
        x = np.asarray(x, dtype=np.float64)
        if x_ref is not None:
            return x - x_ref
        return x if self.reference is None else x - self.reference(t)

    def terms(self, x: Array, u: Array, t: Array | float, x_ref: Array | None = None) -> dict[str, Array]:
        """The two terms of ``h``: ``{"tracking": e^T Q e, "control": u^T R u}``; ``x_ref`` as in
        :meth:`error` (an env that tabulates the reference over the episode passes its row)."""
        e = self.error(x, t, x_ref)
        u = np.asarray(u, dtype=np.float64)
        return {"tracking": _quad(e, self.Q), "control": _quad(u, self.R)}

    def cost(self, x: Array, u: Array, t: Array | float) -> Array:
        terms = self.terms(x, u, t)
        return terms["tracking"] + terms["control"]

    def derivatives(self, x: Array, u: Array, t: Array | float) -> RunningDerivatives:
        e = self.error(x, t)
        u = np.asarray(u, dtype=np.float64)
        batch = np.broadcast_shapes(e.shape[:-1], u.shape[:-1])
        return RunningDerivatives(
            l_x=np.broadcast_to(2.0 * e @ self.Q, batch + (self.n,)),
            l_u=np.broadcast_to(2.0 * u @ self.R, batch + (self.m,)),
            l_xx=np.broadcast_to(2.0 * self.Q, batch + (self.n, self.n)),
            l_uu=np.broadcast_to(2.0 * self.R, batch + (self.m, self.m)),
            l_ux=np.zeros(batch + (self.m, self.n)),
        )


@dataclass(frozen=True, eq=False)
class QuadraticStateCost:
    """``phi(x) = (x - x*)^T W (x - x*)``: terminal (paper 1 eq. 9, paper 2 eq. 33) or via-point cost.

    Attributes:
        W: weight, (n, n) PSD (scalar or diagonal vector expanded); zero rows leave components free.
        target: ``x*``, shape (n,).
    """

    W: Array
    target: Array

    def __post_init__(self) -> None:
        tgt = np.asarray(self.target, dtype=np.float64).reshape(-1)
        object.__setattr__(self, "target", tgt)
        object.__setattr__(self, "W", _sym_matrix(self.W, tgt.size, "W"))

    def cost(self, x: Array) -> Array:
        return _quad(np.asarray(x, dtype=np.float64) - self.target, self.W)

    def derivatives(self, x: Array) -> tuple[Array, Array]:
        e = np.asarray(x, dtype=np.float64) - self.target
        return 2.0 * e @ self.W, np.broadcast_to(2.0 * self.W, e.shape[:-1] + self.W.shape)
