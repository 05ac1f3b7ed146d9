"""Hybrid models: analytic Jacobians vs finite differences, energy, parameter validation."""

from __future__ import annotations

import numpy as np
import pytest
from _fd import fd_jacobian

from vsa_envs.models import (
    HybridModel,
    LinearSwitchingParams,
    LinearSwitchingSystem,
    Pendulum,
    PendulumParams,
    VSAPendulum,
)
from vsa_envs.sim.integrators import euler_with_jacobians, rk4, rk4_with_jacobians

MODELS = {
    "pendulum": lambda: Pendulum(),
    "pendulum_spring": lambda: Pendulum(PendulumParams(mass=1.3, length=0.7, stiffness=4.0, cubic_stiffness=3.0)),
    "vsa_pendulum": lambda: VSAPendulum(),
    "vsa_pendulum_cubic": lambda: VSAPendulum(PendulumParams(mass=0.8, damping=0.2, cubic_stiffness=5.0)),
    "linear_switching": lambda: LinearSwitchingSystem(),
}


def _samples(model: HybridModel, rng: np.random.Generator, k: int = 5):
    for _ in range(k):
        x = rng.normal(size=model.state_dim) * np.array([1.0] * model.state_dim)
        if model.state_dim == 3:
            x[2] = rng.uniform(0, 40)  # a stiffness
        u = rng.normal(size=model.control_dim) * 3
        yield x, u


@pytest.mark.parametrize("name", MODELS)
def test_vector_field_jacobians_match_finite_differences(name: str) -> None:
    model = MODELS[name]()
    rng = np.random.default_rng(0)
    for mode in range(model.n_modes):
        for x, u in _samples(model, rng):
            fx, fu = model.jacobians(mode, x, u)
            assert fx.shape == (model.state_dim, model.state_dim)
            assert fu.shape == (model.state_dim, model.control_dim)
            np.testing.assert_allclose(fx, fd_jacobian(lambda z: model.f(mode, z, u), x), atol=1e-7, rtol=1e-7)
            np.testing.assert_allclose(fu, fd_jacobian(lambda v: model.f(mode, x, v), u), atol=1e-7, rtol=1e-7)


@pytest.mark.parametrize("name", MODELS)
def test_batched_evaluation_equals_pointwise(name: str) -> None:
    model = MODELS[name]()
    rng = np.random.default_rng(1)
    xs, us = zip(*_samples(model, rng, 7), strict=True)
    X, U = np.stack(xs), np.stack(us)
    for mode in range(model.n_modes):
        F = model.f(mode, X, U)
        FX, FU = model.jacobians(mode, X, U)
        for b in range(len(xs)):
            np.testing.assert_array_equal(F[b], model.f(mode, X[b], U[b]))
            np.testing.assert_array_equal(FX[b], model.jacobians(mode, X[b], U[b])[0])
            np.testing.assert_array_equal(FU[b], model.jacobians(mode, X[b], U[b])[1])


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("method", ["rk4", "euler"])
def test_discrete_map_jacobians_match_finite_differences(name: str, method: str) -> None:
    model = MODELS[name]()
    rng = np.random.default_rng(2)
    lin = rk4_with_jacobians if method == "rk4" else euler_with_jacobians
    step = (lambda m, x, u, h: rk4(model, m, x, u, h)) if method == "rk4" else (
        lambda m, x, u, h: x + h * model.f(m, x, u)
    )
    h = 0.02
    for mode in range(model.n_modes):
        for x, u in _samples(model, rng, 3):
            xn, A, B = lin(model, mode, x, u, h)
            np.testing.assert_allclose(xn, step(mode, x, u, h), rtol=1e-14, atol=1e-14)
            np.testing.assert_allclose(A, fd_jacobian(lambda z: step(mode, z, u, h), x), atol=1e-8, rtol=1e-7)
            np.testing.assert_allclose(B, fd_jacobian(lambda v: step(mode, x, v, h), u), atol=1e-8, rtol=1e-7)
    # batched over a time axis with per-step h (the planners' use)
    X = rng.normal(size=(4, model.state_dim))
    U = rng.normal(size=(4, model.control_dim))
    H = np.array([0.01, 0.02, 0.005, 0.03])
    xn, A, B = lin(model, 0, X, U, H)
    for k in range(4):
        xk, ak, bk = lin(model, 0, X[k], U[k], float(H[k]))
        np.testing.assert_allclose(xn[k], xk, rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(A[k], ak, rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(B[k], bk, rtol=1e-13, atol=1e-14)


def test_jump_maps_and_jacobians_match_finite_differences() -> None:
    model = LinearSwitchingSystem()
    rng = np.random.default_rng(3)
    for k, tr in enumerate(model.transitions):
        x = rng.normal(size=2)
        np.testing.assert_allclose(model.jump(k, x), np.array([x[0], 0.5 * x[1]]))  # eq. (32)
        np.testing.assert_allclose(model.jump_jacobian(k, x), fd_jacobian(lambda z: model.jump(k, z), x), atol=1e-9)
        gx = fd_jacobian(lambda z: np.atleast_1d(model.guard(k, z)), x)
        np.testing.assert_allclose(gx, [[1.0, 0.0]], atol=1e-9)
        assert tr.source == k and tr.target == k + 1


def test_linear_switching_matrices_are_paper_2_eq_31() -> None:
    model = LinearSwitchingSystem()
    for i, k in enumerate((1.0, 2.0, 5.0)):
        np.testing.assert_array_equal(model.A(i), [[0, 1], [-k, 0]])
        np.testing.assert_array_equal(model.B(i), [[0], [1]])


def _energy_drift(model: HybridModel, x0: np.ndarray, u: np.ndarray, t_end: float, h: float) -> float:
    x = x0.copy()
    e0 = float(model.energy(0, x0))
    worst = 0.0
    for _ in range(int(round(t_end / h))):
        x = rk4(model, 0, x, u, h)
        worst = max(worst, abs(float(model.energy(0, x)) - e0))
    return worst / max(1.0, abs(e0))


@pytest.mark.parametrize(
    "model,x0,u",
    [
        (Pendulum(PendulumParams(damping=0.0)), np.array([1.2, 0.5]), np.zeros(1)),
        (Pendulum(PendulumParams(damping=0.0, stiffness=3.0, cubic_stiffness=2.0)), np.array([0.9, -1.0]), np.zeros(1)),
        (VSAPendulum(PendulumParams(damping=0.0, cubic_stiffness=1.0)), np.array([0.7, 0.3, 25.0]), np.zeros(2)),
        (LinearSwitchingSystem(), np.array([1.0, -0.4]), np.zeros(1)),
    ],
)
def test_energy_is_conserved_without_damping_and_input(model, x0, u) -> None:
    # RK4 at h = 1e-3 over 5 s: relative drift far below 1e-8
    assert _energy_drift(model, x0, u, 5.0, 1e-3) < 1e-8


def test_energy_decreases_with_damping() -> None:
    model = Pendulum()
    x = np.array([1.0, 0.0])
    e = [float(model.energy(0, x))]
    for _ in range(2000):
        x = rk4(model, 0, x, np.zeros(1), 1e-3)
        e.append(float(model.energy(0, x)))
    assert e[-1] < e[0]
    assert np.all(np.diff(e) <= 1e-12)


def test_paper_1_natural_frequency() -> None:
    assert PendulumParams().natural_frequency == pytest.approx(3.1316, abs=1e-4)  # paper 1: 3.132


@pytest.mark.parametrize(
    "kwargs", [{"mass": -1.0}, {"mass": 0.0}, {"length": -0.5}, {"damping": -0.1}, {"mass": float("nan")}]
)
def test_bad_parameters_raise(kwargs) -> None:
    with pytest.raises(ValueError):
        PendulumParams(**kwargs)


def test_vsa_pendulum_rejects_fixed_stiffness() -> None:
    with pytest.raises(ValueError):
        VSAPendulum(PendulumParams(stiffness=3.0))


def test_bad_modes_and_params_raise() -> None:
    with pytest.raises(ValueError):
        LinearSwitchingSystem().A(3)
    with pytest.raises(ValueError):
        LinearSwitchingParams(stiffnesses=(1.0, 2.0))
    with pytest.raises(KeyError):
        LinearSwitchingSystem().transition_index("nope")


# ------------------------------------------------------------------------------------------------
# disturbance fields and guard gradients
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", MODELS)
def test_disturbance_field_is_a_generalised_force(name: str) -> None:
    model = MODELS[name]()
    assert model.disturbance_dim == len(model.disturbance_names) == 1
    rng = np.random.default_rng(4)
    X = rng.normal(size=(5, model.state_dim))
    W = rng.normal(size=(5, 1))
    inertia = model.params.inertia if hasattr(model.params, "inertia") else 1.0  # m l^2; 1 for eq. (31)
    for mode in range(model.n_modes):
        F = model.disturbance_field(mode, X, W)
        assert F.shape == X.shape
        expected = np.zeros_like(X)
        expected[:, 1] = W[:, 0] / inertia  # q'' += tau_ext / (m l^2); x2' += w
        np.testing.assert_allclose(F, expected, rtol=1e-15, atol=0)
        for b in range(5):
            np.testing.assert_array_equal(model.disturbance_field(mode, X[b], W[b]), F[b])
        # broadcasting like f: one force for the whole batch
        one = model.disturbance_field(mode, X, W[0])
        assert one.shape == X.shape
        np.testing.assert_array_equal(one, np.broadcast_to(model.disturbance_field(mode, X[0], W[0]), X.shape))


def test_models_without_disturbances_say_so() -> None:
    class Bare(HybridModel):
        state_names = ("a",)
        control_names = ("u",)

        def f(self, mode, x, u):
            return np.asarray(u, dtype=float)

        def jacobians(self, mode, x, u):
            return np.zeros((1, 1)), np.ones((1, 1))

    assert Bare().disturbance_dim == 0
    with pytest.raises(NotImplementedError, match="no disturbance"):
        Bare().disturbance_field(0, np.zeros(1), np.zeros(0))


@pytest.mark.parametrize(
    "params",
    [
        LinearSwitchingParams(),
        LinearSwitchingParams(guard_levels=(2.0, 0.0), guard_directions=(1, -1), guard_states=(0, 1)),
        LinearSwitchingParams(guard_levels=(-1.0, 0.5), guard_states=(1, 0)),
    ],
)
def test_guard_gradient_matches_finite_differences(params) -> None:
    model = LinearSwitchingSystem(params)
    rng = np.random.default_rng(5)
    X = rng.normal(size=(4, 2)) * 3
    for k in range(2):
        G = model.guard_gradient(k, X)
        assert G.shape == (4, 2)
        for b in range(4):
            fd = fd_jacobian(lambda z: np.atleast_1d(model.guard(k, z)), X[b])[0]
            np.testing.assert_allclose(G[b], fd, rtol=0, atol=1e-9)
            # the base class's central-difference default agrees with the analytic gradient
            np.testing.assert_allclose(HybridModel.guard_gradient(model, k, X[b]), G[b], rtol=0, atol=1e-9)
            np.testing.assert_array_equal(model.guard(k, X[b]), X[b, params.guard_states[k]] - params.guard_levels[k])
    assert model.transitions[1].direction == params.guard_directions[1]


def test_default_guards_read_x1() -> None:
    model = LinearSwitchingSystem()
    x = np.array([[2.5, -7.0], [1.0, 3.0]])
    np.testing.assert_array_equal(model.guard(0, x), x[:, 0] - 2.0)
    np.testing.assert_array_equal(model.guard(1, x), x[:, 0] - 5.0)


@pytest.mark.parametrize(
    "kwargs",
    [{"guard_states": (0, 2)}, {"guard_states": (0,)}, {"guard_states": (-1, 0)}, {"guard_directions": (1, 2)},
     {"guard_levels": (float("nan"), 1.0)}, {"jump_gains": (1.0, float("inf"))}],
)
def test_bad_linear_switching_params_raise(kwargs) -> None:
    with pytest.raises(ValueError):
        LinearSwitchingParams(**kwargs)
