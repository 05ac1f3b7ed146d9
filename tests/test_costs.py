"""Costs and the tracking task: analytic derivatives vs finite differences, paper 1 definitions."""

from __future__ import annotations

import numpy as np
import pytest
from _fd import fd_jacobian

from vsa_envs.costs import QuadraticRunningCost, QuadraticStateCost
from vsa_envs.primitives import PeriodicPrimitive
from vsa_envs.tasks import PeriodicTrackingTask


def _task() -> PeriodicTrackingTask:
    return PeriodicTrackingTask(
        PeriodicPrimitive.sine(1.5, 2 * np.pi), Q=(1000.0, 1000.0), R=np.diag([0.1, 1e-4]), state_dim=3, P_T=(3.0, 2.0)
    )


def test_running_cost_is_paper_1_eq_8() -> None:
    task = _task()
    x, u, t = np.array([0.2, -1.0, 25.0]), np.array([3.0, -40.0]), 0.13
    y, yd = 1.5 * np.sin(2 * np.pi * t), 1.5 * 2 * np.pi * np.cos(2 * np.pi * t)
    expected = 1000 * (0.2 - y) ** 2 + 1000 * (-1.0 - yd) ** 2 + 0.1 * 9 + 1e-4 * 1600
    assert task.running_cost.cost(x, u, t) == pytest.approx(expected, rel=1e-14)
    terms = task.running_cost.terms(x, u, t)
    assert terms["control"] == pytest.approx(0.1 * 9 + 1e-4 * 1600)


def test_running_cost_derivatives_match_finite_differences() -> None:
    task = _task()
    c = task.running_cost
    rng = np.random.default_rng(0)
    # central differences are exact on quadratics, so a large step only removes rounding error
    fd = lambda fn, z: fd_jacobian(fn, z, eps=1e-2)
    for _ in range(4):
        x, u, t = rng.normal(size=3), rng.normal(size=2), rng.uniform(0, 1)
        d = c.derivatives(x, u, t)
        np.testing.assert_allclose(d.l_x, fd(lambda z: c.cost(z, u, t), x), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(d.l_u, fd(lambda v: c.cost(x, v, t), u), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(d.l_xx, fd(lambda z: c.derivatives(z, u, t).l_x, x), atol=1e-9)
        np.testing.assert_allclose(d.l_uu, fd(lambda v: c.derivatives(x, v, t).l_u, u), atol=1e-9)
        np.testing.assert_allclose(d.l_ux, fd(lambda z: c.derivatives(z, u, t).l_u, x), atol=1e-9)
    # batched over time
    X, U, T = rng.normal(size=(5, 3)), rng.normal(size=(5, 2)), np.linspace(0, 1, 5)
    d = c.derivatives(X, U, T)
    assert d.l_x.shape == (5, 3) and d.l_xx.shape == (5, 3, 3) and d.l_ux.shape == (5, 2, 3)
    np.testing.assert_allclose(c.cost(X, U, T), [c.cost(X[k], U[k], T[k]) for k in range(5)])


def test_state_cost_and_periodicity_term_of_eq_9() -> None:
    task = _task()
    x0 = task.initial_state(np.array([0.0, 0.0, 20.0]))
    np.testing.assert_allclose(x0, [0.0, 1.5 * 2 * np.pi, 20.0])
    phi = task.terminal_cost(x0)
    xT = x0 + np.array([0.1, -0.2, 5.0])
    assert phi.cost(xT) == pytest.approx(3 * 0.01 + 2 * 0.04)  # k is not a tracked component
    lx, lxx = phi.derivatives(xT)
    np.testing.assert_allclose(lx, fd_jacobian(phi.cost, xT), atol=1e-6)
    np.testing.assert_allclose(lxx, fd_jacobian(lambda z: phi.derivatives(z)[0], xT), atol=1e-6)


def test_task_horizon_and_time_scaling() -> None:
    task = PeriodicTrackingTask(PeriodicPrimitive.sine(0.5, 1.0), Q=(1000.0, 1000.0), R=0.1, state_dim=2)
    assert task.n_steps == 628 and task.horizon == pytest.approx(2 * np.pi)
    fast = task.with_frequency(2.0)
    assert fast.n_steps == task.n_steps and fast.dt == pytest.approx(0.005)  # eq. (19): dt' = dt / beta
    assert task.with_frequency(2.0, keep_steps=False).n_steps == 314


def test_bad_weights_raise() -> None:
    with pytest.raises(ValueError):
        QuadraticRunningCost(Q=np.array([[1.0, 2.0], [0.0, 1.0]]), R=1.0)  # not symmetric
    with pytest.raises(ValueError):
        QuadraticRunningCost(Q=np.diag([1.0, -1.0]), R=1.0)  # not PSD
    with pytest.raises(ValueError):
        QuadraticStateCost(W=np.eye(3), target=np.zeros(2))


def test_task_initial_state_uses_its_initial_extra() -> None:
    task = PeriodicTrackingTask(
        PeriodicPrimitive.sine(1.5, 2 * np.pi), Q=(1.0, 1.0), R=np.eye(2), state_dim=3, initial_extra=(0.0, 0.0, 20.0)
    )
    np.testing.assert_allclose(task.initial_state(), [0.0, 3 * np.pi, 20.0])
    np.testing.assert_allclose(task.initial_state(np.array([0.0, 0.0, 5.0])), [0.0, 3 * np.pi, 5.0])
    np.testing.assert_allclose(task.with_frequency(3.0).initial_state()[2], 20.0)
    with pytest.raises(ValueError):
        PeriodicTrackingTask(PeriodicPrimitive.sine(1.0, 1.0), Q=1.0, R=1.0, state_dim=2, initial_extra=(1.0,))


def test_windowed_running_cost_adds_its_state_cost_inside_the_window_only() -> None:
    """:class:`WindowedRunningCost` (a planner's shaping term): the base cost everywhere, plus the state cost for
    ``t_from <= t < t_to``; its derivatives against finite differences (on a linear output: the Gauss-Newton
    Hessian is exact), and batched over times across the window's edges."""
    from vsa_envs.costs import TaskSpaceStateCost, WindowedRunningCost

    base = QuadraticRunningCost(np.diag([1.0, 2.0, 0.5]), np.diag([0.1, 0.3]))
    M = np.array([[1.0, 0.5, 0.0], [0.0, 2.0, -1.0]])
    extra = TaskSpaceStateCost(lambda x: x @ M.T, lambda x: np.broadcast_to(M, np.shape(x)[:-1] + M.shape),
                               np.diag([3.0, 4.0]), np.array([0.2, -0.1]))  # fmt: skip
    c = WindowedRunningCost(base, extra, 0.4, 0.6)
    rng = np.random.default_rng(1)
    fd = lambda fn, z: fd_jacobian(fn, z, eps=1e-2)
    for t in (0.39, 0.4, 0.5, 0.6):
        x, u = rng.normal(size=3), rng.normal(size=2)
        inside = 0.4 <= t < 0.6
        assert c.cost(x, u, t) == pytest.approx(base.cost(x, u, t) + (extra.cost(x) if inside else 0.0), rel=1e-14)
        d = c.derivatives(x, u, t)
        np.testing.assert_allclose(d.l_x, fd(lambda z: c.cost(z, u, t), x), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(d.l_u, fd(lambda v: c.cost(x, v, t), u), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(d.l_xx, fd(lambda z: c.derivatives(z, u, t).l_x, x), atol=1e-9)
        np.testing.assert_allclose(d.l_ux, base.derivatives(x, u, t).l_ux)
    X, U, T = rng.normal(size=(5, 3)), rng.normal(size=(5, 2)), np.linspace(0.3, 0.7, 5)
    np.testing.assert_allclose(c.cost(X, U, T), [c.cost(X[k], U[k], T[k]) for k in range(5)], rtol=1e-14)
    assert c.derivatives(X, U, T).l_xx.shape == (5, 3, 3)
    with pytest.raises(ValueError, match="window"):
        WindowedRunningCost(base, extra, 0.6, 0.4)
