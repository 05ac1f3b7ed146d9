"""Event-locating hybrid simulator: fixed-step RK4 with sub-steps, exact mode switches inside a step.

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

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from vsa_envs.models.hybrid import Array, HybridModel
from vsa_envs.sim.integrators import field, rk4

__all__ = ["Event", "HybridSimulator", "ScheduleResult", "ZenoError", "armed_table", "simulate_schedule"]


def armed_table(armed: Sequence[int], n_transitions: int) -> np.ndarray:
    """The phase table (:meth:`HybridSimulator.step`'s ``table``) of a known sequence of transitions ``armed``:
    row ``p`` watches ``armed[p]`` only and moves on to row ``p + 1`` when it fires; the last row watches
    nothing. Shape ``(len(armed) + 1, n_transitions)``, int64."""
    table = np.full((len(armed) + 1, n_transitions), -1, dtype=np.int64)
    for p, k in enumerate(armed):
        if not 0 <= int(k) < n_transitions:
            raise ValueError(f"armed: transition {k} out of range")
        table[p, int(k)] = p + 1
    return table


@dataclass(frozen=True)
class Event:
    """A fired transition.

    Attributes:
        time: event time (s), absolute.
        transition: index into ``model.transitions``.
        name: the transition's name.
        state_before: ``x(T-)``, shape (n,).
        state_after: ``x(T+) = Delta(x(T-))``, shape (n,).
        mode_before: the mode the transition left.
        mode_after: the mode it entered.
    """

    time: float
    transition: int
    name: str
    state_before: Array
    state_after: Array
    mode_before: int
    mode_after: int


class ZenoError(RuntimeError):
    """More than ``max_events_per_step`` events in one control step (Zeno behaviour).

    Attributes:
        events: the step's events fired before the limit, in order (a list of :class:`Event`).
        time: time of the event that exceeded the limit (s).
        state: the state there, before its jump, shape (n,) (``None`` if unknown).
        mode: the mode there.
        index: the system's row in :meth:`HybridSimulator.step_batch` (``None`` for ``step``).
    """

    def __init__(
        self,
        message: str,
        events: Sequence[Event] = (),
        time: float = float("nan"),
        state: Array | None = None,
        mode: int = -1,
        index: int | None = None,
    ) -> None:
        super().__init__(message)
        self.events = list(events)
        self.time = float(time)
        self.state = state
        self.mode = int(mode)
        self.index = index


def _crossed(direction: int, g0: Array, g1: Array) -> Array:
    """Whether a guard went from strictly before its surface to on or past it."""
    if direction < 0:
        return (g0 > 0.0) & (g1 <= 0.0)
    if direction > 0:
        return (g0 < 0.0) & (g1 >= 0.0)
    return ((g0 > 0.0) & (g1 <= 0.0)) | ((g0 < 0.0) & (g1 >= 0.0))


def _hermite_extrema(g0: float, g1: float, d0: float, d1: float, h: float) -> list[float]:
    """Interior critical points ``s`` in ``(0, h)`` of the cubic Hermite interpolant of ``g`` on ``[0, h]``.

    ``g0, g1``: values at ``0`` and ``h``; ``d0, d1``: slopes ``dg/ds`` there. In ``theta = s / h``,
    ``p'(theta) = 3 a theta^2 + 2 b theta + c`` with the coefficients below. Sorted, at most two.
    """
    c = h * d0
    a = 2.0 * (g0 - g1) + h * (d0 + d1)
    b = 3.0 * (g1 - g0) - h * (2.0 * d0 + d1)
    qa, qb = 3.0 * a, 2.0 * b
    if qa == 0.0:
        roots = [-c / qb] if qb != 0.0 else []
    else:
        disc = qb * qb - 4.0 * qa * c
        if not disc >= 0.0:
            return []
        q = -0.5 * (qb + math.copysign(math.sqrt(disc), qb))
        roots = [q / qa, c / q] if q != 0.0 else []
    return sorted(h * r for r in roots if 0.0 < r < 1.0)


def _may_have_extrema(g0: Array, g1: Array, d0: Array, d1: Array, h: float) -> Array:
    """Vectorised, conservative version of :func:`_hermite_extrema`: True where it may find any.

    A superset (small slack on the discriminant and the interval), so that a batch row it clears
    gets the same answer as a single step.
    """
    with np.errstate(all="ignore"):
        c = h * d0
        a = 2.0 * (g0 - g1) + h * (d0 + d1)
        b = 3.0 * (g1 - g0) - h * (2.0 * d0 + d1)
        qa, qb = 3.0 * a, 2.0 * b
        disc = qb * qb - 4.0 * qa * c
        scale = qb * qb + np.abs(4.0 * qa * c)
        real = disc >= -1e-9 * scale
        sq = np.sqrt(np.maximum(disc, 0.0))
        q = -0.5 * (qb + np.copysign(sq, qb))
        lin = -c / qb
        r1 = np.where(qa != 0.0, q / qa, lin)
        r2 = np.where(qa != 0.0, c / q, np.nan)
        inside = lambda r: (r > -1e-9) & (r < 1.0 + 1e-9)  # noqa: E731
        out = real & (inside(r1) | inside(r2))
    return out | ~np.isfinite(disc)


class HybridSimulator:
    """Fixed-step RK4 simulator of a :class:`HybridModel` with event location.

    Args:
        model: the hybrid model.
        dt: control step (s).
        substeps: RK4 sub-steps per control step.
        event_tol: tolerance of the event time (s).
        max_events_per_step: a step with more events raises :class:`ZenoError`.
        watch: the transitions whose guards this simulator watches when a step is given no phase table
            (default: all).

    Phase tables. Which guards are watched can depend on a task's phase: ``table (P, K)`` (int) gives, for the
    row ``p`` the step is in and each transition ``k``, the row after ``k`` fires, or -1 where ``k``'s guard is
    not watched in row ``p`` (only transitions leaving the current mode are ever watched). An env builds it from
    its task (the expected switch moves on to the next phase, a transition the task does not expect moves to a
    row that watches nothing, since the episode fails there); :func:`armed_table` builds the table of a known
    sequence of transitions. The compiled step (:mod:`vsa_envs.sim.compiled`) reads the same table.
    """

    def __init__(
        self,
        model: HybridModel,
        dt: float,
        substeps: int = 1,
        event_tol: float = 1e-10,
        max_events_per_step: int = 16,
        watch: tuple[int, ...] | None = None,
    ) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be positive, got {dt}")
        if int(substeps) < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        if not (np.isfinite(event_tol) and event_tol > 0):
            raise ValueError(f"event_tol must be positive, got {event_tol}")
        if int(max_events_per_step) < 0:
            raise ValueError(f"max_events_per_step must be >= 0, got {max_events_per_step}")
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
        self._from = tuple(model.transitions_from(i) for i in range(model.n_modes))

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

        Returns:
            ``(x_next (n,), mode_next, events)``.

        Raises:
            ZenoError: more than ``max_events_per_step`` events in the step.
        """
        x = np.asarray(x, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        w = self._check_w(w, (self.model.disturbance_dim,))
        events: list[Event] = []
        if schedule is not None:
            x, mode = self._scheduled_step(x, int(mode), u, float(t), w, schedule, events)
            return x, mode, events
        if armed is not None:
            if table is not None:
                raise ValueError("give a phase table or an armed sequence, not both")
            table, phase = armed_table(armed, len(self.model.transitions)), 0
        table = self.default_table if table is None else table
        p = int(phase)
        for s in range(self.substeps):
            n_events = len(events)
            x, mode, p = self._substep(x, mode, u, t + s * self.h, self.h, events, w, table=table, phase=p)
            for ev in events[n_events:]:  # the command held on, in the new mode's coordinates
                u = np.asarray(self.model.control_jump(ev.transition, u), dtype=np.float64)
        return x, mode, events

    def _zeno(self, events: list[Event], t: float, x: Array, mode: int, index: int | None = None) -> ZenoError:
        return ZenoError(
            f"more than {self.max_events_per_step} events in one step (Zeno behaviour?) at t = {t:.6g} s "
            f"in mode {mode}",
            events, t, x, mode, index,
        )  # fmt: skip

    def _substep(
        self,
        x: Array,
        mode: int,
        u: Array,
        t: float,
        h: float,
        events: list[Event],
        w: Array | None = None,
        index: int | None = None,
        table: Array | None = None,
        phase: int = 0,
    ) -> tuple[Array, int, int]:
        """Integrate ``h`` seconds from ``(t, x)``, firing every event on the way, the guards watched by row
        ``phase`` of the phase ``table`` (default :attr:`default_table`): ``(x, mode, phase)`` at the end."""
        table = self.default_table if table is None else table
        remaining = h
        while True:
            x1 = rk4(self.model, mode, x, u, remaining, w)
            leaving = self._watched(mode, table, phase)
            hit = self._first_event(x, x1, mode, u, remaining, w, leaving=leaving) if leaving else None
            if hit is None:
                return x1, mode, phase
            tau, k, x_minus = hit
            if len(events) >= self.max_events_per_step:
                raise self._zeno(events, t + tau, x_minus, mode, index)
            tr = self.model.transitions[k]
            x_plus = np.asarray(self.model.jump(k, x_minus), dtype=np.float64)
            t = t + tau
            events.append(Event(float(t), k, tr.name, x_minus, x_plus, int(mode), int(tr.target)))
            phase = int(table[phase, k])
            x, mode = x_plus, tr.target
            u = np.asarray(self.model.control_jump(k, u), dtype=np.float64)  # the rest of the sub-step
            remaining = remaining - tau
            if remaining <= self.event_tol:
                return x, mode, phase

    def _watched(self, mode: int, table: Array, phase: int) -> tuple[int, ...]:
        """The transitions leaving ``mode`` that row ``phase`` of ``table`` watches."""
        row = table[phase]
        return tuple(k for k in self._from[mode] if row[k] >= 0)

    def _first_event(
        self, x0: Array, x1: Array, mode: int, u: Array, h: float, w: Array | None = None,
        leaving: tuple[int, ...] = (),
    ) -> tuple[float, int, Array] | None:
        """The earliest of the transitions ``leaving`` whose guard crosses on ``(0, h]``: ``(tau, k, x(tau))``.

        Candidates: the interior extrema of the cubic Hermite model of each guard, then ``h``
        (module docstring, "Grazing").
        """
        if not leaving:
            return None
        model = self.model
        f0 = field(model, mode, x0, u, w)
        f1 = field(model, mode, x1, u, w)
        best: tuple[float, int] | None = None
        for k in leaving:
            direction = model.transitions[k].direction
            g0 = float(model.guard(k, x0))
            g1 = float(model.guard(k, x1))
            d0 = float(np.dot(model.guard_gradient(k, x0), f0))
            d1 = float(np.dot(model.guard_gradient(k, x1), f1))
            fn = lambda s, k=k: float(model.guard(k, rk4(model, mode, x0, u, s, w)))  # noqa: E731
            sa, ga = 0.0, g0
            tau = None
            for s in (*_hermite_extrema(g0, g1, d0, d1, h), h):
                if best is not None and sa >= best[0]:
                    break  # an earlier transition already fires
                gs = g1 if s == h else fn(s)
                if _crossed(direction, ga, gs):
                    from scipy.optimize import brentq  # here, not at the top: scipy.optimize takes ~1 s to import

                    tau = s if gs == 0.0 else brentq(fn, sa, s, xtol=self.event_tol, rtol=4 * np.finfo(float).eps)
                    break
                sa, ga = s, gs
            if tau is not None and (best is None or tau < best[0]):
                best = (tau, k)
        if best is None:
            return None
        tau, k = best
        x_minus = x1 if tau == h else rk4(model, mode, x0, u, tau, w)
        return tau, k, x_minus

    def _scheduled_step(
        self,
        x: Array,
        mode: int,
        u: Array,
        t: float,
        w: Array | None,
        schedule: Sequence[tuple[float, int]],
        events: list[Event],
    ) -> tuple[Array, int]:
        """One control step with time-based switching (the loop of :func:`simulate_schedule`)."""
        t_end = t + self.dt
        pending = []
        for item in schedule:
            if len(item) != 2:
                raise ValueError(f"schedule entries must be (time, transition) pairs, got {item!r}")
            T, k = float(item[0]), int(item[1])
            if not 0 <= k < len(self.model.transitions):
                raise ValueError(f"schedule: transition {k} out of range")
            if t < T <= t_end:
                pending.append((T, k))
        pending.sort(key=lambda p: p[0])
        model, h, i = self.model, self.h, 0
        while i < len(pending) or t < t_end - 1e-15:
            t_next = min(t + h, t_end)
            if i < len(pending) and pending[i][0] <= t_next:
                T, k = pending[i]
                tau = T - t
                if tau > 0:
                    x = rk4(model, mode, x, u, tau, w)
                tr = model.transitions[k]
                if tr.source != mode:
                    raise ValueError(f"schedule: transition {tr.name!r} leaves mode {tr.source}, not {mode}")
                if len(events) >= self.max_events_per_step:
                    raise self._zeno(events, T, x, mode)
                x_plus = np.asarray(model.jump(k, x), dtype=np.float64)
                events.append(Event(T, k, tr.name, x, x_plus, int(mode), int(tr.target)))
                x, t, mode, i = x_plus, T, tr.target, i + 1
                u = np.asarray(model.control_jump(k, u), dtype=np.float64)
                continue
            x = rk4(model, mode, x, u, t_next - t, w)
            t = t_next
        return x, mode

    # --- batch of independent systems ----------------------------------------------------------
    def step_batch(
        self, x: Array, modes: Array, u: Array, t: Array | float = 0.0, w: Array | None = None,
        table: Array | None = None, phases: Array | None = None,
    ) -> tuple[Array, Array, list[list[Event]]]:
        """Advance ``B`` independent systems one control step (event-based switching).

        The RK4 sub-steps are computed batched, one mode group at a time; only the systems whose
        guards cross in a sub-step, or whose guard model has an interior extremum there (a
        possible grazing event), are re-integrated one by one with event location. The result
        equals :meth:`step` row by row.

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
        x = np.array(x, dtype=np.float64)
        modes = np.array(modes, dtype=np.int64)
        u = np.array(u, dtype=np.float64)  # a copy: a row's command is re-based at its events
        t = np.broadcast_to(np.asarray(t, dtype=np.float64), modes.shape)
        w = self._check_w(w, (x.shape[0], self.model.disturbance_dim))
        events: list[list[Event]] = [[] for _ in range(x.shape[0])]
        model = self.model
        table = self.default_table if table is None else np.asarray(table, dtype=np.int64)
        phases = np.zeros(modes.shape, dtype=np.int64) if phases is None else np.array(phases, dtype=np.int64)
        n_rows = table.shape[0]
        for s in range(self.substeps):
            if model.n_modes == 1 and not self._from[0]:
                x = rk4(model, 0, x, u, self.h, w)
                continue
            x_new = np.empty_like(x)
            key = modes * n_rows + phases  # group by the mode and the phase-table row at the start of the sub-step
            for kk in np.unique(key):
                mode, row = divmod(int(kk), n_rows)
                leaving = self._watched(mode, table, row)
                idx = np.flatnonzero(key == kk)
                x0, ui = x[idx], u[idx]
                wi = None if w is None else w[idx]
                x1 = rk4(model, mode, x0, ui, self.h, wi)
                check = np.zeros(idx.shape, dtype=bool)
                if leaving:
                    f0 = field(model, mode, x0, ui, wi)
                    f1 = field(model, mode, x1, ui, wi)
                for k in leaving:
                    g0, g1 = model.guard(k, x0), model.guard(k, x1)
                    check |= _crossed(model.transitions[k].direction, g0, g1)
                    d0 = np.sum(model.guard_gradient(k, x0) * f0, axis=-1)
                    d1 = np.sum(model.guard_gradient(k, x1) * f1, axis=-1)
                    check |= _may_have_extrema(g0, g1, d0, d1, self.h)
                x_new[idx] = x1
                for j in np.flatnonzero(check):
                    b = int(idx[j])
                    wb = None if wi is None or not np.any(wi[j]) else wi[j]
                    n_events = len(events[b])
                    xb, mb, pb = self._substep(
                        x0[j], mode, ui[j], float(t[b]) + s * self.h, self.h, events[b], wb, index=b,
                        table=table, phase=row,
                    )
                    x_new[b] = xb
                    modes[b], phases[b] = mb, pb
                    for ev in events[b][n_events:]:  # the command held on, in the new mode's coordinates
                        u[b] = model.control_jump(ev.transition, u[b])
            x = x_new
        return x, modes, events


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
    h = dt / substeps
    n_steps = int(np.ceil((t_final - t0) / dt - 1e-9))
    ts = [t0]
    xs = [np.asarray(x0, dtype=np.float64)]
    active: list[int] = []
    switches: list[tuple[Array, Array]] = []
    x = xs[0]
    j = 0
    t = t0
    for k in range(n_steps):
        t_end = min(t0 + (k + 1) * dt, t_final)
        u = np.asarray(control(t, x), dtype=np.float64)
        active.append(int(modes[j]))
        # a switch at (or within rounding of) the step's end fires in this step: its end state is post-jump
        while t < t_end - 1e-15 or (j < len(switch_times) and switch_times[j] <= t_end):
            t_next = min(t + h, t_end)
            if j < len(switch_times) and switch_times[j] <= t_next:
                # integrate up to the switch, jump, continue in the next phase
                tau = switch_times[j] - t
                if tau > 0:
                    x = rk4(model, modes[j], x, u, tau)
                x_plus = np.asarray(model.jump(transitions[j], x), dtype=np.float64)
                switches.append((x, x_plus))
                u = np.asarray(model.control_jump(transitions[j], u), dtype=np.float64)
                x, t, j = x_plus, switch_times[j], j + 1
                continue
            x = rk4(model, modes[j], x, u, t_next - t)
            t = t_next
        ts.append(t_end)
        xs.append(x)
    return ScheduleResult(np.asarray(ts), np.asarray(xs), np.asarray(active, dtype=np.int64), tuple(switches))
