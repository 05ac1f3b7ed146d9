"""Tasks: what the robot is asked to do, as the papers' costs. Shared by envs and planners.

An env exposes its task as ``env.unwrapped.task``; a planner builds its optimal-control problem
from ``env.unwrapped.model`` and this object, so both optimise and score the same cost.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np

from vsa_envs.costs import QuadraticRunningCost, QuadraticStateCost, SpringForceRunningCost, TaskSpaceStateCost
from vsa_envs.models.hybrid import Array
from vsa_envs.primitives import PeriodicPrimitive

__all__ = [
    "PAPER1_BAR_DISTANCE",
    "PAPER1_BRACHIATION_P_T",
    "PAPER2_BAR_DISTANCES",
    "PAPER2_BRACHIATION_Q",
    "PAPER2_HOPPER_Q_T1",
    "PAPER2_HOPPER_Q_TF",
    "PAPER2_HOPPER_R",
    "PAPER2_HOPPER_TIMES",
    "MultiPhaseTask",
    "PeriodicTrackingTask",
    "TaskPhase",
    "brachiation_swingup_task",
    "brachiation_task",
    "gripper_cost",
    "hanging_between_bars",
    "hopper_gait",
    "hopper_task",
    "maccepa_brachiation_task",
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

    def features(self, t: Array | float) -> Array:
        """The reference's observation features ``[sin phi, cos phi, y, y']`` at times ``t``: ``(..., 4)`` (the
        phase ``phi`` of the oscillator, paper 1 eq. 5, and the reference, eq. 6)."""
        phase = self.reference.phase(t)
        return np.concatenate([np.stack([np.sin(phase), np.cos(phase)], axis=-1), self.x_ref(t)], axis=-1)

    def feature_bounds(self) -> tuple[Array, Array]:
        """Exact bounds of :meth:`features`: ``|y|`` and ``|y'|`` of the Fourier primitive (paper 1 eqs. 2-4)."""
        ref = self.reference
        theta = np.abs(np.asarray(ref.theta))
        k = np.arange(1, ref.n_harmonics + 1)
        harmonics = theta[1 : ref.n_harmonics + 1] + theta[ref.n_harmonics + 1 :]
        y_max = abs(ref.offset) + abs(ref.amplitude) * float(theta.sum())
        ydot_max = abs(ref.amplitude) * ref.omega * float(k @ harmonics)
        return np.array([-1.0, -1.0, -y_max, -ydot_max]), np.array([1.0, 1.0, y_max, ydot_max])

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
        ignored: transitions leaving ``mode`` whose guards an event-based env does not watch in this phase,
            because they do not describe it (a ladder's grasps of the bars that are not the next one: the guard
            of ``grasp_k`` tests the gripper against bar ``k`` relative to the current handhold). Every other
            transition leaving ``mode`` is watched, and one the phase does not expect ends the episode
            (``"unexpected_event"``) unless it is ``allowed``.
        allowed: transitions that may fire during this phase without ending it (reported in
            ``info["events"]``, the phase goes on).
    """

    mode: int
    duration: float
    running_cost: QuadraticRunningCost
    via_cost: QuadraticStateCost | None = None
    transition: int | None = None
    ignored: tuple[int, ...] = ()
    allowed: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise ValueError(f"TaskPhase.duration must be positive and finite, got {self.duration!r}")
        object.__setattr__(self, "duration", float(self.duration))
        object.__setattr__(self, "mode", int(self.mode))
        for name in ("ignored", "allowed"):
            ks = tuple(int(k) for k in getattr(self, name))
            if any(k < 0 for k in ks) or (self.transition is not None and int(self.transition) in ks):
                raise ValueError(f"TaskPhase.{name} must be transition indices other than the phase's own, "
                                 f"got {getattr(self, name)!r}")
            object.__setattr__(self, name, ks)


@dataclass(frozen=True, eq=False)
class MultiPhaseTask:
    """A movement through a known sequence of phases (paper 2 Sec. II, eq. 12)::

        J = phi(x(T_f)) + sum_j psi_j(x(T_j^-)) + int h(x, u, t) dt + w_T T_f + sum_j w_j (T_{j+1} - T_j)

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
        phase_time_weights: per-phase weights ``w_j`` of a time cost ``sum_j w_j (T_{j+1} - T_j)`` on the
            phase durations, shape (P,), in addition to ``time_weight``; ``None``: none. Paper 2 eq. 39's
            ``w_T T_1`` (the swing-up's time only) is ``(w_T, 0, ..., 0)``. It is *not* part of
            :meth:`final_cost` (which only knows ``T_f``): an env charges :meth:`phase_time_cost` when each
            phase ends (at its event, its scheduled instant, the episode's end, or a failure, with the time
            the phase lasted); a planner uses :attr:`time_weights` (e.g.
            ``planners.TemporalOptions(time_weights=task.time_weights)``).
        final_transition: the model transition whose event completes the last phase (e.g. the last grasp of
            a brachiation task), or ``None``. The task's last phase has no ``transition`` (nothing follows it),
            so the planner optimises a fixed final time with ``phi`` at ``T_f``; an event-based env ends the
            episode at this event instead of reporting it as unexpected, charging :meth:`final_cost` on the
            pre-event state.
        cycle: the number of phases of one cycle when the task repeats a cycle (a gait: flight and stance,
            2), else ``None``. Phases ``j`` and ``j + cycle`` then have the same mode, duration, costs and
            transition; a planner plans :meth:`first_cycle` and an agent runs that plan cycle after cycle
            (plan phase ``j % cycle``).
    """

    phases: tuple[TaskPhase, ...]
    x0: Array
    dt: float
    terminal_cost: QuadraticStateCost | None = None
    time_weight: float = 0.0
    timeout_factor: float = 2.0
    phase_time_weights: tuple[float, ...] | None = None
    final_transition: int | None = None
    cycle: int | None = None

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
        if self.phase_time_weights is not None:
            w = np.asarray(self.phase_time_weights, dtype=np.float64).reshape(-1)
            if w.shape != (len(phases),) or not np.all(np.isfinite(w)) or np.any(w < 0):
                raise ValueError(f"phase_time_weights must be {len(phases)} finite numbers >= 0, "
                                 f"got {self.phase_time_weights!r}")
            object.__setattr__(self, "phase_time_weights", tuple(float(v) for v in w))
        if self.final_transition is not None:
            if int(self.final_transition) != self.final_transition or self.final_transition < 0:
                raise ValueError(f"final_transition must be a transition index >= 0, got {self.final_transition!r}")
            object.__setattr__(self, "final_transition", int(self.final_transition))
        if self.cycle is not None:
            c = self.cycle
            if int(c) != c or not 1 <= c <= len(phases) or len(phases) % c:
                raise ValueError(f"cycle must divide the {len(phases)} phases, got {c!r}")
            object.__setattr__(self, "cycle", int(c))

    def first_cycle(self) -> MultiPhaseTask:
        """The task of one cycle (the first ``cycle`` phases, ending like the whole task: its terminal cost and
        final transition): what a planner optimises for a repeating task; the task itself if it has no cycle."""
        if self.cycle is None or self.cycle == self.n_phases:
            return self
        head = list(self.phases[: self.cycle])
        head[-1] = replace(head[-1], via_cost=self.phases[-1].via_cost, transition=None)
        w = None if self.phase_time_weights is None else self.phase_time_weights[: self.cycle]
        return replace(self, phases=tuple(head), phase_time_weights=w, cycle=None)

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

    @property
    def time_weights(self) -> Array:
        """All time-cost weights per phase duration, ``time_weight + phase_time_weights``, shape (P,): the time
        cost is ``time_weights @ durations`` (``w_T T_f = sum_j w_T (T_{j+1} - T_j)``)."""
        w = np.full(self.n_phases, float(self.time_weight))
        if self.phase_time_weights is not None:
            w += np.asarray(self.phase_time_weights)
        return w

    def time_cost(self, durations: Any) -> float:
        """The whole time cost for phase durations ``(P,)`` (s): ``time_weights @ durations``."""
        d = np.asarray(durations, dtype=np.float64).reshape(-1)
        if d.shape != (self.n_phases,):
            raise ValueError(f"need {self.n_phases} durations, got {d.shape}")
        return float(self.time_weights @ d)

    def phase_time_cost(self, phase: int, duration: float) -> float:
        """``w_phase * duration``, the per-phase time cost (:attr:`phase_time_weights`) of phase ``phase``
        having lasted ``duration`` s; 0 without per-phase weights. ``time_weight``'s ``w_T T_f`` is not in it
        (:meth:`final_cost` charges that)."""
        if self.phase_time_weights is None:
            return 0.0
        return self.phase_time_weights[phase] * float(duration)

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


# ---------------------------------------------------------------------------------------------- brachiation
#: paper 1's bar spacing (m), models.md §2.3 (S1)
PAPER1_BAR_DISTANCE = 1.2
#: paper 1's gripper weight ``P_T`` on ``[r, r']`` (not in the paper; models.md §2.3's checked choice, A)
PAPER1_BRACHIATION_P_T = (1e3, 1e3, 1e2, 1e2)
#: paper 2's bar distances ``d_1..d_4`` (m): swing-up, then three locomotion swings (models.md §3.4, S2)
PAPER2_BAR_DISTANCES = (0.45, 0.40, 0.42, 0.44)
#: paper 2's via-point and terminal weights ``Q_Tj = Q_Tf`` on ``[r, r']`` (not in the paper; models.md §3.4, A)
PAPER2_BRACHIATION_Q = (1e4, 1e4, 1e2, 1e2)


def _grasps(model: Any, n: int | None) -> tuple[int, ...]:
    """Indices of ``grasp_1..grasp_n`` in ``model.transitions`` (``n = None``: every ``grasp_j`` in order)."""
    names = {tr.name for tr in model.transitions}
    if n is None:
        n = 0
        while f"grasp_{n + 1}" in names:
            n += 1
    if int(n) != n or n < 1:
        raise ValueError(f"need at least one bar, got n_bars = {n!r}")
    missing = [f"grasp_{j}" for j in range(1, int(n) + 1) if f"grasp_{j}" not in names]
    if missing:
        raise ValueError(f"{type(model).__name__} has no transitions {missing} (it has {sorted(names)})")
    return tuple(model.transition_index(f"grasp_{j}") for j in range(1, int(n) + 1))


def _bar_targets(model: Any, grasps: Sequence[int], distances: Any, default: Sequence[float]) -> Array:
    """Bar positions ``(d_j, h_j)`` (m) of the grasps, shape (K, 2): the model's own ``bar_position`` where it
    has one (``distances``, if given, must agree with it), else ``distances`` (default ``default``) at h = 0."""
    K = len(grasps)
    given = None
    if distances is not None:
        given = np.asarray(distances, dtype=np.float64).reshape(-1)
        if given.shape != (K,) or not np.all(np.isfinite(given)) or np.any(given <= 0):
            raise ValueError(f"distances must be {K} positive numbers (m), got {distances!r}")
    if hasattr(model, "bar_position"):
        bars = np.array([np.asarray(model.bar_position(k), dtype=np.float64).reshape(2) for k in grasps])
        if given is not None and not np.allclose(bars[:, 0], given, rtol=0, atol=1e-12):
            raise ValueError(f"distances {tuple(given)} differ from the model's bars {tuple(bars[:, 0])}")
        return bars
    d = np.asarray(default, dtype=np.float64).reshape(-1) if given is None else given
    if d.size == 1:
        d = np.repeat(d, K)
    if d.shape != (K,):
        raise ValueError(f"need {K} bar distances, got {d.shape}")
    return np.stack([d, np.zeros(K)], axis=-1)


def gripper_cost(model: Any, mode: int, bar: Any, W: Any) -> TaskSpaceStateCost:
    """The gripper cost ``(y(x) - y*)^T W (y(x) - y*)`` on ``y = [r, r'] = model.gripper(mode, x)`` with the
    target ``y* = [d, h, 0, 0]``: the free gripper on the bar ``bar = (d, h)`` (or ``d`` alone, ``h = 0``), at
    rest (paper 1's terminal cost, paper 2 eq. 39's ``Q_Tj`` terms). ``W``: (4, 4), a diagonal or a scalar."""
    b = np.asarray(bar, dtype=np.float64).reshape(-1)
    b = np.r_[b, 0.0] if b.size == 1 else b
    if b.shape != (2,):
        raise ValueError(f"bar must be d or (d, h), got {bar!r}")
    return TaskSpaceStateCost(
        functools.partial(model.gripper, int(mode)),
        functools.partial(model.gripper_jacobian, int(mode)),
        W,
        np.r_[b, 0.0, 0.0],
    )


def hanging_between_bars(model: Any, distance: float, mode: int = 0, n_iter: int = 50) -> Array:
    """The state at rest with the robot hanging from the current bar (origin) and its free gripper on the
    previous bar at ``(-distance, 0)``: ``x = [q1, q2, 0, ...]``, shape (n,), elbow ``q2 < 0`` (models.md §2.3:
    ``q0 = (-arcsin(d / 2l), -(pi - 2 arcsin(d / 2l)))`` for equal links, ``(-0.6435, -1.8546)`` at d = 1.2 m,
    l = 1 m). Solved by Newton's method on ``model.gripper``'s position (any link lengths), from the
    equal-link posture with ``l1 + l2 = |r|`` hanging straight down."""
    n = model.state_dim
    x = np.zeros(n)
    reach = -float(model.gripper(mode, x)[1])
    s = float(distance) / reach
    if not 0 < s < 1:
        raise ValueError(f"the previous bar at {distance} m is out of reach ({reach} m)")
    target = np.array([-float(distance), 0.0])
    x[0], x[1] = -np.arcsin(s), -(np.pi - 2.0 * np.arcsin(s))
    for _ in range(n_iter):
        res = model.gripper(mode, x)[:2] - target
        if np.abs(res).max() < 1e-14:
            break
        jac = model.gripper_jacobian(mode, x)[:2, :2]
        x[:2] -= np.linalg.solve(jac, res)
    if not np.abs(model.gripper(mode, x)[:2] - target).max() < 1e-10 or not x[1] < 0:
        raise ValueError(f"no hanging posture with the free gripper at {tuple(target)} (reach {reach} m)")
    return x


def _check_against_model(model: Any, task: MultiPhaseTask) -> MultiPhaseTask:
    """The task's modes and transitions must be the model's (as :class:`planners.HybridProblem` checks)."""
    if task.state_dim != model.state_dim:
        raise ValueError(f"x0 has {task.state_dim} entries, the model's state {model.state_dim}")
    for j, ph in enumerate(task.phases):
        model.check_mode(ph.mode)
        if ph.transition is not None:
            tr = model.transitions[ph.transition]
            if tr.source != ph.mode or tr.target != task.phases[j + 1].mode:
                raise ValueError(f"phase {j}: {tr.name!r} goes {tr.source} -> {tr.target}, the phases "
                                 f"{ph.mode} -> {task.phases[j + 1].mode}")
    if task.final_transition is not None and model.transitions[task.final_transition].source != task.phases[-1].mode:
        raise ValueError("the final transition must leave the last phase's mode")
    return task


def _swing_task(model: Any, durations: Sequence[float], modes: Sequence[int], grasps: Sequence[int],
                bars: Array, running: Sequence[Any], W: Any, x0: Array, dt: float, **kw: Any) -> MultiPhaseTask:
    """One phase per swing ``j`` (mode ``modes[j]``, running cost ``running[j]``): the gripper cost on bar ``j``
    is the via-point cost charged at the grasp ``T_j^-`` (transition ``grasps[j]``), and for the last swing the
    terminal cost at ``T_f``; the last grasp is the task's ``final_transition``."""
    K = len(durations)
    trs = model.transitions
    # the grasps of the other bars leaving the swing's mode are not watched: their guards test other bars
    others = [tuple(k for k in range(len(trs)) if k != grasps[j] and trs[k].source == modes[j]) for j in range(K)]
    phases = tuple(
        TaskPhase(modes[j], durations[j], running[j],
                  via_cost=gripper_cost(model, modes[j], bars[j], W) if j < K - 1 else None,
                  transition=grasps[j] if j < K - 1 else None, ignored=others[j])
        for j in range(K)
    )
    terminal = gripper_cost(model, modes[-1], bars[-1], W)
    task = MultiPhaseTask(phases, x0, dt, terminal_cost=terminal, final_transition=grasps[-1], **kw)
    return _check_against_model(model, task)


def brachiation_task(
    model: Any,
    T: float = 1.421,
    dt: float = 0.01,
    P_T: Any = PAPER1_BRACHIATION_P_T,
    R: float = 0.1,
    n_bars: int | None = None,
    x0: Array | None = None,
    distances: Any = None,
) -> MultiPhaseTask:
    """Paper 1 Sec. III-B, locomotion (models.md §2.3): swing to the next bar in ``T`` seconds,
    ``J = (y(T) - y*)^T P_T (y(T) - y*) + int_0^T R u^2 dt`` with ``y = [r, r']`` the free gripper
    (``model.gripper(0, x)``) and ``y* = [d, 0, 0, 0]``.

    One phase per bar, all in mode 0: phase ``j`` runs ``T`` s with the running cost ``R u^2``
    (:class:`~vsa_envs.costs.QuadraticRunningCost` with ``Q = 0``) and ends at ``grasp_{j+1}``, with the gripper
    cost on bar ``j+1`` as its via-point cost. The last swing's grasp ends the task: its phase has no
    ``transition`` (nothing follows), the gripper cost is the task's ``terminal_cost`` (charged at ``T_f``, as in
    the paper's fixed-``T`` problem and as :func:`planners.individual.phase_problem` expects), and the grasp is
    the task's ``final_transition`` (an event-based env ends the episode there). A one-bar task (the paper's) is
    thus ``phases = (TaskPhase(0, T, R u^2),)``, ``terminal_cost = gripper cost``, ``final_transition = grasp_1``.

    Weights: ``T = 1.421`` s is paper 1's optimum (S1); ``R = 0.1`` and ``P_T = diag(1e3, 1e3, 1e2, 1e2)`` are
    **not in the paper**: models.md §2.3's values (A, checked to reproduce S1's J(T) to a few per cent).

    Args:
        model: a brachiator with ``gripper(mode, x) (..., 4)``, ``gripper_jacobian(mode, x) (..., 4, n)`` and
            transitions ``grasp_1..grasp_K`` (e.g. :class:`vsa_envs.models.brachiation.TorqueBrachiator`).
        T: duration of each swing (s).
        dt: control step (s).
        P_T: gripper weight (4, 4), a diagonal or a scalar.
        R: torque weight (1/(N m)^2 s).
        n_bars: swings (grasps) in the task; ``None``: one per ``grasp_j`` of the model.
        x0: start; default at rest hanging from the bar at the origin with the free gripper on the previous bar,
            the first spacing ``d_1`` behind (models.md §2.3: ``(-0.6435, -1.8546, 0, 0)`` at 1.2 m), computed by
            :func:`hanging_between_bars` from the model's gripper.
        distances: bar spacings (m); default: the model's ``bar_position`` (one definition of the ladder; if
            given, they must agree with it), or 1.2 m (S1) for a model without bar positions.
    """
    grasps = _grasps(model, n_bars)
    K = len(grasps)
    bars = _bar_targets(model, grasps, distances, (PAPER1_BAR_DISTANCE,))
    x0 = hanging_between_bars(model, float(bars[0, 0])) if x0 is None else np.asarray(x0, dtype=np.float64)
    n = model.state_dim
    running = QuadraticRunningCost(np.zeros((n, n)), R)  # R u^2 (paper 1 eq. 8 with Q = 0)
    return _swing_task(model, [T] * K, [0] * K, grasps, bars, [running] * K, P_T, x0, dt)


def brachiation_swingup_task(
    model: Any,
    T: float = 4.437,
    w_T: float = 10.0,
    dt: float = 0.01,
    P_T: Any = PAPER1_BRACHIATION_P_T,
    R: float = 0.1,
    x0: Array | None = None,
    distance: float | None = None,
) -> MultiPhaseTask:
    """Paper 1 Sec. III-B, swing-up (models.md §2.3): from rest hanging from one bar (``q = 0``), reach the next
    bar, ``J = (y(T) - y*)^T P_T (y(T) - y*) + int_0^T R u^2 dt + w_T T``.

    One phase in mode 0 of ``T`` s (the one-bar form of :func:`brachiation_task`: terminal gripper cost,
    ``final_transition = grasp_1``), the time cost ``w_T T`` as the task's ``time_weight`` (charged on ``T_f = T``).

    Weights: ``w_T = 10`` and ``T = 4.437`` s (the optimum) are paper 1's (S1); ``R = 0.1`` and
    ``P_T = diag(1e3, 1e3, 1e2, 1e2)`` are models.md's (A, not in the paper); the bar at 1.2 m (as in locomotion) is
    **assumed** (models.md: S1 does not state it); default ``distance``: the model's first bar, else 1.2 m.
    """
    grasps = _grasps(model, 1)
    bars = _bar_targets(model, grasps, None if distance is None else (distance,), (PAPER1_BAR_DISTANCE,))
    x0 = np.zeros(model.state_dim) if x0 is None else np.asarray(x0, dtype=np.float64)
    n = model.state_dim
    running = QuadraticRunningCost(np.zeros((n, n)), R)  # R u^2
    return _swing_task(model, [T], [0], grasps, bars, [running], P_T, x0, dt, time_weight=float(w_T))


def maccepa_brachiation_task(
    model: Any,
    times: Any = (2.073, 2.852, 3.463, 4.230),
    dt: float = 0.01,
    Q: Any = PAPER2_BRACHIATION_Q,
    R1: Any = 1e-4,
    R2: float = 1e-3,
    w_T: float = 10.0,
    x0: Array | None = None,
    distances: Any = None,
) -> MultiPhaseTask:
    """Paper 2 Sec. IV-B, eq. (39) (models.md §3.4): the MACCEPA brachiator swings up to a bar ``d_1 = 0.45`` m
    away, then swings on to bars 0.40, 0.42 and 0.44 m further::

        J = (y(T_f) - y_f*)^T Q_Tf (y(T_f) - y_f*) + sum_{j=1}^{3} (y(T_j^-) - y_j*)^T Q_Tj (y(T_j^-) - y_j*)
            + int_0^{T_f} (u^T R1 u + R2 F^2) dt + w_T T_1

    Phases ``j = 0..K-1`` (``K = len(times)``, 4 by default) in modes 0, 1, 0, 1 (``set_1`` / ``set_2``, the
    link set flips at each grasp), ending at ``grasp_1..grasp_{K-1}``; running cost
    :class:`~vsa_envs.costs.SpringForceRunningCost` on ``model.spring_force(mode, x)``; via-point costs
    :func:`gripper_cost` on ``y = model.gripper(mode, x)`` with ``y_j* = (d_j, 0, 0, 0)`` at each grasp, and the
    terminal cost on the last bar at ``T_f`` (the last grasp, ``grasp_K``, is ``final_transition``).

    The time cost is ``w_T T_1``, the swing-up's duration only (paper 2 eq. 39), not ``w_T T_f``: it is the task's
    ``phase_time_weights = (w_T, 0, ..., 0)`` (``time_weight = 0``); the env charges
    :meth:`MultiPhaseTask.phase_time_cost` when phase 0 ends, a planner passes ``task.time_weights``.

    Weights: ``times`` are paper 2's optimised ``T_1, T_2, T_3, T_f`` (S2); the distances are S2's (bars at one
    height: A); ``Q_Tj = Q_Tf = diag(1e4, 1e4, 1e2, 1e2)``, ``R1 = 1e-4 I``, ``R2 = 1e-3`` and ``w_T = 10`` are
    **not in the paper**: models.md §3.4's assumptions (``w_T = 10`` is paper 1's swing-up value); the start
    ``x0 = 0`` (hanging at rest, servos at 0) is assumed too (A). The gripper weights are Bryson's rule for a
    1 cm miss and a 0.1 m/s arrival (each costs 1): kept (assumed), because a *converged* swing-up reaches the
    bar with them (0.1 cm off, 0.006 m/s, effort 1.4 at ``T_1 = 2`` s, dt 0.05 s): a 1 cm miss costs about
    as much as the whole swing-up's effort, far more than it saves. A plan that ends centimetres off the bar
    is an iLQR stopped by its iteration limit (the swing-up needs ~250 iterations), not this optimum.

    Args:
        model: a MACCEPA brachiator with ``gripper``, ``gripper_jacobian``, ``spring_force(mode, x) (...)``,
            ``spring_force_gradient(mode, x) (..., n)`` and transitions ``grasp_j`` from mode ``(j-1) % 2`` to
            ``j % 2`` (e.g. :class:`vsa_envs.models.brachiation.MACCEPABrachiator`).
        times: ``(T_1, ..., T_f)`` (s), increasing.
        dt: control step (s).
        Q: gripper weight (4, 4), a diagonal or a scalar, at every grasp.
        R1: servo command weight, (m, m) or a scalar (times ``I_m``).
        R2: spring force weight (1/N^2).
        w_T: weight of the swing-up time ``T_1``.
        x0: start, shape (n,); default 0.
        distances: the bars ``d_j`` (m); default: the model's ``bar_position`` (if given, they must agree with it),
            or :data:`PAPER2_BAR_DISTANCES` for a model without bar positions.
    """
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    d = np.diff(np.r_[0.0, t])
    if t.size < 1 or np.any(d <= 0) or not np.all(np.isfinite(d)):
        raise ValueError(f"times must be finite and increasing from 0, got {times!r}")
    K = t.size
    grasps = _grasps(model, K)
    bars = _bar_targets(model, grasps, distances, PAPER2_BAR_DISTANCES[:K])
    m, n = model.control_dim, model.state_dim
    r1 = np.asarray(R1, dtype=np.float64)
    r1 = r1 * np.eye(m) if r1.ndim == 0 else r1
    modes = [j % 2 for j in range(K)]
    running = {
        i: SpringForceRunningCost(r1, R2, functools.partial(model.spring_force, i),
                                  functools.partial(model.spring_force_gradient, i), n=n)  # eq. (39)
        for i in set(modes)
    }
    x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=np.float64)
    w = (float(w_T),) + (0.0,) * (K - 1)  # w_T T_1 (eq. 39)
    return _swing_task(model, d, modes, grasps, bars, [running[i] for i in modes], Q, x0, dt, phase_time_weights=w)


#: paper 2 Sec. IV-C's optimised flight time ``T_1`` and cycle ``T_f`` (s)
PAPER2_HOPPER_TIMES = (0.410, 0.487)
#: ``Q_Tf`` on ``[x, y, theta, phi, r, x', y', theta', phi', r']`` (A, models.md §4.7): ``x`` advances a stride
#: and ``r, r'`` are reset at lift-off, so they get no weight
PAPER2_HOPPER_Q_TF = (0.0, 100.0, 100.0, 100.0, 0.0, 10.0, 10.0, 10.0, 10.0, 0.0)
#: ``(Q_T1,1, Q_T1,2)``: foot height and ``mu^2`` at touchdown (A, models.md §4.7)
PAPER2_HOPPER_Q_T1 = (1e4, 10.0)
#: ``R`` on ``[u1, u2, u3, u4]`` (A, models.md §4.7: "small weights on u3, u4")
PAPER2_HOPPER_R = (1e-2, 1e-5, 1e-4, 1e-10)


@functools.lru_cache(maxsize=8)
def hopper_gait(params: Any) -> Any:
    """The passive gait of ``params`` (:func:`vsa_envs.models.hopper.passive_gait`, variant B, polished),
    cached per parameter set (a pure function of the frozen params; ~3 s to compute)."""
    from vsa_envs.models.hopper import passive_gait

    return passive_gait(params, multipliers=False)


def hopper_task(
    model: Any,
    n_hops: int = 1,
    times: Any = PAPER2_HOPPER_TIMES,
    dt: float = 0.001,
    Q_T1: Any = PAPER2_HOPPER_Q_T1,
    Q_Tf: Any = PAPER2_HOPPER_Q_TF,
    R: Any = PAPER2_HOPPER_R,
    x0: Array | None = None,
) -> MultiPhaseTask:
    """Paper 2 Sec. IV-C, eqs. (44)-(45): ``n_hops`` hopping cycles from the lift-off state ``x0``::

        J = (x(T_f) - x0)^T Q_Tf (x(T_f) - x0) + Psi(x(T_1^-)) + int_0^{T_f} u^T R u dt       (44)
        Psi(x) = Q_T1,1 y_foot(x)^2 + Q_T1,2 mu(x)^2                                           (45)

    One cycle is a flight phase (mode 0, ``T_1``, ending at ``touchdown`` with ``Psi`` as its via-point cost)
    and a stance phase (mode 1, ``T_f - T_1``, ending at ``liftoff``). With ``n_hops > 1`` the cycle repeats
    (the multi-hop run of Sec. IV-C-3): each lift-off but the last charges the periodicity term as a via-point
    cost, the last lift-off (``final_transition``) the same term as the terminal cost; ``cycle = 2``, so a planner
    optimises :meth:`MultiPhaseTask.first_cycle` (paper 2's problem, the same as ``n_hops = 1``) and an agent
    runs it hop after hop.

    Weights and start: ``times`` are paper 2's optimised ``T_1 = 0.410``, ``T_f = 0.487`` s; ``Q_T1``, ``Q_Tf``
    and ``R`` are **not in the paper** (models.md §4.7's assumptions: :data:`PAPER2_HOPPER_Q_T1`,
    :data:`PAPER2_HOPPER_Q_TF`, :data:`PAPER2_HOPPER_R`); ``x0`` defaults to the lift-off state of the passive
    gait at ``x0' = 2`` m/s, ``theta0 = -6 deg`` (paper 2; models.md §4.8, :func:`hopper_gait`). ``x`` gets no
    periodicity weight, so every hop has the same target.

    Args:
        model: a hopper with ``touchdown_outputs``, ``touchdown_outputs_jacobian`` and transitions
            ``touchdown`` (0 -> 1), ``liftoff`` (1 -> 0) (:class:`vsa_envs.models.hopper.VSAHopper`).
        n_hops: cycles, >= 1.
        times: ``(T_1, T_f)`` (s) of one cycle, increasing.
        dt: control / cost step (s).
        Q_T1: ``(Q_T1,1, Q_T1,2)``.
        Q_Tf: periodicity weight, (10,) diagonal or (10, 10).
        R: control weight, (4,) diagonal or (4, 4).
        x0: lift-off start, shape (10,), in flight form (``r = r0``, ``r' = 0``).
    """
    if int(n_hops) != n_hops or n_hops < 1:
        raise ValueError(f"n_hops must be a positive integer, got {n_hops!r}")
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    if t.shape != (2,) or not (0 < t[0] < t[1]) or not np.all(np.isfinite(t)):
        raise ValueError(f"times must be (T_1, T_f) with 0 < T_1 < T_f, got {times!r}")
    n = model.state_dim
    td, lo = model.transition_index("touchdown"), model.transition_index("liftoff")
    x0 = np.asarray(hopper_gait(model.params).x0 if x0 is None else x0, dtype=np.float64)
    r = np.asarray(R, dtype=np.float64)
    running = QuadraticRunningCost(np.zeros((n, n)), np.diag(r) if r.ndim == 1 else r)  # u^T R u (eq. 44)
    touchdown = TaskSpaceStateCost(model.touchdown_outputs, model.touchdown_outputs_jacobian,
                                   np.diag(np.asarray(Q_T1, dtype=np.float64)), np.zeros(2))  # Psi (eq. 45)
    q = np.asarray(Q_Tf, dtype=np.float64)
    periodic = QuadraticStateCost(np.diag(q) if q.ndim == 1 else q, x0)  # (x(T_f) - x0)^T Q_Tf (...) (eq. 44)
    flight, stance = float(t[0]), float(t[1] - t[0])
    phases: list[TaskPhase] = []
    for k in range(int(n_hops)):
        last = k == n_hops - 1
        phases.append(TaskPhase(0, flight, running, via_cost=touchdown, transition=td))
        phases.append(TaskPhase(1, stance, running, via_cost=None if last else periodic,
                                transition=None if last else lo))  # fmt: skip
    task = MultiPhaseTask(tuple(phases), x0, dt, terminal_cost=periodic, final_transition=lo, cycle=2)
    return _check_against_model(model, task)
