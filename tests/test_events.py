"""Event semantics of the simulator (grazing, a start on a guard) and the saltation matrix.

References: closed forms of the harmonic oscillator, scipy's ``solve_ivp`` with events (DOP853,
tol 1e-12, a small ``max_step`` so that the reference itself cannot step over a graze), and central
finite differences of the simulator's event-based flow map.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from vsa_envs.models import HybridModel, LinearSwitchingParams, LinearSwitchingSystem, Transition
from vsa_envs.sim import HybridSimulator, rk4, saltation_matrix
from vsa_envs.sim.integrators import rk4_with_jacobians


# ------------------------------------------------------------------------------------------------
# grazing: the guard is crossed and re-crossed inside one RK4 sub-step
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("depth", [1e-5, 1e-6])
@pytest.mark.parametrize("which", ["x1_up", "x2_down"])
def test_grazing_event_inside_one_substep_is_found(which: str, depth: float) -> None:
    # mode 0 (k = 1), u = 0: x(t) = [cos(t - tp), -sin(t - tp)]; the guard's extremum is at t_c = 0.05,
    # the middle of the sub-step [0.04, 0.06], and passes the level by `depth` for 2 sqrt(2 depth) < 0.02 s
    t_c, h = 0.05, 0.02
    if which == "x1_up":  # x1 peaks at 1: guard x1 - (1 - depth), upwards
        params = LinearSwitchingParams(guard_levels=(1.0 - depth, 100.0), guard_directions=(1, 1))
        tp = t_c
    else:  # x2 dips to -1: guard x2 + (1 - depth), downwards (guard_states reads x2)
        level = -(1.0 - depth)
        params = LinearSwitchingParams(guard_levels=(level, 100.0), guard_directions=(-1, 1), guard_states=(1, 0))
        tp = t_c - np.pi / 2
    model = LinearSwitchingSystem(params)
    exact = lambda t: np.array([np.cos(t - tp), -np.sin(t - tp)])  # noqa: E731
    x0 = exact(0.0)
    t_event = t_c - np.arccos(1.0 - depth)
    # both ends of the sub-step are strictly before the surface: only a within-sub-step search finds it
    sign = params.guard_directions[0]
    assert sign * model.guard(0, exact(0.04)) < 0 and sign * model.guard(0, exact(0.06)) < 0
    sim = HybridSimulator(model, dt=h, substeps=1, event_tol=1e-13)
    x, mode, events = x0, 0, []
    for k in range(5):
        x, mode, ev = sim.step(x, mode, np.zeros(1), k * h)
        events += ev
    assert len(events) == 1 and mode == 1
    ev = events[0]
    assert (ev.mode_before, ev.mode_after) == (0, 1)
    g = lambda tt, y: model.guard(0, y)  # noqa: E731
    g.direction = sign
    ref = solve_ivp(lambda tt, y: model.f(0, y, np.zeros(1)), (0.0, 0.1), x0, method="DOP853",
                    rtol=1e-12, atol=1e-12, max_step=1e-3, events=g)  # fmt: skip
    assert abs(ref.t_events[0][0] - t_event) < 1e-9  # the reference agrees with the closed form
    # RK4 at h = 0.02 near a graze: the event-time error is the RK4 error / the guard's slope there
    assert abs(ev.time - ref.t_events[0][0]) < 2e-8
    np.testing.assert_allclose(ev.state_before, ref.y_events[0][0], rtol=0, atol=1e-9)
    # the batch path finds the same event
    Xb, Mb, evb = sim.step_batch(np.stack([exact(0.04), exact(0.0)]), np.zeros(2, int), np.zeros((2, 1)), 0.04)
    x1, m1, ev1 = sim.step(exact(0.04), 0, np.zeros(1), 0.04)
    assert Mb[0] == m1 == 1 and len(evb[0]) == len(ev1) == 1 and evb[0][0].time == ev1[0].time and evb[1] == []
    np.testing.assert_allclose(Xb[0], x1, rtol=0, atol=1e-15)


def test_cross_recross_cross_in_one_substep_fires_at_the_first_crossing() -> None:
    # direction 0 (either way): x1 = cos(t - tp) passes 1 - d up, then down again inside one sub-step;
    # with the guard in both directions the first (upward) crossing fires, not the later one
    d, t_c = 1e-4, 0.05
    model = LinearSwitchingSystem(LinearSwitchingParams(guard_levels=(1.0 - d, 100.0), guard_directions=(0, 1)))
    x0 = np.array([np.cos(-t_c), np.sin(t_c)])
    sim = HybridSimulator(model, dt=0.1, substeps=1, event_tol=1e-13)
    x, mode, ev = sim.step(x0, 0, np.zeros(1), 0.0)
    assert len(ev) == 1 and abs(ev[0].time - (t_c - np.arccos(1.0 - d))) < 1e-7


# ------------------------------------------------------------------------------------------------
# a start exactly on a guard
# ------------------------------------------------------------------------------------------------
def test_start_on_the_surface_does_not_fire_and_moving_past_it_does_not_either() -> None:
    model = LinearSwitchingSystem(LinearSwitchingParams(guard_levels=(0.0, 100.0), guard_directions=(1, 1)))
    sim = HybridSimulator(model, dt=0.1, substeps=10)
    # x1 = 0 (on the surface), moving up (past it): no event, now or later in this half period
    x, mode = np.array([0.0, 1.0]), 0
    for k in range(20):  # 2 s < pi: x1 = sin t stays >= 0
        x, mode, ev = sim.step(x, mode, np.zeros(1), 0.1 * k)
        assert ev == [] and mode == 0
    # ... and it fires at the next genuine upward crossing, x1 = sin t at t = 2 pi
    t, events = 2.0, []
    while not events:
        x, mode, events = sim.step(x, mode, np.zeros(1), t)
        t += 0.1
    assert abs(events[0].time - 2 * np.pi) < 1e-8  # RK4 at h = 0.01 over 2 pi


def test_start_on_the_surface_leaving_and_returning_within_a_substep_fires() -> None:
    # x1 = 0 at t = 0 moving down (strictly before the upward surface), pushed back by u = 1:
    # x1 = -e sin t + (1 - cos t) returns to 0 at t* ~ 2 e, inside the first sub-step
    e = 0.01
    model = LinearSwitchingSystem(LinearSwitchingParams(guard_levels=(0.0, 100.0), guard_directions=(1, 1)))
    sim = HybridSimulator(model, dt=0.1, substeps=1, event_tol=1e-13)
    x, mode, ev = sim.step(np.array([0.0, -e]), 0, np.ones(1), 0.0)
    t_star = brentq(lambda t: -e * np.sin(t) + 1.0 - np.cos(t), 1e-3, 0.05, xtol=1e-15)
    assert len(ev) == 1 and mode == 1 and abs(ev[0].time - t_star) < 1e-9


def test_event_at_a_substep_end_fires_there_and_not_again() -> None:
    # x1 = 2 sin t hits the level exactly at a sub-step end (level = the RK4 value there)
    model0 = LinearSwitchingSystem()
    x_end = rk4(model0, 0, np.array([0.0, 2.0]), np.zeros(1), 0.1)
    model = LinearSwitchingSystem(LinearSwitchingParams(guard_levels=(float(x_end[0]), 100.0)))
    sim = HybridSimulator(model, dt=0.1, substeps=1)
    x, mode, ev = sim.step(np.array([0.0, 2.0]), 0, np.zeros(1), 0.0)
    assert len(ev) == 1 and ev[0].time == 0.1 and mode == 1
    np.testing.assert_array_equal(ev[0].state_before, x_end)


# ------------------------------------------------------------------------------------------------
# the saltation matrix vs finite differences of the event-based flow
# ------------------------------------------------------------------------------------------------
class _ImpactPendulum(HybridModel):
    """A nonlinear test model: pendulum hitting a wall at q = 0 (restitution 0.8, a nonlinear jump)."""

    state_names = ("q", "qd")
    control_names = ("u",)
    mode_names = ("swing", "rebound")
    transitions = (Transition("impact", 0, 1, -1),)

    def f(self, mode, x, u):
        x, u = np.asarray(x, float), np.asarray(u, float)
        c = 1.0 if mode == 0 else 1.7
        return np.stack([x[..., 1], -c * np.sin(x[..., 0]) - 0.1 * x[..., 1] + u[..., 0]], axis=-1)

    def jacobians(self, mode, x, u):
        raise NotImplementedError

    def guard(self, transition, x):
        x = np.asarray(x, float)
        return x[..., 0] + 0.05 * x[..., 1] ** 2 - 0.1  # a curved surface

    def guard_gradient(self, transition, x):
        x = np.asarray(x, float)
        return np.stack([np.ones(x.shape[:-1]), 0.1 * x[..., 1]], axis=-1)

    def jump(self, transition, x):
        x = np.asarray(x, float)
        return np.stack([x[..., 0] + 0.02 * x[..., 1] ** 2, -0.8 * x[..., 1] + 0.1 * np.sin(x[..., 0])], axis=-1)

    def jump_jacobian(self, transition, x):
        x = np.asarray(x, float)
        out = np.zeros(x.shape + (2,))
        out[..., 0, 0] = 1.0
        out[..., 0, 1] = 0.04 * x[..., 1]
        out[..., 1, 0] = 0.1 * np.cos(x[..., 0])
        out[..., 1, 1] = -0.8
        return out


def _flow_jacobian(sim, x_a, mode, u):
    """Central FD (eps 1e-6) of one simulator step (with its event) and the predicted A_post Xi A_pre."""
    x_b, mode_b, ev = sim.step(x_a, mode, u, 0.0)
    assert len(ev) == 1
    fd = np.empty((2, 2))
    eps = 1e-6
    for i in range(2):
        e = np.zeros(2)
        e[i] = eps
        xp, mp, evp = sim.step(x_a + e, mode, u, 0.0)
        xm, mm, evm = sim.step(x_a - e, mode, u, 0.0)
        assert len(evp) == len(evm) == 1 and mp == mm == mode_b
        fd[:, i] = (xp - xm) / (2 * eps)
    tau = ev[0].time
    model = sim.model
    tr = model.transitions[ev[0].transition]
    a_pre = _rk4_jacobian(model, tr.source, x_a, u, tau)
    a_post = _rk4_jacobian(model, tr.target, ev[0].state_after, u, sim.dt - tau)
    xi = saltation_matrix(model, ev[0].transition, ev[0].state_before, u)
    return fd, a_post @ xi @ a_pre, xi, ev[0]


def _rk4_jacobian(model, mode, x, u, h):
    if type(model).jacobians is not _ImpactPendulum.jacobians:
        return rk4_with_jacobians(model, mode, x, u, h)[1]
    cols = [(rk4(model, mode, x + e, u, h) - rk4(model, mode, x - e, u, h)) / 2e-7 for e in np.eye(2) * 1e-7]
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize(
    "case",
    ["x1_up_through_2", "x2_down_through_0", "impact_pendulum"],
)
def test_saltation_matrix_matches_finite_differences_of_the_event_based_flow(case: str) -> None:
    if case == "x1_up_through_2":  # transition 0 -> 1 of the Table I setting
        model, x_a, mode, u = LinearSwitchingSystem(), np.array([1.99, 1.3]), 0, np.array([0.7])
    elif case == "x2_down_through_0":  # the apex of x1 in mode 2 (guard_states reads x2)
        params = LinearSwitchingParams(guard_levels=(2.0, 0.0), guard_directions=(1, -1), guard_states=(0, 1))
        model, x_a, mode, u = LinearSwitchingSystem(params), np.array([3.0, 0.05]), 1, np.array([0.4])
    else:
        model, x_a, mode, u = _ImpactPendulum(), np.array([0.045, -1.2]), 0, np.array([0.3])
    sim = HybridSimulator(model, dt=0.02, substeps=1, event_tol=1e-15)
    fd, predicted, xi, ev = _flow_jacobian(sim, x_a, mode, u)
    assert 0.0 < ev.time < sim.dt
    gamma = model.jump_jacobian(ev.transition, ev.state_before)
    assert np.abs(xi - gamma).max() > 0.05  # the timing term matters here
    # FD error: eps^2 f''' ~ 1e-12 plus event-time noise 1e-15 / eps ~ 1e-9; the composition's RK4 error ~ 1e-9
    # (observed: 2e-9 to 2e-8 relative)
    np.testing.assert_allclose(predicted, fd, rtol=1e-7, atol=1e-8)
    # and the time-based Gamma does not
    assert np.abs(_rk4_jacobian(model, 1 if mode == 0 else 2, ev.state_after, u, sim.dt - ev.time) @ gamma
                  @ _rk4_jacobian(model, mode, x_a, u, ev.time) - fd).max() > 1e-2  # fmt: skip


def test_saltation_matrix_is_batched_and_flags_tangency() -> None:
    model = LinearSwitchingSystem()
    rng = np.random.default_rng(0)
    X = np.column_stack([np.full(5, 2.0), rng.uniform(0.5, 2.0, 5)])
    U = rng.normal(size=(5, 1))
    XI = saltation_matrix(model, 0, X, U)
    assert XI.shape == (5, 2, 2)
    for b in range(5):
        np.testing.assert_allclose(XI[b], saltation_matrix(model, 0, X[b], U[b]), rtol=1e-15, atol=0)
        # closed form for eqs. (31)-(32): Xi = [[g1, 0], [((k1 - g2 k2) ... ]] written out
        x1, x2, uu = X[b, 0], X[b, 1], U[b, 0]
        fm = np.array([x2, -1.0 * x1 + uu])
        fp = np.array([0.5 * x2, -2.0 * x1 + uu])
        expected = np.diag([1.0, 0.5]) + np.outer(fp - np.diag([1.0, 0.5]) @ fm, [1.0, 0.0]) / x2
        np.testing.assert_allclose(XI[b], expected, rtol=1e-14, atol=1e-14)
    with pytest.raises(ValueError, match="tangent"):
        saltation_matrix(model, 0, np.array([2.0, 0.0]), np.zeros(1))
    np.testing.assert_array_equal(
        saltation_matrix(model, 0, np.array([2.0, 0.0]), np.zeros(1), on_tangent="gamma"), np.diag([1.0, 0.5])
    )
