"""Event-locating simulator vs scipy's solve_ivp with events (the reference), and time-based switching."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vsa_envs.models import LinearSwitchingParams, LinearSwitchingSystem, Pendulum
from vsa_envs.sim.integrators import rk4
from vsa_envs.sim.simulator import HybridSimulator, simulate_schedule


def _reference_events(model: LinearSwitchingSystem, x0, control, t_end: float):
    """Event times and pre/post-jump states by solve_ivp (DOP853, tol 1e-12) with terminal events."""
    x, t, mode, out = np.asarray(x0, float), 0.0, 0, []
    while True:
        leaving = model.transitions_from(mode)
        fun = lambda tt, y, mode=mode: model.f(mode, y, control(tt))
        if not leaving:
            sol = solve_ivp(fun, (t, t_end), x, method="DOP853", rtol=1e-12, atol=1e-12)
            return out, sol.y[:, -1], mode
        k = leaving[0]
        ev = lambda tt, y, k=k: model.guard(k, y)
        ev.terminal, ev.direction = True, model.transitions[k].direction
        sol = solve_ivp(fun, (t, t_end), x, method="DOP853", rtol=1e-12, atol=1e-12, events=ev)
        if sol.status != 1:
            return out, sol.y[:, -1], mode
        te, xe = float(sol.t_events[0][0]), sol.y_events[0][0]
        xp = model.jump(k, xe)
        out.append((te, k, xe, xp))
        x, t, mode = xp, te, model.transitions[k].target


def _run(sim: HybridSimulator, x0, control, t_end: float):
    x, mode, t, events = np.asarray(x0, float), 0, 0.0, []
    for _ in range(int(round(t_end / sim.dt))):
        x, mode, ev = sim.step(x, mode, control(t), t)
        events += ev
        t += sim.dt
    return events, x, mode


@pytest.mark.parametrize(
    "params,control",
    [
        # up through x1 = 2 (to the via-point), then down through x1 = 1 in mode 2
        (LinearSwitchingParams(guard_levels=(2.0, 1.0), guard_directions=(1, -1)), np.array([1.5])),
        # both switches inside one control step, and inside one RK4 sub-step
        (LinearSwitchingParams(guard_levels=(2.0, 2.0004)), np.array([1.5])),
        # downward crossings from a displaced start
        (LinearSwitchingParams(guard_levels=(0.5, -0.2), guard_directions=(-1, -1)), np.array([0.3])),
    ],
)
def test_event_times_and_jumps_match_solve_ivp(params, control) -> None:
    model = LinearSwitchingSystem(params)
    sim = HybridSimulator(model, dt=0.01, substeps=10)
    x0 = np.array([1.0, 0.0]) if params.guard_directions[0] < 0 else np.array([0.0, 0.0])
    u = control
    control = lambda t: u
    events, x_end, mode_end = _run(sim, x0, control, 4.0)
    ref, x_ref, mode_ref = _reference_events(model, x0, control, 4.0)
    assert len(events) == len(ref) == 2
    for ev, (te, k, xm, xp) in zip(events, ref, strict=True):
        assert ev.transition == k
        assert abs(ev.time - te) < 1e-9
        np.testing.assert_allclose(ev.state_before, xm, atol=1e-9)
        np.testing.assert_allclose(ev.state_after, xp, atol=1e-9)
    assert mode_end == mode_ref == 2
    np.testing.assert_allclose(x_end, x_ref, atol=1e-8)


def test_guard_is_zero_at_event_to_tolerance() -> None:
    model = LinearSwitchingSystem()
    sim = HybridSimulator(model, dt=0.05, substeps=2, event_tol=1e-12)
    events, _, _ = _run(sim, [0.0, 0.0], lambda t: np.array([1.5]), 4.0)
    for ev in events:
        # |g(x(T-))| <= |g'| * tol, with |x1'| = |x2| < 3 here
        assert abs(model.guard(ev.transition, ev.state_before)) < 1e-10


def test_two_events_in_one_control_step_are_both_fired() -> None:
    model = LinearSwitchingSystem(LinearSwitchingParams(guard_levels=(2.0, 2.0004)))
    sim = HybridSimulator(model, dt=0.1, substeps=1)
    x, mode, t, n_two = np.zeros(2), 0, 0.0, 0
    for _ in range(40):
        x, mode, ev = sim.step(x, mode, np.array([1.5]), t)
        t += 0.1
        n_two += len(ev) == 2
    assert n_two == 1 and mode == 2


def test_event_direction_is_respected() -> None:
    # x1 rises through 2 (no event for a downward guard), then falls back through it (event)
    model = LinearSwitchingSystem(LinearSwitchingParams(guard_levels=(2.0, -100.0), guard_directions=(-1, -1)))
    sim = HybridSimulator(model, dt=0.01, substeps=4)
    x, mode, t = np.array([1.0, 2.0]), 0, 0.0
    times = []
    for _ in range(400):
        x, mode, ev = sim.step(x, mode, np.zeros(1), t)
        t += 0.01
        times += [e.time for e in ev]
    # closed form in mode 0 (k = 1): x1 = cos t + 2 sin t = sqrt(5) cos(t - atan2(2, 1))
    phi = np.arctan2(2.0, 1.0)
    t_down = phi + np.arccos(2.0 / np.sqrt(5.0))
    assert len(times) == 1 and abs(times[0] - t_down) < 1e-9


def test_step_batch_equals_single_steps() -> None:
    model = LinearSwitchingSystem(LinearSwitchingParams(guard_levels=(1.5, 1.5), guard_directions=(1, 0)))
    sim = HybridSimulator(model, dt=0.02, substeps=3)
    rng = np.random.default_rng(0)
    X = rng.normal(size=(16, 2)) * 0.3 + np.array([1.0, 1.5])
    modes = rng.integers(0, 2, size=16)
    xs, ms = X.copy(), modes.copy()
    n_events = 0
    for k in range(60):
        U = rng.normal(size=(16, 1)) + 1.0
        t = k * sim.dt
        Xn, Mn, evs = sim.step_batch(xs, ms, U, t)
        for b in range(16):
            xb, mb, eb = sim.step(xs[b], int(ms[b]), U[b], t)
            np.testing.assert_allclose(Xn[b], xb, rtol=0, atol=1e-14)
            assert Mn[b] == mb and [e.time for e in evs[b]] == [e.time for e in eb]
        n_events += sum(len(e) for e in evs)
        xs, ms = Xn, Mn
    assert n_events > 5


def test_no_transition_model_batch_is_plain_rk4() -> None:
    model = Pendulum()
    sim = HybridSimulator(model, dt=0.01, substeps=2)
    X = np.array([[0.1, 0.0], [1.0, -2.0]])
    U = np.array([[0.5], [-1.0]])
    Xn, modes, evs = sim.step_batch(X, np.zeros(2, int), U)
    np.testing.assert_allclose(Xn, rk4(model, 0, rk4(model, 0, X, U, 0.005), U, 0.005))
    assert evs == [[], []]


def test_schedule_switches_at_given_times_and_matches_solve_ivp() -> None:
    model = LinearSwitchingSystem()
    T = (1.003, 2.5)
    u = lambda t, x: np.array([np.sin(t)])
    res = simulate_schedule(model, np.array([0.2, 0.0]), (0, 1, 2), T, (0, 1), u, 3.0, dt=0.01, substeps=4)
    assert res.x.shape == (301, 2) and res.modes.shape == (300,)
    assert len(res.switch_states) == 2
    # reference: each phase by solve_ivp with the same zero-order-hold input
    zoh = lambda t: np.array([np.sin(np.floor(t / 0.01 + 1e-9) * 0.01)])
    x, bounds = np.array([0.2, 0.0]), (0.0, *T, 3.0)
    for j in range(3):
        grid = np.unique(np.r_[np.arange(bounds[j], bounds[j + 1], 0.01), bounds[j + 1]])
        grid = np.unique(np.r_[bounds[j], np.ceil(grid / 0.01 - 1e-9) * 0.01, bounds[j + 1]])
        grid = grid[(grid >= bounds[j]) & (grid <= bounds[j + 1])]
        for a, b in zip(grid[:-1], grid[1:], strict=True):
            sol = solve_ivp(lambda t, y: model.f(j, y, zoh(a)), (a, b), x, method="DOP853", rtol=1e-12, atol=1e-12)
            x = sol.y[:, -1]
        if j < 2:
            np.testing.assert_allclose(res.switch_states[j][0], x, atol=1e-9)
            x = model.jump(j, x)
    np.testing.assert_allclose(res.x[-1], x, atol=1e-9)


def test_bad_arguments_raise() -> None:
    with pytest.raises(ValueError):
        HybridSimulator(Pendulum(), dt=0.0)
    with pytest.raises(ValueError):
        HybridSimulator(Pendulum(), dt=0.01, substeps=0)
    with pytest.raises(ValueError):
        simulate_schedule(LinearSwitchingSystem(), np.zeros(2), (0, 1), (1.0, 2.0), (0,), lambda t, x: [0.0], 3.0, 0.01)
