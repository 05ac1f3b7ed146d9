"""Multi-phase optimal-control problems with time-based switching (paper 2 Sec. II, eq. 12).

A :class:`HybridProblem` is a known sequence of :class:`Phase` objects. Phase ``j`` runs model mode
``i_j`` for ``N_j`` steps of length ``dt_j`` starting at the switching instant ``T_j``; at its end the
via-point cost ``psi_j(x(T_{j+1}^-))`` is charged and the jump map of ``transition`` gives the first
state of phase ``j+1``. The composite cost (paper 2 eq. 12, discretised as eq. 19) is::

    J = phi(x_N) + sum_j psi_j(x^-_j) + sum_j sum_{k in phase j} h_j(x_k, u_k, t_k) dt_j

with ``t_k`` the absolute time of step ``k``. The problem holds the very model and cost objects of
``vsa_envs``; nothing here restates a dynamics equation or a cost.

Step indexing (``N = sum_j N_j`` steps, ``N + 1`` nodes): phase ``j`` owns steps
``k_j <= k < k_{j+1}`` (``k_0 = 0``, ``k_P = N``, :attr:`HybridProblem.phase_starts`); node ``k_j`` of a
later phase holds the post-jump state ``x(T_j^+)``; the pre-jump states ``x(T_j^-)`` are kept apart.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from vsa_envs.costs import RunningCost, StateCost
from vsa_envs.models.hybrid import Array, HybridModel
from vsa_envs.tasks import MultiPhaseTask, PeriodicTrackingTask

__all__ = ["HybridProblem", "Phase", "multiphase_problem", "planned_task", "task_problem", "tracking_problem"]

INTEGRATORS = ("rk4", "euler")


@dataclass(frozen=True, eq=False)
class Phase:
    """One phase of a time-based switching schedule (paper 2 eqs. 4-5).

    Attributes:
        mode: index of the model mode ``i_j`` active in this phase.
        n_steps: number of control steps ``N_j`` (> 0).
        dt: step length ``dt_j`` (s, > 0); the phase lasts ``N_j dt_j``.
        running_cost: ``h(x, u, t)``, evaluated at the absolute step times and integrated as
            ``sum h dt_j`` (eq. 19).
        via_cost: optional ``psi_j`` charged on the state at the end of the phase, before the jump
            (on the last phase it is charged on the final state, in addition to the terminal cost).
        transition: index into ``model.transitions`` whose jump map leads into the next phase;
            ``None`` for the last phase.
    """

    mode: int
    n_steps: int
    dt: float
    running_cost: RunningCost
    via_cost: StateCost | None = None
    transition: int | None = None

    def __post_init__(self) -> None:
        if int(self.n_steps) != self.n_steps or self.n_steps < 1:
            raise ValueError(f"Phase.n_steps must be a positive integer, got {self.n_steps}")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"Phase.dt must be positive and finite, got {self.dt}")
        object.__setattr__(self, "n_steps", int(self.n_steps))
        object.__setattr__(self, "dt", float(self.dt))

    @property
    def duration(self) -> float:
        """``N_j dt_j`` (s)."""
        return self.n_steps * self.dt


@dataclass(frozen=True, eq=False)
class HybridProblem:
    """A multi-phase problem: model, phases, terminal cost ``phi``, ``x0``, ``t0`` and control box.

    Attributes:
        model: the hybrid model (one fixed state size in every mode).
        phases: the phases in order; every phase but the last names a ``transition`` whose source is
            its mode and whose target is the next phase's mode.
        x0: initial state, shape (n,).
        terminal_cost: ``phi(x_N)``; ``None`` means no terminal cost.
        t0: ``T_0`` (s), the absolute time of step 0.
        u_min, u_max: control box, shape (m,) (``-inf`` / ``inf`` entries are unbounded); ``None``
            means unbounded.
        integrator: ``"rk4"`` (default; Jacobians of the discrete RK4 map) or ``"euler"`` (paper 2
            eq. 17).
        jump_linearization: the jump Jacobian the returned feedback gains are computed with:
            ``"time"`` (default; ``Gamma``, eq. 18, time-based switching as in the papers) or
            ``"saltation"`` (the saltation matrix ``Xi`` of state-triggered switching,
            :func:`vsa_envs.sim.saltation_matrix`, with the control of the step that ends at the
            jump). The nominal, its rollouts and iterations stay time-based (``Gamma``).
    """

    model: HybridModel
    phases: tuple[Phase, ...]
    x0: Array
    terminal_cost: StateCost | None = None
    t0: float = 0.0
    u_min: Array | None = None
    u_max: Array | None = None
    integrator: str = "rk4"
    jump_linearization: str = "time"
    phase_starts: Array = field(init=False, repr=False)

    def __post_init__(self) -> None:
        model = self.model
        phases = tuple(self.phases)
        if not phases:
            raise ValueError("a HybridProblem needs at least one phase")
        object.__setattr__(self, "phases", phases)
        n, m = model.state_dim, model.control_dim
        x0 = np.array(self.x0, dtype=np.float64).reshape(-1)
        if x0.shape != (n,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be a finite vector of length {n}, got {self.x0!r}")
        x0.flags.writeable = False
        object.__setattr__(self, "x0", x0)
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {self.integrator!r}")
        if self.jump_linearization not in ("time", "saltation"):
            raise ValueError(f"jump_linearization must be 'time' or 'saltation', got {self.jump_linearization!r}")
        for j, ph in enumerate(phases):
            model.check_mode(ph.mode)
            last = j == len(phases) - 1
            if last:
                if ph.transition is not None:
                    raise ValueError("the last phase must not have a transition")
                continue
            if ph.transition is None:
                raise ValueError(f"phase {j} needs a transition into phase {j + 1}")
            if not 0 <= ph.transition < len(model.transitions):
                raise ValueError(f"phase {j}: transition {ph.transition} out of range")
            tr = model.transitions[ph.transition]
            if tr.source != ph.mode or tr.target != phases[j + 1].mode:
                raise ValueError(
                    f"phase {j}: transition {tr.name!r} goes {tr.source} -> {tr.target}, "
                    f"but the phases go {ph.mode} -> {phases[j + 1].mode}"
                )
        for name in ("u_min", "u_max"):
            v = getattr(self, name)
            if v is not None:
                v = np.array(np.broadcast_to(np.asarray(v, dtype=np.float64), (m,)))
                if np.any(np.isnan(v)):
                    raise ValueError(f"{name} must not contain NaN")
                v.flags.writeable = False
                object.__setattr__(self, name, v)
        if self.u_min is not None and self.u_max is not None and np.any(self.u_min > self.u_max):
            raise ValueError("u_min must not exceed u_max")
        starts = np.concatenate([[0], np.cumsum([ph.n_steps for ph in phases])]).astype(np.int64)
        starts.flags.writeable = False
        object.__setattr__(self, "phase_starts", starts)
        steps = np.repeat([ph.dt for ph in phases], [ph.n_steps for ph in phases])
        t = self.t0 + np.concatenate([[0.0], np.cumsum(steps)])
        t.flags.writeable = False
        object.__setattr__(self, "_times", t)

    # --- sizes -----------------------------------------------------------------------------------
    @property
    def n_phases(self) -> int:
        return len(self.phases)

    @property
    def n_steps(self) -> int:
        """Total number of control steps ``N``."""
        return int(self.phase_starts[-1])

    @property
    def state_dim(self) -> int:
        return self.model.state_dim

    @property
    def control_dim(self) -> int:
        return self.model.control_dim

    @property
    def has_bounds(self) -> bool:
        lo, hi = self.u_min, self.u_max
        return bool((lo is not None and np.any(np.isfinite(lo))) or (hi is not None and np.any(np.isfinite(hi))))

    def bounds(self) -> tuple[Array, Array]:
        """``(u_min, u_max)`` as (m,) arrays with ``-inf`` / ``inf`` for unbounded entries."""
        m = self.control_dim
        lo = np.full(m, -np.inf) if self.u_min is None else np.array(self.u_min)
        hi = np.full(m, np.inf) if self.u_max is None else np.array(self.u_max)
        return lo, hi

    # --- time grid (paper 2 eqs. 29-30) ----------------------------------------------------------
    @property
    def dts(self) -> Array:
        """Per-phase step lengths ``dt_j``, shape (P,)."""
        return np.array([ph.dt for ph in self.phases])

    @property
    def durations(self) -> Array:
        """Per-phase durations ``N_j dt_j`` (s), shape (P,)."""
        return np.array([ph.duration for ph in self.phases])

    @property
    def switch_times(self) -> Array:
        """Switching instants ``T_1..T_K`` (eq. 29), shape (P-1,)."""
        return self.t0 + np.cumsum(self.durations)[:-1]

    @property
    def t_final(self) -> float:
        """Final time ``T_f`` (eq. 30)."""
        return float(self.t0 + self.durations.sum())

    def step_dt(self) -> Array:
        """Step length of every step, shape (N,)."""
        return np.repeat(self.dts, [ph.n_steps for ph in self.phases])

    def times(self) -> Array:
        """Absolute time of every node, shape (N+1,) (read-only); node ``k_j`` is the instant ``T_j``."""
        return self._times

    def step_modes(self) -> Array:
        """Active mode of every step, shape (N,)."""
        return np.repeat([ph.mode for ph in self.phases], [ph.n_steps for ph in self.phases]).astype(np.int64)

    def phase_slices(self) -> list[slice]:
        """Step slice of each phase."""
        s = self.phase_starts
        return [slice(int(s[j]), int(s[j + 1])) for j in range(self.n_phases)]

    # --- variants --------------------------------------------------------------------------------
    def with_dts(self, dts: Sequence[float]) -> HybridProblem:
        """The same problem with new step lengths ``dt_j`` (step counts kept)."""
        dts = np.asarray(dts, dtype=np.float64).reshape(-1)
        if dts.shape != (self.n_phases,):
            raise ValueError(f"need {self.n_phases} step lengths, got {dts.shape}")
        return replace(self, phases=tuple(replace(ph, dt=float(d)) for ph, d in zip(self.phases, dts, strict=True)))

    def with_time_scaling(self, beta: Sequence[float]) -> HybridProblem:
        """Paper 2 eq. (27): ``dt'_j = dt_j / beta_j`` for every phase."""
        beta = np.asarray(beta, dtype=np.float64).reshape(-1)
        if beta.shape != (self.n_phases,) or np.any(~np.isfinite(beta)) or np.any(beta <= 0):
            raise ValueError(f"beta must be {self.n_phases} positive numbers, got {beta}")
        return self.with_dts(self.dts / beta)

    def with_x0(self, x0: Array) -> HybridProblem:
        return replace(self, x0=x0)


def tracking_problem(
    model: HybridModel,
    task: PeriodicTrackingTask,
    x0: Array | None = None,
    integrator: str = "rk4",
    u_min: Array | None = None,
    u_max: Array | None = None,
) -> HybridProblem:
    """The one-phase problem of a :class:`~vsa_envs.tasks.PeriodicTrackingTask` (paper 1 eq. 7).

    ``N = task.n_steps`` steps of ``task.dt`` in mode 0, running cost ``task.running_cost``,
    terminal cost ``task.terminal_cost(x0)`` (eq. 9), ``t0 = 0``.

    Args:
        model: the plant (its state size must be ``task.state_dim``).
        task: the tracking task.
        x0: initial state; default ``task.initial_state()`` (on the reference, zeros elsewhere).
        integrator: ``"rk4"`` or ``"euler"``.
        u_min, u_max: optional control box.
    """
    if model.state_dim != task.state_dim:
        raise ValueError(f"model state size {model.state_dim} != task.state_dim {task.state_dim}")
    x0 = task.initial_state() if x0 is None else np.asarray(x0, dtype=np.float64)
    phase = Phase(mode=0, n_steps=task.n_steps, dt=task.dt, running_cost=task.running_cost)
    return HybridProblem(
        model=model,
        phases=(phase,),
        x0=x0,
        terminal_cost=task.terminal_cost(x0),
        integrator=integrator,
        u_min=u_min,
        u_max=u_max,
    )


def multiphase_problem(
    model: HybridModel,
    task: MultiPhaseTask,
    x0: Array | None = None,
    integrator: str = "rk4",
    u_min: Array | None = None,
    u_max: Array | None = None,
    steps_per_phase: int | Sequence[int] | None = None,
) -> HybridProblem:
    """The time-based switching problem of a :class:`~vsa_envs.tasks.MultiPhaseTask` (paper 2 eq. 12).

    Phase ``j`` gets ``N_j`` steps of ``dt_j = duration_j / N_j``: by default ``N_j = task.phase_steps[j]``
    (``round(duration_j / task.dt)``, so ``dt_j = task.dt`` when the schedule lies on the env's step grid and
    an env with ``switching="time"`` scores exactly this problem); ``steps_per_phase`` overrides the counts
    (a fixed count per phase, as paper 2's temporal optimisation keeps them). Via-point costs, jumps and
    the terminal cost are the task's; the time cost ``w_T T_f`` is not part of the iLQR cost (the temporal
    optimiser adds it, :func:`planners.temporal.time_cost`).
    """
    if model.state_dim != task.state_dim:
        raise ValueError(f"model state size {model.state_dim} != task.state_dim {task.state_dim}")
    if steps_per_phase is None:
        counts = task.phase_steps
    else:
        counts = tuple(np.broadcast_to(np.asarray(steps_per_phase, dtype=np.int64), (task.n_phases,)).tolist())
    phases = tuple(
        Phase(ph.mode, int(n), ph.duration / int(n), ph.running_cost, ph.via_cost, ph.transition)
        for ph, n in zip(task.phases, counts, strict=True)
    )
    return HybridProblem(
        model=model,
        phases=phases,
        x0=task.initial_state() if x0 is None else np.asarray(x0, dtype=np.float64),
        terminal_cost=task.terminal_cost,
        integrator=integrator,
        u_min=u_min,
        u_max=u_max,
    )


def planned_task(task: PeriodicTrackingTask | MultiPhaseTask) -> PeriodicTrackingTask | MultiPhaseTask:
    """The task a plan covers: one cycle of a repeating multi-phase task (a gait, whose plan runs cycle after
    cycle), else the task itself."""
    return task.first_cycle() if isinstance(task, MultiPhaseTask) else task


def task_problem(
    model: HybridModel,
    task: PeriodicTrackingTask | MultiPhaseTask,
    x0: Array | None = None,
    integrator: str = "rk4",
    u_min: Array | None = None,
    u_max: Array | None = None,
) -> HybridProblem:
    """The planner's problem of any task an env of this package exposes as ``env.unwrapped.task``:
    :func:`tracking_problem` for a periodic task, :func:`multiphase_problem` for a multi-phase one."""
    if isinstance(task, PeriodicTrackingTask):
        return tracking_problem(model, task, x0=x0, integrator=integrator, u_min=u_min, u_max=u_max)
    if isinstance(task, MultiPhaseTask):
        return multiphase_problem(model, task, x0=x0, integrator=integrator, u_min=u_min, u_max=u_max)
    raise TypeError(f"no problem builder for a {type(task).__name__}")
