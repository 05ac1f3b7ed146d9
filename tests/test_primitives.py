"""Periodic movement primitive (paper 1 eqs. 1-4): basis, analytic derivatives, fit, modulation."""

from __future__ import annotations

import numpy as np
import pytest

from vsa_envs.primitives import PeriodicPrimitive, fourier_basis


def test_basis_layout_is_eq_3() -> None:
    phi = 0.7
    np.testing.assert_allclose(
        fourier_basis(phi, 2), [1, np.cos(phi), np.cos(2 * phi), np.sin(phi), np.sin(2 * phi)]
    )
    assert fourier_basis(np.zeros((4, 3)), 5).shape == (4, 3, 11)


def test_sine_reference_of_paper_1() -> None:
    ref = PeriodicPrimitive.sine(0.5, 3.0)
    t = np.linspace(0, 3, 50)
    np.testing.assert_allclose(ref.y(t), 0.5 * np.sin(3 * t), atol=1e-15)
    np.testing.assert_allclose(ref.ydot(t), 1.5 * np.cos(3 * t), atol=1e-14)
    np.testing.assert_allclose(ref.x_ref(t), np.stack([ref.y(t), ref.ydot(t)], -1))


def test_analytic_derivatives_match_finite_differences() -> None:
    rng = np.random.default_rng(0)
    ref = PeriodicPrimitive(tuple(rng.normal(size=9)), omega=2.3, amplitude=1.7, offset=-0.4, phase0=0.3)
    t = np.linspace(0, 4, 37)
    eps = 1e-6
    np.testing.assert_allclose(ref.ydot(t), (ref.y(t + eps) - ref.y(t - eps)) / (2 * eps), atol=1e-7)
    np.testing.assert_allclose(ref.yddot(t), (ref.ydot(t + eps) - ref.ydot(t - eps)) / (2 * eps), atol=1e-6)


def test_fit_recovers_known_coefficients() -> None:
    rng = np.random.default_rng(1)
    theta = rng.normal(size=11)  # N = 5 harmonics, as in paper 1 Fig. 1
    period = 1.167
    truth = PeriodicPrimitive(tuple(theta), omega=2 * np.pi / period)
    t = np.linspace(0, period, 200, endpoint=False)
    fit = PeriodicPrimitive.fit(t, truth.y(t), n_harmonics=5, period=period)
    np.testing.assert_allclose(fit.theta, theta, atol=1e-12)
    assert fit.omega == pytest.approx(truth.omega)
    # default period: the span of the samples of one period
    fit2 = PeriodicPrimitive.fit(t, truth.y(t), n_harmonics=5)
    np.testing.assert_allclose(fit2.theta, theta, atol=1e-10)


def test_fit_with_fewer_harmonics_is_the_truncated_series() -> None:
    theta = np.array([0.3, 1.0, 0.2, 0.05, -0.5, 0.1, 0.02])  # N = 3
    truth = PeriodicPrimitive(tuple(theta), omega=1.0)
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    fit = PeriodicPrimitive.fit(t, truth.y(t), n_harmonics=2)
    # orthogonality of the basis: the N = 2 least-squares fit keeps the first two harmonics exactly
    np.testing.assert_allclose(fit.theta, theta[[0, 1, 2, 4, 5]], atol=1e-12)


def test_amplitude_frequency_offset_modulation() -> None:
    ref = PeriodicPrimitive((0.1, 0.4, -0.2, 0.3, 0.05), omega=2.0)
    t = np.linspace(0, 3, 31)
    np.testing.assert_allclose(ref.with_amplitude(2.0).y(t), 2 * (ref.y(t) - 0.0))
    np.testing.assert_allclose(ref.with_offset(30.0).y(t), ref.y(t) + 30.0)
    np.testing.assert_allclose(ref.with_frequency(6.0).y(t), ref.y(3 * t))
    assert ref.with_frequency(6.0).period == pytest.approx(np.pi / 3)


def test_bad_primitives_raise() -> None:
    with pytest.raises(ValueError):
        PeriodicPrimitive((1.0, 2.0), omega=1.0)
    with pytest.raises(ValueError):
        PeriodicPrimitive((0.0, 0.0, 1.0), omega=0.0)
    with pytest.raises(ValueError):
        PeriodicPrimitive.fit(np.arange(3.0), np.arange(3.0), n_harmonics=5)
