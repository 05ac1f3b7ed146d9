"""Tasks: what the robot is asked to do, as the papers' costs. Shared by envs and planners.

An env exposes its task as ``env.unwrapped.task``; a planner builds its optimal-control problem
from ``env.unwrapped.model`` and this object, so both optimise and score the same cost.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from vsa_envs.costs import QuadraticRunningCost, QuadraticStateCost
from vsa_envs.models.hybrid import Array
from vsa_envs.primitives import PeriodicPrimitive

__all__ = ["PeriodicTrackingTask"]


@dataclass(frozen=True, eq=False)
class PeriodicTrackingTask:
    """Track ``x_ref = [y, y']`` of a periodic primitive with state components ``tracked``
    (paper 1 Sec. II-B): cost (7) with running cost (8) and periodicity terminal cost (9).

    Attributes:
        reference: the periodic movement primitive (eq. 2).
        Q: weight on the tracking error ``[q - y, q' - y']``, (2, 2).
        R: input weight, (m, m), physical units.
        P_T: periodicity weight of eq. (9) on the tracked components, (2, 2); 0 in the paper.
        state_dim: the model's state dimension n.
        dt: control / cost step (s); the cost integral is ``sum_k h(x_k, u_k, t_k) dt`` (paper 2 eq. 19).
        n_periods: horizon in periods of the reference.
        tracked: indices of ``(q, q')`` in the state.
        initial_extra: the state at t = 0 in the untracked components (e.g. the initial stiffness
            ``k0`` of the VSA pendulum), shape (n,) with the tracked entries ignored; ``None`` means 0.
            The task's start, ``initial_state()``, is ``x_ref(0)`` in the tracked components and this
            elsewhere, so an env and a planner built from the same task start from the same state.
    """

    reference: PeriodicPrimitive
    Q: Array
    R: Array
    state_dim: int
    dt: float = 0.01
    n_periods: float = 1.0
    P_T: Array | None = None
    tracked: tuple[int, int] = (0, 1)
    initial_extra: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.initial_extra is not None:
            extra = tuple(float(v) for v in np.asarray(self.initial_extra, dtype=np.float64).reshape(-1))
            if len(extra) != self.state_dim or not np.all(np.isfinite(extra)):
                raise ValueError(f"initial_extra must be {self.state_dim} finite numbers, got {self.initial_extra!r}")
            object.__setattr__(self, "initial_extra", extra)
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError("dt must be positive")
        if not self.n_periods > 0:
            raise ValueError("n_periods must be positive")
        sel = np.zeros((2, self.state_dim))
        sel[0, self.tracked[0]] = 1.0
        sel[1, self.tracked[1]] = 1.0
        object.__setattr__(self, "_sel", sel)
        q = np.asarray(self.Q, dtype=np.float64)
        q = np.diag(q) if q.ndim == 1 else q
        object.__setattr__(self, "Q", q)
        p = np.zeros((2, 2)) if self.P_T is None else np.asarray(self.P_T, dtype=np.float64)
        object.__setattr__(self, "P_T", np.diag(p) if p.ndim == 1 else p)
        object.__setattr__(
            self, "running_cost", QuadraticRunningCost(sel.T @ q @ sel, self.R, self.x_ref_full)
        )

    @property
    def horizon(self) -> float:
        """Duration of the task, ``n_periods * 2 pi / omega`` (s)."""
        return self.n_periods * self.reference.period

    @property
    def n_steps(self) -> int:
        """Number of control steps ``N`` in the horizon."""
        return int(round(self.horizon / self.dt))

    def x_ref(self, t: Array | float) -> Array:
        """``[y(t), y'(t)]`` (eq. 6), shape (..., 2)."""
        return self.reference.x_ref(t)

    def x_ref_full(self, t: Array | float) -> Array:
        """The reference as a full state (zeros in untracked components), shape (..., n)."""
        return self.reference.x_ref(t) @ self._sel

    def initial_state(self, extra: Array | None = None) -> Array:
        """``x0 = x_ref(0)`` in the tracked components, ``extra`` (default :attr:`initial_extra`, else 0)
        in the others."""
        if extra is None:
            extra = self.initial_extra
        x0 = np.zeros(self.state_dim) if extra is None else np.array(extra, dtype=np.float64)
        x0[list(self.tracked)] = self.x_ref(0.0)
        return x0

    def terminal_cost(self, x0: Array) -> QuadraticStateCost:
        """Eq. (9): ``(x(T) - x(0))^T P_T (x(T) - x(0))`` on the tracked components."""
        return QuadraticStateCost(self._sel.T @ self.P_T @ self._sel, np.asarray(x0, dtype=np.float64))

    def with_frequency(self, omega: float, keep_steps: bool = True) -> PeriodicTrackingTask:
        """The same task at frequency ``omega``; with ``keep_steps`` the step count ``N`` is kept
        and ``dt`` scaled (the time scaling of paper 1 eq. 19), else ``dt`` is kept."""
        dt = self.dt * self.reference.omega / omega if keep_steps else self.dt
        return replace(self, reference=self.reference.with_frequency(omega), dt=dt)
