"""Tasks: what the robot is asked to do, as the papers' costs. Shared by envs and planners.

An env exposes its task as ``env.unwrapped.task``; a planner builds its optimal-control problem
from ``env.unwrapped.model`` and this object, so both optimise and score the same cost.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np

from vsa_envs.costs import QuadraticRunningCost, QuadraticStateCost
from vsa_envs.models.hybrid import Array
from vsa_envs.primitives import PeriodicPrimitive

__all__ = [
    "PAPER1_KBAR",
    "MultiPhaseTask",
    "PeriodicTrackingTask",
    "TaskPhase",
    "linear_switching_task",
    "pendulum_stiffness_tasks",
    "pendulum_temporal_task",
]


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

    @property
    def phases(self) -> tuple[TaskPhase, ...]:
        """One phase in mode 0 over the horizon (the generic env's view of this task)."""
        return (TaskPhase(0, self.horizon, self.running_cost),)

    #: no time cost in paper 1's tracking cost (eq. 7)
    time_weight: ClassVar[float] = 0.0

    def final_cost(self, x: Array, t_final: float, x_start: Array | None = None) -> float:
        """Eq. (9) at the end of an episode that started at ``x_start``; 0 when ``P_T = 0`` (the paper)."""
        if not np.any(self.P_T) or x_start is None:
            return 0.0
        return float(self.terminal_cost(x_start).cost(x))

    def with_frequency(self, omega: float, keep_steps: bool = True) -> PeriodicTrackingTask:
        """The same task at frequency ``omega``; with ``keep_steps`` the step count ``N`` is kept
        and ``dt`` scaled (the time scaling of paper 1 eq. 19), else ``dt`` is kept."""
        dt = self.dt * self.reference.omega / omega if keep_steps else self.dt
        return replace(self, reference=self.reference.with_frequency(omega), dt=dt)


# ---------------------------------------------------------------------------------------------- multi-phase
@dataclass(frozen=True, eq=False)
class TaskPhase:
    """One phase of a multi-phase task (paper 2 eqs. 4-5, 12).

    Attributes:
        mode: the model mode ``i_j`` active in this phase.
        duration: nominal duration ``T_{j+1} - T_j`` (s), > 0: the schedule of time-based switching,
            the planner's phase length, and how long the last phase runs after it starts.
        running_cost: ``h_j(x, u, t)`` with :meth:`~vsa_envs.costs.QuadraticRunningCost.terms`.
        via_cost: ``psi_j``, charged on ``x(T_{j+1}^-)`` when the phase ends at a switch (paper 2 eq. 12);
            on the last phase it is charged on the final state.
        transition: index into ``model.transitions`` leading into the next phase; ``None`` for the last.
    """

    mode: int
    duration: float
    running_cost: QuadraticRunningCost
    via_cost: QuadraticStateCost | None = None
    transition: int | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"TaskPhase.duration must be positive and finite, got {self.duration!r}")
        object.__setattr__(self, "duration", float(self.duration))
        object.__setattr__(self, "mode", int(self.mode))


@dataclass(frozen=True, eq=False)
class MultiPhaseTask:
    """A movement through a known sequence of phases (paper 2 Sec. II, eq. 12)::

        J = phi(x(T_f)) + sum_j psi_j(x(T_j^-)) + int h(x, u, t) dt + w_T T_f

    An env scores it with event-based switching (a phase ends when the model's guard of its
    ``transition`` fires) or time-based switching (phase ``j`` ends at ``T_{j+1}``, the cumulative
    durations); the last phase ends ``duration`` seconds after it started (to the nearest control
    step). A planner turns it into a :class:`planners.HybridProblem` with
    :func:`planners.task_problem`.

    Attributes:
        phases: the phases in order; every phase but the last names a ``transition``.
        x0: initial state ``x(T_0)``, shape (n,).
        dt: control / cost step (s).
        terminal_cost: ``phi`` (paper 2 eq. 12), or ``None``.
        time_weight: ``w_T`` of the time cost ``w_T T_f`` charged at the end (0: none).
        timeout_factor: a phase with a transition that has lasted ``timeout_factor * duration`` without
            its event is a missed switch (a failure of the episode).
    """

    phases: tuple[TaskPhase, ...]
    x0: Array
    dt: float
    terminal_cost: QuadraticStateCost | None = None
    time_weight: float = 0.0
    timeout_factor: float = 2.0

    def __post_init__(self) -> None:
        phases = tuple(self.phases)
        if not phases:
            raise ValueError("a MultiPhaseTask needs at least one phase")
        for j, ph in enumerate(phases):
            if not isinstance(ph, TaskPhase):
                raise TypeError(f"phases[{j}] must be a TaskPhase, got {type(ph).__name__}")
            last = j == len(phases) - 1
            if last and ph.transition is not None:
                raise ValueError("the last phase must not have a transition")
            if not last and ph.transition is None:
                raise ValueError(f"phase {j} needs a transition into phase {j + 1}")
        object.__setattr__(self, "phases", phases)
        x0 = np.array(self.x0, dtype=np.float64).reshape(-1)
        if not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be finite, got {self.x0!r}")
        x0.flags.writeable = False
        object.__setattr__(self, "x0", x0)
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be positive, got {self.dt!r}")
        if not (np.isfinite(self.time_weight) and self.time_weight >= 0):
            raise ValueError(f"time_weight must be >= 0, got {self.time_weight!r}")
        if not self.timeout_factor > 1:
            raise ValueError(f"timeout_factor must exceed 1, got {self.timeout_factor!r}")

    @property
    def state_dim(self) -> int:
        return int(self.x0.size)

    @property
    def n_phases(self) -> int:
        return len(self.phases)

    @property
    def durations(self) -> Array:
        """Phase durations (s), shape (P,)."""
        return np.array([ph.duration for ph in self.phases])

    @property
    def switch_times(self) -> Array:
        """``T_1..T_K`` (s) of the nominal schedule (paper 2 eq. 29), shape (P-1,)."""
        return np.cumsum(self.durations)[:-1]

    @property
    def horizon(self) -> float:
        """``T_f`` of the nominal schedule (paper 2 eq. 30), s."""
        return float(self.durations.sum())

    @property
    def n_steps(self) -> int:
        """Control steps of the nominal schedule, ``round(T_f / dt)``."""
        return int(round(self.horizon / self.dt))

    @property
    def phase_steps(self) -> tuple[int, ...]:
        """Control steps of each phase, ``max(1, round(duration / dt))``."""
        return tuple(max(1, int(round(ph.duration / self.dt))) for ph in self.phases)

    def initial_state(self) -> Array:
        """``x0`` (a copy)."""
        return np.array(self.x0)

    def with_switch_times(self, times: Any) -> MultiPhaseTask:
        """The same task with the schedule ``times = (T_1, ..., T_K, T_f)`` (s), increasing."""
        t = np.asarray(times, dtype=np.float64).reshape(-1)
        if t.shape != (self.n_phases,):
            raise ValueError(f"need {self.n_phases} times (T_1..T_K, T_f), got {t.shape}")
        d = np.diff(np.r_[0.0, t])
        if np.any(d <= 0) or not np.all(np.isfinite(d)):
            raise ValueError(f"times must be finite and increasing from 0, got {t}")
        phases = tuple(replace(ph, duration=float(dj)) for ph, dj in zip(self.phases, d, strict=True))
        return replace(self, phases=phases)

    def final_cost(self, x: Array, t_final: float) -> float:
        """``phi(x(T_f)) + psi_P(x(T_f)) + w_T T_f``: what the env charges at the end."""
        c = 0.0 if self.terminal_cost is None else float(self.terminal_cost.cost(x))
        last = self.phases[-1].via_cost
        if last is not None:
            c += float(last.cost(x))
        return c + self.time_weight * float(t_final)

    def failure_cost(self, x: Array, phase: int, t: float) -> float:
        """Cost charged when an episode fails in ``phase`` at state ``x``: the via-point costs of every
        switch not reached and the final cost, all evaluated at ``x`` (a miss never pays less than
        reaching the targets from where it ended)."""
        c = sum(float(ph.via_cost.cost(x)) for ph in self.phases[phase:-1] if ph.via_cost is not None)
        return c + self.final_cost(x, t)


def linear_switching_task(
    times: Any = (1.0, 2.0, 3.0),
    dt: float = 0.01,
    via_x1: tuple[float, float] = (2.0, 5.0),
    x_final: tuple[float, float] = (-5.0, 0.0),
    via_weight: float = 500.0,
    final_weight: tuple[float, float] = (500.0, 500.0),
    R: float = 0.1,
    x0: tuple[float, float] = (0.0, 0.0),
) -> MultiPhaseTask:
    """Paper 2 Sec. IV-A, eq. (33): three phases in modes 0, 1, 2 of the linear switching system,
    via-points ``x1(T_1^-) = 2`` and ``x1(T_2^-) = 5`` (velocity free), target ``x(T_f) = (-5, 0)``,
    ``Q_Tj = 500``, ``Q_Tf = diag(500, 500)``, ``R = 0.1``, ``x0 = 0``; ``times = (T_1, T_2, T_f)``
    (Table I starts from ``(1, 2, 3)``)."""
    running = QuadraticRunningCost(np.zeros((2, 2)), R)  # R u^2 (eq. 33)
    vias = tuple(QuadraticStateCost(np.diag([via_weight, 0.0]), np.array([v, 0.0])) for v in via_x1)  # Q_Tj
    d = np.diff(np.r_[0.0, np.asarray(times, dtype=np.float64)])
    phases = (
        TaskPhase(0, d[0], running, vias[0], 0),
        TaskPhase(1, d[1], running, vias[1], 1),
        TaskPhase(2, d[2], running),
    )
    terminal = QuadraticStateCost(np.diag(np.asarray(final_weight, dtype=np.float64)), np.asarray(x_final))  # Q_Tf
    return MultiPhaseTask(phases, np.asarray(x0, dtype=np.float64), dt, terminal_cost=terminal)


# ---------------------------------------------------------------------------------------------- paper 1's tasks
#: cubic spring ``kbar`` of paper 1 eq. (33) (N m/rad^3), not given in the paper. Chosen so that the spring
#: matters at the task's amplitude without making the problem degenerate: at q = 1.5 rad, kbar q^2 = 22.5 N m/rad
#: is of the order of omega^2 = 39.5 and of g = 9.8, so the stiffness the plant needs,
#: omega^2 - g sin(q)/q - kbar q^2, swings between about 11 and 30 N m/rad over a period (strongly time-varying,
#: but positive, so a VSA can realise it); with kbar = 20 it would have to turn negative.
PAPER1_KBAR = 10.0

_PAPER1_Q = ((1000.0, 0.0), (0.0, 1000.0))


def pendulum_temporal_task(n_steps: int) -> PeriodicTrackingTask:
    """Paper 1 Sec. III-A-1 at omega = 1: ``y = 0.5 sin(t)``, ``Q = diag(1000, 1000)``, ``R = 0.1``, ``P_T = 0``,
    one period in ``n_steps`` steps (the count is kept when omega changes, eq. 19)."""
    ref = PeriodicPrimitive.sine(0.5, 1.0)
    return PeriodicTrackingTask(
        ref, Q=np.array(_PAPER1_Q), R=np.array([[0.1]]), state_dim=2, dt=2 * np.pi / n_steps, P_T=np.zeros(2)
    )


def pendulum_stiffness_tasks(dt: float = 0.01) -> tuple[PeriodicTrackingTask, PeriodicTrackingTask]:
    """Paper 1 Sec. III-A-2/3: ``y = 1.5 sin(2 pi t)``, one period; the augmented task (R on ``[u, k']``,
    for the VSA pendulum's state ``[q, q', k]``) and the plain one (R on ``u``, a fixed spring)."""
    ref = PeriodicPrimitive.sine(1.5, 2 * np.pi)
    aug = PeriodicTrackingTask(ref, Q=np.array(_PAPER1_Q), R=np.diag([0.1, 1e-4]), state_dim=3, dt=dt)
    plain = PeriodicTrackingTask(ref, Q=np.array(_PAPER1_Q), R=np.array([[0.1]]), state_dim=2, dt=dt)
    return aug, plain
