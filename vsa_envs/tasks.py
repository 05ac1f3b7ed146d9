"""Tasks: what the robot is asked to do, as the papers' costs. Shared by envs and planners.

An env exposes its task as ``env.unwrapped.task``; a planner builds its optimal-control problem
from ``env.unwrapped.model`` and this object, so both optimise and score the same cost.

Only what is generic is here: :class:`PeriodicTrackingTask`, :class:`TaskPhase`, :class:`MultiPhaseTask` and
:func:`check_against_model`. Each robot's task builders and constants are beside the robot, in its env module:
:func:`~vsa_envs.envs.pendulum.pendulum_temporal_task` / :func:`~vsa_envs.envs.pendulum.pendulum_stiffness_tasks`
(:mod:`vsa_envs.envs.pendulum`), :func:`~vsa_envs.envs.linear_switching.linear_switching_task`,
:func:`~vsa_envs.envs.brachiation.brachiation_task` and its kin (:mod:`vsa_envs.envs.brachiation`),
:func:`~vsa_envs.envs.hopper.hopper_task` (:mod:`vsa_envs.envs.hopper`). The planners need none of them (they take
``env.unwrapped.task``, or a task a script builds), so nothing here imports an env.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np

from vsa_envs.costs import QuadraticRunningCost, QuadraticStateCost
from vsa_envs.models.hybrid import Array
from vsa_envs.primitives import PeriodicPrimitive

__all__ = [
    "MultiPhaseTask",
    "PeriodicTrackingTask",
    "TaskPhase",
    "check_against_model",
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
        """The task's cost of an episode failing in ``phase`` at state ``x`` at time ``t``: the via-point cost of
        the switch it missed and the final cost, both at ``x`` (how far it ended from the next target). An env
        adds its own price of every goal missed (:meth:`vsa_envs.envs.base.HybridTaskEnv.failure_charge`)."""
        ph = self.phases[phase]
        c = float(ph.via_cost.cost(x)) if ph.via_cost is not None and phase < len(self.phases) - 1 else 0.0
        return c + self.final_cost(x, t)


def check_against_model(model: Any, task: MultiPhaseTask) -> MultiPhaseTask:
    """``task``, after checking that its modes and transitions are ``model``'s (as :class:`planners.HybridProblem`
    checks): a ``ValueError`` otherwise. What every robot's task builder ends with."""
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
