"""Cost terms shared by the envs (reward = minus the running cost increment) and the planners.

Two kinds, both batched over leading dimensions and with analytic derivatives:

* a *running cost* ``h(x, u, t)`` (paper 1 eq. 8, paper 2 eq. 12's integrand):
  ``cost(x, u, t) -> (...)`` and ``derivatives(x, u, t) -> RunningDerivatives``;
* a *state cost* ``phi(x)`` or ``psi_j(x)`` (terminal or via-point, paper 2 eq. 12):
  ``cost(x) -> (...)`` and ``derivatives(x) -> (l_x (..., n), l_xx (..., n, n))``.

A cost whose Hessians are the same at every argument (the quadratic ones) says so with two more methods, which
its ``derivatives`` is made of: a running cost ``gradients(x, u, t) -> (l_x, l_u)`` and
``constant_hessians() -> (l_xx (n, n), l_uu (m, m), l_ux (m, n))``, a state cost ``gradient(x) -> l_x`` and
``constant_hessian() -> l_xx (n, n)``. The planner (:func:`planners.core.quadratize`) then builds the Hessians of
a problem once, and checks their convexity once, instead of at every iteration; a cost without them (a plug-in's)
is asked for ``derivatives`` at every iteration.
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
    "SpringForceRunningCost",
    "StateCost",
    "WindowedRunningCost",
    "TaskSpaceStateCost",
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

    def gradients(self, x: Array, u: Array, t: Array | float) -> tuple[Array, Array]:
        """``(l_x (..., n), l_u (..., m))``, each over its own argument's leading dimensions."""
        return 2.0 * self.error(x, t) @ self.Q, 2.0 * np.asarray(u, dtype=np.float64) @ self.R

    def constant_hessians(self) -> tuple[Array, Array, Array]:
        """``(l_xx (n, n), l_uu (m, m), l_ux (m, n))``, the same at every ``(x, u, t)``."""
        return 2.0 * self.Q, 2.0 * self.R, np.zeros((self.m, self.n))

    def derivatives(self, x: Array, u: Array, t: Array | float) -> RunningDerivatives:
        l_x, l_u = self.gradients(x, u, t)
        l_xx, l_uu, _ = self.constant_hessians()
        batch = np.broadcast_shapes(l_x.shape[:-1], l_u.shape[:-1])
        return RunningDerivatives(
            l_x=np.broadcast_to(l_x, batch + (self.n,)),
            l_u=np.broadcast_to(l_u, batch + (self.m,)),
            l_xx=np.broadcast_to(l_xx, batch + (self.n, self.n)),
            l_uu=np.broadcast_to(l_uu, batch + (self.m, self.m)),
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

    def gradient(self, x: Array) -> Array:
        """``l_x (..., n)``."""
        return 2.0 * (np.asarray(x, dtype=np.float64) - self.target) @ self.W

    def constant_hessian(self) -> Array:
        """``l_xx (n, n)``, the same at every ``x``."""
        return 2.0 * self.W

    def derivatives(self, x: Array) -> tuple[Array, Array]:
        l_x = self.gradient(x)
        return l_x, np.broadcast_to(self.constant_hessian(), l_x.shape[:-1] + self.W.shape)


@dataclass(frozen=True, eq=False)
class TaskSpaceStateCost:
    """``psi(x) = (y(x) - y*)^T W (y(x) - y*)`` on an output ``y(x)``: via-point or terminal cost in task
    space (paper 1's gripper cost ``(y(T) - y*)^T P_T (y(T) - y*)``, paper 2 eq. 39's ``Q_Tj`` terms).

    :meth:`derivatives` returns the exact gradient ``l_x = 2 J^T W (y - y*)`` and the **Gauss-Newton**
    Hessian ``l_xx = 2 J^T W J`` (``J = dy/dx``): the term ``2 sum_i [W (y - y*)]_i d^2 y_i / dx^2`` is left
    out, so ``l_xx`` is positive semi-definite wherever it is evaluated, as iLQR's backward pass needs; it is
    exact at ``y = y*`` and for an output linear in ``x``.

    Attributes:
        output: ``y(x)``, ``(..., n) -> (..., k)`` (e.g. ``functools.partial(model.gripper, mode)``; keep it
            picklable, not a lambda, so envs holding the cost pickle).
        output_jacobian: ``dy/dx``, ``(..., n) -> (..., k, n)``.
        W: weight, (k, k) PSD (a scalar or a diagonal vector is expanded).
        target: ``y*``, shape (k,).
    """

    output: Callable[[Array], Array]
    output_jacobian: Callable[[Array], Array]
    W: Array
    target: Array

    def __post_init__(self) -> None:
        tgt = np.asarray(self.target, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(tgt)):
            raise ValueError(f"target must be finite, got {self.target!r}")
        object.__setattr__(self, "target", tgt)
        object.__setattr__(self, "W", _sym_matrix(self.W, tgt.size, "W"))

    @property
    def k(self) -> int:
        """Output size."""
        return int(self.target.size)

    def error(self, x: Array) -> Array:
        """``y(x) - y*``, ``(..., n) -> (..., k)``."""
        return np.asarray(self.output(np.asarray(x, dtype=np.float64)), dtype=np.float64) - self.target

    def cost(self, x: Array) -> Array:
        """``(..., n) -> (...)``."""
        return _quad(self.error(x), self.W)

    def derivatives(self, x: Array) -> tuple[Array, Array]:
        """``(l_x (..., n), l_xx (..., n, n))``: exact gradient, Gauss-Newton Hessian ``2 J^T W J``."""
        x = np.asarray(x, dtype=np.float64)
        e = self.error(x)
        jac = np.asarray(self.output_jacobian(x), dtype=np.float64)  # (..., k, n)
        wj = np.einsum("ij,...jn->...in", self.W, jac)  # W J, (..., k, n)
        l_x = 2.0 * np.einsum("...i,...in->...n", e, wj)
        l_xx = 2.0 * np.einsum("...im,...in->...mn", jac, wj)
        return l_x, l_xx


@dataclass(frozen=True, eq=False)
class SpringForceRunningCost:
    """``h = u^T R1 u + R2 F(x)^2``: paper 2 eq. 39's integrand (control effort plus the squared spring
    tension of the MACCEPA, which keeps the stiffness, and so the energy stored, low).

    :meth:`derivatives` returns the exact gradients ``l_x = 2 R2 F g`` (``g = dF/dx``), ``l_u = 2 R1 u`` and the
    **Gauss-Newton** Hessian ``l_xx = 2 R2 g g^T`` (the term ``2 R2 F d^2F/dx^2`` is left out, so ``l_xx`` is
    PSD as iLQR needs), ``l_uu = 2 R1``, ``l_ux = 0``.

    :meth:`terms` uses the env's info names: ``"tracking"`` holds the spring term ``R2 F^2`` here (there is no
    reference to track), ``"control"`` the term ``u^T R1 u``.

    Attributes:
        R1: input weight, (m, m) PSD (a scalar or a diagonal vector is expanded; a scalar means m = 1, so pass
            ``R1 * np.eye(m)`` for several inputs).
        R2: weight of the squared spring force, >= 0 (1/N^2).
        force: ``F(x)``, ``(..., n) -> (...)`` (e.g. ``functools.partial(model.spring_force, mode)``; keep it
            picklable, not a lambda).
        force_gradient: ``dF/dx``, ``(..., n) -> (..., n)``.
        n: state size (8 for the MACCEPA brachiator, paper 2 eq. 11); the env checks it against the model.
        R: ``R1`` (the attribute the env reads for the largest control cost); m: input size.
    """

    R1: Array
    R2: float
    force: Callable[[Array], Array]
    force_gradient: Callable[[Array], Array]
    n: int = 8
    R: Array = field(init=False, repr=False)
    m: int = field(init=False)

    def __post_init__(self) -> None:
        r = np.asarray(self.R1, dtype=np.float64)
        m = r.shape[0] if r.ndim else 1
        r = _sym_matrix(r, m, "R1")
        r2 = float(self.R2)
        if not (np.isfinite(r2) and r2 >= 0):
            raise ValueError(f"R2 must be finite and >= 0, got {self.R2!r}")
        if int(self.n) != self.n or self.n < 1:
            raise ValueError(f"n must be a positive integer, got {self.n!r}")
        object.__setattr__(self, "R1", r)
        object.__setattr__(self, "R", r)
        object.__setattr__(self, "R2", r2)
        object.__setattr__(self, "n", int(self.n))
        object.__setattr__(self, "m", m)

    def terms(self, x: Array, u: Array, t: Array | float, x_ref: Array | None = None) -> dict[str, Array]:
        """``{"tracking": R2 F(x)^2, "control": u^T R1 u}``, each ``(...)``; ``t`` and ``x_ref`` are unused
        (the signature of :meth:`QuadraticRunningCost.terms`)."""
        f = np.asarray(self.force(np.asarray(x, dtype=np.float64)), dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        return {"tracking": self.R2 * f * f, "control": _quad(u, self.R1)}  # eq. (39)

    def cost(self, x: Array, u: Array, t: Array | float) -> Array:
        """``(..., n), (..., m) -> (...)`` (leading dimensions broadcast)."""
        terms = self.terms(x, u, t)
        return terms["tracking"] + terms["control"]

    def derivatives(self, x: Array, u: Array, t: Array | float) -> RunningDerivatives:
        x = np.asarray(x, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        f = np.asarray(self.force(x), dtype=np.float64)
        g = np.asarray(self.force_gradient(x), dtype=np.float64)  # (..., n)
        batch = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
        n, m = self.n, self.m
        return RunningDerivatives(
            l_x=np.broadcast_to(2.0 * self.R2 * f[..., None] * g, batch + (n,)),
            l_u=np.broadcast_to(2.0 * u @ self.R1, batch + (m,)),
            l_xx=np.broadcast_to(2.0 * self.R2 * g[..., :, None] * g[..., None, :], batch + (n, n)),  # Gauss-Newton
            l_uu=np.broadcast_to(2.0 * self.R1, batch + (m, m)),
            l_ux=np.zeros(batch + (m, n)),
        )


@dataclass(frozen=True, eq=False)
class WindowedRunningCost:
    """``h(x, u, t) = base(x, u, t) + [t_from <= t < t_to] extra(x)``: a running cost plus a state cost charged per
    second inside a time window (absolute times, as the running costs are evaluated).

    A planner's shaping term rather than a task's: e.g. the MACCEPA swing recipe's approach cost, the gripper's
    speed squared over the last 50 ms of each swing (:class:`planners.recipes.SwingRecipe`), so that the plan
    arrives slowly on the bar and a grasp at the closest approach, a few ms off the planned instant, costs what
    the plan expects. :meth:`derivatives` adds ``extra``'s (``l_x``, ``l_xx``; a Gauss-Newton ``l_xx`` stays PSD)
    inside the window.

    Attributes:
        base: the running cost outside the window and under it.
        extra: the state cost added inside the window (per second: it is integrated like ``base``).
        t_from, t_to: the window (s), ``t_from < t_to``.
    """

    base: RunningCost
    extra: StateCost
    t_from: float
    t_to: float

    def __post_init__(self) -> None:
        a, b = float(self.t_from), float(self.t_to)
        if not (np.isfinite(a) and np.isfinite(b) and a < b):
            raise ValueError(f"the window must be finite with t_from < t_to, got ({self.t_from!r}, {self.t_to!r})")
        object.__setattr__(self, "t_from", a)
        object.__setattr__(self, "t_to", b)

    def _inside(self, t: Array | float) -> Array:
        t = np.asarray(t, dtype=np.float64)
        return ((t >= self.t_from) & (t < self.t_to)).astype(np.float64)

    def cost(self, x: Array, u: Array, t: Array | float) -> Array:
        """``(..., n), (..., m), (...) -> (...)``."""
        return self.base.cost(x, u, t) + self._inside(t) * self.extra.cost(x)

    def derivatives(self, x: Array, u: Array, t: Array | float) -> RunningDerivatives:
        d = self.base.derivatives(x, u, t)
        w = self._inside(t)
        l_x, l_xx = self.extra.derivatives(x)
        return RunningDerivatives(d.l_x + w[..., None] * l_x, d.l_u, d.l_xx + w[..., None, None] * l_xx, d.l_uu,
                                  d.l_ux)  # fmt: skip
