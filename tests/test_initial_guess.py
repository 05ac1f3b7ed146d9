"""planners.initial_guess: the pumping start and the resampling of a plan's controls onto another grid."""

from __future__ import annotations

import numpy as np
import pytest

from planners.initial_guess import pumping_controls, resample_controls


def test_pumping_controls_are_a_clipped_sine_and_a_pretension() -> None:
    t = np.linspace(0.0, 1.0, 11)
    u = pumping_controls(t, amplitude=1.0, omega=5.7, pretension=np.pi / 2, u_min=[-0.8, 0.0], u_max=[0.8, 1.5])
    np.testing.assert_allclose(u[:, 0], np.clip(np.sin(5.7 * t), -0.8, 0.8), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(u[:, 1], 1.5)


def test_resampling_onto_the_same_grid_changes_nothing() -> None:
    u = np.random.default_rng(0).normal(size=(12, 2))
    starts = [0, 5, 12]
    np.testing.assert_array_equal(resample_controls(u, starts, starts), u)


def test_resampling_is_linear_in_each_phases_normalised_time() -> None:
    # phase 0: u = s (its normalised midpoint time) on 4 steps; phase 1: u = 10 - 2 s on 3 steps
    s4, s3 = (np.arange(4) + 0.5) / 4, (np.arange(3) + 0.5) / 3
    u = np.concatenate([s4, 10.0 - 2.0 * s3])[:, None]
    out = resample_controls(u, [0, 4, 7], [0, 8, 14])
    assert out.shape == (14, 1)
    s8, s6 = (np.arange(8) + 0.5) / 8, (np.arange(6) + 0.5) / 6
    # inside the outer midpoints the line is kept; outside them the end values (numpy.interp's clamping)
    np.testing.assert_allclose(out[:8, 0], np.clip(s8, s4[0], s4[-1]), rtol=0, atol=1e-15)
    np.testing.assert_allclose(out[8:, 0], 10.0 - 2.0 * np.clip(s6, s3[0], s3[-1]), rtol=0, atol=1e-14)


def test_resampling_keeps_the_phases_apart_and_each_input() -> None:
    u = np.array([[1.0, -1.0]] * 3 + [[5.0, 7.0]] * 2)  # constant per phase, a jump at the switch
    out = resample_controls(u, [0, 3, 5], [0, 1, 6])
    np.testing.assert_array_equal(out, [[1.0, -1.0]] + [[5.0, 7.0]] * 5)
    coarse = resample_controls(u, np.array([0, 3, 5]), np.array([0, 2, 3]))  # fewer steps than before
    np.testing.assert_array_equal(coarse, [[1.0, -1.0], [1.0, -1.0], [5.0, 7.0]])
    with pytest.raises(ValueError, match="phase counts"):
        resample_controls(u, [0, 3, 5], [0, 5])
