"""Hybrid iLQR: exact LQ solutions, monotone cost, backends and rollouts agree, every failure is loud.

The reference for the LQ tests is built here, independently of the solver and of
``vsa_envs.sim.integrators``: the discrete maps of a linear system are written in closed form
(Euler ``I + hA``; RK4 ``sum_{i<=4} (hA)^i / i!``), the states are stacked as an affine function of the
controls, and the cost is minimised by one linear least-squares solve (``scipy.optimize.lsq_linear``
with bounds for the box-constrained case).
"""

from __future__ import annotations

from dataclasses import dataclass
from math import factorial
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from planners import HybridProblem, ILQROptions, NonFiniteError, Phase, evaluate_policy, solve, tracking_problem
from planners._kernels import HAVE_NUMBA
from planners.core import backward_pass, quadratize
from vsa_envs.costs import QuadraticRunningCost, QuadraticStateCost, RunningDerivatives
from vsa_envs.models import LinearSwitchingSystem, Pendulum, Transition, VSAPendulum
from vsa_envs.primitives import PeriodicPrimitive
from vsa_envs.sim import saltation_matrix
from vsa_envs.tasks import PeriodicTrackingTask

# ------------------------------------------------------------------------------------------------
# the independent LQ reference
# ------------------------------------------------------------------------------------------------


def _discrete(Ac: np.ndarray, Bc: np.ndarray, h: float, integrator: str) -> tuple[np.ndarray, np.ndarray]:
    n = Ac.shape[0]
    if integrator == "euler":
        return np.eye(n) + h * Ac, h * Bc
    Ad = sum(np.linalg.matrix_power(h * Ac, i) / factorial(i) for i in range(5))
    Bd = sum(h * np.linalg.matrix_power(h * Ac, i) / factorial(i + 1) for i in range(4)) @ Bc
    return Ad, Bd


def _lq_reference(problem: HybridProblem, Q, R, ref, via, gamma, terminal, bounds=None):
    """Minimise the problem's cost over u by stacked least squares. Returns (u (N,), J)."""
    model = problem.model
    N, n = problem.n_steps, problem.state_dim
    t = problem.times()
    # x_k = a_k + S_k u  (affine in the controls); pre-jump states likewise
    a = [np.asarray(problem.x0, dtype=float)]
    S = [np.zeros((n, N))]
    a_minus, S_minus = [], []
    k = 0
    for j, ph in enumerate(problem.phases):
        Ad, Bd = _discrete(model.A(ph.mode), model.B(ph.mode), ph.dt, problem.integrator)
        for _ in range(ph.n_steps):
            an, Sn = Ad @ a[-1], Ad @ S[-1]
            Sn[:, k] += Bd[:, 0]
            if _ == ph.n_steps - 1 and j < problem.n_phases - 1:
                a_minus.append(an)
                S_minus.append(Sn)
                an, Sn = gamma @ an, gamma @ Sn
            a.append(an)
            S.append(Sn)
            k += 1
    rows, rhs = [], []
    sq = np.linalg.cholesky
    k = 0
    for ph in problem.phases:
        for _ in range(ph.n_steps):
            w = np.sqrt(ph.dt) * sq(Q).T
            rows.append(w @ S[k])
            rhs.append(w @ (ref(t[k]) - a[k]))
            ur = np.zeros((1, N))
            ur[0, k] = np.sqrt(ph.dt * R)
            rows.append(ur)
            rhs.append(np.zeros(1))
            k += 1
    for j, (W, target) in enumerate(via):
        w = np.sqrt(W)
        rows.append(w @ S_minus[j])
        rhs.append(w @ (target - a_minus[j]))
    W, target = terminal
    w = sq(W).T
    rows.append(w @ S[N])
    rhs.append(w @ (target - a[N]))
    M, b = np.vstack(rows), np.concatenate(rhs)
    if bounds is None:
        u = np.linalg.lstsq(M, b, rcond=None)[0]
    else:
        u = lsq_linear(M, b, bounds=bounds, tol=1e-14, lsmr_tol="auto", max_iter=5000, method="bvls").x
    return u, float(np.sum((M @ u - b) ** 2))


def _linear_problem(integrator: str, n_phases: int, steps=(40, 30, 50), dts=(0.025, 0.03, 0.02), **kw):
    model = LinearSwitchingSystem()
    Q = np.diag([2.0, 0.5])
    R = 0.1
    ref = lambda t: np.stack([np.sin(t), np.cos(t)], axis=-1)
    rc = QuadraticRunningCost(Q, R, ref)
    via_targets = [np.array([2.0, 0.0]), np.array([5.0, 0.0])]
    W_via = np.diag([500.0, 0.0])
    phases = []
    for j in range(n_phases):
        last = j == n_phases - 1
        phases.append(
            Phase(
                mode=j,
                n_steps=steps[j],
                dt=dts[j],
                running_cost=rc,
                via_cost=None if last else QuadraticStateCost(W_via, via_targets[j]),
                transition=None if last else j,
            )
        )
    terminal = (np.diag([500.0, 500.0]), np.array([-5.0, 0.0]))
    problem = HybridProblem(
        model, tuple(phases), x0=np.array([0.3, -0.2]), terminal_cost=QuadraticStateCost(*terminal),
        t0=0.5, integrator=integrator, **kw,
    )  # fmt: skip
    gamma = np.diag(model.params.jump_gains)
    ref_t = lambda t: ref(t)
    via = [(W_via, via_targets[j]) for j in range(n_phases - 1)]
    return problem, (Q, R, ref_t, via, gamma, terminal)


# ------------------------------------------------------------------------------------------------
# exactness on LQ problems
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("integrator", ["euler", "rk4"])
@pytest.mark.parametrize("n_phases", [1, 3])
def test_lq_problem_matches_batch_least_squares(integrator: str, n_phases: int) -> None:
    problem, spec = _linear_problem(integrator, n_phases)
    u_ref, J_ref = _lq_reference(problem, *spec)
    res = solve(problem)
    assert res.converged, res.message
    np.testing.assert_allclose(res.u[:, 0], u_ref, rtol=1e-8, atol=1e-8 * np.abs(u_ref).max())
    assert res.cost == pytest.approx(J_ref, rel=1e-8)
    # the exact Riccati step is taken at once: one accepted iterate
    assert len(res.cost_history) == 2
    assert res.x.shape == (problem.n_steps + 1, 2) and res.x_minus.shape == (n_phases - 1, 2)
    assert res.L.shape == (problem.n_steps, 1, 2) and res.l.shape == (problem.n_steps, 1)
    np.testing.assert_array_equal(res.phase_starts, problem.phase_starts)
    np.testing.assert_allclose(res.switch_times, problem.switch_times)


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_lq_jump_bookkeeping(integrator: str) -> None:
    """Post-jump nodes are Gamma times the stored pre-jump states; modes follow the phases."""
    problem, _ = _linear_problem(integrator, 3)
    res = solve(problem)
    gamma = np.diag(problem.model.params.jump_gains)
    for j, k in enumerate(res.phase_starts[1:-1]):
        np.testing.assert_allclose(res.x[k], gamma @ res.x_minus[j], rtol=1e-12, atol=1e-12)
        assert res.t[k] == pytest.approx(res.switch_times[j])
    np.testing.assert_array_equal(res.modes, np.repeat([0, 1, 2], [40, 30, 50]))


def test_lq_feedback_gains_are_riccati_gains() -> None:
    """The feedback law is optimal for a perturbed initial state: L[0] is d u*_0 / d x0."""
    problem, spec = _linear_problem("rk4", 3)
    res = solve(problem)
    eps = 1e-3
    e = np.array([1.0, 0.0])
    up, _ = _lq_reference(problem.with_x0(problem.x0 + eps * e), *spec)
    um, _ = _lq_reference(problem.with_x0(problem.x0 - eps * e), *spec)
    np.testing.assert_allclose(res.L[0, 0, 0], (up[0] - um[0]) / (2 * eps), rtol=1e-7)
    # and the closed-loop policy run from the perturbed x0 is the exact optimum there
    J_pol, _ = evaluate_policy(problem.with_x0(problem.x0 + eps * e), res)
    _, J_opt = _lq_reference(problem.with_x0(problem.x0 + eps * e), *spec)
    assert J_pol == pytest.approx(J_opt, rel=1e-9)


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_box_constrained_lq_matches_bounded_least_squares(integrator: str) -> None:
    problem, spec = _linear_problem(integrator, 3, u_min=-6.0, u_max=8.0)
    u_ref, J_ref = _lq_reference(problem, *spec, bounds=(-6.0, 8.0))
    free, _ = _lq_reference(problem, *spec)
    assert free.min() < -6.0 or free.max() > 8.0  # the box is active
    res = solve(problem, options=ILQROptions(tol_grad=1e-12))
    assert res.converged, res.message
    assert res.u.min() >= -6.0 and res.u.max() <= 8.0
    assert res.cost == pytest.approx(J_ref, rel=1e-8)
    np.testing.assert_allclose(res.u[:, 0], u_ref, atol=1e-6)
    clamped = (res.u[:, 0] <= -6.0) | (res.u[:, 0] >= 8.0)
    assert np.all(res.L[clamped] == 0.0)


# ------------------------------------------------------------------------------------------------
# nonlinear problems
# ------------------------------------------------------------------------------------------------
def _pendulum_problem(integrator="rk4", omega=2.0, n_periods=1.0, **kw):
    task = PeriodicTrackingTask(
        PeriodicPrimitive.sine(0.5, omega), Q=np.diag([1000.0, 1000.0]), R=np.array([[0.1]]),
        state_dim=2, dt=0.01, n_periods=n_periods,
    )  # fmt: skip
    return tracking_problem(Pendulum(), task, integrator=integrator, **kw)


def test_tracking_problem_layout() -> None:
    problem = _pendulum_problem(omega=np.pi)
    assert problem.n_steps == 200 and problem.n_phases == 1
    np.testing.assert_allclose(problem.x0, [0.0, 0.5 * np.pi])
    assert problem.times()[-1] == pytest.approx(2.0)


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_cost_never_increases(integrator: str) -> None:
    problem = _pendulum_problem(integrator, u_min=-2.0, u_max=2.0)
    # a poor start (large torque) so that many iterations are accepted
    res = solve(problem, u_init=np.full((problem.n_steps, 1), 1.5))
    assert res.converged, res.message
    assert len(res.cost_history) > 3
    assert np.all(np.diff(res.cost_history) <= 0.0)


def test_cost_matches_definition() -> None:
    """J = sum h(x_k, u_k, t_k) dt + terminal, recomputed here from the result's arrays."""
    problem = _pendulum_problem()
    res = solve(problem)
    h = problem.phases[0].running_cost.cost(res.x[:-1], res.u, res.t[:-1])
    J = np.sum(h) * 0.01 + problem.terminal_cost.cost(res.x[-1])
    assert res.cost == pytest.approx(J, rel=1e-12)
    assert res.cost_terms["running"] == pytest.approx(np.sum(h) * 0.01, rel=1e-12)


@pytest.mark.parametrize("options", [ILQROptions(regularization="vxx"), ILQROptions(mu_init=1.0)])
def test_regularisation_variants_reach_same_optimum(options: ILQROptions) -> None:
    problem = _pendulum_problem()
    ref = solve(problem)
    res = solve(problem, options=options)
    assert res.converged
    assert res.cost == pytest.approx(ref.cost, rel=1e-7)


def test_parallel_and_sequential_rollouts_agree() -> None:
    problem = _pendulum_problem(u_min=-3.0, u_max=3.0)
    u0 = np.full((problem.n_steps, 1), 1.0)
    a = solve(problem, u0, ILQROptions(rollout="parallel"))
    b = solve(problem, u0, ILQROptions(rollout="sequential"))
    assert a.cost == pytest.approx(b.cost, rel=1e-9)
    np.testing.assert_allclose(a.u, b.u, atol=1e-7)
    np.testing.assert_allclose(a.x, b.x, atol=1e-9)


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not importable")
@pytest.mark.parametrize("bounded", [False, True])
def test_compiled_and_uncompiled_kernels_agree(bounded: bool) -> None:
    """The one backward pass and Newton kernels, compiled (numba) and run as Python (``backend="python"``)."""
    kw = {"u_min": -6.0, "u_max": 8.0} if bounded else {}
    problem, _ = _linear_problem("rk4", 3, **kw)
    a = solve(problem, options=ILQROptions(backend="numba"))
    b = solve(problem, options=ILQROptions(backend="python"))
    assert (a.backend, b.backend) == ("numba", "python")
    np.testing.assert_allclose(a.u, b.u, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(a.L, b.L, rtol=1e-10, atol=1e-10)
    assert a.cost == pytest.approx(b.cost, rel=1e-12)
    pend = _pendulum_problem(u_min=-1.0, u_max=1.0) if bounded else _pendulum_problem()
    a = solve(pend, options=ILQROptions(backend="numba"))
    b = solve(pend, options=ILQROptions(backend="python"))
    np.testing.assert_allclose(a.u, b.u, rtol=1e-8, atol=1e-8)
    assert a.cost == pytest.approx(b.cost, rel=1e-10)
    assert a.iterations == b.iterations


def test_python_fallback_without_numba() -> None:
    """With numba not importable, the planners import and run the same kernels as Python (fresh interpreter)."""
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['numba'] = None\n"
        "import numpy as np\n"
        "from planners._kernels import HAVE_NUMBA, get_backend\n"
        "assert not HAVE_NUMBA and get_backend().name == 'python'\n"
        "from tests.test_ilqr import _linear_problem\n"
        "from planners import solve\n"
        "r = solve(_linear_problem('rk4', 3)[0])\n"
        "print(repr(r.cost), r.backend)\n"
    )
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=root)
    cost, backend = out.stdout.split()
    assert backend == "python"
    assert float(cost) == pytest.approx(solve(_linear_problem("rk4", 3)[0]).cost, rel=1e-12)


def test_result_is_frozen() -> None:
    res = solve(_pendulum_problem())
    with pytest.raises(ValueError):
        res.u[0, 0] = 1.0
    with pytest.raises(AttributeError):
        res.cost = 0.0  # type: ignore[misc]
    k = 17
    x = res.x[k] + np.array([0.01, -0.02])
    np.testing.assert_allclose(res.control(k, x), res.u[k] + res.L[k] @ (x - res.x[k]))


def test_warm_start_from_result_converges_at_once() -> None:
    problem = _pendulum_problem()
    res = solve(problem)
    again = solve(problem, u_init=res)
    assert again.iterations <= 1
    assert again.cost == pytest.approx(res.cost, rel=1e-10)


# ------------------------------------------------------------------------------------------------
# failures are loud
# ------------------------------------------------------------------------------------------------
class _NaNPendulum(Pendulum):
    """A pendulum whose vector field is NaN beyond |q| > q_max (a broken model)."""

    def __init__(self, q_max: float) -> None:
        super().__init__()
        self.q_max = q_max

    def f(self, mode, x, u):
        out = super().f(mode, x, u)
        return np.where(np.abs(np.asarray(x)[..., :1]) > self.q_max, np.nan, out)


def test_nan_dynamics_in_initial_rollout_raise() -> None:
    task = PeriodicTrackingTask(PeriodicPrimitive.sine(0.5, 2.0), Q=np.eye(2), R=np.eye(1), state_dim=2)
    problem = tracking_problem(_NaNPendulum(q_max=0.2), task)
    with pytest.raises(NonFiniteError, match="non-finite state"):
        solve(problem)


def test_nan_dynamics_during_line_search_are_rejected() -> None:
    """Trial rollouts that hit NaN are rejected; the solve ends finite (flagged if it cannot go on)."""
    task = PeriodicTrackingTask(PeriodicPrimitive.sine(0.5, 2.0), Q=np.eye(2) * 100, R=np.eye(1), state_dim=2)
    problem = tracking_problem(_NaNPendulum(q_max=0.45), task)
    res = solve(problem)
    assert np.all(np.isfinite(res.x)) and np.isfinite(res.cost)
    assert np.abs(res.x[:, 0]).max() <= 0.45
    assert res.converged or res.status in ("line_search_failed", "max_iter")


@dataclass(frozen=True)
class _ConcaveCost:
    """A running cost with a negative control weight (not convex)."""

    r: float = -0.1

    def cost(self, x, u, t):
        return self.r * np.sum(np.asarray(u) ** 2, axis=-1)

    def derivatives(self, x, u, t):
        x, u = np.asarray(x), np.asarray(u)
        b = x.shape[:-1]
        return RunningDerivatives(
            np.zeros(b + (2,)), 2 * self.r * u, np.zeros(b + (2, 2)),
            np.broadcast_to(2 * self.r * np.eye(1), b + (1, 1)), np.zeros(b + (1, 2)),
        )  # fmt: skip


def test_non_psd_cost_hessian_raises() -> None:
    problem = HybridProblem(Pendulum(), (Phase(0, 50, 0.01, _ConcaveCost()),), x0=np.zeros(2))
    with pytest.raises(ValueError, match="not positive semi-definite"):
        solve(problem)


def test_non_psd_terminal_hessian_raises() -> None:
    @dataclass(frozen=True)
    class Bad:
        def cost(self, x):
            return -np.sum(np.asarray(x) ** 2, axis=-1)

        def derivatives(self, x):
            return -2 * np.asarray(x), np.broadcast_to(-2 * np.eye(2), np.shape(x)[:-1] + (2, 2))

    rc = QuadraticRunningCost(np.eye(2), 0.1)
    problem = HybridProblem(Pendulum(), (Phase(0, 50, 0.01, rc),), x0=np.zeros(2), terminal_cost=Bad())
    with pytest.raises(ValueError, match="terminal cost Hessian"):
        solve(problem)


@dataclass(frozen=True)
class _LyingCost:
    """Cost u^2 whose reported gradient has the wrong sign: no step along it lowers the cost."""

    def cost(self, x, u, t):
        return np.sum((np.asarray(u) - 1.0) ** 2, axis=-1)

    def derivatives(self, x, u, t):
        x, u = np.asarray(x), np.asarray(u)
        b = x.shape[:-1]
        return RunningDerivatives(
            np.zeros(b + (2,)), -2 * (u - 1.0), np.zeros(b + (2, 2)), np.broadcast_to(2 * np.eye(1), b + (1, 1)),
            np.zeros(b + (1, 2)),
        )  # fmt: skip


def test_failed_line_search_is_flagged() -> None:
    problem = HybridProblem(Pendulum(), (Phase(0, 50, 0.01, _LyingCost()),), x0=np.zeros(2))
    res = solve(problem, options=ILQROptions(mu_max=1e3))
    assert not res.converged
    assert res.status == "line_search_failed" and "alpha" in res.message
    assert np.isfinite(res.cost) and res.cost == pytest.approx(res.cost_history[0])


def test_failed_regularisation_is_flagged() -> None:
    """With V_xx regularisation and an input that acts on nothing, Q_uu can never be made PD."""

    class Deaf(Pendulum):
        def jacobians(self, mode, x, u):
            fx, fu = super().jacobians(mode, x, u)
            return fx, np.zeros_like(fu)

    rc = QuadraticRunningCost(np.eye(2), 0.0)
    problem = HybridProblem(Deaf(), (Phase(0, 20, 0.01, rc),), x0=np.array([0.1, 0.0]))
    res = solve(problem, options=ILQROptions(regularization="vxx", mu_max=1e4))
    assert not res.converged and res.status == "regularization_failed"


def test_bad_problem_definitions_raise() -> None:
    model = LinearSwitchingSystem()
    rc = QuadraticRunningCost(np.eye(2), 0.1)
    with pytest.raises(ValueError, match="transition"):
        HybridProblem(model, (Phase(0, 5, 0.1, rc), Phase(1, 5, 0.1, rc)), x0=np.zeros(2))
    with pytest.raises(ValueError, match="goes 0 -> 1"):
        HybridProblem(model, (Phase(0, 5, 0.1, rc, transition=0), Phase(2, 5, 0.1, rc)), x0=np.zeros(2))
    with pytest.raises(ValueError, match="x0"):
        HybridProblem(model, (Phase(0, 5, 0.1, rc),), x0=np.array([np.nan, 0.0]))
    with pytest.raises(ValueError):
        Phase(0, 0, 0.1, rc)
    with pytest.raises(ValueError):
        HybridProblem(model, (Phase(0, 5, 0.1, rc),), x0=np.zeros(2), u_min=1.0, u_max=0.0)


# ------------------------------------------------------------------------------------------------
# backends across jumps with m = 2; the saltation-matrix gains
# ------------------------------------------------------------------------------------------------
class _VSAWithKicks(VSAPendulum):
    """The VSA pendulum (n = 3, m = 2) with two modes and jumps: a velocity loss ``q' -> 0.8 q'`` and a
    stiffness reset ``k -> 0.5 k + 2`` (affine, so Gamma is constant but not the identity)."""

    mode_names = ("a", "b")
    transitions = (Transition("lose", 0, 1, -1), Transition("reset", 1, 0, -1))

    def jump(self, transition, x):
        x = np.array(x, dtype=float)
        if transition == 0:
            x[..., 1] *= 0.8
        else:
            x[..., 2] = 0.5 * x[..., 2] + 2.0
        return x

    def jump_jacobian(self, transition, x):
        d = [1.0, 0.8, 1.0] if transition == 0 else [1.0, 1.0, 0.5]
        return np.broadcast_to(np.diag(d), np.shape(x)[:-1] + (3, 3)).copy()

    def guard(self, transition, x):
        return np.asarray(x, dtype=float)[..., 0]


def _vsa_multiphase_problem(**kw) -> HybridProblem:
    ref = lambda t: np.stack([0.5 * np.sin(2 * t), np.cos(2 * t), 10.0 + 0 * t], axis=-1)  # noqa: E731
    rc = QuadraticRunningCost(np.diag([100.0, 1.0, 0.01]), np.diag([0.1, 0.01]), ref)
    via = QuadraticStateCost(np.diag([200.0, 0.0, 0.0]), np.array([0.4, 0.0, 0.0]))
    phases = (
        Phase(0, 30, 0.02, rc, via, 0),
        Phase(1, 25, 0.024, rc, via, 1),
        Phase(0, 35, 0.02, rc, None, None),
    )
    return HybridProblem(
        _VSAWithKicks(), phases, x0=np.array([0.0, 1.0, 10.0]),
        terminal_cost=QuadraticStateCost(np.diag([50.0, 5.0, 0.0]), np.array([0.0, 1.0, 0.0])), **kw,
    )  # fmt: skip


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not importable")
@pytest.mark.parametrize("bounded", [False, True])
def test_compiled_and_uncompiled_kernels_agree_across_jumps_with_two_inputs(bounded: bool) -> None:
    kw = {"u_min": [-3.0, -40.0], "u_max": [3.0, 40.0]} if bounded else {}
    problem = _vsa_multiphase_problem(**kw)
    a = solve(problem, options=ILQROptions(backend="numba"))
    b = solve(problem, options=ILQROptions(backend="python"))
    assert a.converged and b.converged, (a.message, b.message)
    assert (a.backend, b.backend) == ("numba", "python") and problem.n_phases == 3 and problem.control_dim == 2
    assert a.iterations == b.iterations > 1
    np.testing.assert_allclose(a.u, b.u, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(a.L, b.L, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(a.x_minus, b.x_minus, rtol=1e-10, atol=1e-10)
    assert a.cost == pytest.approx(b.cost, rel=1e-11)
    if bounded:
        assert np.any(np.isclose(np.abs(a.u[:, 0]), 3.0))  # the box binds


def _table1_problem(steps: int, jump_linearization: str = "time") -> HybridProblem:
    """Paper 2 Table I, complete optimisation at T = (1, 2, 3) (eqs. 31-33), built here."""
    running = QuadraticRunningCost(np.zeros((2, 2)), 0.1)
    via = [QuadraticStateCost(np.diag([500.0, 0.0]), np.array([x1, 0.0])) for x1 in (2.0, 5.0)]
    phases = tuple(
        Phase(j, steps, 1.0 / steps, running, via[j] if j < 2 else None, j if j < 2 else None) for j in range(3)
    )
    terminal = QuadraticStateCost(np.diag([500.0, 500.0]), np.array([-5.0, 0.0]))
    return HybridProblem(
        LinearSwitchingSystem(), phases, x0=np.zeros(2), terminal_cost=terminal, jump_linearization=jump_linearization
    )


def test_saltation_gains_on_the_table_1_problem() -> None:
    time_based = solve(_table1_problem(30))
    problem = _table1_problem(30, "saltation")
    res = solve(problem)
    assert res.converged and res.status == "converged", res.message
    assert res.mu == 0.0
    # the nominal is the time-based optimum; J = 34.4 (Table I, row 3)
    np.testing.assert_array_equal(res.u, time_based.u)
    assert res.cost == time_based.cost == pytest.approx(34.43, abs=0.01)
    # the last phase's gains see no jump; the earlier ones see Xi instead of Gamma
    s = problem.phase_starts
    np.testing.assert_allclose(res.L[s[2]:], time_based.L[s[2]:], rtol=1e-12, atol=1e-12)
    assert np.abs(res.L[: s[2]] - time_based.L[: s[2]]).max() > 1e-3  # (the numbers agree to 1e-12 below)
    # independent check: one backward pass with the saltation matrices built by vsa_envs.sim
    k_jump = s[1:-1] - 1
    xi = np.stack([saltation_matrix(problem.model, j, res.x_minus[j], res.u[k_jump[j]]) for j in range(2)])
    assert np.abs(xi - np.diag([1.0, 0.5])).max() > 0.1
    traj = res.trajectory
    _, L, _, fail = backward_pass(problem, traj._replace(G=xi), quadratize(problem, traj))
    assert fail < 0
    np.testing.assert_allclose(res.L, L, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="jump_linearization"):
        _table1_problem(10, "event")


def test_a_symmetric_start_is_reported_as_stationary_not_converged() -> None:
    """The hanging MACCEPA arm at u = 0 (BrachiationVSA-v0's task, models.md §3): every first-order change of the
    cost vanishes by symmetry, so the cost model expects no decrease although its step is not small. The solve
    says so instead of calling the start converged (issue 19 item 2); the env's recipe (planners.recipes) leaves it."""
    import gymnasium as gym

    import vsa_envs  # noqa: F401
    from planners.agent import OCAgent

    plan = OCAgent.from_env(gym.make("vsa_envs/BrachiationVSA-v0"), recipe=None).plan  # the planner alone
    assert plan.status == "stationary" and not plan.converged
    assert "stationary point that is not a minimum" in plan.message
    assert float(np.abs(plan.u).max()) == 0.0  # it stayed at the start


# ------------------------------------------------------------------------------------------------
# the compiled forward pass (issue 20 item 1): one numba call per rollout, the sequential rollout to round-off
# ------------------------------------------------------------------------------------------------
def _robot_problems():
    from planners import multiphase_problem
    from planners.initial_guess import pumping_controls
    from vsa_envs.envs.brachiation import maccepa_brachiation_task
    from vsa_envs.envs.hopper import hopper_task
    from vsa_envs.models import MACCEPABrachiator, VSAHopper

    out = []
    model = MACCEPABrachiator()
    lo, hi = np.array(model.params.u_low), np.array(model.params.u_high)
    prob = multiphase_problem(model, maccepa_brachiation_task(model, dt=0.05), integrator="rk4", u_min=lo, u_max=hi)
    out.append((prob, pumping_controls(prob.times()[:-1], amplitude=1.0, pretension=np.pi / 2, u_min=lo, u_max=hi)))
    hop = VSAHopper()
    p = hop.params
    prob = multiphase_problem(hop, hopper_task(hop), integrator="euler", u_min=np.array(p.u_low),
                              u_max=np.array(p.u_high))  # fmt: skip
    out.append((prob, np.tile(p.u_nominal, (prob.n_steps, 1))))
    return out


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not importable")
def test_compiled_rollout_equals_the_sequential_rollout_with_its_linearisation() -> None:
    from planners import core

    for problem, u0 in _robot_problems():
        assert core.uses_compiled_rollout(problem) and not core.uses_compiled_rollout(problem, "parallel")
        assert not core.uses_compiled_rollout(problem, backend="python")
        nominal = core.rollout(problem, u0, method="sequential")
        comp = core.rollout(problem, u0, method="compiled")
        for name in ("x", "x_minus", "u", "A", "B", "G"):
            a, b = getattr(comp, name), getattr(nominal, name)
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(b).max()), err_msg=name)
        d = core.quadratize(problem, nominal)
        l, L, _, fail = core.backward_pass(problem, nominal, d, 1e-3)
        assert fail < 0
        for alpha in (1.0, 0.25):
            seq, _ = core.rollout_policy(problem, nominal, l, L, alpha, method="sequential")
            com, evals = core.rollout_policy(problem, nominal, l, L, alpha, method="compiled")
            assert evals == 1
            for name in ("x", "x_minus", "u", "A", "B", "G"):
                a, b = getattr(com, name), getattr(seq, name)
                np.testing.assert_allclose(a, b, rtol=1e-11, atol=1e-11 * max(1.0, np.abs(b).max()), err_msg=name)
            # a line-search trial without its Jacobians: bitwise the same states, linearised later by a re-run
            bare, _ = core.rollout_policy(problem, nominal, l, L, alpha, with_jacobians=False)
            assert bare.A is None and bare.B is None and bare.G is None
            for name in ("x", "x_minus", "u"):
                np.testing.assert_array_equal(getattr(bare, name), getattr(com, name), err_msg=name)
        # a non-finite state: None, as the other rollouts
        x0 = np.full(problem.state_dim, np.nan)
        assert core.rollout_policy(problem, nominal, l, L, 1.0, x0=x0, method="compiled")[0] is None


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not importable")
def test_solve_with_the_compiled_rollout_takes_the_sequential_rollouts_steps() -> None:
    """The same iterates as the sequential rollout to round-off (on the MACCEPA swing-up, measured: the first 19
    accepted costs agree to 1e-10; then a line search decided by round-off may take another step)."""
    for problem, u0 in _robot_problems()[:1]:
        opts = dict(max_iter=15, tol_cost=1e-8)
        a = solve(problem, u0, options=ILQROptions(rollout="compiled", **opts))
        b = solve(problem, u0, options=ILQROptions(rollout="sequential", **opts))
        assert a.iterations == b.iterations == 15
        np.testing.assert_allclose(a.cost_history, b.cost_history, rtol=1e-9)
    # a model without compiled Jacobians (a test model overriding f) falls back to Newton
    class Broken(Pendulum):  # a model whose f is not its kernel: no compiled rollout
        def f(self, mode, x, u):
            return super().f(mode, x, u)

    task = PeriodicTrackingTask(PeriodicPrimitive.sine(0.5, 3.0), Q=np.diag([100.0, 1.0]), R=np.array([[0.1]]),
                                state_dim=2, dt=0.02)  # fmt: skip
    problem = tracking_problem(Broken(), task)
    from planners import core

    assert not core.uses_compiled_rollout(problem, "compiled")
    res = solve(problem, options=ILQROptions(rollout="compiled", max_iter=50))
    ref = solve(tracking_problem(Pendulum(), task), options=ILQROptions(rollout="compiled", max_iter=50))
    assert res.converged and ref.converged and abs(res.cost - ref.cost) <= 1e-8 * ref.cost
    with pytest.raises(ValueError, match="rollout"):
        ILQROptions(rollout="bogus")


def test_a_diverged_iterate_has_no_jump_and_warns_nothing() -> None:
    """A Newton iterate or a rollout that diverged (NaN) reaches no jump map (issue 21 item 4: the MACCEPA grasp of
    a NaN state printed "invalid value" RuntimeWarnings while planning): ``jumps`` gives NaN rows for it, the
    finite rows their jump, and the rollouts return ``None`` as before."""
    import warnings

    from planners import core

    problem, u0 = _robot_problems()[0]
    nominal = core.rollout(problem, u0, method="sequential")
    x_minus = np.array(nominal.x_minus)
    x_minus[0] = np.nan
    x_minus[1, :2] = np.inf, -np.inf  # inf - inf: "invalid value" in the grasp's re-basing
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        x_plus, G = core.jumps(problem, x_minus)
        ok_plus, ok_G = core.jumps(problem, nominal.x_minus)
        assert len(x_plus) == 3 and np.isnan(x_plus[:2]).all() and np.isnan(G[:2]).all()
        np.testing.assert_array_equal(x_plus[2], ok_plus[2])
        np.testing.assert_array_equal(G[2], ok_G[2])
        x0 = np.array(problem.x0)
        x0[0] = np.nan
        assert core.rollout_policy(problem, nominal, None, None, 1.0, x0=x0, method="sequential")[0] is None
        assert core.rollout_policy(problem, nominal, None, None, 1.0, x0=x0, method="newton")[0] is None


def _quadratic_problems():
    """Compiled problems whose running costs are all quadratic: the pendulum tracking its reference (one phase),
    the hopper (two phases, a touch-down jump) and the hopper with a reference in its stance phase and phases of
    different step lengths."""
    from dataclasses import replace

    hopper, u_hop = _robot_problems()[1]
    flight, stance = hopper.phases
    ref = lambda t: np.stack([np.sin(3.0 * t + k) for k in range(hopper.state_dim)], axis=-1)
    mixed = replace(hopper, phases=(replace(flight, dt=0.0012),
                                    replace(stance, running_cost=replace(stance.running_cost, reference=ref))))
    pend = _pendulum_problem()
    u_pend = 0.5 * np.sin(np.linspace(0.0, 9.0, pend.n_steps))[:, None]
    return [(pend, u_pend), (hopper, u_hop), (mixed, u_hop)]


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not importable")
def test_the_compiled_rollout_evaluates_the_quadratic_running_cost_and_its_gradients_as_numpy() -> None:
    """Issue 20: where every running cost is quadratic the compiled rollout sums it (the env step's
    ``quadratic_terms``, per phase then times its dt) with its dt-scaled gradients; on the same states they equal
    :func:`trajectory_cost`'s and :func:`quadratize`'s numpy definitions to round-off (the same terms summed in
    another order); with another running cost in a phase it evaluates none (the numpy definitions are used)."""
    from planners import core

    for problem, u in _quadratic_problems():
        problem = core.with_cached_references(problem)
        assert core.uses_compiled_rollout(problem)
        comp = core.rollout(problem, u)
        seq = comp._replace(running=None, lx=None, lu=None)  # the same states, no compiled cost
        J, terms = core.trajectory_cost(problem, seq.x, seq.x_minus, seq.u)
        assert comp.running == pytest.approx(terms["running"], rel=1e-13, abs=0.0)
        J_comp, terms_comp = core.trajectory_cost(problem, comp.x, comp.x_minus, comp.u, comp.running)
        assert terms_comp["running"] == comp.running and J_comp == pytest.approx(J, rel=1e-13, abs=0.0)
        d_comp, d_seq = quadratize(problem, comp), quadratize(problem, seq)
        assert d_comp.lx is comp.lx and d_comp.lu is comp.lu  # used as they are, not recomputed
        for name in ("lx", "lu"):
            ref = getattr(d_seq, name)
            np.testing.assert_allclose(getattr(d_comp, name), ref, rtol=1e-12, atol=1e-13 * np.abs(ref).max(),
                                       err_msg=name)  # fmt: skip
        for name in ("lxx", "luu", "lux"):
            np.testing.assert_array_equal(getattr(d_comp, name), getattr(d_seq, name), err_msg=name)
        # a line-search trial without Jacobians: its running cost, no gradients
        N, m, n = problem.n_steps, problem.control_dim, problem.state_dim
        bare, _ = core.rollout_policy(problem, comp, np.zeros((N, m)), np.zeros((N, m, n)), with_jacobians=False)
        assert bare.lx is None and bare.running == comp.running
    # another running cost in one phase: nothing evaluated in the rollout
    maccepa, u = _robot_problems()[0]
    other = core.rollout(maccepa, u)
    assert other.running is None and other.lx is None and other.lu is None
