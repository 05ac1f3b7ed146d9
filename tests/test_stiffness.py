"""Stiffness optimisation: augmented VSA pendulum (paper 1 eqs. 26-32) and constant-optimal baseline."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from planners import evaluate_policy, solve, tracking_problem
from planners.stiffness import optimize_constant_stiffness, solve_stiffness, stiffness_problem
from planners.temporal import TemporalOptions
from vsa_envs.envs.pendulum import PAPER1_KBAR as KBAR
from vsa_envs.envs.pendulum import pendulum_stiffness_tasks as stiffness_tasks
from vsa_envs.models import Pendulum, PendulumParams, VSAPendulum


def test_augmented_problem_starts_on_reference_with_k0() -> None:
    aug, _ = stiffness_tasks()
    p = stiffness_problem(VSAPendulum(), aug, 20.0)
    np.testing.assert_allclose(p.x0, [0.0, 1.5 * 2 * np.pi, 20.0])
    assert p.n_steps == 100 and p.control_dim == 2


def test_time_varying_stiffness_beats_constant_k20() -> None:
    """Sec. III-A-2: k rises from 20 towards omega^2 - g (29.7; higher at amplitude 1.5), J drops ~118x."""
    aug, plain = stiffness_tasks()
    vsa = solve_stiffness(VSAPendulum(), aug, 20.0)
    k20 = solve(tracking_problem(Pendulum(PendulumParams(stiffness=20.0)), plain))
    assert vsa.converged and k20.converged
    k = vsa.x[:, 2]
    assert k[0] == 20.0
    assert 29.0 < k[-1] < 33.5 and 29.0 < k[50:].mean() < 33.5
    assert k20.cost / vsa.cost > 115  # measured 16.72 / 0.1419 = 117.9


def test_constant_stiffness_gradient_matches_finite_difference() -> None:
    _, plain = stiffness_tasks()
    out = optimize_constant_stiffness(PendulumParams(), plain, 20.0, options=TemporalOptions(max_iter=3))
    k = out.k
    h = 1e-4 * k
    Jp, Jm = (solve(tracking_problem(Pendulum(PendulumParams(stiffness=k + s * h)), plain)).cost for s in (1, -1))
    # out.gradient is the last dJ/dk, computed at the previous iterate; recompute it at k here
    from planners.temporal import beta_gradient

    def make(scale):
        return tracking_problem(Pendulum(PendulumParams(stiffness=k * float(scale[0]))), plain)

    g, _ = beta_gradient(make, np.ones(1), out.result)
    assert g[0] / k == pytest.approx((Jp - Jm) / (2 * h), rel=1e-5)


def test_constant_optimal_stiffness_is_stationary() -> None:
    _, plain = stiffness_tasks()
    out = optimize_constant_stiffness(PendulumParams(), plain, 20.0)
    assert out.converged, out.message
    assert out.k == pytest.approx(32.18, abs=0.05)  # omega^2 - g_eff at amplitude 1.5
    for dk in (-0.2, 0.2):
        p = tracking_problem(Pendulum(PendulumParams(stiffness=out.k + dk)), plain)
        assert solve(p).cost > out.cost
    # the feedback law of the optimum, run on a neighbouring plant, costs more than its own optimum
    near = tracking_problem(Pendulum(replace(PendulumParams(), stiffness=out.k + 0.5)), plain)
    assert evaluate_policy(near, out.result)[0] >= solve(near).cost


def test_nonlinear_spring_time_varying_beats_constant_optimal() -> None:
    """Sec. III-A-3 with kbar = KBAR: the time-varying stiffness needs several times less cost."""
    aug, plain = stiffness_tasks()
    p = PendulumParams(cubic_stiffness=KBAR)
    tv = solve_stiffness(VSAPendulum(p), aug, 20.0)
    co = optimize_constant_stiffness(p, plain, 20.0)
    assert tv.converged and co.converged
    assert co.cost / tv.cost > 3.0
    k = tv.x[:, 2]
    assert k.max() - k.min() > 8.0  # clearly time-varying
