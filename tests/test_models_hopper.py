"""Paper 2's VSA hopper (models.md §4).

References: central finite differences (every analytic Jacobian), the mass matrix of models.md §4.2
solved by numpy (the flight field), pointwise evaluation (batching), models.md §5 items 11-16 and
§4.8's numbers, scipy's ``solve_ivp`` (DOP853) with the guards as events (energy, the simulator's events).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _fd import fd_jacobian
from scipy.integrate import solve_ivp

from vsa_envs.models import GRAVITY, HopperParams, VSAHopper, passive_gait, run_strides
from vsa_envs.models.hopper import FLIGHT, LIFTOFF, STANCE, TOUCHDOWN
from vsa_envs.sim import HybridSimulator

MODELS = {"d0": lambda: VSAHopper(), "d012": lambda: VSAHopper(HopperParams(d=0.12))}


def _state(rng: np.random.Generator, mode: int, r0: float = 0.75) -> np.ndarray:
    x = rng.normal(size=10)
    x[1] = 0.8 + 0.1 * rng.normal()
    x[2:4] = rng.uniform(-0.6, 0.6, 2)
    x[4] = r0 - 0.05 * rng.uniform() if mode == STANCE else r0
    x[9] = rng.normal() if mode == STANCE else 0.0
    return x


def _control(rng: np.random.Generator) -> np.ndarray:
    return rng.uniform([-10, -200, 0, 1e4], [10, 200, 50, 4e4])


@pytest.fixture(scope="module")
def gait():
    return passive_gait()  # variant B, polished, with multipliers


@pytest.fixture(scope="module")
def recipe_gait():
    return passive_gait(polish=False, multipliers=False)


# ------------------------------------------------------------------------------------------------
# parameters
# ------------------------------------------------------------------------------------------------
def test_default_parameters_and_modes() -> None:
    """models.md §4.7."""
    p = HopperParams()
    assert (p.M, p.J, p.m, p.I, p.d, p.r0, p.g) == (12.0, 0.5, 1.5, 0.1, 0.0, 0.75, GRAVITY)
    assert p.k_hip == pytest.approx(13.682, abs=1e-3) and p.k_leg == pytest.approx(22061.2, abs=0.1)
    assert p.u_low == (-10.0, -200.0, 0.0, 1e4) and p.u_high == (10.0, 200.0, 50.0, 4e4)
    model = VSAHopper()
    assert model.mode_names == ("flight", "stance") and model.state_dim == 10 and model.control_dim == 4
    assert [(t.name, t.source, t.target, t.direction) for t in model.transitions] == [
        ("touchdown", FLIGHT, STANCE, -1),
        ("liftoff", STANCE, FLIGHT, 1),
    ]
    assert model.disturbance_names == ("F_push",)


@pytest.mark.parametrize(
    "kw", [dict(M=0.0), dict(J=-1.0), dict(m=-0.1), dict(d=0.75), dict(I=0.0, d=0.0), dict(r0=math.nan),
           dict(k_leg=-1.0), dict(u_low=(0, 0, 0)), dict(u_low=(10, -200, 0, 1e4))],
)  # fmt: skip
def test_params_validation(kw) -> None:
    with pytest.raises(ValueError):
        HopperParams(**kw)


def test_vsa_formulas_and_command_helpers() -> None:
    model = VSAHopper()
    x = np.zeros(10)
    x[2], x[3], x[4] = 0.1, 0.3, 0.7
    u = np.array([1.0, 2.0, 10.0, 2e4])
    assert model.hip_torque(x, u) == pytest.approx(1.0 - 10.0 * 0.2)  # eq. 41
    assert model.leg_force(x, u) == pytest.approx(2.0 + 2e4 * 0.05)  # eq. 42
    assert model.stiffness_ok(u) and not model.stiffness_ok(np.array([0, 0, -1.0, 1e4]))
    np.testing.assert_array_equal(model.clip_control([20, -300, -1, 5e4]), [10, -200, 0, 4e4])
    # a negative stiffness is evaluated as given, not clipped
    assert model.hip_torque(x, np.array([0, 0, -5.0, 0])) == pytest.approx(1.0)


# ------------------------------------------------------------------------------------------------
# analytic derivatives against central differences
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("mode", [FLIGHT, STANCE])
def test_flow_jacobians_match_finite_differences(name, mode) -> None:
    model = MODELS[name]()
    rng = np.random.default_rng(1 + mode)
    worst = 0.0
    for _ in range(5):
        x, u = _state(rng, mode), _control(rng)
        fx, fu = model.jacobians(mode, x, u)
        fx_fd = fd_jacobian(lambda z: model.f(mode, z, u), x)
        fu_fd = np.stack([fd_jacobian(lambda v: model.f(mode, x, v), u, eps=1e-6 * s)[:, j]
                          for j, s in enumerate([1, 1, 1, 1e4])], axis=-1)  # fmt: skip
        np.testing.assert_allclose(fx, fx_fd, rtol=1e-6, atol=1e-6 * np.abs(fx).max())
        np.testing.assert_allclose(fu, fu_fd, rtol=1e-6, atol=1e-6 * np.abs(fu).max())
        worst = max(worst, np.abs(fx - fx_fd).max() / np.abs(fx).max(), np.abs(fu - fu_fd).max() / np.abs(fu).max())
    assert worst < 1e-8  # measured 3e-11 (f_x) to 2e-9 (f_u) relative to the largest entry


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("transition", [TOUCHDOWN, LIFTOFF])
def test_jump_and_guard_jacobians_match_finite_differences(name, transition) -> None:
    model = MODELS[name]()
    rng = np.random.default_rng(7 + transition)
    mode = model.transitions[transition].source
    for _ in range(5):
        x = _state(rng, mode)
        G = model.jump_jacobian(transition, x)
        np.testing.assert_allclose(G, fd_jacobian(lambda z: model.jump(transition, z), x), rtol=1e-8, atol=1e-8)
        gx = model.guard_gradient(transition, x)
        np.testing.assert_allclose(gx, fd_jacobian(lambda z: model.guard(transition, z), x), rtol=1e-8, atol=1e-9)


@pytest.mark.parametrize("name", MODELS)
def test_flight_field_is_the_mass_matrix_solve(name) -> None:
    """f and the push field in flight against models.md §4.2's M1 q1'' = tau - h - g + [F, 0, 0, 0]."""
    model = MODELS[name]()
    p = model.params
    rng = np.random.default_rng(3)
    Mt, md = p.M + p.m, p.m * p.d
    for _ in range(4):
        x, u, F = _state(rng, FLIGHT), _control(rng), rng.normal() * 100
        th, thd = x[2], x[7]
        s, c = math.sin(th), math.cos(th)
        M1 = np.array([[Mt, 0, md * c, 0], [0, Mt, md * s, 0], [md * c, md * s, p.I + md * p.d, 0], [0, 0, 0, p.J]])
        tau = u[0] - u[2] * (x[3] - x[2])
        rhs = np.array([md * s * thd**2 + F, -md * c * thd**2 - Mt * p.g, -p.m * p.g * p.d * s - tau, tau])
        acc = model.f(FLIGHT, x, u) + model.disturbance_field(FLIGHT, x, np.array([F]))
        np.testing.assert_allclose(acc[5:9], np.linalg.solve(M1, rhs), rtol=1e-12, atol=1e-10)
        np.testing.assert_array_equal(acc[[0, 1, 2, 3, 4, 9]], [x[5], x[6], x[7], x[8], 0.0, 0.0])


def test_stance_push_field_is_the_generalised_force() -> None:
    """Stance push: generalised force [-r c F, 0, -s F] on [theta, phi, r]; x'', y'' follow the kinematic rows."""
    model = VSAHopper(HopperParams(d=0.12))
    p = model.params
    x, F = _state(np.random.default_rng(4), STANCE), 50.0
    dw = model.disturbance_field(STANCE, x, np.array([F]))
    th, r = x[2], x[4]
    Mth = p.M * r * r + p.m * (r - p.d) ** 2 + p.I
    assert dw[7] == pytest.approx(-r * math.cos(th) * F / Mth)
    assert dw[9] == pytest.approx(-math.sin(th) * F / (p.M + p.m))
    assert dw[8] == 0.0 and not dw[:5].any()
    # the kinematic rows are linear in (theta'', r''): the push adds exactly their contribution
    assert dw[5] == pytest.approx(-math.sin(th) * dw[9] - r * math.cos(th) * dw[7])
    assert dw[6] == pytest.approx(math.cos(th) * dw[9] - r * math.sin(th) * dw[7])


@pytest.mark.parametrize("mode", [FLIGHT, STANCE])
def test_batched_equals_pointwise(mode) -> None:
    model = VSAHopper(HopperParams(d=0.05))
    rng = np.random.default_rng(11)
    X = np.stack([_state(rng, mode) for _ in range(6)]).reshape(2, 3, 10)
    U = np.stack([_control(rng) for _ in range(6)]).reshape(2, 3, 4)
    W = rng.normal(size=(2, 3, 1))
    fx, fu = model.jacobians(mode, X, U)
    assert fx.shape == (2, 3, 10, 10) and fu.shape == (2, 3, 10, 4)
    tr = TOUCHDOWN if mode == FLIGHT else LIFTOFF
    for i in range(2):
        for j in range(3):
            x, u = X[i, j], U[i, j]
            np.testing.assert_array_equal(model.f(mode, X, U)[i, j], model.f(mode, x, u))
            np.testing.assert_allclose(fx[i, j], model.jacobians(mode, x, u)[0], rtol=1e-14, atol=1e-12)
            np.testing.assert_allclose(fu[i, j], model.jacobians(mode, x, u)[1], rtol=1e-14, atol=1e-14)
            dw = model.disturbance_field(mode, X, W)[i, j]
            np.testing.assert_array_equal(dw, model.disturbance_field(mode, x, W[i, j]))
            np.testing.assert_array_equal(model.jump(tr, X)[i, j], model.jump(tr, x))
            np.testing.assert_array_equal(model.jump_jacobian(tr, X)[i, j], model.jump_jacobian(tr, x))
            assert model.energy(mode, X, U)[i, j] == model.energy(mode, x, u)
    # one u for a batch of states
    np.testing.assert_array_equal(model.f(mode, X, U[0, 0])[1, 2], model.f(mode, X[1, 2], U[0, 0]))


# ------------------------------------------------------------------------------------------------
# models.md §5 items 11-13, 16
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", MODELS)
def test_flight_com_is_ballistic_and_angular_momentum_constant(name) -> None:
    """models.md §5 item 11."""
    model = MODELS[name]()
    p = model.params
    k = p.m * p.d / (p.M + p.m)
    rng = np.random.default_rng(5)
    for _ in range(5):
        x, u = _state(rng, FLIGHT), _control(rng)
        a = model.f(FLIGHT, x, u)
        s, c, thd = math.sin(x[2]), math.cos(x[2]), x[7]
        com_acc = a[5:7] + k * np.array([c * a[7] - s * thd**2, s * a[7] + c * thd**2])
        np.testing.assert_allclose(com_acc, [0.0, -GRAVITY], atol=1e-12)
        # d/dt L_G = I_eff theta'' + J phi'' = 0 (L_G is linear in the velocities)
        assert abs(model.angular_momentum_com(np.r_[np.zeros(5), a[5:]])) < 1e-12 * (1.0 + abs(u[2]))


def _integrate(model, mode, x0, u, T):
    return solve_ivp(lambda t, x: model.f(mode, x, u), (0.0, T), x0, method="DOP853", rtol=1e-12, atol=1e-12,
                     dense_output=False, t_eval=np.linspace(0.0, T, 50))  # fmt: skip


@pytest.mark.parametrize("name", MODELS)
def test_energy_conserved_and_foot_fixed(name) -> None:
    """models.md §5 item 12."""
    model = MODELS[name]()
    u = np.array([0.0, 0.0, 20.0, 3e4])
    x = np.zeros(10)
    x[1], x[2], x[3], x[5], x[6], x[7], x[8] = 1.0, 0.2, -0.3, 1.5, 2.0, -2.0, 1.0
    x[4] = model.params.r0
    sol = _integrate(model, FLIGHT, x, u, 0.5)
    E = model.energy(FLIGHT, sol.y.T, u)
    assert np.ptp(E) < 1e-10 * abs(E[0])  # measured ~2e-12 J of 200 J
    assert np.ptp(model.angular_momentum_com(sol.y.T)) < 1e-12
    # stance from a compressing touchdown-like state: foot at (0.3, 0)
    th, r = 0.1, 0.72
    xs = np.array([0.3 - r * math.sin(th), r * math.cos(th), th, 0.05, r, 0, 0, -2.3, 0.4, -1.0])
    xs[5] = -xs[9] * math.sin(th) - r * math.cos(th) * xs[7]  # the kinematic hip velocity
    xs[6] = xs[9] * math.cos(th) - r * math.sin(th) * xs[7]
    sol = _integrate(model, STANCE, xs, u, 0.06)
    E = model.energy(STANCE, sol.y.T, u)
    assert np.ptp(E) < 1e-10 * abs(E[0])
    np.testing.assert_allclose(model.foot_position(sol.y.T), np.tile([0.3, 0.0], (50, 1)), atol=1e-10)
    # energy with u = None uses the nominal stiffness
    assert model.energy(STANCE, xs) == model.energy(STANCE, xs, model.params.u_nominal)


@pytest.mark.parametrize("name", MODELS)
def test_impact_invariants(name) -> None:
    """models.md §5 item 13 (the map of §4.4)."""
    model = MODELS[name]()
    p = model.params
    rng = np.random.default_rng(13)
    for _ in range(5):
        x = _state(rng, FLIGHT)
        x[1] = p.r0 * math.cos(x[2])  # foot on the ground
        xp = model.jump(TOUCHDOWN, x)
        foot = model.foot_position(x)
        e = np.array([-math.sin(x[2]), math.cos(x[2])])  # foot -> hip
        assert abs(model.mu(xp)) < 1e-13
        assert model.angular_momentum_about(xp, foot) == pytest.approx(model.angular_momentum_about(x, foot), abs=1e-12)
        assert model.com_velocity(xp) @ e == pytest.approx(model.com_velocity(x) @ e, abs=1e-13)  # linear momentum
        assert xp[8] == x[8] and xp[9] == pytest.approx(x[5:7] @ e, abs=1e-14)
        np.testing.assert_array_equal(xp[:5], x[:5])
        loss = model.energy(FLIGHT, x) - model.energy(STANCE, xp)
        assert loss == pytest.approx(model.impact_energy_loss(x), rel=1e-10, abs=1e-11)
        assert model.energy(FLIGHT, xp) == pytest.approx(model.energy(STANCE, xp), rel=1e-13)
        assert np.all(np.isfinite(xp))
    # mu- = 0: the velocities do not change
    x = _state(rng, FLIGHT)
    x[1] = p.r0 * math.cos(x[2])
    x[7] = -(x[5] * math.cos(x[2]) + x[6] * math.sin(x[2])) / p.r0
    np.testing.assert_allclose(model.jump(TOUCHDOWN, x)[5:9], x[5:9], atol=1e-15)


def test_impact_sigma_and_the_energy_loss_with_a_hip_offset() -> None:
    """models.md §5 item 13: sigma = 5.6991; with d = 0.12 and mu- = 2.492, Delta E = 0.6711 J."""
    assert VSAHopper().impact_sigma() == pytest.approx(5.6991, abs=1e-4)
    assert VSAHopper().impact_sigma() == pytest.approx(1 / 13.5 + 0.75**2 / 0.1, rel=1e-15)
    model = VSAHopper(HopperParams(d=0.12))
    x = np.zeros(10)
    x[2], x[4], x[5], x[6] = 0.1, 0.75, 2.0, -1.5
    x[1] = 0.75 * math.cos(0.1)
    x[7] = (2.492 - 2.0 * math.cos(0.1) + 1.5 * math.sin(0.1)) / 0.75  # mu- = 2.492
    assert model.mu(x) == pytest.approx(2.492)
    assert model.impact_energy_loss(x) == pytest.approx(0.6711, abs=5e-5)
    assert model.energy(FLIGHT, x) - model.energy(STANCE, model.jump(TOUCHDOWN, x)) == pytest.approx(0.6711, abs=5e-5)


@pytest.mark.parametrize("name", MODELS)
def test_liftoff_keeps_energy_and_the_hip_velocity(name) -> None:
    """models.md §5 item 13 (the stance energy at lift-off is the flight energy after it), §4.5."""
    model = MODELS[name]()
    rng = np.random.default_rng(17)
    for _ in range(4):
        x = _state(rng, STANCE)
        x[4] = model.params.r0
        x[1] = x[4] * math.cos(x[2])  # the foot on the ground
        x[9] = abs(x[9])
        x[5] = -x[9] * math.sin(x[2]) - x[4] * math.cos(x[2]) * x[7]
        x[6] = x[9] * math.cos(x[2]) - x[4] * math.sin(x[2]) * x[7]
        xp = model.jump(LIFTOFF, x)
        np.testing.assert_allclose(xp[5:7], x[5:7], atol=1e-14)
        assert xp[9] == 0.0 and xp[4] == model.params.r0
        assert model.energy(FLIGHT, xp) == pytest.approx(model.energy(STANCE, x), rel=1e-13)
        assert abs(model.mu(x)) < 1e-13  # the foot was at rest


def test_ground_reaction_and_push() -> None:
    model = VSAHopper()
    x = np.array([0.0, 0.7, 0.0, 0.0, 0.7, 0, 0, 0, 0, 0])  # upright, compressed by 5 cm, at rest
    u = np.array([0.0, 0.0, 10.0, 2e4])
    np.testing.assert_allclose(model.ground_reaction(x, u), [0.0, 2e4 * 0.05], atol=1e-9)  # the spring force
    # a push is not the ground's: the ground force changes only through the robot's response
    x[2] = 0.1
    F = np.array([80.0])
    grf = model.ground_reaction(x, u, F)
    acc = model.f(STANCE, x, u) + model.disturbance_field(STANCE, x, F)
    np.testing.assert_allclose(grf, 13.5 * (acc[5:7] + [0, GRAVITY]) - [80.0, 0.0], rtol=1e-12)


def test_natural_frequencies_of_leg_bounce_and_hip(gait) -> None:
    """models.md §5 item 16: 40.4 rad/s (leg bounce), 12.81 rad/s (flight hip counter-oscillation)."""
    p = gait.params
    model = VSAHopper(p)
    assert math.sqrt(p.k_leg / p.M_total) == pytest.approx(40.4, abs=0.05)
    # flight: the hip counter-oscillation is the imaginary pair of f_x
    ev = np.linalg.eigvals(model.f_x(FLIGHT, np.r_[0, 1, 0, 0, 0.75, np.zeros(5)], p.u_nominal))
    assert max(ev.imag) == pytest.approx(12.81, abs=0.005)
    assert max(ev.imag) == pytest.approx(math.sqrt(p.k_hip * (p.I + p.J) / (p.I * p.J)), rel=1e-12)
    # stance about the upright static compression: the leg bounce
    r_eq = p.r0 - p.M_total * p.g / p.k_leg
    ev = np.linalg.eigvals(model.f_x(STANCE, np.r_[0, r_eq, 0, 0, r_eq, np.zeros(5)], p.u_nominal))
    assert np.any(np.isclose(np.abs(ev.imag), math.sqrt(p.k_leg / p.M_total), rtol=1e-12))


# ------------------------------------------------------------------------------------------------
# the passive gait (models.md §4.8, §5 items 14-15)
# ------------------------------------------------------------------------------------------------
def test_passive_gait_values(gait, recipe_gait) -> None:
    """models.md §4.8 and §5 item 14."""
    for g in (recipe_gait, gait):
        y0, th0, ph0, xd0, yd0, thd0, phd0 = g.x0[[1, 2, 3, 5, 6, 7, 8]]
        assert (g.x0[0], g.x0[4], g.x0[9], xd0) == (0.0, 0.75, 0.0, 2.0)
        assert (y0, yd0, th0, thd0) == pytest.approx((0.745891, 2.010363, math.radians(-6), -2.371871), abs=1e-6)
        assert (ph0, phd0) == pytest.approx((0.020944, 0.474374), abs=2e-5)
        assert g.k_hip == pytest.approx(13.682, abs=1e-3) and g.k_leg == pytest.approx(22061.2, abs=0.05)
        assert g.t_flight == pytest.approx(0.4100, abs=1e-12)
        assert g.t_stance == pytest.approx(0.0804, abs=5e-5)
        assert g.period == pytest.approx(g.t_flight + g.t_stance)
        assert g.stride == pytest.approx(0.977, abs=5e-4)
        assert g.max_compression == pytest.approx(0.0578, abs=5e-5)
        assert g.peak_leg_force == pytest.approx(1276, abs=1.0)
        assert g.energy == pytest.approx(153.47, abs=5e-3)
    assert recipe_gait.residual < 1e-5  # measured 9.8e-6, in phi and phi' (models.md §4.8b)
    assert gait.polished and gait.residual < 1e-10  # measured 1.7e-12
    # the recipe's zero angular momentum and step 4 hold exactly for the unpolished start
    assert VSAHopper().angular_momentum_com(recipe_gait.x0) == pytest.approx(0.0, abs=1e-15)
    assert VSAHopper().mu(gait.x0) == pytest.approx(0.0, abs=1e-14)


def test_passive_gait_return_map_is_unstable(gait) -> None:
    """models.md §5 item 15: the return map's multipliers (one outside the unit circle)."""
    mods = np.abs(gait.multipliers)
    np.testing.assert_allclose(mods, [1.190, 1.043, 1.043, 1.0, 0.434, 0.0], atol=1e-3)
    assert abs(gait.multipliers[1].imag) > 0.5 and gait.multipliers[1] == np.conj(gait.multipliers[2])
    assert abs(gait.multipliers[3] - 1.0) < 1e-6  # the gait family


def test_perturbed_passive_gait_fails_after_about_30_strides(recipe_gait) -> None:
    """models.md §5 item 15."""
    x = recipe_gait.x0.copy()  # the recipe's start (steps 1-5), as models.md §5 item 15
    x[6] += 1e-3
    n, why = run_strides(recipe_gait.params, x, max_strides=100)
    # measured: 31 strides (degenerate touchdown); models.md §5 item 15 says "about 30". With
    # normal_force=True: 26 (the normal force dips below 0 at an end of stance). The polished start: 31 / 26.
    assert 20 <= n <= 45 and why != "ok"


@pytest.mark.slow
def test_smaller_and_negative_perturbations_fail_later(recipe_gait) -> None:
    """models.md §5 item 15: 1e-4 m/s after about 47 strides."""
    counts = {}
    for dy in (-1e-3, 1e-4):
        x = recipe_gait.x0.copy()
        x[6] += dy
        counts[dy] = run_strides(recipe_gait.params, x, max_strides=200)[0]
    # measured: -1e-3 -> 56 (models.md ~56), 1e-4 -> 47 (models.md ~47); with normal_force=True 32 and 41.
    # The polished start: 57 and 44.
    assert 40 <= counts[-1e-3] <= 75 and 35 <= counts[1e-4] <= 60


@pytest.mark.slow
def test_passive_gait_variant_a_and_d012() -> None:
    a = passive_gait(variant="A", multipliers=False)  # the default springs are variant B's polished ones
    assert a.residual < 1e-10 and a.t_flight == pytest.approx(0.41, abs=1e-9)
    b = passive_gait(HopperParams(d=0.12), multipliers=False)
    assert b.residual < 1e-10 and b.t_flight == pytest.approx(0.41, abs=1e-12)


# ------------------------------------------------------------------------------------------------
# the package simulator against scipy over one passive stride
# ------------------------------------------------------------------------------------------------
def test_simulator_events_match_solve_ivp(gait) -> None:
    model = VSAHopper(gait.params)
    u = gait.params.u_nominal
    # reference: solve_ivp DOP853 (tol 1e-12) with the guards as terminal events
    td = lambda t, x: model.guard(TOUCHDOWN, x)  # noqa: E731
    td.terminal, td.direction = True, -1
    fl = solve_ivp(lambda t, x: model.f(FLIGHT, x, u), (0, 1), gait.x0, method="DOP853", rtol=1e-12, atol=1e-12,
                   events=td)  # fmt: skip
    t1, x1m = fl.t_events[0][0], fl.y_events[0][0]
    lo = lambda t, x: model.guard(LIFTOFF, x)  # noqa: E731
    lo.terminal, lo.direction = True, 1
    st = solve_ivp(lambda t, x: model.f(STANCE, x, u), (t1, t1 + 1), model.jump(TOUCHDOWN, x1m), method="DOP853",
                   rtol=1e-12, atol=1e-12, events=lo)  # fmt: skip
    t2, x2m = st.t_events[0][0], st.y_events[0][0]

    sim = HybridSimulator(model, dt=1e-3, substeps=4)  # RK4, h = 0.25 ms
    x, mode, t, events = gait.x0.copy(), FLIGHT, 0.0, []
    while len(events) < 2 and t < 1.0:
        x, mode, ev = sim.step(x, mode, u, t)
        events += ev
        t += sim.dt
    assert [e.name for e in events] == ["touchdown", "liftoff"]
    # measured with h = 0.25 ms: touchdown time 2e-15 s, lift-off time 1e-11 s; states 3e-12 / 7e-11
    assert events[0].time == pytest.approx(t1, abs=1e-12)
    assert events[1].time == pytest.approx(t2, abs=1e-10)
    np.testing.assert_allclose(events[0].state_before, x1m, atol=1e-10)
    np.testing.assert_allclose(events[0].state_after, model.jump(TOUCHDOWN, x1m), atol=1e-10)
    np.testing.assert_allclose(events[1].state_before, x2m, atol=1e-9)
    np.testing.assert_allclose(events[1].state_after, model.jump(LIFTOFF, x2m), atol=1e-9)


def test_touchdown_outputs_and_their_jacobian() -> None:
    model = VSAHopper()
    rng = np.random.default_rng(7)
    for mode in (FLIGHT, STANCE):
        x = _state(rng, mode)
        y = model.touchdown_outputs(x)
        assert y[0] == pytest.approx(model.foot_position(x)[1], abs=1e-15)
        assert y[1] == pytest.approx(float(model.mu(x)), abs=1e-15)
        fd = fd_jacobian(model.touchdown_outputs, x)
        np.testing.assert_allclose(model.touchdown_outputs_jacobian(x), fd, rtol=0, atol=1e-8)


# ------------------------------------------------------------------------------------------------
# the Jacobian kernel compiled (issue 20 item 2): what the env's kernels and the planner's compiled rollout run
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("mode", [FLIGHT, STANCE])
def test_compiled_jacobian_kernel_matches_numpy_and_finite_differences(name, mode) -> None:
    from vsa_envs.models.hybrid import runs_kernels
    from vsa_envs.sim import compiled
    from vsa_envs.sim.integrators import rk4, rk4_with_jacobians

    model = MODELS[name]()
    assert model.kernels.jacobians is not None and runs_kernels(model, jacobians=True)
    if not compiled.compiled_available():
        pytest.skip("numba not importable")
    import numba

    jac = numba.njit(model.kernels.jacobians)
    rng = np.random.default_rng(11 + mode)
    for _ in range(4):
        x, u = _state(rng, mode), _control(rng)
        fx, fu = np.empty((10, 10)), np.empty((10, 4))
        jac(mode, x, u, model.constants, fx, fu)
        nfx, nfu = model.jacobians(mode, x, u)
        np.testing.assert_allclose(fx, nfx, rtol=1e-13, atol=1e-13 * np.abs(nfx).max())
        np.testing.assert_allclose(fu, nfu, rtol=1e-13, atol=1e-13 * np.abs(nfu).max())
        fx_fd = fd_jacobian(lambda z: model.f(mode, z, u), x)
        fu_fd = np.stack([fd_jacobian(lambda v: model.f(mode, x, v), u, eps=1e-6 * s)[:, j]
                          for j, s in enumerate([1, 1, 1, 1e4])], axis=-1)  # fmt: skip
        np.testing.assert_allclose(fx, fx_fd, rtol=1e-6, atol=1e-6 * np.abs(fx).max())
        np.testing.assert_allclose(fu, fu_fd, rtol=1e-6, atol=1e-6 * np.abs(fu).max())
    # the compiled linearisation of the RK4 map (rows >= 8 run compiled) against central differences of rk4
    X = np.array([_state(rng, mode) for _ in range(8)])
    U = np.array([_control(rng) for _ in range(8)])
    h = 1e-3
    xn, A, B = rk4_with_jacobians(model, mode, X, U, h)
    for r in range(8):
        np.testing.assert_allclose(xn[r], rk4(model, mode, X[r], U[r], h), rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(A[r], fd_jacobian(lambda z: rk4(model, mode, z, U[r], h), X[r]), rtol=1e-6,
                                   atol=1e-7)  # fmt: skip
        Bfd = np.stack([fd_jacobian(lambda v: rk4(model, mode, X[r], v, h), U[r], eps=1e-6 * s)[:, j]
                        for j, s in enumerate([1, 1, 1, 1e4])], axis=-1)  # fmt: skip
        np.testing.assert_allclose(B[r], Bfd, rtol=1e-6, atol=1e-6 * np.abs(B[r]).max())
