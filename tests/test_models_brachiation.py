"""Brachiation models (paper 1's torque-driven arm, paper 2's MACCEPA arm).

References: central finite differences (every analytic Jacobian), pointwise evaluation (batching),
models.md §5 items 1-10 and §3.2's magnitudes, gymnasium's ``AcrobotEnv._dsdt`` (book dynamics) and
scipy's ``solve_ivp`` (DOP853, tol 1e-12) with the grasp guards as terminal events.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from _fd import fd_jacobian
from scipy.integrate import solve_ivp

from vsa_envs.models import (
    HybridModel,
    MACCEPABrachiator,
    MACCEPABrachiatorParams,
    TorqueBrachiator,
    TorqueBrachiatorParams,
    TwoLinkArm,
    TwoLinkParams,
    maccepa_arm_set_a,
    maccepa_arm_set_a_flipped,
    paper1_arm,
)
from vsa_envs.sim.integrators import rk4
from vsa_envs.sim.simulator import HybridSimulator

G = 9.80665
Q_START = np.array([-math.asin(0.6), -(math.pi - 2.0 * math.asin(0.6))])  # models.md §2.3


def _no_damping(p: TwoLinkParams) -> TwoLinkParams:
    return replace(p, d1=0.0, d2=0.0)


MODELS = {
    "torque": lambda: TorqueBrachiator(),
    "torque_ladder": lambda: TorqueBrachiator(
        TorqueBrachiatorParams(bars=(1.2, 1.1, 1.3), bar_heights=(0.0, 0.2, -0.1))
    ),
    "maccepa": lambda: MACCEPABrachiator(),
    "maccepa_alpha50": lambda: MACCEPABrachiator(MACCEPABrachiatorParams(alpha=(50.0, 50.0))),
}


def _samples(model: HybridModel, rng: np.random.Generator, k: int = 6):
    for _ in range(k):
        x = rng.normal(size=model.state_dim) * 1.5
        if model.state_dim == 8:
            x[4:6] = rng.uniform([-1.5, 0.0], [1.5, 1.5])
        yield x, rng.normal(size=model.control_dim)


# ------------------------------------------------------------------------------------------------
# parameters and presets
# ------------------------------------------------------------------------------------------------
def test_paper1_arm_puts_3kg_at_the_elbow() -> None:
    # models.md §5 item 1: M(0) = [[7, 2], [2, 1]]; with the masses the other way round [[13, 6], [6, 3]]
    np.testing.assert_allclose(TwoLinkArm(paper1_arm()).mass_matrix(np.zeros(2)), [[7, 2], [2, 1]], rtol=1e-15)
    swapped = replace(paper1_arm(), m1=1.0, m2=3.0)
    np.testing.assert_allclose(TwoLinkArm(swapped).mass_matrix(np.zeros(2)), [[13, 6], [6, 3]], rtol=1e-15)
    assert TorqueBrachiator().params.arm == paper1_arm() == TwoLinkParams()


def test_maccepa_link_set_a_and_its_flipped_set() -> None:
    """models.md §3.2: link set A (C1) and the flipped set of the other hand's hold (``lc``, ``I`` exchanged)."""
    a, b = maccepa_arm_set_a(), maccepa_arm_set_a_flipped()
    assert (a.m1, a.m2, a.l1, a.l2, a.lc1, a.d1, a.d2) == (0.420, 0.230, 0.25, 0.25, 0.135, 0.01, 0.01)
    assert a.lc2 == pytest.approx(0.098348, abs=1e-6)
    assert (a.I1, a.I2) == pytest.approx((2.184448e-3, 1.779170e-3), abs=1e-9)
    assert (b.m1, b.m2, b.l1, b.l2) == (0.230, 0.420, 0.25, 0.25)
    assert (b.lc1, b.lc2) == pytest.approx((0.151652, 0.115), abs=1e-6)
    assert (b.I1, b.I2) == pytest.approx((9.520502e-4, 3.011568e-3), abs=1e-9)
    assert a.lc2 + b.lc1 == pytest.approx(0.25) and a.lc1 + b.lc2 == pytest.approx(0.25)
    p = MACCEPABrachiatorParams()
    assert p.arm_sets == (a, b) and p.alpha == (20.0, 20.0) and p.bars == (0.45, 0.40, 0.42, 0.44)
    assert (p.kappa, p.B, p.C, p.r_d) == (771.0, 0.03, 0.125, 0.01)
    assert p.u_low == (-math.pi / 2, 0.0) and p.u_high == (math.pi / 2, math.pi / 2)


@pytest.mark.parametrize(
    "kwargs",
    [{"m1": 0.0}, {"l2": -1.0}, {"lc1": -0.1}, {"I2": float("nan")}, {"d1": -0.01}, {"gravity": float("inf")},
     {"lc2": 0.0, "I2": 0.0}],
)  # fmt: skip
def test_bad_arm_parameters_raise(kwargs) -> None:
    with pytest.raises(ValueError):
        TwoLinkParams(**kwargs)


@pytest.mark.parametrize(
    "cls,kwargs",
    [
        (TorqueBrachiatorParams, {"bars": ()}),
        (TorqueBrachiatorParams, {"bars": (1.2, -1.0)}),
        (TorqueBrachiatorParams, {"bar_heights": (0.0, 0.0)}),
        (TorqueBrachiatorParams, {"capture_radius": 0.0}),
        (TorqueBrachiatorParams, {"max_grasp_speed": float("nan")}),
        (TorqueBrachiatorParams, {"arm": "paper1"}),
        (MACCEPABrachiatorParams, {"B": 0.2}),
        (MACCEPABrachiatorParams, {"kappa": -1.0}),
        (MACCEPABrachiatorParams, {"alpha": (20.0, 0.0)}),
        (MACCEPABrachiatorParams, {"alpha": (20.0,)}),
        (MACCEPABrachiatorParams, {"u_low": (0.0, 2.0)}),
        (MACCEPABrachiatorParams, {"arm_sets": (maccepa_arm_set_a(),)}),
    ],
)
def test_bad_robot_parameters_raise(cls, kwargs) -> None:
    with pytest.raises(ValueError):
        cls(**kwargs)


def test_transitions_alternate_the_link_sets() -> None:
    m = MACCEPABrachiator()
    assert m.mode_names == ("set_1", "set_2") and m.state_dim == 8 and m.control_dim == 2
    assert [(t.name, t.source, t.target, t.direction) for t in m.transitions] == [
        ("grasp_1", 0, 1, -1), ("grasp_2", 1, 0, -1), ("grasp_3", 0, 1, -1), ("grasp_4", 1, 0, -1)
    ]  # fmt: skip
    t = TorqueBrachiator(TorqueBrachiatorParams(bars=(1.2, 1.0)))
    assert [(tr.name, tr.source, tr.target) for tr in t.transitions] == [("grasp_1", 0, 0), ("grasp_2", 0, 0)]
    assert t.disturbance_names == m.disturbance_names == ("tau_1", "tau_2")
    np.testing.assert_array_equal(t.bar_position(1), [1.0, 0.0])


# ------------------------------------------------------------------------------------------------
# analytic Jacobians vs central differences
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", MODELS)
def test_vector_field_jacobians_match_finite_differences(name: str) -> None:
    model = MODELS[name]()
    rng = np.random.default_rng(0)
    for mode in range(model.n_modes):
        for x, u in _samples(model, rng):
            fx, fu = model.jacobians(mode, x, u)
            assert fx.shape == (model.state_dim,) * 2 and fu.shape == (model.state_dim, model.control_dim)
            scale = max(1.0, np.abs(fx).max())
            np.testing.assert_allclose(fx, fd_jacobian(lambda z: model.f(mode, z, u), x), atol=1e-7 * scale)
            np.testing.assert_allclose(fu, fd_jacobian(lambda v: model.f(mode, x, v), u), atol=1e-7 * scale)
            np.testing.assert_array_equal(model.f_x(mode, x, u), fx)


@pytest.mark.parametrize("name", MODELS)
def test_jump_guard_and_gripper_jacobians_match_finite_differences(name: str) -> None:
    model = MODELS[name]()
    rng = np.random.default_rng(1)
    for x, _ in _samples(model, rng):
        for k, tr in enumerate(model.transitions):
            np.testing.assert_allclose(model.jump_jacobian(k, x), fd_jacobian(lambda z: model.jump(k, z), x), atol=1e-9)
            gx = model.guard_gradient(k, x)
            fd = fd_jacobian(lambda z: np.atleast_1d(model.guard(k, z)), x)[0]
            np.testing.assert_allclose(gx, fd, atol=1e-8)
            np.testing.assert_allclose(HybridModel.guard_gradient(model, k, x), gx, atol=1e-8)
            assert tr.direction == -1
        for mode in range(model.n_modes):
            J = model.gripper_jacobian(mode, x)
            assert J.shape == (4, model.state_dim)
            np.testing.assert_allclose(J, fd_jacobian(lambda z: model.gripper(mode, z), x), atol=1e-8)


def test_guard_gradient_is_zero_at_the_bar() -> None:
    model = TorqueBrachiator()
    x = np.concatenate([-Q_START, [0.3, 0.1]])  # gripper exactly on the bar (1.2, 0)
    assert model.guard(0, x) == pytest.approx(-model.params.capture_radius, abs=1e-15)
    np.testing.assert_array_equal(model.guard_gradient(0, x), np.zeros(4))


def test_maccepa_spring_jacobians_match_finite_differences() -> None:
    model = MACCEPABrachiator()
    rng = np.random.default_rng(2)
    for mode in range(2):
        for x, _ in _samples(model, rng):
            np.testing.assert_allclose(
                model.spring_force_gradient(mode, x),
                fd_jacobian(lambda z: np.atleast_1d(model.spring_force(mode, z)), x)[0], atol=1e-6,
            )  # fmt: skip
            # K = -dtau/dq2 (eq. 9); dtau/dqm1 = K
            dtau = fd_jacobian(lambda z: np.atleast_1d(model.joint_torque(mode, z)), x)[0]
            K = model.stiffness(mode, x)
            assert K == pytest.approx(-dtau[1], abs=1e-8) and K == pytest.approx(dtau[4], abs=1e-8)
            # tau = -dU/dq2 with U = F^2 / (2 kappa) (models.md §5 item 7)
            dU = fd_jacobian(lambda z: np.atleast_1d(model.spring_potential(mode, z)), x)[0]
            assert model.joint_torque(mode, x) == pytest.approx(-dU[1], abs=1e-8)


def test_arm_jacobians_match_finite_differences() -> None:
    arm = TwoLinkArm(maccepa_arm_set_a())
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, qd, tau = rng.normal(size=2) * 2, rng.normal(size=2) * 2, rng.normal(size=2)
        qdd, dq, dqd, minv = arm.forward_dynamics_jacobians(q, qd, tau)
        np.testing.assert_array_equal(qdd, arm.forward_dynamics(q, qd, tau))
        np.testing.assert_allclose(dq, fd_jacobian(lambda z: arm.forward_dynamics(z, qd, tau), q), atol=1e-6)
        np.testing.assert_allclose(dqd, fd_jacobian(lambda z: arm.forward_dynamics(q, z, tau), qd), atol=1e-6)
        np.testing.assert_allclose(minv, np.linalg.inv(arm.mass_matrix(q)), rtol=1e-12)
        np.testing.assert_allclose(minv, arm.inverse_mass_matrix(q), rtol=1e-15)
        np.testing.assert_allclose(arm.gripper_jacobian(q), fd_jacobian(arm.gripper_position, q), atol=1e-9)
        y = arm.gripper_state(q, qd)
        np.testing.assert_allclose(y[2:], arm.gripper_jacobian(q) @ qd, rtol=1e-13, atol=1e-15)
        np.testing.assert_array_equal(arm.gripper_velocity(q, qd), y[2:])
        z = np.concatenate([q, qd])
        np.testing.assert_allclose(
            arm.gripper_state_jacobian(q, qd), fd_jacobian(lambda v: arm.gripper_state(v[:2], v[2:]), z), atol=1e-8
        )
        # the equation of motion itself: M q'' + C q' + g + D q' = tau
        lhs = arm.mass_matrix(q) @ qdd + arm.coriolis(q, qd) + arm.gravity_vector(q) + arm.damping_matrix() @ qd
        np.testing.assert_allclose(lhs, tau, atol=1e-12)
        np.testing.assert_allclose(arm.coriolis_matrix(q, qd) @ qd, arm.coriolis(q, qd), atol=1e-14)


# ------------------------------------------------------------------------------------------------
# batching
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", MODELS)
def test_batched_evaluation_equals_pointwise(name: str) -> None:
    model = MODELS[name]()
    rng = np.random.default_rng(4)
    xs, us = zip(*_samples(model, rng, 6), strict=True)
    X, U = np.stack(xs).reshape(2, 3, -1), np.stack(us).reshape(2, 3, -1)
    W = rng.normal(size=(2, 3, 2))
    for mode in range(model.n_modes):
        out = {
            "f": model.f(mode, X, U),
            "fx": model.jacobians(mode, X, U)[0],
            "fu": model.jacobians(mode, X, U)[1],
            "gripper": model.gripper(mode, X),
            "gripper_jacobian": model.gripper_jacobian(mode, X),
            "energy": model.energy(mode, X),
            "dist": model.disturbance_field(mode, X, W),
        }
        if isinstance(model, MACCEPABrachiator):
            for fn in ("spring_force", "spring_force_gradient", "joint_torque", "stiffness"):
                out[fn] = getattr(model, fn)(mode, X)
        for i in range(2):
            for j in range(3):
                x, u, w = X[i, j], U[i, j], W[i, j]
                np.testing.assert_array_equal(out["f"][i, j], model.f(mode, x, u))
                np.testing.assert_array_equal(out["fx"][i, j], model.jacobians(mode, x, u)[0])
                np.testing.assert_array_equal(out["fu"][i, j], model.jacobians(mode, x, u)[1])
                np.testing.assert_array_equal(out["gripper"][i, j], model.gripper(mode, x))
                np.testing.assert_array_equal(out["gripper_jacobian"][i, j], model.gripper_jacobian(mode, x))
                np.testing.assert_array_equal(out["energy"][i, j], model.energy(mode, x))
                np.testing.assert_array_equal(out["dist"][i, j], model.disturbance_field(mode, x, w))
                for fn in ("spring_force", "spring_force_gradient", "joint_torque", "stiffness"):
                    if fn in out:
                        np.testing.assert_array_equal(out[fn][i, j], getattr(model, fn)(mode, x))
        # one input for the whole batch broadcasts like f
        np.testing.assert_array_equal(model.f(mode, X, U[0, 0]), model.f(mode, X, np.broadcast_to(U[0, 0], U.shape)))
    for k in range(len(model.transitions)):
        G_, GX, J, JJ = model.guard(k, X), model.guard_gradient(k, X), model.jump(k, X), model.jump_jacobian(k, X)
        for i in range(2):
            for j in range(3):
                np.testing.assert_array_equal(G_[i, j], model.guard(k, X[i, j]))
                np.testing.assert_array_equal(GX[i, j], model.guard_gradient(k, X[i, j]))
                np.testing.assert_array_equal(J[i, j], model.jump(k, X[i, j]))
                np.testing.assert_array_equal(JJ[i, j], model.jump_jacobian(k, X[i, j]))


@pytest.mark.parametrize("name", MODELS)
def test_disturbance_field_is_a_generalised_force_on_q(name: str) -> None:
    model = MODELS[name]()
    rng = np.random.default_rng(5)
    for mode in range(model.n_modes):
        for x, _ in _samples(model, rng, 3):
            w = rng.normal(size=2)
            expected = np.zeros(model.state_dim)
            expected[2:4] = np.linalg.solve(model.mass_matrix(mode, x), w)
            np.testing.assert_allclose(model.disturbance_field(mode, x, w), expected, rtol=1e-12, atol=1e-14)
            # a generalised force on q2 is the same as that much extra elbow torque (torque robot)
            if isinstance(model, TorqueBrachiator):
                np.testing.assert_allclose(
                    model.f(mode, x, [0.3]) + model.disturbance_field(mode, x, [0.0, 0.2]),
                    model.f(mode, x, [0.5]), atol=1e-12,
                )  # fmt: skip


# ------------------------------------------------------------------------------------------------
# models.md §5, two-link (paper 1's arm), items 1-4
# ------------------------------------------------------------------------------------------------
def test_mass_matrix_is_spd_and_mdot_minus_2c_is_skew() -> None:
    """models.md §5 item 1."""
    rng = np.random.default_rng(6)
    for params in (paper1_arm(), maccepa_arm_set_a(), maccepa_arm_set_a_flipped()):
        arm = TwoLinkArm(params)
        for _ in range(10):
            q, qd = rng.uniform(-np.pi, np.pi, 2), rng.normal(size=2) * 3
            M = arm.mass_matrix(q)
            np.testing.assert_array_equal(M, M.T)
            assert np.all(np.linalg.eigvalsh(M) > 0)
            eps = 1e-6
            Mdot = (arm.mass_matrix(q + eps * qd) - arm.mass_matrix(q - eps * qd)) / (2 * eps)
            S = Mdot - 2.0 * arm.coriolis_matrix(q, qd)
            np.testing.assert_allclose(S, -S.T, atol=1e-8)


def _linear_frequencies(model: HybridModel, mode: int, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Linearised frequencies (rad/s) of the [q, q'] block of f_x (servos locked)."""
    A = model.jacobians(mode, x, u)[0][:4, :4]
    ev = np.linalg.eigvals(A)
    np.testing.assert_allclose(ev.real, 0.0, atol=1e-9)  # undamped
    return np.sort(np.abs(ev.imag))[::2]


def test_small_oscillation_frequencies_about_hanging() -> None:
    """models.md §5 item 2: 2.557 and 4.429 rad/s; sqrt(5 g / 7) with the elbow rigid."""
    model = TorqueBrachiator(TorqueBrachiatorParams(arm=paper1_arm(damping=0.0)))
    w = _linear_frequencies(model, 0, np.zeros(4), np.zeros(1))
    np.testing.assert_allclose(w, [2.557, 4.429], atol=5e-4)
    # elbow rigid: one pendulum, sqrt(g1'(0) / M11(0)) = sqrt(5 g / 7)
    arm = model.arm(0)
    dg = fd_jacobian(arm.gravity_vector, np.zeros(2))
    rigid = math.sqrt(dg[0, 0] / arm.mass_matrix(np.zeros(2))[0, 0])
    assert rigid == pytest.approx(math.sqrt(5 * G / 7), rel=1e-9) and rigid == pytest.approx(2.647, abs=5e-4)


def _energy_drift(model: HybridModel, mode: int, x0, u, t_end: float) -> float:
    """Largest |E(t) - E(0)| (J) along a DOP853 solution (tol 1e-12), sampled every 10 ms."""
    sol = solve_ivp(lambda t, y: model.f(mode, y, u), (0.0, t_end), np.asarray(x0, float), method="DOP853",
                    rtol=1e-12, atol=1e-12, t_eval=np.linspace(0.0, t_end, int(round(t_end / 0.01)) + 1))  # fmt: skip
    return float(np.abs(model.energy(mode, sol.y.T) - model.energy(mode, np.asarray(x0, float))).max())


def test_energy_is_conserved_without_damping_and_input() -> None:
    """models.md §5 item 3 (and with damping it only decreases)."""
    model = TorqueBrachiator(TorqueBrachiatorParams(arm=paper1_arm(damping=0.0)))
    x0 = np.concatenate([Q_START, [0.5, -1.0]])
    # over 3 s (models.md: a drift of about 1e-11 J with tight RK45; here about 2e-10 of |E| ~ 40 J)
    assert _energy_drift(model, 0, x0, np.zeros(1), 3.0) < 1e-9
    # with the paper's damping it only decreases
    damped = TorqueBrachiator()
    x, e = x0.copy(), [float(damped.energy(0, x0))]
    for _ in range(1000):
        x = rk4(damped, 0, x, np.zeros(1), 1e-3)
        e.append(float(damped.energy(0, x)))
    assert np.all(np.diff(e) <= 1e-12) and e[-1] < e[0]


def test_tip_at_the_start_and_mirrored_grasp_posture() -> None:
    """models.md §5 item 4: the tip at q = (-+0.6435, -+1.8546) is (-+1.2, 0); the grasp there re-bases (§2.3)."""
    model = TorqueBrachiator()
    arm = model.arm(0)
    np.testing.assert_allclose(arm.gripper_position(Q_START), [-1.2, 0.0], atol=1e-15)
    np.testing.assert_allclose(arm.gripper_position(-Q_START), [1.2, 0.0], atol=1e-15)
    q_star = arm.inverse_kinematics([1.2, 0.0])
    np.testing.assert_allclose(q_star, [0.6435, 1.8546], atol=1e-4)
    np.testing.assert_allclose(q_star, -Q_START, atol=1e-14)
    # the grasp at the mirrored posture re-bases onto the natural start (models.md §2.3), at rest,
    # with the old bar 1.2 m behind: the guard of the next bar is far away again
    x_minus = np.concatenate([q_star, [0.4, -0.2]])
    x_plus = model.jump(0, x_minus)
    np.testing.assert_allclose(x_plus, np.concatenate([Q_START, [0.0, 0.0]]), atol=1e-14)
    assert model.guard(0, x_minus) < 0 < model.guard(0, x_plus)
    np.testing.assert_allclose(model.gripper(0, x_plus), [-1.2, 0.0, 0.0, 0.0], atol=1e-14)
    assert model.gripper_speed(0, x_minus) == pytest.approx(np.linalg.norm(arm.gripper_jacobian(q_star) @ [0.4, -0.2]))


# ------------------------------------------------------------------------------------------------
# models.md §5, MACCEPA robot, items 5-10, and §3.2's magnitudes
# ------------------------------------------------------------------------------------------------
def _x8(q2=0.0, qm1=0.0, qm2=0.0, q1=0.0) -> np.ndarray:
    x = np.zeros(8)
    x[0], x[1], x[4], x[5] = q1, q2, qm1, qm2
    return x


def test_magnitudes_for_orientation() -> None:
    m = MACCEPABrachiator()
    x = _x8(q2=0.0, qm1=math.pi / 2, qm2=math.pi / 2)  # a = pi/2
    assert m.spring_force(0, x) == pytest.approx(37.98, abs=5e-3)
    assert m.joint_torque(0, x) == pytest.approx(1.108, abs=5e-4)
    a = np.linspace(-np.pi, np.pi, 2001)
    F = m.spring_force(0, np.stack([_x8(q2=-ai, qm2=math.pi / 2) for ai in a]))
    assert F.max() == pytest.approx(58.37, abs=5e-3) and abs(a[np.argmax(F)]) == pytest.approx(math.pi)
    assert m.spring_length(0, _x8()) == pytest.approx(0.095)  # rest length C - B


def test_maccepa_torque_is_zero_at_equilibrium_and_odd() -> None:
    """models.md §5 item 5."""
    m = MACCEPABrachiator()
    rng = np.random.default_rng(7)
    for _ in range(10):
        q2, qm2, a = rng.uniform(-2, 2), rng.uniform(0, math.pi / 2), rng.uniform(-3, 3)
        assert m.joint_torque(0, _x8(q2, q2, qm2)) == 0.0
        t_plus = m.joint_torque(0, _x8(q2, q2 + a, qm2))
        t_minus = m.joint_torque(1, _x8(q2, q2 - a, qm2))
        assert t_plus == pytest.approx(-t_minus, rel=1e-12, abs=1e-15)
        assert np.sign(t_plus) == np.sign(np.sin(a))  # pulls q2 towards qm1


def test_maccepa_stiffness_at_equilibrium_and_off_it() -> None:
    """models.md §5 item 6: 0.30434 q_m2 at equilibrium; 0.74302 = -d tau / d q2 off it."""
    m = MACCEPABrachiator()
    for qm2 in (0.0, 0.5, 1.0, math.pi / 2):
        assert m.stiffness(0, _x8(0.2, 0.2, qm2)) == pytest.approx(0.30434 * qm2, abs=1e-5)
    assert m.stiffness(0, _x8(0.0, 0.0, math.pi / 2)) == pytest.approx(0.478, abs=5e-4)
    x = _x8(q2=0.3, qm1=-0.4, qm2=1.0)
    assert m.stiffness(0, x) == pytest.approx(0.74302, abs=1e-5)
    fd = fd_jacobian(lambda z: np.atleast_1d(m.joint_torque(0, z)), x)[0, 1]
    assert m.stiffness(0, x) == pytest.approx(-fd, abs=1e-8)


@pytest.mark.parametrize("mode", [0, 1])
def test_energy_with_spring_is_conserved_with_servos_held(mode: int) -> None:
    """models.md §5 item 7: E = arm energy + F^2 / (2 kappa)."""
    p = MACCEPABrachiatorParams(arm_sets=tuple(_no_damping(a) for a in MACCEPABrachiatorParams().arm_sets))
    m = MACCEPABrachiator(p)
    x0 = _x8(q1=0.4, q2=-0.9, qm1=0.3, qm2=1.0)
    x0[2:4] = [1.0, -2.0]
    u = x0[4:6].copy()  # servos at rest at their commands stay put
    np.testing.assert_array_equal(m.f(mode, x0, u)[4:], 0.0)
    assert _energy_drift(m, mode, x0, u, 1.5) < 1e-10
    assert m.energy(mode, x0) == pytest.approx(
        m.arm(mode).energy(x0[:2], x0[2:4]) + m.spring_force(mode, x0) ** 2 / (2 * 771.0), rel=1e-15
    )


def test_maccepa_linearised_frequencies_with_servos_locked() -> None:
    """models.md §5 item 8."""
    p = MACCEPABrachiatorParams(arm_sets=tuple(_no_damping(a) for a in MACCEPABrachiatorParams().arm_sets))
    m = MACCEPABrachiator(p)
    w0 = _linear_frequencies(m, 0, _x8(), np.zeros(2))
    np.testing.assert_allclose(w0, [5.650, 10.944], atol=5e-4)
    w1 = _linear_frequencies(m, 0, _x8(qm2=math.pi / 2), np.array([0.0, math.pi / 2]))
    np.testing.assert_allclose(w1, [5.786, 20.225], atol=5e-4)


@pytest.mark.parametrize("alpha", [20.0, 50.0])
def test_servo_step_response_has_no_overshoot_and_keeps_the_spring_taut(alpha: float) -> None:
    """models.md §5 item 9."""
    m = MACCEPABrachiator(MACCEPABrachiatorParams(alpha=(alpha, alpha)))
    u = np.array([0.7, 1.2])
    x, h, qm = np.zeros(8), 2.5e-4, []
    for _ in range(1000):
        x = rk4(m, 0, x, u, h)
        qm.append(x[4:6])
    t = h * np.arange(1, 1001)[:, None]
    expected = u * (1.0 - (1.0 + alpha * t) * np.exp(-alpha * t))
    np.testing.assert_allclose(np.array(qm), expected, rtol=0, atol=1e-8)
    assert np.all(np.array(qm) <= u + 1e-12)  # no overshoot
    # q_m2 >= 0 and F >= 0 for u2 >= 0 and q_m2(0) >= 0, whatever the commands do
    rng = np.random.default_rng(8)
    x = _x8(qm2=0.0)
    for _ in range(60):
        ui = m.clip_control(rng.uniform([-3, -1], [3, 3]))
        assert -math.pi / 2 <= ui[0] <= math.pi / 2 and 0 <= ui[1] <= math.pi / 2
        for _ in range(5):
            x = rk4(m, 0, x, ui, 2e-3)
            assert x[5] >= 0.0 and m.spring_force(0, x) >= 0.0


def test_maccepa_start_state_and_switch_map() -> None:
    """models.md §5 item 10, and §3.4's equal-length grasp postures."""
    m = MACCEPABrachiator()
    x = _x8(q1=-0.6435, q2=-1.8546)
    np.testing.assert_allclose(m.gripper(0, x)[:2], [-0.300, 0.0], atol=1e-4)
    # equal-length grasp postures of models.md §3.4
    expected = [(1.1198, 0.9021), (0.9273, 1.2870), (0.9973, 1.1470), (1.0759, 0.9899)]
    Gamma, gamma = m.jump_matrix
    for j, (d, q_star) in enumerate(zip(m.params.bars, expected, strict=True)):
        mode = m.transitions[j].source
        q = m.arm(mode).inverse_kinematics([d, 0.0])
        np.testing.assert_allclose(q, q_star, atol=1e-4)
        x_minus = np.concatenate([q, [0.7, -0.3], [0.5, 1.1, -2.0, 0.4]])
        assert m.guard(j, x_minus) == pytest.approx(-m.params.capture_radius, abs=1e-14)
        x_plus = m.jump(j, x_minus)
        np.testing.assert_allclose(x_plus, Gamma @ x_minus + gamma, atol=1e-15)  # eqs. (37)-(38)
        np.testing.assert_allclose(x_plus[2:4], 0.0)
        np.testing.assert_allclose(x_plus[4:], [-0.5, 1.1, 2.0, 0.4])
        # after the switch (the other link set) the old bar is at (-d_j, 0)
        target = m.transitions[j].target
        np.testing.assert_allclose(m.gripper(target, x_plus), [-d, 0.0, 0.0, 0.0], atol=1e-14)
        # the same torque in the new coordinates is the reaction torque (tau odd in qm1 - q2)
        assert m.joint_torque(target, x_plus) == pytest.approx(-m.joint_torque(mode, x_minus), rel=1e-13)


# ------------------------------------------------------------------------------------------------
# gymnasium's Acrobot-v1 (book dynamics)
# ------------------------------------------------------------------------------------------------
def test_two_link_vector_field_equals_gymnasium_acrobot() -> None:
    from gymnasium.envs.classic_control.acrobot import AcrobotEnv

    env = AcrobotEnv()
    assert env.book_or_nips == "book"
    # Acrobot-v1: theta1 from the downward vertical (its gravity terms are cos(theta - pi/2) = sin theta),
    # theta2 relative, torque on joint 2: the same convention as models.md §2.1, so states map 1:1
    arm = TwoLinkParams(m1=env.LINK_MASS_1, m2=env.LINK_MASS_2, l1=env.LINK_LENGTH_1, l2=env.LINK_LENGTH_2,
                        lc1=env.LINK_COM_POS_1, lc2=env.LINK_COM_POS_2, I1=env.LINK_MOI, I2=env.LINK_MOI,
                        d1=0.0, d2=0.0, gravity=9.8)  # fmt: skip
    assert (arm.m1, arm.l1, arm.lc1, arm.I1) == (1.0, 1.0, 0.5, 1.0)
    model = TorqueBrachiator(TorqueBrachiatorParams(arm=arm))
    rng = np.random.default_rng(9)
    S = np.concatenate([rng.uniform(-np.pi, np.pi, (50, 2)), rng.uniform(-4 * np.pi, 4 * np.pi, (50, 2))], axis=1)
    A = rng.uniform(-1, 1, 50)
    F = model.f(0, S, A[:, None])
    for s, a, f in zip(S, A, F, strict=True):
        ref = np.array(env._dsdt(np.append(s, a))[:4])
        np.testing.assert_allclose(f, ref, rtol=0, atol=1e-12)


# ------------------------------------------------------------------------------------------------
# event-based grasps vs solve_ivp
# ------------------------------------------------------------------------------------------------
def _reference_events(model: HybridModel, x0, u, t_end: float, mode: int = 0, dt: float = 0.01):
    """Event times and pre/post-jump states by solve_ivp (DOP853, tol 1e-12), guards as terminal events. The
    command is ``u`` at every control step of ``dt``; after an event, the rest of its step holds
    ``model.control_jump(k, u)`` (the same command in the new mode's coordinates, as the simulator does)."""
    x, t, out = np.asarray(x0, float), 0.0, []
    u_step = np.asarray(u, float)
    while True:
        t_step = min(np.ceil(t / dt - 1e-9) * dt, t_end)  # the end of the step the last event fell in
        if t_step > t + 1e-15 and not np.array_equal(u_step, u):
            sol = solve_ivp(lambda tt, y, mode=mode: model.f(mode, y, u_step), (t, t_step), x, method="DOP853",
                            rtol=1e-12, atol=1e-12)  # fmt: skip
            x, t = sol.y[:, -1], t_step
        u_step = np.asarray(u, float)
        leaving = model.transitions_from(mode)
        evs = []
        for k in leaving:
            ev = lambda tt, y, k=k: model.guard(k, y)
            ev.terminal, ev.direction = True, model.transitions[k].direction
            evs.append(ev)
        sol = solve_ivp(lambda tt, y, mode=mode: model.f(mode, y, u), (t, t_end), x, method="DOP853",
                        rtol=1e-12, atol=1e-12, events=evs)  # fmt: skip
        if sol.status != 1:
            return out, sol.y[:, -1], mode
        i = next(i for i, te in enumerate(sol.t_events) if len(te))
        k, te, xe = leaving[i], float(sol.t_events[i][0]), sol.y_events[i][0]
        xp = model.jump(k, xe)
        out.append((te, k, xe, xp))
        x, t, mode = xp, te, model.transitions[k].target
        u_step = np.asarray(model.control_jump(k, u), float)


def _run(sim: HybridSimulator, x0, u, t_end: float):
    x, mode, events = np.asarray(x0, float), 0, []
    for s in range(int(round(t_end / sim.dt))):
        x, mode, ev = sim.step(x, mode, u, s * sim.dt)
        events += ev
    return events, x, mode


@pytest.mark.parametrize(
    "model,x0,u,t_end,n_events,substeps",
    [
        # paper 1's robot, free swing (u = 0) from the natural start; re-grasps the next bar of an
        # evenly spaced ladder twice (the capture disc is wide enough for the damped passive swing)
        (TorqueBrachiator(TorqueBrachiatorParams(capture_radius=0.15)), np.concatenate([Q_START, [0.0, 0.0]]),
         np.zeros(1), 3.0, 2, 10),
        # the MACCEPA robot from the locomotion start of a 0.4 m gap, pretensioned, constant commands:
        # grasp_1 in set_1, then the flipped set (faster dynamics: RK4 at h = 2.5e-4 s)
        (MACCEPABrachiator(MACCEPABrachiatorParams(bars=(0.4, 0.4), capture_radius=0.05)),
         np.array([-0.9273, -1.2870, 0.0, 0.0, -1.2870, 1.5, 0.0, 0.0]), np.array([1.0, 1.5]), 0.7, 1, 40),
    ],
)  # fmt: skip
def test_grasp_events_match_solve_ivp(model, x0, u, t_end, n_events, substeps) -> None:
    sim = HybridSimulator(model, dt=0.01, substeps=substeps, event_tol=1e-12)
    events, x_end, mode_end = _run(sim, x0, u, t_end)
    ref, x_ref, mode_ref = _reference_events(model, x0, u, t_end)
    assert len(events) == len(ref) == n_events
    for ev, (te, k, xm, xp) in zip(events, ref, strict=True):
        assert ev.transition == k and ev.name == model.transitions[k].name
        assert abs(ev.time - te) < 1e-9
        np.testing.assert_allclose(ev.state_before, xm, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ev.state_after, xp, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(ev.state_after, model.jump(k, ev.state_before))
        assert abs(model.guard(k, ev.state_before)) < 1e-10
    assert mode_end == mode_ref
    np.testing.assert_allclose(x_end, x_ref, rtol=0, atol=1e-8)


# ------------------------------------------------------------------------------------------------
# the Jacobian kernels compiled (issue 20 item 2): what the env's kernels and the planner's compiled rollout run
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", MODELS)
def test_compiled_jacobian_kernel_matches_numpy_and_finite_differences(name: str) -> None:
    from vsa_envs.models.hybrid import runs_kernels
    from vsa_envs.sim import compiled
    from vsa_envs.sim.integrators import rk4_with_jacobians

    model = MODELS[name]()
    assert model.kernels.jacobians is not None and runs_kernels(model, jacobians=True)
    if not compiled.compiled_available():
        pytest.skip("numba not importable")
    import numba

    jac = numba.njit(model.kernels.jacobians)
    n, m = model.state_dim, model.control_dim
    rng = np.random.default_rng(3)
    for mode in range(model.n_modes):
        for x, u in _samples(model, rng, 4):
            fx, fu = np.empty((n, n)), np.empty((n, m))
            jac(mode, x, u, model.constants, fx, fu)
            nfx, nfu = model.jacobians(mode, x, u)
            scale = max(1.0, np.abs(nfx).max())
            np.testing.assert_allclose(fx, nfx, rtol=1e-13, atol=1e-13 * scale)
            np.testing.assert_allclose(fu, nfu, rtol=1e-13, atol=1e-13 * scale)
            np.testing.assert_allclose(fx, fd_jacobian(lambda z: model.f(mode, z, u), x), atol=1e-7 * scale)
            np.testing.assert_allclose(fu, fd_jacobian(lambda v: model.f(mode, x, v), u), atol=1e-7 * scale)
        # the compiled linearisation of the RK4 map (rows >= 8 run compiled) against central differences of rk4
        X = np.array([x for x, _ in _samples(model, rng, 8)])
        U = rng.normal(size=(8, m))
        h = 0.01
        xn, A, B = rk4_with_jacobians(model, mode, X, U, h)
        for r in range(8):
            np.testing.assert_allclose(xn[r], rk4(model, mode, X[r], U[r], h), rtol=1e-14, atol=1e-14)
            np.testing.assert_allclose(A[r], fd_jacobian(lambda z: rk4(model, mode, z, U[r], h), X[r]), atol=1e-7)
            np.testing.assert_allclose(B[r], fd_jacobian(lambda v: rk4(model, mode, X[r], v, h), U[r]), atol=1e-7)
