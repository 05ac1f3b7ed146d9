"""Event-locating hybrid simulator: fixed-step RK4 with sub-steps, exact mode switches inside a step.

One implementation: :class:`HybridSimulator` runs the template of :mod:`vsa_envs.sim.compiled`, compiled with numba
on a model's :class:`~vsa_envs.models.hybrid.ModelKernels`, or, for a model without kernels (a plug-in written with
plain numpy methods), the same source run as Python calling the model's methods
(:func:`~vsa_envs.sim.compiled.method_kernels`). The envs step the same template, batched.

Event-based switching. Within every RK4 sub-step of length ``h`` from ``x0`` the guards ``g`` of the
transitions leaving the current mode are checked along ``gamma(s) = g(rk4(x0, u, s))``,
``0 < s <= h`` (the RK4 interpolant of the sub-step). An event fires where ``gamma`` goes from
strictly before its surface to on or past it, in the transition's direction (:class:`Transition`);
its time ``tau`` is found by Brent's method on ``gamma`` to ``event_tol`` seconds, the jump map is
applied there, and integration continues in the new mode for the remaining ``h - tau``. Several
events in one control step are handled in turn; the earliest transition fires first. The control
``u`` (and the external generalised force ``w``, if any) is held constant over a control step
(zero-order hold), as in the planners' discretisation.

Grazing. A guard crossed and re-crossed inside one sub-step has the same sign at both ends. To find
it, ``gamma`` is modelled on the sub-step by the cubic Hermite interpolant ``p`` of
``gamma(0), gamma(h)`` and the slopes ``g_x . f`` at both ends (:meth:`HybridModel.guard_gradient`;
the slope at ``s = 0`` is exact, ``d rk4(x0, u, s) / ds = f(x0)`` there). The true ``gamma`` is then
evaluated at the interior extrema of ``p`` (at most two) and at ``h``, in order; the first
consecutive pair that shows a crossing brackets the event for Brent. Stated limit: with
``E = h^4 max|gamma''''| / 384 + (4 h / 27) |gamma'(h) - g_x(x1) . f(x1)|`` (the Hermite interpolation
error bound plus the effect of the end-slope error; that error is the RK4 interpolant's, ``O(h^4)``,
so ``E = O(h^4)``), every excursion past the surface that goes deeper than ``2 E`` within one
sub-step is found (``p`` then has an interior extremum ``s_c`` with ``gamma(s_c) <= min gamma + 2 E``,
past the surface); shallower excursions may be missed. ``gamma`` is the RK4 interpolant, so
excursions of the exact flow are found to the integrator's accuracy. A sub-step whose ends already
show a crossing uses the same candidates, so a cross / re-cross / cross inside one sub-step fires
at the first crossing.

Start on a guard. The crossing test needs the guard *strictly* before the surface at the earlier
point: a sub-step that starts exactly on a surface (``g = 0``, e.g. right after an event that left the
new mode's guard at 0, or an initial state on a guard) does not fire it at ``s = 0``, nor when it moves
on past the surface; the transition fires later only after the trajectory has first been strictly
before the surface (at a sub-step end or an interior extremum of ``p``) and then reaches it again.
An event located exactly at a sub-step's end (``g(x1) = 0``) fires at that end.

Zeno. More than ``max_events_per_step`` events in one control step raise :class:`ZenoError`, which
carries the step's events so far, so an env can end the episode as a failure.

Time-based switching. :meth:`HybridSimulator.step` with a ``schedule`` of ``(time, transition)``
pairs ignores the guards and switches at exactly those instants (as the planners do); the end of
the step counts as inside it. :func:`simulate_schedule` runs a whole trajectory that way (paper 2
eqs. 3-5). The planners optimise the time-based problem; the envs run the event-based truth.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from vsa_envs.models.hybrid import Array, HybridModel, runs_kernels
from vsa_envs.sim import compiled as _compiled
from vsa_envs.sim.events import Event, ZenoError, armed_table

__all__ = ["Event", "HybridSimulator", "ScheduleResult", "ZenoError", "armed_table", "simulate_schedule"]


class HybridSimulator:
    """Fixed-step RK4 simulator of a :class:`HybridModel` with event location (module docstring).

    Args:
        model: the hybrid model.
        dt: control step (s).
        substeps: RK4 sub-steps per control step.
        event_tol: tolerance of the event time (s).
        max_events_per_step: a step with more events raises :class:`ZenoError`.
        watch: the transitions whose guards this simulator watches when a step is given no phase table
            (default: all).
        compiled: run the template compiled on the model's kernels (``None``: where numba is importable and the
            model's methods are its kernels, :func:`~vsa_envs.models.hybrid.runs_kernels`); ``False``: as Python,
            calling the model's methods.

    Phase tables. Which guards are watched can depend on a task's phase: ``table (P, K)`` (int) gives, for the
    row ``p`` the step is in and each transition ``k``, the row after ``k`` fires, or -1 where ``k``'s guard is
    not watched in row ``p`` (only transitions leaving the current mode are ever watched). An env builds it from
    its task (the expected switch moves on to the next phase, a transition the task does not expect moves to a
    row that watches nothing, since the episode fails there); :func:`armed_table` builds the table of a known
    sequence of transitions.

    Attributes for direct calls of the template (``fns.step_one``, ``fns.step_batch``; the envs'): ``fns``,
    ``fcfg``, ``icfg`` (:func:`~vsa_envs.sim.compiled.int_config`), ``ws``, ``ev``, ``K``, ``n``, ``m``;
    :meth:`constants_of` gives the constants of a batch's models.
    """

    _announced: set[str] = set()

    def __init__(
        self,
        model: HybridModel,
        dt: float,
        substeps: int = 1,
        event_tol: float = 1e-10,
        max_events_per_step: int = 16,
        watch: tuple[int, ...] | None = None,
        compiled: bool | None = None,
    ) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be positive, got {dt}")
        if int(substeps) < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        if not (np.isfinite(event_tol) and event_tol > 0):
            raise ValueError(f"event_tol must be positive, got {event_tol}")
        if int(max_events_per_step) < 0:
            raise ValueError(f"max_events_per_step must be >= 0, got {max_events_per_step}")
        available = self.compiles(model)
        if compiled and not available:
            raise ValueError(f"no compiled step for {type(model).__name__}: numba is not importable, "
                             "VSA_ENVS_NO_NUMBA is set, or the model's methods are not its kernels")
        self.model = model
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.h = self.dt / self.substeps
        self.event_tol = float(event_tol)
        self.max_events_per_step = int(max_events_per_step)
        K = len(model.transitions)
        if watch is not None:
            watch = tuple(int(k) for k in watch)
            if any(not 0 <= k < K for k in watch):
                raise ValueError(f"watch: transitions out of range, got {watch}")
        self.watch = watch
        #: the phase table without a task: one row watching ``watch`` (every transition by default), staying there
        self.default_table = np.array([[0 if watch is None or k in watch else -1 for k in range(K)]], dtype=np.int64)
        self.compiled = available if compiled is None else bool(compiled)
        #: the models a row's constants index where the template runs as Python on their methods
        self._registry: list[HybridModel] = [model]
        if self.compiled:
            self.fns = self._compile(model.kernels)
        else:
            self.fns = _compiled.interpret_kernels(_compiled.method_kernels(self._registry))
        self.K = K
        self.icfg = _compiled.int_config(model, self.substeps, self.max_events_per_step)
        self.fcfg = np.array([0.0, self.dt, self.event_tol, np.inf])
        self.n, self.m = model.state_dim, model.control_dim
        self.n_w = max(model.disturbance_dim, 1)
        self.ws = _compiled.workspace(self.n, self.m, K)
        self.ev = np.empty((self.max_events_per_step + 1, 2 + 2 * self.n))
        self.no_w = np.zeros(self.n_w)
        self.no_schedule = np.zeros((0, 2))
        self.c = model.constants if self.compiled else np.zeros(1)

    @staticmethod
    def compiles(model: HybridModel) -> bool:
        """Whether a simulator of ``model`` can run compiled: numba is importable and ``model``'s simulation
        methods are its kernels."""
        return _compiled.compiled_available() and runs_kernels(model)

    @classmethod
    def _compile(cls, kernels):
        fns = _compiled.compile_kernels(kernels)
        if fns.tag not in cls._announced:
            cls._announced.add(fns.tag)
            # (the envs call step_batch, HybridSimulator.step calls step_one: either cached, nothing to announce)
            if not (_compiled.cached_on_disk(fns.step_batch) or _compiled.cached_on_disk(fns.step_one)):
                _compiled.announce(f"vsa_envs: compiling the {kernels.name} step with numba (first run only, "
                                   "~5-15 s of CPU; cached on disk afterwards)")
        return fns

    def constants_of(self, models: Sequence[HybridModel]) -> Array:
        """The template's constants of a batch whose row ``b`` has the model ``models[b]`` (of this robot, with the
        nominal's transitions), ``(B, n_c)``: their kernel constants (compiled), or each row's index into the
        models the Python run calls (their distinct ones, kept here: one call's worth, not a growing list)."""
        trs = self.model.transitions
        if any(mdl.transitions != trs for mdl in models):
            raise ValueError("every row's model must have the simulator's transitions")
        if self.compiled:
            cs = [mdl.constants for mdl in models]
            if len({c.shape for c in cs}) != 1:
                raise ValueError("every row's model must have constants of one shape")
            return np.ascontiguousarray(np.stack(cs))
        distinct: dict[int, int] = {}
        index = np.empty((len(models), 1))
        for b, mdl in enumerate(models):
            index[b, 0] = distinct.setdefault(id(mdl), len(distinct))
        by_id = {id(mdl): mdl for mdl in models}
        self._registry[:] = [by_id[i] for i in distinct]
        return index

    def _check_w(self, w: Array | None, shape: tuple[int, ...]) -> Array | None:
        """``w`` as a float array of ``shape``, or ``None`` if it is ``None`` or all zeros."""
        if w is None:
            return None
        w = np.asarray(w, dtype=np.float64)
        if w.shape != shape:
            names = self.model.disturbance_names
            raise ValueError(
                f"w must have shape {shape} (the generalised forces {names} of {type(self.model).__name__}), "
                f"got {w.shape}"
            )
        if not np.all(np.isfinite(w)):
            raise ValueError("w must be finite")
        return w if np.any(w) else None

    def _schedule_rows(self, schedule: Sequence[tuple[float, int]], t: float) -> Array:
        """The switches of ``schedule`` inside the step from ``t`` (``t < time <= t + dt``), in time order, as rows
        ``[time, transition]`` ``(S, 2)``."""
        t_end = t + self.dt
        pending = []
        for item in schedule:
            if len(item) != 2:
                raise ValueError(f"schedule entries must be (time, transition) pairs, got {item!r}")
            T, k = float(item[0]), int(item[1])
            if not 0 <= k < self.K:
                raise ValueError(f"schedule: transition {k} out of range")
            if t < T <= t_end:
                pending.append((T, k))
        pending.sort(key=lambda p: p[0])
        return np.array(pending, dtype=np.float64).reshape(-1, 2)

    # --- single system -------------------------------------------------------------------------
    def step(
        self,
        x: Array,
        mode: int,
        u: Array,
        t: float = 0.0,
        w: Array | None = None,
        schedule: Sequence[tuple[float, int]] | None = None,
        armed: Sequence[int] | None = None,
        table: Array | None = None,
        phase: int = 0,
        c: Array | None = None,
    ) -> tuple[Array, int, list[Event]]:
        """Advance one control step from ``(t, x, mode)`` with input ``u`` held constant.

        Args:
            x: state, shape (n,).
            mode: current mode index.
            u: input, shape (m,).
            t: current time (s), used to time-stamp events (and to place the ``schedule``).
            w: external generalised force, shape (n_w,) (``model.disturbance_names``), held over
                the step: ``x' = f(x, u) + model.disturbance_field(x, w)``. ``None`` or zeros: none
                (the arithmetic is then exactly the undisturbed one).
            schedule: time-based switching instead of the guards: ``(time, transition)`` pairs;
                each with ``t < time <= t + dt`` fires at exactly ``time`` (integrate to it, jump,
                continue in the target mode), in time order; the step's end state is post-jump for
                a time at ``t + dt``. The guards are ignored. A transition whose source is not the
                mode at that time raises ``ValueError``.
            armed: event-based switching through a known sequence of transitions: only ``armed[0]``'s guard is
                watched, and after it fires ``armed[1]``'s, and so on (the phase table :func:`armed_table`).
            table, phase: the phase table (class docstring) and the row the step starts in; ``None``: the
                simulator's :attr:`default_table` (``watch``). Not with ``armed``.
            c: the template's constants of the model to step (:meth:`constants_of`; default this simulator's model).

        Returns:
            ``(x_next (n,), mode_next, events)``.

        Raises:
            ZenoError: more than ``max_events_per_step`` events in the step.
        """
        x = np.ascontiguousarray(x, dtype=np.float64)
        u = np.ascontiguousarray(u, dtype=np.float64)
        w = self._check_w(w, (self.model.disturbance_dim,))
        icfg, fcfg = self.icfg.copy(), self.fcfg.copy()
        sched = self.no_schedule
        if schedule is not None:
            sched, phase = self._schedule_rows(schedule, float(t)), 0
            icfg[_compiled.timed_index(self.K)] = 1
            table = self.default_table
        elif armed is not None:
            if table is not None:
                raise ValueError("give a phase table or an armed sequence, not both")
            table, phase = armed_table(armed, self.K), 0
        table = self.default_table if table is None else np.ascontiguousarray(table, dtype=np.int64)
        icfg[0], icfg[3], icfg[4] = int(mode), w is not None, int(phase)
        fcfg[0] = float(t)
        x_out = np.empty(self.n)
        mode_out, ne, st = self.fns.step_one(x, u, self.no_w if w is None else np.ascontiguousarray(w),
                                             self.c if c is None else c, fcfg, icfg, table, sched, self.ws, x_out,
                                             self.ev)  # fmt: skip
        events = _compiled.events_of(self.ev[:ne], self.model.transitions)
        if st == _compiled.ZENO:  # the event past the limit: its time and pre-jump state in the row after the last
            t_z = float(self.ev[ne, 0])
            raise ZenoError(f"more than {self.max_events_per_step} events in one step (Zeno behaviour?) at t = "
                            f"{t_z:.6g} s in mode {int(mode_out)}", events, t_z, self.ev[ne, 2 : 2 + self.n].copy(),
                            int(mode_out))  # fmt: skip
        if st == _compiled.BAD_SCHEDULE:
            tr = self.model.transitions[int(sched[ne, 1])]  # (the switch after the ne that fired)
            raise ValueError(f"schedule: transition {tr.name!r} leaves mode {tr.source}, not {int(mode_out)}")
        return x_out, int(mode_out), events

    # --- batch of independent systems ----------------------------------------------------------
    def step_batch(
        self, x: Array, modes: Array, u: Array, t: Array | float = 0.0, w: Array | None = None,
        table: Array | None = None, phases: Array | None = None,
    ) -> tuple[Array, Array, list[list[Event]]]:
        """Advance ``B`` independent systems one control step (event-based switching): :meth:`step` row by row.

        Args:
            x: states, shape (B, n).
            modes: mode indices, shape (B,), int.
            u: inputs, shape (B, m).
            t: current times, shape (B,) or a float.
            w: external generalised forces, shape (B, n_w), or ``None``.
            table, phases: the phase table (class docstring) and each row's phase in it, shape (B,) (default
                :attr:`default_table`, row 0).

        Returns:
            ``(x_next (B, n), modes_next (B,), events)`` where ``events[b]`` lists system b's events.

        Raises:
            ZenoError: a system had more than ``max_events_per_step`` events; ``err.index`` is its row.
        """
        x = np.asarray(x, dtype=np.float64)
        modes = np.asarray(modes, dtype=np.int64)
        u = np.asarray(u, dtype=np.float64)
        B = x.shape[0]
        t = np.broadcast_to(np.asarray(t, dtype=np.float64), (B,))
        w = self._check_w(w, (B, self.model.disturbance_dim))
        phases = np.zeros(B, dtype=np.int64) if phases is None else np.asarray(phases, dtype=np.int64)
        x_out, m_out, events = np.empty_like(x), np.empty(B, dtype=np.int64), []
        for b in range(B):
            try:
                x_out[b], m_out[b], ev = self.step(x[b], int(modes[b]), u[b], float(t[b]),
                                                   w=None if w is None else w[b], table=table, phase=int(phases[b]))
            except ZenoError as e:
                e.index = b
                raise
            events.append(ev)
        return x_out, m_out, events


@dataclass(frozen=True)
class ScheduleResult:
    """Trajectory of a time-based switching run.

    Attributes:
        t: sample times, shape (N+1,).
        x: states at the samples, shape (N+1, n); at a switch time the post-jump state.
        modes: active mode over each interval ``[t_k, t_k+1)``, shape (N,).
        switch_states: ``(x(T_j-), x(T_j+))`` for each switch, in order.
    """

    t: Array
    x: Array
    modes: Array
    switch_states: tuple[tuple[Array, Array], ...]


def simulate_schedule(
    model: HybridModel,
    x0: Array,
    modes: Sequence[int],
    switch_times: Sequence[float],
    transitions: Sequence[int],
    control: Callable[[float, Array], Array],
    t_final: float,
    dt: float,
    substeps: int = 1,
    t0: float = 0.0,
) -> ScheduleResult:
    """Simulate with time-based switching (paper 2 eqs. 4-5): mode ``modes[j]`` on ``[T_j, T_j+1)``.

    Args:
        model: the hybrid model.
        x0: initial state, shape (n,).
        modes: mode of each phase, length K+1.
        switch_times: ``T_1 <= ... <= T_K`` (s), length K.
        transitions: transition applied at each switch (its jump map), length K.
        control: ``u = control(t, x)`` evaluated at the start of each control step, shape (m,).
        t_final: ``T_f`` (s).
        dt: control step (s); a step that straddles a switch is split at the switch.
        substeps: RK4 sub-steps per control step.
        t0: ``T_0`` (s).
    """
    if len(modes) != len(switch_times) + 1 or len(transitions) != len(switch_times):
        raise ValueError("need len(modes) == len(switch_times) + 1 == len(transitions) + 1")
    if np.any(np.diff(np.r_[t0, switch_times, t_final]) < 0):
        raise ValueError("switch times must be non-decreasing within [t0, t_final]")
    if len(switch_times) and not switch_times[0] > t0:
        raise ValueError(f"the first switch must come after t0 = {t0}, got {switch_times[0]}")
    for j, k in enumerate(transitions):
        tr = model.transitions[int(k)]
        if (tr.source, tr.target) != (modes[j], modes[j + 1]):
            raise ValueError(f"switch {j}: transition {tr.name!r} goes {tr.source} -> {tr.target}, "
                             f"the modes go {modes[j]} -> {modes[j + 1]}")
    n_steps = int(np.ceil((t_final - t0) / dt - 1e-9))
    sim = HybridSimulator(model, dt, substeps)
    schedule = [(float(T), int(k)) for T, k in zip(switch_times, transitions, strict=True)]
    ts = [t0]
    xs = [np.asarray(x0, dtype=np.float64)]
    active: list[int] = []
    switches: list[tuple[Array, Array]] = []
    x, mode, t = xs[0], int(modes[0]), t0
    for k in range(n_steps):
        t_end = min(t0 + (k + 1) * dt, t_final)
        u = np.asarray(control(t, x), dtype=np.float64)
        active.append(mode)
        if t_end - t < dt * (1 - 1e-12):  # a shorter last step: its own simulator (the sub-steps scaled with it)
            sim = HybridSimulator(model, t_end - t, max(1, int(np.ceil(substeps * (t_end - t) / dt - 1e-9))))
        # a switch at the step's end fires in this step: its end state is post-jump
        x, mode, events = sim.step(x, mode, u, t, schedule=schedule)
        switches.extend((ev.state_before, ev.state_after) for ev in events)
        t = t_end
        ts.append(t_end)
        xs.append(x)
    return ScheduleResult(np.asarray(ts), np.asarray(xs), np.asarray(active, dtype=np.int64), tuple(switches))
