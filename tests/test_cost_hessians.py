"""Constant cost Hessians (issue 20 item 3): the quadratic costs' ``gradients`` / ``constant_hessians`` are their
``derivatives``; the planner's quadratic model built from them once per problem is bit for bit the one a cost of
plain ``derivatives`` gives (a user's plug-in), and their convexity is checked once per problem."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from _fd import fd_jacobian

from planners import HybridProblem, Phase, core, solve
from vsa_envs.costs import QuadraticRunningCost, QuadraticStateCost, RunningDerivatives
from vsa_envs.models import LinearSwitchingSystem


@dataclass(frozen=True, eq=False)
class _PlugInRunning:
    """A running cost of plain numpy methods, without ``gradients`` / ``constant_hessians`` (a user's plug-in)."""

    inner: object

    def cost(self, x, u, t):
        return self.inner.cost(x, u, t)

    def derivatives(self, x, u, t):
        return self.inner.derivatives(x, u, t)


@dataclass(frozen=True, eq=False)
class _PlugInState:
    inner: object

    def cost(self, x):
        return self.inner.cost(x)

    def derivatives(self, x):
        return self.inner.derivatives(x)


def _ref(t):
    return np.stack([np.sin(t), np.cos(t)], axis=-1)


def _problem(plug_running=(False, False, False), plug_via=(False, False), plug_terminal=False) -> HybridProblem:
    """The three-phase linear switching problem (via-points, jumps, a terminal cost) with the chosen costs
    wrapped as plug-ins."""
    rc = QuadraticRunningCost(np.array([[2.0, 0.3], [0.3, 0.5]]), 0.1, _ref)
    vias = [QuadraticStateCost(np.diag([500.0, 0.0]), [2.0, 0.0]), QuadraticStateCost(np.diag([50.0, 5.0]), [5.0, 0.0])]
    phases = []
    for j, (steps, dt) in enumerate(zip((40, 30, 50), (0.025, 0.03, 0.02), strict=True)):
        last = j == 2
        via = None if last else (_PlugInState(vias[j]) if plug_via[j] else vias[j])
        phases.append(Phase(j, steps, dt, _PlugInRunning(rc) if plug_running[j] else rc, via, None if last else j))
    terminal = QuadraticStateCost(np.diag([500.0, 400.0]), [-5.0, 0.0])
    return HybridProblem(LinearSwitchingSystem(), tuple(phases), x0=np.array([0.3, -0.2]),
                         terminal_cost=_PlugInState(terminal) if plug_terminal else terminal, t0=0.5,
                         integrator="rk4")  # fmt: skip


def _trajectory(problem: HybridProblem) -> core.Trajectory:
    u = np.sin(np.linspace(0.0, 7.0, problem.n_steps))[:, None]
    return core.rollout(problem, u, method="sequential")


def test_quadratic_gradients_and_constant_hessians_are_their_derivatives() -> None:
    rng = np.random.default_rng(3)
    rc = QuadraticRunningCost(np.array([[2.0, 0.3, 0.0], [0.3, 0.5, 0.1], [0.0, 0.1, 1.0]]), np.diag([0.1, 2.0]),
                              lambda t: np.stack([np.sin(t), np.cos(t), t], axis=-1))  # fmt: skip
    X, U, T = rng.normal(size=(6, 3)), rng.normal(size=(6, 2)), rng.uniform(0.0, 2.0, 6)
    d = rc.derivatives(X, U, T)
    l_x, l_u = rc.gradients(X, U, T)
    np.testing.assert_array_equal(l_x, d.l_x)
    np.testing.assert_array_equal(l_u, d.l_u)
    for a, b in zip(rc.constant_hessians(), (d.l_xx, d.l_uu, d.l_ux), strict=True):
        np.testing.assert_array_equal(np.broadcast_to(a, b.shape), b)
    # against central differences (exact on a quadratic up to rounding: a large step)
    fd = lambda fn, z: fd_jacobian(fn, z, eps=1e-2)
    x, u, t = X[0], U[0], T[0]
    np.testing.assert_allclose(rc.gradients(x, u, t)[0], fd(lambda z: rc.cost(z, u, t), x), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(rc.gradients(x, u, t)[1], fd(lambda v: rc.cost(x, v, t), u), rtol=1e-9, atol=1e-9)
    l_xx, l_uu, l_ux = rc.constant_hessians()
    np.testing.assert_allclose(l_xx, fd(lambda z: rc.gradients(z, u, t)[0], x), atol=1e-9)
    np.testing.assert_allclose(l_uu, fd(lambda v: rc.gradients(x, v, t)[1], u), atol=1e-9)
    np.testing.assert_allclose(l_ux, fd(lambda z: rc.gradients(z, u, t)[1], x), atol=1e-9)

    sc = QuadraticStateCost(np.array([[3.0, 1.0], [1.0, 2.0]]), [0.5, -1.0])
    Z = rng.normal(size=(4, 2))
    g, h = sc.derivatives(Z)
    np.testing.assert_array_equal(sc.gradient(Z), g)
    np.testing.assert_array_equal(np.broadcast_to(sc.constant_hessian(), h.shape), h)
    np.testing.assert_allclose(sc.gradient(Z[0]), fd(sc.cost, Z[0]), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(sc.constant_hessian(), fd(sc.gradient, Z[0]), atol=1e-9)


@pytest.mark.parametrize(
    "plugged",
    [
        dict(plug_running=(True, False, True), plug_via=(False, True)),
        dict(plug_running=(False, True, False), plug_terminal=True),
        dict(),
    ],
)
def test_quadratic_model_from_constant_hessians_is_the_plug_in_one_bit_for_bit(plugged) -> None:
    """Every cost a plug-in (only ``derivatives``) against some or none of them: the same arrays, bit for bit."""
    reference = _problem((True,) * 3, (True,) * 2, True)
    problem = _problem(**plugged)
    traj = _trajectory(reference)
    want, got = core.quadratize(reference, traj), core.quadratize(problem, traj)
    for name, a, b in zip(want._fields, want, got, strict=True):
        assert a.shape == b.shape, name
        np.testing.assert_array_equal(a, b, err_msg=name)
    again = core.quadratize(problem, traj)
    if not plugged:  # every Hessian constant: the problem's arrays, built once and shared
        assert again.lxx is got.lxx and again.pxx is got.pxx and again.fxx is got.fxx
    assert again.lx is not got.lx  # the gradients are evaluated anew


def test_solve_leaves_the_shared_hessians_unchanged_and_matches_the_plug_in_solve() -> None:
    problem, plugged = _problem(), _problem((True,) * 3, (True,) * 2, True)
    res, ref = solve(problem), solve(plugged)
    d = core.quadratize(problem, _trajectory(problem))
    fresh = core.quadratize(plugged, _trajectory(plugged))
    for name in ("lxx", "luu", "lux", "pxx", "fxx"):
        np.testing.assert_array_equal(getattr(d, name), getattr(fresh, name), err_msg=name)
    np.testing.assert_array_equal(res.u, ref.u)
    np.testing.assert_array_equal(res.L, ref.L)
    assert res.cost == ref.cost


def test_constant_hessians_are_checked_once_per_problem(monkeypatch) -> None:
    problem = _problem()
    traj = _trajectory(problem)
    d = core.quadratize(problem, traj)
    core.check_convexity(d, problem=problem)
    seen = []
    monkeypatch.setattr(core, "_check_psd", lambda name, mats, tol: seen.append(name))
    core.check_convexity(core.quadratize(problem, traj), problem=problem)
    assert seen == []  # remembered: running, via-point and terminal Hessians are the problem's constant ones
    core.check_convexity(d)  # without the problem: every part checked
    assert seen == ["running cost", "via-point cost", "terminal cost"]
    mixed = _problem(plug_running=(True, False, False))  # the running Hessians not constant in one phase
    for _ in range(2):
        seen.clear()
        core.check_convexity(core.quadratize(mixed, traj), problem=mixed)
    assert seen == ["running cost"]  # checked at every call; the constant via-point and terminal ones once


@dataclass(frozen=True, eq=False)
class _Indefinite:
    """A plug-in declaring constant Hessians with an indefinite ``l_xx``."""

    def cost(self, x, u, t):
        return x[..., 0] ** 2 - 0.5 * x[..., 1] ** 2 + (u * u).sum(axis=-1)

    def gradients(self, x, u, t):
        return np.stack([2.0 * x[..., 0], -x[..., 1]], axis=-1), 2.0 * u

    def constant_hessians(self):
        return np.diag([2.0, -1.0]), 2.0 * np.eye(1), np.zeros((1, 2))

    def derivatives(self, x, u, t):  # pragma: no cover - the planner asks for the two above
        l_x, l_u = self.gradients(x, u, t)
        l_xx, l_uu, l_ux = self.constant_hessians()
        b = l_x.shape[:-1]
        return RunningDerivatives(l_x, l_u, np.broadcast_to(l_xx, b + (2, 2)), np.broadcast_to(l_uu, b + (1, 1)),
                                  np.broadcast_to(l_ux, b + (1, 2)))  # fmt: skip


def test_an_indefinite_constant_hessian_raises_at_every_solve() -> None:
    problem = HybridProblem(LinearSwitchingSystem(), (Phase(0, 20, 0.05, _Indefinite()),), x0=np.array([0.3, -0.2]))
    for _ in range(2):  # a failed check is not remembered
        with pytest.raises(ValueError, match="not positive semi-definite"):
            solve(problem)
