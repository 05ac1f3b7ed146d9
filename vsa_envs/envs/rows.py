"""The batched episode state of the hybrid envs and the physics of one control step of all its rows.

A single env is one row of the same batch a native vector env steps (:class:`Rows`): one set of arrays, one
step (:class:`RowPhysics`), called with ``B = 1`` or ``B = num_envs``. Each row carries its own model (its
parameters: a reset option or a randomised draw), its constants for the simulator's step, its mode, phase and
clock.

The physics of a step (:meth:`RowPhysics.step`) is the action map, the running cost at the start (left-point
rule, paper 1 eq. 8, paper 2 eq. 19), the event-located RK4 step with the guards the task's phase watches
(:func:`phase_table`), or time-based switching through the task's schedule, the state limits and the state bound:
one call of the simulator's batched step for every row (:func:`vsa_envs.sim.compiled.step_batch`), compiled where
numba and the model's kernels are there, else the same code run as Python on the model's methods.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from vsa_envs.costs import QuadraticRunningCost
from vsa_envs.models.hybrid import Array, HybridModel
from vsa_envs.sim import compiled as _compiled
from vsa_envs.sim.simulator import Event, HybridSimulator

__all__ = ["NO_EVENTS", "NonFiniteAction", "PhysicsStep", "RowPhysics", "Rows", "phase_table"]


class _NoEvents(list):
    """The events of a step without events: an empty list that cannot be changed (one object shared by every such
    row of every step, so a step of many rows makes no lists; a copy is a plain list)."""

    __slots__ = ()

    def _read_only(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError("a step's events are read-only (copy them: list(info['events']))")

    append = extend = insert = remove = pop = clear = sort = reverse = _read_only
    __setitem__ = __delitem__ = __iadd__ = __imul__ = _read_only

    def __reduce__(self) -> tuple[type, tuple]:
        return (list, ())


#: the ``events`` of every row that had none in a step (``== []``; read-only, shared)
NO_EVENTS: list[Event] = _NoEvents()


@dataclass
class Rows:
    """The state of ``B`` episodes (a single env: ``B = 1``), one row each.

    Attributes:
        x: plant states, ``(B, n)``.
        mode: modes, ``(B,)`` int.
        step: control steps since the episode started, ``(B,)`` int.
        phase: task phases, ``(B,)`` int.
        phase_t0: the instants the phases started (s), ``(B,)``.
        x_start: each episode's first state, ``(B, n)`` (the periodicity cost, paper 1 eq. 9, compares with it).
        disturbance: external generalised forces held over the next step, ``(B, n_w)``.
        last_control: the control of the last step, ``(B, m)`` (rendering).
        done: the episode ended at the last step, ``(B,)`` bool.
        success: the episode ended in success, ``(B,)`` bool.
        models: the model of each row (its parameters), length ``B``; rows with equal parameters share one.
        constants: each row's constants for the simulator's step (:meth:`HybridSimulator.constants_of`),
            ``(B, n_c)``; rebuilt whenever a row's model changes.
    """

    x: Array
    mode: np.ndarray
    step: np.ndarray
    phase: np.ndarray
    phase_t0: Array
    x_start: Array
    disturbance: Array
    last_control: Array
    done: np.ndarray
    success: np.ndarray
    models: list[HybridModel]
    constants: Array | None

    @property
    def size(self) -> int:
        return int(self.x.shape[0])


@dataclass(slots=True)
class PhysicsStep:
    """What the physics of one step gives for every row.

    Attributes:
        u: the controls applied, ``(B, m)``.
        tracking, control: the running-cost terms at the start of the step, ``(B,)`` (per second).
        x: the states at the end, ``(B, n)`` (the state at the start where the step failed on the state bound).
        mode: the modes at the end, ``(B,)``.
        events: each row's events, an object array of lists of :class:`~vsa_envs.sim.Event`, ``(B,)``.
        failure: the simulator's failure reason of each row or ``None`` (``"zeno"``, ``"state_out_of_range"``,
            ``"non_finite_state"``), object ``(B,)``.
        failed: where ``failure`` is set, bool ``(B,)``.
        n_events: the number of events of each row, ``(B,)`` int.
        account: the step's accounting ``(9, B)`` (:data:`~vsa_envs.sim.compiled.N_ACCOUNT` rows: the running-cost
            terms, the clock at the start and the end, the cost parts; ``tracking`` and ``control`` are its rows).
        attention: how many rows need the episode's rules beyond the accounting (events, a failed step, a time
            rule: :func:`~vsa_envs.sim.compiled.step_batch`); 0: none, the step is the accounting alone.
    """

    u: Array
    tracking: Array
    control: Array
    x: Array
    mode: np.ndarray
    events: np.ndarray
    failure: np.ndarray
    failed: np.ndarray
    n_events: np.ndarray
    account: Array
    attention: int


class NonFiniteAction(ValueError):
    """An action of the batch is not finite (nothing was stepped)."""


def phase_table(phases: Any, model: HybridModel, final_transition: int | None, multiphase: bool) -> np.ndarray:
    """The phase table of a task (:class:`~vsa_envs.sim.HybridSimulator`): which guards an event-based env watches
    in each phase and where each event leads, ``(P + 1, K)`` int.

    A multi-phase task watches, in phase ``j``, every transition leaving the phase's mode but those the phase
    ``ignored``: its own transition moves on to phase ``j + 1`` (the last phase's ``final_transition`` to row
    ``P``), an ``allowed`` one stays in ``j``, any other moves to row ``P``, which watches nothing (the episode
    fails there: an unexpected event). A periodic task (one phase, no sequence) watches every transition and
    only reports its events (row 0 stays row 0)."""
    K, P = len(model.transitions), len(phases)
    table = np.full((P + 1, K), -1, dtype=np.int64)
    if not multiphase:
        table[0, :] = 0
        return table
    for j, ph in enumerate(phases):
        expected = ph.transition if ph.transition is not None else final_transition
        for k in model.transitions_from(ph.mode):
            if k in ph.ignored:
                continue
            table[j, k] = j + 1 if k == expected and j < P - 1 else (P if k == expected else (j if k in ph.allowed
                                                                                            else P))
    return table


class RowPhysics:
    """The physics of a control step of :class:`Rows` (module docstring) for an env's task and action map.

    Args:
        model: the nominal model (its transitions and kernels decide the compiled step).
        phases: the task's phases (running cost of each).
        table: the phase table (:func:`phase_table`).
        dt, substeps: control step (s) and RK4 sub-steps.
        control_scale, control_offset: the action map ``u = offset + clip(a, -1, 1) scale``, ``(m,)`` each.
        state_low, state_high: the state limits ``(n,)`` (clamped after each step).
        state_bound_sq: the squared state bound (a step beyond it fails, keeping the state).
        compiled: run the simulator's step compiled (``None``: where available; ``False``: as Python on the model's
            methods; :class:`~vsa_envs.sim.HybridSimulator`).
        attend_after: when a row's step needs the episode's rules beyond its accounting, per phase, s since the
            phase started (:func:`~vsa_envs.sim.compiled.step_batch`); default never.
        schedule: time-based switching: the switch out of each phase but the last, ``[time (s), transition]`` rows
            ``(P - 1, 2)``, each time on the step grid where it is within round-off of a step's end; ``None``: the
            guards switch (event-based).
    """

    def __init__(self, model: HybridModel, phases: Any, table: np.ndarray, dt: float, substeps: int,
                 control_scale: Array, control_offset: Array, state_low: Array, state_high: Array,
                 state_bound_sq: float, compiled: bool | None = None, attend_after: Array | None = None,
                 schedule: Array | None = None) -> None:
        self.model, self.phases, self.table = model, tuple(phases), np.ascontiguousarray(table)
        self.dt, self.substeps = float(dt), int(substeps)
        self.attend_after = np.full(len(self.phases), np.inf) if attend_after is None else np.asarray(attend_after,
                                                                                                      dtype=np.float64)
        n, m = model.state_dim, model.control_dim
        self.quadratic = tuple(isinstance(ph.running_cost, QuadraticRunningCost) for ph in self.phases)
        self.all_quadratic = all(self.quadratic)
        #: the simulator whose batched step runs every row
        self.stepper = st = HybridSimulator(model, self.dt, self.substeps, compiled=compiled)
        st.fcfg[3] = float(state_bound_sq)
        self._icfg = st.icfg.copy()
        self._schedule = st.no_schedule
        if schedule is not None:
            self._icfg[_compiled.timed_index(st.K)] = 1
            self._schedule = np.ascontiguousarray(schedule, dtype=np.float64).reshape(-1, 2)
        self._act = np.stack([control_scale, control_offset])
        self._lim = np.stack([state_low, state_high])
        zq, zr = np.zeros((n, n)), np.zeros((m, m))
        self._Qs = np.ascontiguousarray(np.stack([ph.running_cost.Q if q else zq
                                                  for ph, q in zip(self.phases, self.quadratic, strict=True)]))
        self._Rs = np.ascontiguousarray(np.stack([ph.running_cost.R if q else zr
                                                  for ph, q in zip(self.phases, self.quadratic, strict=True)]))
        self._ws = _compiled.workspace(n, m, st.K)
        self._no_ref = np.zeros((1, n))
        self._scratch: dict[int, tuple] = {}

    @property
    def compiled(self) -> bool:
        """Whether the step runs compiled (else as Python on the model's methods)."""
        return self.stepper.compiled

    def simulator_of(self, model: HybridModel) -> HybridSimulator:
        """A simulator of ``model`` (one of this robot's) like the step's: the step's own for the nominal model."""
        st = self.stepper
        if model is st.model:
            return st
        return HybridSimulator(model, self.dt, self.substeps, compiled=st.compiled)

    def constants_of(self, models: list[HybridModel]) -> Array:
        """The step's constants of rows with ``models`` ``(B, n_c)`` (:meth:`HybridSimulator.constants_of`)."""
        return self.stepper.constants_of(models)

    # --- the step -----------------------------------------------------------------------------------------
    def step(self, rows: Rows, A: Array, W: Array, x_ref: Array | None) -> PhysicsStep | None:
        """One control step of every row (``rows.step`` advanced in place): actions ``A (B, m)`` (float64),
        disturbances ``W (B, n_w)``, the running cost's reference tabulated by step index ``x_ref (R, n)`` (``None``:
        none). ``None`` (nothing stepped) where a step index is beyond ``x_ref``'s rows (extend it and call again);
        :class:`NonFiniteAction` where an action is not finite. The rows whose step needs the episode's rules
        (events, a failed step, :attr:`attend_after`) are counted in ``attention``."""
        st = self.stepper
        B = rows.x.shape[0]
        no_w, ev, n_ev, status = self._buffers(B)
        X_out, U_out, M_out = np.empty((B, st.n)), np.empty((B, st.m)), np.empty(B, dtype=np.int64)
        F = np.empty((_compiled.N_ACCOUNT, B))
        self._icfg[_compiled.has_ref_index(st.K)] = x_ref is not None
        attention = st.fns.step_batch(rows.x, A, W if W.shape[1] else no_w, rows.constants, self._Qs, self._Rs,
                                      self._no_ref if x_ref is None else x_ref, self._act, self._lim, st.fcfg,
                                      self._icfg, rows.mode, rows.step, rows.phase, rows.phase_t0, self.attend_after,
                                      self.table, self._schedule, self._ws, X_out, M_out, U_out, ev, n_ev, status,
                                      F)  # fmt: skip
        if attention < 0:
            if attention == -1:
                raise NonFiniteAction("action must be finite")
            return None
        if not self.all_quadratic:
            self._other_costs(rows, U_out, F)
        events = np.empty(B, dtype=object)
        events.fill(NO_EVENTS)  # (B lists made per step cost more than the compiled step of a pendulum row)
        failure = np.empty(B, dtype=object)  # None everywhere
        if attention:
            n_ev, status = n_ev.copy(), status.copy()
            if n_ev.any():
                trs = self.model.transitions
                for b in np.flatnonzero(n_ev):
                    events[b] = _compiled.events_of(ev[b, : n_ev[b]], trs)
            failed = status != _compiled.OK
            if failed.any():
                for b in np.flatnonzero(failed):
                    failure[b] = _compiled.FAILURES[int(status[b])]
        else:
            n_ev, failed = np.zeros(B, dtype=np.int64), np.zeros(B, dtype=bool)
        return PhysicsStep(U_out, F[_compiled.F_TRACKING], F[_compiled.F_CONTROL], X_out, M_out, events, failure,
                           failed, n_ev, F, attention)

    def _buffers(self, B: int) -> tuple:
        """The per-batch-size arrays of the step read only within a step (made once per size): a zero disturbance,
        the events' rows (converted to Event objects), their counts, the statuses."""
        buf = self._scratch.get(B)
        if buf is None:
            st = self.stepper
            buf = self._scratch[B] = (np.zeros((B, 1)), np.empty((B, st.max_events_per_step + 1, 2 + 2 * st.n)),
                                      np.empty(B, dtype=np.int64), np.empty(B, dtype=np.int64))
        return buf

    def _other_costs(self, rows: Rows, u: Array, F: Array) -> None:
        """The running costs the compiled step does not evaluate (not quadratic), by numpy, per phase, into the
        accounting ``F`` (its cost parts again), in place (``rows.step`` already advanced)."""
        t = F[_compiled.F_T0]
        tracking, control = F[_compiled.F_TRACKING], F[_compiled.F_CONTROL]
        for j in np.unique(rows.phase):
            if not self.quadratic[int(j)]:
                idx = np.flatnonzero(rows.phase == j)
                terms = self.phases[int(j)].running_cost.terms(rows.x[idx], u[idx], t[idx])
                tracking[idx], control[idx] = terms["tracking"], terms["control"]
        _compiled.cost_parts_batch(F, self.dt)


def event_phase_starts(t0: float, events: list[Event]) -> list[float]:
    """The instant each event's phase started: ``t0`` for the first, the previous event's time for the others."""
    return [t0] + [float(e.time) for e in events[:-1]]
