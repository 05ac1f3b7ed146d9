"""Task-space and spring-force costs, and the brachiation tasks of paper 1 (models.md §2.3) and paper 2
(eq. 39, models.md §3.4), on small stand-in arms defined here (independent of the shipped models)."""

from __future__ import annotations

import functools
import pickle

import numpy as np
import pytest
from _fd import fd_jacobian

from planners import multiphase_problem
from planners.core import check_convexity, quadratize, rollout, trajectory_cost
from vsa_envs.costs import QuadraticRunningCost, SpringForceRunningCost, TaskSpaceStateCost
from vsa_envs.envs.brachiation import (
    PAPER2_BAR_DISTANCES,
    brachiation_swingup_task,
    brachiation_task,
    gripper_cost,
    hanging_between_bars,
    maccepa_brachiation_task,
)
from vsa_envs.envs.linear_switching import linear_switching_task
from vsa_envs.models.hybrid import HybridModel, Transition
from vsa_envs.tasks import MultiPhaseTask, TaskPhase

# MACCEPA constants of models.md §3.2 (C1)
KAPPA, B, C, RD = 771.0, 0.03, 0.125, 0.01


# ---------------------------------------------------------------------------------------------- stand-ins
class _Arm(HybridModel):
    """A planar two-link arm in models.md §2.1's convention, its tip the free gripper; per-mode link lengths;
    linear stand-in dynamics; the grasp jump of models.md §3.3. State ``[q1, q2, q1', q2', (servos)]``."""

    def __init__(self, lengths, n: int, m: int, transitions) -> None:
        self.lengths = tuple(lengths)
        self.state_names = tuple(f"x{i}" for i in range(n))
        self.control_names = tuple(f"u{i}" for i in range(m))
        self.mode_names = tuple(f"set_{i + 1}" for i in range(len(self.lengths)))
        self.transitions = tuple(transitions)

    def gripper(self, mode: int, x):
        x = np.asarray(x, dtype=np.float64)
        l1, l2 = self.lengths[mode]
        q1, q2, w1, w2 = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
        s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q1 + q2), np.cos(q1 + q2)
        rx, ry = l1 * s1 + l2 * s12, -l1 * c1 - l2 * c12
        vx = (l1 * c1 + l2 * c12) * w1 + l2 * c12 * w2
        vy = (l1 * s1 + l2 * s12) * w1 + l2 * s12 * w2
        return np.stack([rx, ry, vx, vy], axis=-1)

    def gripper_jacobian(self, mode: int, x):
        x = np.asarray(x, dtype=np.float64)
        l1, l2 = self.lengths[mode]
        q1, q2, w1, w2 = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
        s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q1 + q2), np.cos(q1 + q2)
        J = np.zeros(x.shape[:-1] + (4, x.shape[-1]))
        a, b = l1 * c1 + l2 * c12, l2 * c12  # d rx / d q
        c, d = l1 * s1 + l2 * s12, l2 * s12  # d ry / d q
        J[..., 0, 0], J[..., 0, 1], J[..., 1, 0], J[..., 1, 1] = a, b, c, d
        J[..., 2, 2], J[..., 2, 3], J[..., 3, 2], J[..., 3, 3] = a, b, c, d
        J[..., 2, 0], J[..., 2, 1] = -c * w1 - d * w2, -d * (w1 + w2)
        J[..., 3, 0], J[..., 3, 1] = a * w1 + b * w2, b * (w1 + w2)
        return J

    def f(self, mode, x, u):
        x, u = np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64)
        A, Bm = self._ab()
        return x @ A.T + u @ Bm.T

    def jacobians(self, mode, x, u):
        A, Bm = self._ab()
        batch = np.broadcast_shapes(np.shape(x)[:-1], np.shape(u)[:-1])
        return np.broadcast_to(A, batch + A.shape), np.broadcast_to(Bm, batch + Bm.shape)

    def _ab(self):
        n, m = self.state_dim, self.control_dim
        A, Bm = np.zeros((n, n)), np.zeros((n, m))
        A[0, 2] = A[1, 3] = 1.0
        A[2, 0] = A[3, 1] = -1.0
        if n == 4:
            Bm[3, 0] = 1.0
        else:  # servos: critically damped, alpha = 20 (paper 2 eq. 7)
            al = 20.0
            A[4, 6] = A[5, 7] = 1.0
            A[6, 4] = A[7, 5] = -al * al
            A[6, 6] = A[7, 7] = -2 * al
            Bm[6, 0] = Bm[7, 1] = al * al
        return A, Bm

    def _gamma(self):
        n = self.state_dim
        G = np.zeros((n, n))
        G[0, 0] = G[0, 1] = 1.0
        G[1, 1] = -1.0
        if n == 8:
            G[4, 4], G[5, 5], G[6, 6], G[7, 7] = -1.0, 1.0, -1.0, 1.0
        return G

    def jump(self, transition, x):
        out = np.asarray(x, dtype=np.float64) @ self._gamma().T
        out[..., 0] -= np.pi
        return out

    def jump_jacobian(self, transition, x):
        G = self._gamma()
        return np.broadcast_to(G, np.shape(x)[:-1] + G.shape)

    def guard(self, transition, x):
        return np.zeros(np.shape(x)[:-1])


class TorqueArm(_Arm):
    """Paper 1's arm (1 m links), one mode, ``grasp_1..grasp_K`` from mode 0 to 0, no bar positions."""

    def __init__(self, n_bars: int = 1) -> None:
        super().__init__([(1.0, 1.0)], 4, 1, [Transition(f"grasp_{j + 1}", 0, 0) for j in range(n_bars)])


class TorqueArmWithBars(TorqueArm):
    """The same, with a ladder it owns (``bar_position`` as the shipped models have)."""

    def __init__(self, bars=(1.2, 1.1), heights=(0.0, 0.05)) -> None:
        super().__init__(len(bars))
        self.bars = tuple(zip(bars, heights, strict=True))

    def bar_position(self, transition):
        return np.array(self.bars[transition])


class SpringArm(_Arm):
    """An 8-state MACCEPA stand-in: two modes (link lengths swapped, to see the mode reach the cost), grasps
    ``grasp_j`` from ``(j-1) % 2`` to ``j % 2``, and the spring tension of models.md §3.1."""

    def __init__(self, n_bars: int = 4) -> None:
        super().__init__([(0.25, 0.22), (0.22, 0.25)], 8, 2,
                         [Transition(f"grasp_{j + 1}", j % 2, (j + 1) % 2) for j in range(n_bars)])

    def spring_force(self, mode, x):
        x = np.asarray(x, dtype=np.float64)
        gam = np.sqrt(B * B + C * C - 2 * B * C * np.cos(x[..., 4] - x[..., 1]))
        return KAPPA * (gam - (C - B) + RD * x[..., 5]) * (1.0 + 0.1 * mode)  # mode-dependent, for the test

    def spring_force_gradient(self, mode, x):
        x = np.asarray(x, dtype=np.float64)
        a = x[..., 4] - x[..., 1]
        gam = np.sqrt(B * B + C * C - 2 * B * C * np.cos(a))
        dg = B * C * np.sin(a) / gam
        g = np.zeros(x.shape)
        g[..., 1], g[..., 4], g[..., 5] = -KAPPA * dg, KAPPA * dg, KAPPA * RD
        return g * (1.0 + 0.1 * mode)


def _hessian_fd(fn, x, eps=1e-5):
    """FD Hessian of a scalar function from FD of its FD gradient (the reference for exact Hessians)."""
    return fd_jacobian(lambda z: fd_jacobian(fn, z, eps), x, eps)


# ---------------------------------------------------------------------------------------------- stand-in sanity
def test_stand_in_gripper_jacobian_matches_finite_differences() -> None:
    arm, rng = SpringArm(), np.random.default_rng(1)
    for mode in (0, 1):
        x = rng.normal(size=8)
        np.testing.assert_allclose(arm.gripper_jacobian(mode, x), fd_jacobian(lambda z: arm.gripper(mode, z), x),
                                   atol=1e-8)
        np.testing.assert_allclose(arm.spring_force_gradient(mode, x),
                                   fd_jacobian(lambda z: arm.spring_force(mode, z), x), rtol=1e-7, atol=1e-6)


# ---------------------------------------------------------------------------------------------- TaskSpaceStateCost
def _gripper_cost(arm=None, mode=0, W=(1e4, 1e4, 1e2, 1e2), target=(0.45, 0.0, 0.0, 0.0)) -> TaskSpaceStateCost:
    arm = SpringArm() if arm is None else arm
    return TaskSpaceStateCost(functools.partial(arm.gripper, mode), functools.partial(arm.gripper_jacobian, mode),
                              W, target)


def test_task_space_cost_value_gradient_and_gauss_newton_hessian() -> None:
    arm, rng = SpringArm(), np.random.default_rng(2)
    W = np.diag([1e4, 1e4, 1e2, 1e2])
    W[0, 1] = W[1, 0] = 300.0  # not diagonal
    for mode in (0, 1):
        psi = _gripper_cost(arm, mode, W)
        assert psi.W.shape == (4, 4) and psi.k == 4
        for _ in range(3):
            x = rng.normal(scale=0.7, size=8)
            e = arm.gripper(mode, x) - psi.target
            assert psi.cost(x) == pytest.approx(e @ W @ e, rel=1e-13)
            lx, lxx = psi.derivatives(x)
            np.testing.assert_allclose(lx, fd_jacobian(psi.cost, x), rtol=1e-7, atol=1e-5)  # exact gradient
            J = fd_jacobian(lambda z: arm.gripper(mode, z), x)
            np.testing.assert_allclose(lxx, 2 * J.T @ W @ J, rtol=1e-7, atol=1e-5)  # Gauss-Newton 2 J^T W J
            np.testing.assert_allclose(lxx, lxx.T, atol=1e-9)
            assert np.linalg.eigvalsh(lxx).min() > -1e-8 * np.abs(lxx).max()  # PSD, as iLQR needs


def test_task_space_gauss_newton_is_exact_on_target_and_for_a_linear_output() -> None:
    arm = TorqueArm()
    q1 = np.arcsin(0.6)
    x_star = np.array([q1, np.pi - 2 * q1, 0.0, 0.0])  # gripper on (1.2, 0) at rest: y = y*
    psi = _gripper_cost(arm, 0, (1e3, 1e3, 1e2, 1e2), (1.2, 0.0, 0.0, 0.0))
    assert psi.cost(x_star) < 1e-25
    np.testing.assert_allclose(psi.derivatives(x_star)[1], _hessian_fd(psi.cost, x_star), rtol=1e-5, atol=1e-3)
    A = np.random.default_rng(3).normal(size=(3, 5))
    lin = TaskSpaceStateCost(_Lin(A), _LinJac(A), (2.0, 3.0, 1.0), (0.5, -1.0, 2.0))
    x = np.arange(5.0) / 7
    lx, lxx = lin.derivatives(x)
    np.testing.assert_allclose(lxx, fd_jacobian(lambda z: lin.derivatives(z)[0], x, eps=1e-2), atol=1e-9)
    np.testing.assert_allclose(lx, fd_jacobian(lin.cost, x, eps=1e-2), atol=1e-9)  # quadratic: FD exact


class _Lin:
    def __init__(self, A):
        self.A = A

    def __call__(self, x):
        return np.asarray(x) @ self.A.T


class _LinJac(_Lin):
    def __call__(self, x):
        return np.broadcast_to(self.A, np.shape(x)[:-1] + self.A.shape)


def test_task_space_cost_is_batched() -> None:
    arm, rng = SpringArm(), np.random.default_rng(4)
    psi = _gripper_cost(arm, 1)
    X = rng.normal(size=(2, 3, 8))
    c = psi.cost(X)
    lx, lxx = psi.derivatives(X)
    assert c.shape == (2, 3) and lx.shape == (2, 3, 8) and lxx.shape == (2, 3, 8, 8)
    for i in range(2):
        for j in range(3):
            assert c[i, j] == pytest.approx(psi.cost(X[i, j]), rel=1e-14)
            one = psi.derivatives(X[i, j])
            np.testing.assert_allclose(lx[i, j], one[0], rtol=1e-13, atol=1e-12)
            np.testing.assert_allclose(lxx[i, j], one[1], rtol=1e-13, atol=1e-12)


def test_gripper_cost_targets_the_bar_at_rest() -> None:
    arm = SpringArm()
    np.testing.assert_array_equal(gripper_cost(arm, 1, 0.4, 1.0).target, [0.4, 0.0, 0.0, 0.0])
    c = gripper_cost(arm, 1, (0.4, 0.1), (1.0, 2.0, 3.0, 4.0))
    np.testing.assert_array_equal(c.target, [0.4, 0.1, 0.0, 0.0])
    x = np.full(8, 0.3)
    e = arm.gripper(1, x) - c.target
    assert c.cost(x) == pytest.approx(e @ np.diag([1.0, 2.0, 3.0, 4.0]) @ e, rel=1e-14)
    with pytest.raises(ValueError, match="bar must be"):
        gripper_cost(arm, 0, (1.0, 2.0, 3.0), 1.0)


def test_task_space_cost_rejects_bad_weights() -> None:
    with pytest.raises(ValueError, match="W must be"):
        _gripper_cost(W=np.ones((3, 3)))
    with pytest.raises(ValueError, match="semi-definite"):
        _gripper_cost(W=(1.0, -1.0, 1.0, 1.0))


# ---------------------------------------------------------------------------------------------- SpringForceRunningCost
def _spring_cost(arm=None, mode=0, R1=(2e-4, 1e-4), R2=1e-3) -> SpringForceRunningCost:
    arm = SpringArm() if arm is None else arm
    return SpringForceRunningCost(np.diag(R1), R2, functools.partial(arm.spring_force, mode),
                                  functools.partial(arm.spring_force_gradient, mode))


def test_spring_force_cost_is_eq_39s_integrand() -> None:
    arm = SpringArm()
    h = _spring_cost(arm)
    assert (h.n, h.m) == (8, 2)
    np.testing.assert_array_equal(h.R, np.diag([2e-4, 1e-4]))
    np.testing.assert_array_equal(h.R, h.R1)
    x = np.zeros(8)
    x[1], x[4], x[5] = 0.3, -np.pi / 2 + 0.3, np.pi / 2  # a = q_m1 - q2 = -pi/2, q_m2 = pi/2
    F = KAPPA * (np.sqrt(B * B + C * C) - (C - B) + RD * np.pi / 2)
    assert F == pytest.approx(37.98, abs=5e-3)  # models.md §3.2: F = 37.98 N at a = pi/2, q_m2 = pi/2
    u = np.array([0.5, -1.5])
    terms = h.terms(x, u, 0.3)
    assert set(terms) == {"tracking", "control"}
    assert terms["tracking"] == pytest.approx(1e-3 * F * F, rel=1e-12)  # the spring term, under the env's name
    assert terms["control"] == pytest.approx(2e-4 * 0.25 + 1e-4 * 2.25, rel=1e-12)
    assert h.terms(x, u, 0.3, x_ref=np.ones(8))["tracking"] == terms["tracking"]  # x_ref unused
    assert h.cost(x, u, 0.3) == pytest.approx(terms["tracking"] + terms["control"], rel=1e-14)


def test_spring_force_cost_derivatives() -> None:
    arm, rng = SpringArm(), np.random.default_rng(5)
    for mode in (0, 1):
        h = _spring_cost(arm, mode)
        for _ in range(3):
            x, u, t = rng.normal(size=8), rng.normal(size=2), 0.1
            d = h.derivatives(x, u, t)
            np.testing.assert_allclose(d.l_x, fd_jacobian(lambda z: h.cost(z, u, t), x), rtol=1e-7, atol=1e-6)
            np.testing.assert_allclose(d.l_u, fd_jacobian(lambda v: h.cost(x, v, t), u, eps=1e-2), atol=1e-12)
            np.testing.assert_allclose(d.l_uu, fd_jacobian(lambda v: h.derivatives(x, v, t).l_u, u, eps=1e-2),
                                       atol=1e-12)
            np.testing.assert_array_equal(d.l_ux, np.zeros((2, 8)))
            g = fd_jacobian(lambda z: arm.spring_force(mode, z), x)
            np.testing.assert_allclose(d.l_xx, 2e-3 * np.outer(g, g), rtol=1e-7, atol=1e-6)  # Gauss-Newton
            # ... which is the exact Hessian of the Gauss-Newton model R2 (F(x0) + g0 (z - x0))^2 + u^T R1 u
            F0 = float(arm.spring_force(mode, x))
            gn = lambda z: 1e-3 * (F0 + g @ (z - x)) ** 2
            np.testing.assert_allclose(d.l_xx, fd_jacobian(lambda z: fd_jacobian(gn, z, 1e-2), x, 1e-2),
                                       rtol=1e-6, atol=1e-6)
            assert np.linalg.eigvalsh(d.l_xx).min() > -1e-9 * np.abs(d.l_xx).max()


def test_spring_force_gauss_newton_is_exact_where_the_spring_is_slack() -> None:
    arm = SpringArm()
    h = _spring_cost(arm)
    x = np.zeros(8)  # a = 0, q_m2 = 0: F = 0 (models.md §3.1)
    x[1] = x[4] = 0.2
    assert abs(arm.spring_force(0, x)) < 1e-10
    np.testing.assert_allclose(h.derivatives(x, np.zeros(2), 0.0).l_xx,
                               _hessian_fd(lambda z: h.cost(z, np.zeros(2), 0.0), x), atol=2e-3)


def test_spring_force_cost_is_batched_and_validated() -> None:
    h, rng = _spring_cost(), np.random.default_rng(6)
    X, U, T = rng.normal(size=(5, 8)), rng.normal(size=(5, 2)), np.linspace(0, 1, 5)
    c, d = h.cost(X, U, T), h.derivatives(X, U, T)
    assert c.shape == (5,) and d.l_x.shape == (5, 8) and d.l_xx.shape == (5, 8, 8) and d.l_ux.shape == (5, 2, 8)
    assert d.l_u.shape == (5, 2) and d.l_uu.shape == (5, 2, 2)
    for k in range(5):
        assert c[k] == pytest.approx(h.cost(X[k], U[k], T[k]), rel=1e-14)
        for a, b in zip(d, h.derivatives(X[k], U[k], T[k]), strict=True):
            np.testing.assert_allclose(a[k], b, rtol=1e-13, atol=1e-15)
    d1 = h.derivatives(X[0], U, T)  # one state, a batch of inputs: broadcast
    assert d1.l_x.shape == (5, 8) and d1.l_xx.shape == (5, 8, 8)
    with pytest.raises(ValueError, match="R2"):
        _spring_cost(R2=-1.0)
    with pytest.raises(ValueError, match="semi-definite"):
        _spring_cost(R1=(1.0, -1.0))


# ------------------------------------------------------------------------------------------ MultiPhaseTask additions
def test_per_phase_time_weights_and_final_transition_are_backward_compatible() -> None:
    task = linear_switching_task()
    assert task.phase_time_weights is None and task.final_transition is None
    np.testing.assert_array_equal(task.time_weights, np.zeros(3))
    assert task.phase_time_cost(0, 1.0) == 0.0
    run = QuadraticRunningCost(np.zeros((2, 2)), 0.1)
    phases = (TaskPhase(0, 1.0, run, transition=0), TaskPhase(1, 2.0, run))
    both = MultiPhaseTask(phases, np.zeros(2), 0.01, time_weight=2.0, phase_time_weights=(3.0, 0.0))
    np.testing.assert_array_equal(both.time_weights, [5.0, 2.0])
    assert both.time_cost([1.5, 2.5]) == pytest.approx(2.0 * 4.0 + 3.0 * 1.5)  # w_T T_f + w_1 T_1
    assert both.phase_time_cost(0, 1.5) == 4.5 and both.phase_time_cost(1, 2.5) == 0.0
    assert both.final_cost(np.zeros(2), 4.0) == pytest.approx(8.0)  # w_T T_f only; per-phase costs apart
    assert both.with_switch_times((1.2, 3.0)).phase_time_weights == (3.0, 0.0)
    for bad in ((1.0,), (1.0, -1.0), (np.nan, 0.0)):
        with pytest.raises(ValueError, match="phase_time_weights"):
            MultiPhaseTask(phases, np.zeros(2), 0.01, phase_time_weights=bad)
    with pytest.raises(ValueError, match="final_transition"):
        MultiPhaseTask(phases, np.zeros(2), 0.01, final_transition=-1)


# ---------------------------------------------------------------------------------------------- paper 1's tasks
def test_hanging_posture_between_two_bars() -> None:
    """models.md §2.3: the natural start, q0 = (-arcsin 0.6, -(pi - 2 arcsin 0.6))."""
    arm = TorqueArm()
    x0 = hanging_between_bars(arm, 1.2)
    np.testing.assert_allclose(x0, [-0.6435, -1.8546, 0.0, 0.0], atol=1e-4)  # models.md §2.3
    np.testing.assert_allclose(x0[:2], [-np.arcsin(0.6), -(np.pi - 2 * np.arcsin(0.6))], atol=1e-12)
    unequal = _Arm([(1.0, 0.7)], 4, 1, [])
    x1 = hanging_between_bars(unequal, 1.2)
    np.testing.assert_allclose(unequal.gripper(0, x1)[:2], [-1.2, 0.0], atol=1e-12)
    assert x1[1] < 0
    with pytest.raises(ValueError, match="out of reach"):
        hanging_between_bars(arm, 2.5)


def _problem_checks(model, task) -> None:
    """The planner's problem builds (its transition / mode validation), its costs evaluate, and the quadratic
    model of the composite cost is convex (the Gauss-Newton Hessians)."""
    prob = multiphase_problem(model, task)
    u = 0.1 * np.ones((prob.n_steps, prob.control_dim))
    traj = rollout(prob, u)
    J, parts = trajectory_cost(prob, traj.x, traj.x_minus, traj.u)
    assert np.isfinite(J) and parts["terminal"] > 0
    check_convexity(quadratize(prob, traj))
    clone = pickle.loads(pickle.dumps(task))  # envs pickle their task
    assert clone.terminal_cost.cost(traj.x[-1]) == pytest.approx(task.terminal_cost.cost(traj.x[-1]), rel=1e-14)


def test_brachiation_task_one_bar() -> None:
    arm = TorqueArm()
    task = brachiation_task(arm)
    assert task.n_phases == 1 and task.horizon == pytest.approx(1.421)
    (ph,) = task.phases
    assert ph.mode == 0 and ph.transition is None and ph.via_cost is None and task.final_transition == 0
    assert task.time_weight == 0 and task.phase_time_weights is None
    np.testing.assert_allclose(task.x0, [-0.6435, -1.8546, 0, 0], atol=1e-4)
    np.testing.assert_array_equal(task.terminal_cost.target, [1.2, 0.0, 0.0, 0.0])  # y* = [r*, 0], r* = (1.2, 0)
    np.testing.assert_array_equal(task.terminal_cost.W, np.diag([1e3, 1e3, 1e2, 1e2]))  # P_T (models.md)
    assert isinstance(ph.running_cost, QuadraticRunningCost)
    terms = ph.running_cost.terms(task.x0, np.array([2.0]), 0.0)
    assert terms["tracking"] == 0.0 and terms["control"] == pytest.approx(0.1 * 4.0)  # R u^2, R = 0.1
    mirror = np.array([0.6435011087932844, 1.8545904360032244, 0.0, 0.0])  # the target posture (models.md)
    assert task.final_cost(mirror, 1.421) < 1e-20
    start = task.terminal_cost.cost(task.x0)
    assert start == pytest.approx(1e3 * 2.4**2, rel=1e-12)  # the gripper on the previous bar: 2.4 m short
    _problem_checks(arm, task)


def test_brachiation_task_ladder_and_bars_from_the_model() -> None:
    arm = TorqueArm(n_bars=3)
    task = brachiation_task(arm, T=1.3)
    assert [ph.transition for ph in task.phases] == [0, 1, None] and task.final_transition == 2
    assert all(ph.via_cost.target[0] == 1.2 for ph in task.phases[:-1])
    assert task.switch_times == pytest.approx([1.3, 2.6])
    assert brachiation_task(arm, n_bars=2).n_phases == 2
    assert brachiation_task(arm, distances=(1.0, 1.1, 1.3)).terminal_cost.target[0] == 1.3
    _problem_checks(arm, task)
    owned = TorqueArmWithBars()
    task = brachiation_task(owned)
    np.testing.assert_array_equal(task.phases[0].via_cost.target, [1.2, 0.0, 0, 0])
    np.testing.assert_array_equal(task.terminal_cost.target, [1.1, 0.05, 0, 0])  # the model's own bar heights
    with pytest.raises(ValueError, match="differ from the model"):
        brachiation_task(owned, distances=(1.2, 1.2))
    with pytest.raises(ValueError, match="no transitions"):
        brachiation_task(arm, n_bars=4)


def test_brachiation_swingup_task() -> None:
    arm = TorqueArm()
    task = brachiation_swingup_task(arm)
    assert task.n_phases == 1 and task.horizon == pytest.approx(4.437) and task.time_weight == 10.0
    np.testing.assert_array_equal(task.x0, np.zeros(4))  # at rest hanging
    np.testing.assert_array_equal(task.terminal_cost.target, [1.2, 0, 0, 0])  # assumed 1.2 m (models.md)
    assert task.final_transition == 0
    np.testing.assert_array_equal(task.time_weights, [10.0])
    x = np.array([0.3, 0.2, 0.1, 0.0])
    assert task.final_cost(x, 4.437) == pytest.approx(task.terminal_cost.cost(x) + 44.37, rel=1e-14)  # + w_T T
    assert brachiation_swingup_task(arm, distance=1.0).terminal_cost.target[0] == 1.0
    _problem_checks(arm, task)


# ---------------------------------------------------------------------------------------------- paper 2's task
def test_maccepa_brachiation_task_is_eq_39() -> None:
    arm = SpringArm()
    task = maccepa_brachiation_task(arm)
    assert [ph.mode for ph in task.phases] == [0, 1, 0, 1]
    assert [ph.transition for ph in task.phases] == [0, 1, 2, None] and task.final_transition == 3
    assert [arm.transitions[ph.transition].name for ph in task.phases[:-1]] == ["grasp_1", "grasp_2", "grasp_3"]
    np.testing.assert_allclose(task.switch_times, [2.073, 2.852, 3.463], atol=1e-12)
    assert task.horizon == pytest.approx(4.230)
    targets = [ph.via_cost.target for ph in task.phases[:-1]] + [task.terminal_cost.target]
    np.testing.assert_array_equal(targets, [[d, 0, 0, 0] for d in PAPER2_BAR_DISTANCES])  # 0.45, 0.40, 0.42, 0.44
    for c in [ph.via_cost for ph in task.phases[:-1]] + [task.terminal_cost]:
        np.testing.assert_array_equal(c.W, np.diag([1e4, 1e4, 1e2, 1e2]))  # Q_Tj = Q_Tf (models.md)
    np.testing.assert_array_equal(task.x0, np.zeros(8))
    # w_T T_1, not w_T T_f
    assert task.time_weight == 0.0 and task.phase_time_weights == (10.0, 0.0, 0.0, 0.0)
    assert task.time_cost(task.durations) == pytest.approx(20.73)  # models.md: w_T T_1 = 20.7 of J = 33.1
    assert task.phase_time_cost(0, 2.073) == pytest.approx(20.73)
    assert task.final_cost(np.zeros(8), 4.23) == pytest.approx(task.terminal_cost.cost(np.zeros(8)))
    # running cost u^T R1 u + R2 F^2 in each phase's own mode
    x = np.random.default_rng(7).normal(size=8)
    u = np.array([0.4, 0.9])
    for ph in task.phases:
        h = ph.running_cost
        assert isinstance(h, SpringForceRunningCost) and (h.n, h.m, h.R2) == (8, 2, 1e-3)
        np.testing.assert_array_equal(h.R, 1e-4 * np.eye(2))
        F = arm.spring_force(ph.mode, x)
        assert h.cost(x, u, 0.0) == pytest.approx(1e-4 * (u @ u) + 1e-3 * F * F, rel=1e-13)
    # via costs in the phase's mode (the flipped link set in mode 1)
    for ph in task.phases[:-1]:
        e = arm.gripper(ph.mode, x) - ph.via_cost.target
        assert ph.via_cost.cost(x) == pytest.approx(e @ ph.via_cost.W @ e, rel=1e-13)
    e = arm.gripper(1, x) - task.terminal_cost.target
    assert task.terminal_cost.cost(x) == pytest.approx(e @ task.terminal_cost.W @ e, rel=1e-13)
    _problem_checks(arm, task)


def test_maccepa_task_options_and_validation() -> None:
    arm = SpringArm()
    one = maccepa_brachiation_task(arm, times=(2.0,))  # the swing-up alone
    assert one.n_phases == 1 and one.final_transition == 0 and one.terminal_cost.target[0] == 0.45
    assert one.time_cost(one.durations) == pytest.approx(20.0)
    seq = maccepa_brachiation_task(arm, times=(2.0, 2.6, 3.1, 3.75), R1=np.diag([1e-3, 2e-3]), w_T=0.0)
    np.testing.assert_array_equal(seq.phases[0].running_cost.R1, np.diag([1e-3, 2e-3]))
    np.testing.assert_array_equal(seq.time_weights, np.zeros(4))
    with pytest.raises(ValueError, match="increasing"):
        maccepa_brachiation_task(arm, times=(2.0, 1.0, 3.0, 4.0))
    with pytest.raises(ValueError, match="goes 0 -> 0"):  # the torque arm's grasps do not flip the mode
        maccepa_brachiation_task(_TorqueLikeSpringArm())


class _TorqueLikeSpringArm(SpringArm):
    def __init__(self) -> None:
        super().__init__()
        self.transitions = tuple(Transition(f"grasp_{j + 1}", 0, 0) for j in range(4))


# ---------------------------------------------------------------------------------------------- the shipped models
def _real():
    return pytest.importorskip("vsa_envs.models.brachiation")


def test_paper1_tasks_on_the_torque_brachiator() -> None:
    br = _real()
    model = br.TorqueBrachiator()
    task = brachiation_task(model)
    np.testing.assert_allclose(task.x0, [-0.6435, -1.8546, 0, 0], atol=1e-4)  # models.md §2.3
    np.testing.assert_allclose(model.gripper(0, task.x0)[:2], [-1.2, 0.0], atol=1e-12)  # on the previous bar
    np.testing.assert_array_equal(task.terminal_cost.target, [1.2, 0, 0, 0])
    assert task.final_transition == model.transition_index("grasp_1")
    q1 = np.arcsin(0.6)
    x_grasp = np.array([q1, np.pi - 2 * q1, 0.0, 0.0])  # the mirror posture: gripper on the bar at rest
    assert task.final_cost(x_grasp, 1.421) < 1e-20
    assert model.guard(task.final_transition, x_grasp) < 0  # the model's grasp fires where the cost is 0
    _problem_checks(model, task)
    ladder = br.TorqueBrachiator(br.TorqueBrachiatorParams(bars=(1.2, 1.1, 1.0)))
    task = brachiation_task(ladder)
    assert [ph.transition for ph in task.phases] == [0, 1, None] and task.final_transition == 2
    assert [ph.via_cost.target[0] for ph in task.phases[:-1]] + [task.terminal_cost.target[0]] == [1.2, 1.1, 1.0]
    up = brachiation_swingup_task(model)
    np.testing.assert_array_equal(up.x0, np.zeros(4))
    assert up.time_weight == 10.0 and up.terminal_cost.target[0] == 1.2
    _problem_checks(model, up)


def test_paper2_task_on_the_maccepa_brachiator() -> None:
    br = _real()
    model = br.MACCEPABrachiator()
    task = maccepa_brachiation_task(model)
    assert [ph.mode for ph in task.phases] == [0, 1, 0, 1]
    targets = [ph.via_cost.target[0] for ph in task.phases[:-1]] + [task.terminal_cost.target[0]]
    np.testing.assert_allclose(targets, PAPER2_BAR_DISTANCES, rtol=0, atol=1e-15)  # the model's bars = S2's
    assert task.phase_time_weights == (10.0, 0.0, 0.0, 0.0)
    # the grasp postures of models.md §3.4 (equal 0.25 m links): q1* = arcsin(d / 0.5), q2* = pi - 2 q1*
    for c, d, ref in zip([ph.via_cost for ph in task.phases[:-1]] + [task.terminal_cost], PAPER2_BAR_DISTANCES,
                         [(1.1198, 0.9021), (0.9273, 1.2870), (0.9973, 1.1470), (1.0759, 0.9899)], strict=True):
        q1 = np.arcsin(d / 0.5)
        np.testing.assert_allclose([q1, np.pi - 2 * q1], ref, atol=1e-4)
        x = np.zeros(8)
        x[0], x[1] = q1, np.pi - 2 * q1
        assert c.cost(x) < 1e-20
    rng = np.random.default_rng(8)
    x = np.zeros(8)
    x[:4] = rng.normal(scale=0.3, size=4)
    x[4:6] = [0.4, 1.0]
    for ph in task.phases:
        h = ph.running_cost
        d = h.derivatives(x, np.array([0.2, 0.7]), 0.0)
        np.testing.assert_allclose(d.l_x, fd_jacobian(lambda z: h.cost(z, np.array([0.2, 0.7]), 0.0), x),
                                   rtol=1e-6, atol=1e-6)
        F = model.spring_force(ph.mode, x)
        assert h.terms(x, np.zeros(2), 0.0)["tracking"] == pytest.approx(1e-3 * F * F, rel=1e-14)
    _problem_checks(model, task)
