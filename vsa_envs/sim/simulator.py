"""Event-locating hybrid simulator: fixed-step RK4 with sub-steps, exact mode switches inside a step.

Within every RK4 sub-step of length ``h`` the guards of the transitions leaving the current mode
are evaluated at both ends. Where one changes sign in its direction, the event time ``tau`` in
``(0, h]`` is found by Brent's method on ``g(rk4(x, u, tau))`` to ``event_tol`` seconds, the jump
map is applied there, and integration continues in the new mode for the remaining ``h - tau``.
Several events in one control step are handled in turn. The control is held constant over a
control step (zero-order hold), as in the planners' discretisation.

:func:`simulate_schedule` runs the same integrator with a *time-based* switching schedule
(paper 2 eqs. 3-5): switch at given instants, whatever the guards say. This is what the planners
optimise; the envs run the event-based truth with :class:`HybridSimulator`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from vsa_envs.models.hybrid import Array, HybridModel
from vsa_envs.sim.integrators import rk4

__all__ = ["Event", "HybridSimulator", "ScheduleResult", "simulate_schedule"]


@dataclass(frozen=True)
class Event:
    """A fired transition.

    Attributes:
        time: event time (s), absolute.
        transition: index into ``model.transitions``.
        name: the transition's name.
        state_before: ``x(T-)``, shape (n,).
        state_after: ``x(T+) = Delta(x(T-))``, shape (n,).
    """

    time: float
    transition: int
    name: str
    state_before: Array
    state_after: Array


def _crossed(direction: int, g0: Array, g1: Array) -> Array:
    """Whether a guard went from strictly before its surface to on or past it."""
    if direction < 0:
        return (g0 > 0.0) & (g1 <= 0.0)
    if direction > 0:
        return (g0 < 0.0) & (g1 >= 0.0)
    return ((g0 > 0.0) & (g1 <= 0.0)) | ((g0 < 0.0) & (g1 >= 0.0))


class HybridSimulator:
    """Fixed-step RK4 simulator of a :class:`HybridModel` with event location.

    Args:
        model: the hybrid model.
        dt: control step (s).
        substeps: RK4 sub-steps per control step.
        event_tol: tolerance of the event time (s).
        max_events_per_step: a step with more events raises ``RuntimeError`` (Zeno guard).
    """

    def __init__(
        self,
        model: HybridModel,
        dt: float,
        substeps: int = 1,
        event_tol: float = 1e-10,
        max_events_per_step: int = 16,
    ) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be positive, got {dt}")
        if int(substeps) < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.model = model
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.h = self.dt / self.substeps
        self.event_tol = float(event_tol)
        self.max_events_per_step = int(max_events_per_step)
        self._leaving = tuple(model.transitions_from(i) for i in range(model.n_modes))

    # --- single system -------------------------------------------------------------------------
    def step(self, x: Array, mode: int, u: Array, t: float = 0.0) -> tuple[Array, int, list[Event]]:
        """Advance one control step from ``(t, x, mode)`` with input ``u`` held constant.

        Args:
            x: state, shape (n,).
            mode: current mode index.
            u: input, shape (m,).
            t: current time (s), used to time-stamp events.

        Returns:
            ``(x_next (n,), mode_next, events)``.
        """
        x = np.asarray(x, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        events: list[Event] = []
        for s in range(self.substeps):
            x, mode = self._substep(x, mode, u, t + s * self.h, self.h, events)
        return x, mode, events

    def _substep(
        self, x: Array, mode: int, u: Array, t: float, h: float, events: list[Event]
    ) -> tuple[Array, int]:
        """Integrate ``h`` seconds from ``(t, x)``, firing every event on the way."""
        remaining = h
        while True:
            x1 = rk4(self.model, mode, x, u, remaining)
            hit = self._first_event(x, x1, mode, u, remaining)
            if hit is None:
                return x1, mode
            tau, k, x_minus = hit
            if len(events) >= self.max_events_per_step:
                raise RuntimeError(
                    f"more than {self.max_events_per_step} events in one step (Zeno behaviour?)"
                )
            tr = self.model.transitions[k]
            x_plus = np.asarray(self.model.jump(k, x_minus), dtype=np.float64)
            t = t + tau
            events.append(Event(float(t), k, tr.name, x_minus, x_plus))
            x, mode = x_plus, tr.target
            remaining = remaining - tau
            if remaining <= self.event_tol:
                return x, mode

    def _first_event(
        self, x0: Array, x1: Array, mode: int, u: Array, h: float
    ) -> tuple[float, int, Array] | None:
        """The earliest transition whose guard crosses on ``[0, h]``: ``(tau, k, x(tau))``."""
        best: tuple[float, int] | None = None
        for k in self._leaving[mode]:
            g0 = float(self.model.guard(k, x0))
            g1 = float(self.model.guard(k, x1))
            if not _crossed(self.model.transitions[k].direction, np.float64(g0), np.float64(g1)):
                continue
            if g1 == 0.0:
                tau = h
            else:
                fn = lambda s, k=k: float(self.model.guard(k, rk4(self.model, mode, x0, u, s)))  # noqa: B023
                tau = brentq(fn, 0.0, h, xtol=self.event_tol, rtol=4 * np.finfo(float).eps)
            if best is None or tau < best[0]:
                best = (tau, k)
        if best is None:
            return None
        tau, k = best
        x_minus = x1 if tau == h else rk4(self.model, mode, x0, u, tau)
        return tau, k, x_minus

    # --- batch of independent systems ----------------------------------------------------------
    def step_batch(
        self, x: Array, modes: Array, u: Array, t: Array | float = 0.0
    ) -> tuple[Array, Array, list[list[Event]]]:
        """Advance ``B`` independent systems one control step.

        The RK4 sub-steps are computed batched, one mode group at a time; only the systems whose
        guards cross in a sub-step are re-integrated one by one with event location.

        Args:
            x: states, shape (B, n).
            modes: mode indices, shape (B,), int.
            u: inputs, shape (B, m).
            t: current times, shape (B,) or a float.

        Returns:
            ``(x_next (B, n), modes_next (B,), events)`` where ``events[b]`` lists system b's events.
        """
        x = np.array(x, dtype=np.float64)
        modes = np.array(modes, dtype=np.int64)
        u = np.asarray(u, dtype=np.float64)
        t = np.broadcast_to(np.asarray(t, dtype=np.float64), modes.shape)
        events: list[list[Event]] = [[] for _ in range(x.shape[0])]
        single_mode = self.model.n_modes == 1
        for s in range(self.substeps):
            if single_mode and not self._leaving[0]:
                x = rk4(self.model, 0, x, u, self.h)
                continue
            x_new = np.empty_like(x)
            modes_start = modes.copy()  # group by the mode at the start of the sub-step
            for mode in np.unique(modes_start):
                idx = np.flatnonzero(modes_start == mode)
                x0, ui = x[idx], u[idx]
                x1 = rk4(self.model, int(mode), x0, ui, self.h)
                crossed = np.zeros(idx.shape, dtype=bool)
                for k in self._leaving[int(mode)]:
                    crossed |= _crossed(
                        self.model.transitions[k].direction, self.model.guard(k, x0), self.model.guard(k, x1)
                    )
                x_new[idx] = x1
                for j in np.flatnonzero(crossed):
                    b = idx[j]
                    xb, mb = self._substep(x0[j], int(mode), ui[j], float(t[b]) + s * self.h, self.h, events[b])
                    x_new[b] = xb
                    modes[b] = mb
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
        while t < t_end - 1e-15:
            t_next = min(t + h, t_end)
            if j < len(switch_times) and switch_times[j] <= t_next:
                # integrate up to the switch, jump, continue in the next phase
                tau = switch_times[j] - t
                if tau > 0:
                    x = rk4(model, modes[j], x, u, tau)
                x_plus = np.asarray(model.jump(transitions[j], x), dtype=np.float64)
                switches.append((x, x_plus))
                x, t, j = x_plus, switch_times[j], j + 1
                continue
            x = rk4(model, modes[j], x, u, t_next - t)
            t = t_next
        ts.append(t_end)
        xs.append(x)
    return ScheduleResult(np.asarray(ts), np.asarray(xs), np.asarray(active, dtype=np.int64), tuple(switches))
