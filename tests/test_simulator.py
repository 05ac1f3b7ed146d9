"""Event-locating simulator vs scipy's solve_ivp with events (the reference), and time-based switching."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from vsa_envs.models import LinearSwitchingParams, LinearSwitchingSystem, Pendulum, PendulumParams, VSAPendulum
from vsa_envs.sim import ZenoError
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


# ------------------------------------------------------------------------------------------------
# external generalised forces w
# ------------------------------------------------------------------------------------------------
def _rk4_disturbed(model, mode, x, u, w, h):
    """RK4 of ``f + disturbance_field`` written out here (the reference for ``w``)."""
    F = lambda z: model.f(mode, z, u) + model.disturbance_field(mode, z, w)
    k1 = F(x)
    k2 = F(x + 0.5 * h * k1)
    k3 = F(x + 0.5 * h * k2)
    k4 = F(x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@pytest.mark.parametrize(
    "model,x0,u",
    [
        (Pendulum(PendulumParams(mass=1.3, length=0.7)), np.array([0.4, -1.0]), np.array([0.3])),
        (VSAPendulum(), np.array([0.4, -1.0, 12.0]), np.array([0.3, 2.0])),
    ],
)
def test_step_with_w_integrates_f_plus_disturbance_field(model, x0, u) -> None:
    sim = HybridSimulator(model, dt=0.02, substeps=3)
    w = np.array([0.7])
    x_ref = x0
    for _ in range(3):
        x_ref = _rk4_disturbed(model, 0, x_ref, u, w, sim.h)
    x, mode, ev = sim.step(x0, 0, u, 0.0, w=w)
    np.testing.assert_array_equal(x, x_ref)
    assert mode == 0 and ev == []
    # the force is a torque on q: the same as adding it to the torque input of the plain pendulum
    if isinstance(model, Pendulum):
        np.testing.assert_allclose(x, sim.step(x0, 0, u + w)[0], rtol=0, atol=1e-15)
    # w = None and w = 0 take exactly the undisturbed arithmetic
    x_none = sim.step(x0, 0, u)[0]
    np.testing.assert_array_equal(sim.step(x0, 0, u, w=np.zeros(1))[0], x_none)
    x_plain = x0
    for _ in range(3):
        x_plain = rk4(model, 0, x_plain, u, sim.h)
    np.testing.assert_array_equal(x_none, x_plain)


def test_bad_w_raises() -> None:
    sim = HybridSimulator(Pendulum(), dt=0.01)
    with pytest.raises(ValueError, match="shape"):
        sim.step(np.zeros(2), 0, np.zeros(1), w=np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        sim.step(np.zeros(2), 0, np.zeros(1), w=np.array([np.nan]))
    with pytest.raises(ValueError, match="shape"):
        sim.step_batch(np.zeros((3, 2)), np.zeros(3, int), np.zeros((3, 1)), w=np.zeros(3))


def test_step_with_w_locates_events_of_the_disturbed_flow() -> None:
    # x1'' = -x1 + u + w in mode 0: the force moves the event; compare with solve_ivp on the disturbed field
    model = LinearSwitchingSystem()
    sim = HybridSimulator(model, dt=0.01, substeps=4)
    u, w = np.array([1.0]), np.array([0.8])
    x, mode, t, events = np.zeros(2), 0, 0.0, []
    while not events:
        x, mode, ev = sim.step(x, mode, u, t, w=w)
        events += ev
        t += sim.dt
    ev = solve_ivp(lambda tt, y: model.f(0, y, u) + model.disturbance_field(0, y, w), (0.0, 5.0), np.zeros(2),
                   method="DOP853", rtol=1e-12, atol=1e-12, events=lambda tt, y: model.guard(0, y))  # fmt: skip
    assert abs(events[0].time - ev.t_events[0][0]) < 1e-9
    assert (events[0].mode_before, events[0].mode_after) == (0, 1)


def test_step_batch_with_w_equals_single_steps() -> None:
    model = LinearSwitchingSystem(LinearSwitchingParams(guard_levels=(1.5, 1.5), guard_directions=(1, 0)))
    sim = HybridSimulator(model, dt=0.02, substeps=3)
    rng = np.random.default_rng(1)
    xs = rng.normal(size=(12, 2)) * 0.3 + np.array([1.0, 1.5])
    ms = rng.integers(0, 2, size=12)
    n_events = 0
    for k in range(50):
        U = rng.normal(size=(12, 1)) + 1.0
        W = rng.normal(size=(12, 1))
        W[::3] = 0.0  # some systems undisturbed
        Xn, Mn, evs = sim.step_batch(xs, ms, U, k * sim.dt, w=W)
        for b in range(12):
            xb, mb, eb = sim.step(xs[b], int(ms[b]), U[b], k * sim.dt, w=W[b])
            np.testing.assert_allclose(Xn[b], xb, rtol=0, atol=1e-14)
            assert Mn[b] == mb and [(e.time, e.mode_before, e.mode_after) for e in evs[b]] == [
                (e.time, e.mode_before, e.mode_after) for e in eb
            ]
        n_events += sum(len(e) for e in evs)
        xs, ms = Xn, Mn
    assert n_events > 5
    # pendulum batch: w enters every row
    pend = HybridSimulator(VSAPendulum(), dt=0.01, substeps=2)
    X = np.array([[0.1, 0.0, 5.0], [1.0, -2.0, 20.0]])
    U = np.array([[0.5, 1.0], [-1.0, 0.0]])
    W = np.array([[0.3], [-2.0]])
    Xn, _, _ = pend.step_batch(X, np.zeros(2, int), U, w=W)
    for b in range(2):
        np.testing.assert_allclose(Xn[b], pend.step(X[b], 0, U[b], w=W[b])[0], rtol=0, atol=1e-15)


# ------------------------------------------------------------------------------------------------
# time-based switching inside a step, mode fields, Zeno
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("substeps", [1, 4])
def test_schedule_step_equals_simulate_schedule(substeps: int) -> None:
    model = LinearSwitchingSystem()
    dt, t0 = 0.01, 0.25
    T = (0.25 + 0.7 + 0.0037, 0.25 + 1.5)  # inside a sub-step, and exactly at a step's end (k = 150)
    u = lambda t, x: np.array([np.sin(3 * t) + 0.2 * x[0]])
    ref = simulate_schedule(model, np.array([0.2, 0.1]), (0, 1, 2), T, (0, 1), u, t0 + 2.0, dt, substeps, t0)
    sim = HybridSimulator(model, dt, substeps)
    schedule = list(zip(T, (0, 1), strict=True))
    x, mode, events = np.array([0.2, 0.1]), 0, []
    for k in range(200):
        t = ref.t[k]
        x, mode, ev = sim.step(x, mode, u(t, x), t, schedule=schedule)
        events += ev
        np.testing.assert_allclose(x, ref.x[k + 1], rtol=0, atol=1e-13)
        assert k + 1 == 200 or mode == ref.modes[k + 1]
    assert [e.time for e in events] == list(T)
    assert [(e.mode_before, e.mode_after, e.transition) for e in events] == [(0, 1, 0), (1, 2, 1)]
    for e, (xm, xp) in zip(events, ref.switch_states, strict=True):
        np.testing.assert_allclose(e.state_before, xm, rtol=0, atol=1e-13)
        np.testing.assert_allclose(e.state_after, xp, rtol=0, atol=1e-13)


def test_schedule_ignores_guards_and_checks_transitions() -> None:
    model = LinearSwitchingSystem()
    sim = HybridSimulator(model, dt=0.1, substeps=2)
    x0 = np.array([1.99, 1.0])  # the guard x1 = 2 is crossed in this step, but no switch is scheduled
    x, mode, ev = sim.step(x0, 0, np.zeros(1), 0.0, schedule=[(5.0, 0)])
    assert mode == 0 and ev == [] and x[0] > 2.0
    np.testing.assert_array_equal(x, rk4(model, 0, rk4(model, 0, x0, np.zeros(1), 0.05), np.zeros(1), 0.05))
    with pytest.raises(ValueError, match="leaves mode"):
        sim.step(x0, 0, np.zeros(1), 0.0, schedule=[(0.05, 1)])
    with pytest.raises(ValueError, match="out of range"):
        sim.step(x0, 0, np.zeros(1), 0.0, schedule=[(0.05, 7)])
    # a time at the step's start belongs to the previous step; one at its end to this one
    assert sim.step(x0, 0, np.zeros(1), 0.0, schedule=[(0.0, 0)])[1] == 0
    x, mode, ev = sim.step(x0, 0, np.zeros(1), 0.0, schedule=[(0.1, 0)])
    assert mode == 1 and ev[0].time == 0.1
    np.testing.assert_array_equal(x, model.jump(0, ev[0].state_before))


def test_zeno_raises_with_the_events_attached() -> None:
    model = LinearSwitchingSystem(LinearSwitchingParams(guard_levels=(2.0, 2.0004)))
    sim = HybridSimulator(model, dt=0.1, substeps=1, max_events_per_step=1)
    x, mode, t = np.zeros(2), 0, 0.0
    with pytest.raises(ZenoError) as info:
        for _ in range(40):
            x, mode, _ = sim.step(x, mode, np.array([1.5]), t)
            t += 0.1
    err = info.value
    assert isinstance(err, RuntimeError) and err.index is None
    assert [(e.name, e.mode_before, e.mode_after) for e in err.events] == [("switch_1_2", 0, 1)]
    assert err.mode == 1 and err.time > err.events[0].time and abs(err.state[0] - 2.0004) < 1e-9
    assert pickle.loads(pickle.dumps(err)).events[0].time == err.events[0].time
    # the same in a batch: the row is named
    with pytest.raises(ZenoError) as info:
        sim.step_batch(np.stack([np.zeros(2), x]), np.array([0, mode]), np.array([[0.0], [1.5]]), np.array([0.0, t]))
    assert info.value.index == 1 and len(info.value.events) == 1
    # and with a schedule
    sim2 = HybridSimulator(LinearSwitchingSystem(), dt=0.1, max_events_per_step=1)
    with pytest.raises(ZenoError) as info:
        sim2.step(np.zeros(2), 0, np.zeros(1), 0.0, schedule=[(0.02, 0), (0.05, 1)])
    assert [e.time for e in info.value.events] == [0.02]


def test_a_command_held_across_a_mid_step_jump_is_rebased():
    """The MACCEPA grasp mirrors servo 1 (qm1+ = -qm1): the servo command held on after a grasp inside a step is
    mirrored too (``model.control_jump``), so one step across the grasp equals the step split at the grasp with
    the mirrored command, in the single and the batched simulator."""
    from vsa_envs.models import MACCEPABrachiator
    from vsa_envs.sim import HybridSimulator
    from vsa_envs.sim.integrators import rk4

    model = MACCEPABrachiator()
    np.testing.assert_array_equal(model.control_jump(0, np.array([0.3, 0.7])), [-0.3, 0.7])
    dt, T = 0.01, 0.0037
    x0 = np.array([0.2, 1.1, 0.4, -0.3, 0.25, 0.6, 0.1, 0.0])
    u = np.array([0.5, 0.8])
    sim = HybridSimulator(model, dt, substeps=1)
    x, mode, events = sim.step(x0, 0, u, 0.0, schedule=[(T, 0)])
    assert [e.name for e in events] == ["grasp_1"] and mode == 1
    x_minus = rk4(model, 0, x0, u, T)
    expected = rk4(model, 1, model.jump(0, x_minus), np.array([-0.5, 0.8]), dt - T)
    np.testing.assert_allclose(x, expected, rtol=0, atol=1e-14)


class _Reverser:
    """x' = u in two modes; crossing x = 0.5 upwards jumps to mode 1, where the held command means -u."""

    @staticmethod
    def model():
        from vsa_envs.models import HybridModel, Transition

        class Reverser(HybridModel):
            state_names, control_names = ("x",), ("u",)
            mode_names = ("a", "b")
            transitions = (Transition("cross", 0, 1, +1),)

            def f(self, mode, x, u):
                return np.asarray(u, dtype=np.float64) * np.ones_like(x)

            def jacobians(self, mode, x, u):
                return np.zeros(x.shape + (1,)), np.ones(x.shape + (1,))

            def guard(self, k, x):
                return np.asarray(x)[..., 0] - 0.5

            def guard_gradient(self, k, x):
                return np.ones_like(x)

            def jump(self, k, x):
                return np.array(x, dtype=np.float64)

            def jump_jacobian(self, k, x):
                return np.ones(np.shape(x) + (1,))

            def control_jump(self, k, u):
                return -np.asarray(u, dtype=np.float64)

        return Reverser()


def test_event_inside_a_step_rebases_the_command_for_the_rest_of_it():
    model = _Reverser.model()
    sim = HybridSimulator(model, 0.01, substeps=2)
    x, mode, events = sim.step(np.array([0.47]), 0, np.array([10.0]), 0.0)
    assert mode == 1 and events[0].time == pytest.approx(0.003, abs=1e-9)
    # 3 ms up at +10 to the guard, then the remaining 7 ms (1 ms of sub-step 0, all of sub-step 1) at -10
    np.testing.assert_allclose(x, [0.5 - 10 * 0.007], atol=1e-9)
    xb, modes, evb = sim.step_batch(np.array([[0.47], [0.1]]), np.array([0, 0]), np.array([[10.0], [10.0]]), 0.0)
    np.testing.assert_allclose(xb, [[0.5 - 10 * 0.007], [0.2]], atol=1e-9)
    assert list(modes) == [1, 0] and len(evb[0]) == 1 and not evb[1]
