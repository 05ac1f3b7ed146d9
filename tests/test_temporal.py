"""Temporal optimisation: the beta-gradient against finite differences of the re-optimised cost,
switching times from the time scaling (paper 2 eqs. 27, 29-30), and the outer loops."""

from __future__ import annotations

import numpy as np
import pytest

from planners import multiphase_problem, solve
from planners.temporal import TemporalOptions, beta_gradient, optimize_frequency, optimize_times, time_cost
from vsa_envs.envs.linear_switching import linear_switching_task
from vsa_envs.envs.pendulum import pendulum_temporal_task as temporal_task
from vsa_envs.models import LinearSwitchingSystem, Pendulum


def complete_problem(times, steps: int):
    """Paper 2's Table I problem (eqs. 31-33) at ``times``, ``steps`` steps per phase."""
    return multiphase_problem(LinearSwitchingSystem(), linear_switching_task(times), steps_per_phase=steps)


def _fd_of_optimum(make_problem, scale, result, h=1e-4):
    """Independent reference: central differences of J* re-optimised from scratch (no warm start)."""
    g = np.zeros(scale.size)
    for j in range(scale.size):
        vals = []
        for s in (1.0, -1.0):
            beta = np.ones(scale.size)
            beta[j] += s * h
            vals.append(solve(make_problem(scale * beta)).cost)
        g[j] = (vals[0] - vals[1]) / (2 * h)
    return g


def test_time_scaling_gives_switching_times() -> None:
    problem = complete_problem((1.0, 2.0, 3.0), steps=20)
    scaled = problem.with_time_scaling([2.0, 0.5, 1.0])  # dt'_j = dt_j / beta_j (eq. 27)
    np.testing.assert_allclose(scaled.dts, [0.025, 0.1, 0.05])
    np.testing.assert_allclose(scaled.switch_times, [0.5, 2.5])  # eq. (29)
    assert scaled.t_final == pytest.approx(3.5)  # eq. (30)
    assert scaled.n_steps == problem.n_steps
    with pytest.raises(ValueError):
        problem.with_time_scaling([1.0, -1.0, 1.0])


@pytest.mark.parametrize("method", ["policy", "resolve"])
def test_beta_gradient_matches_finite_difference_multiphase(method: str) -> None:
    problem = complete_problem((1.0, 2.0, 3.0), steps=40)
    res = solve(problem)
    g, _ = beta_gradient(problem.with_time_scaling, np.ones(3), res, method=method)
    ref = _fd_of_optimum(problem.with_time_scaling, np.ones(3), res)
    np.testing.assert_allclose(g, ref, rtol=1e-5, atol=1e-6 * np.abs(ref).max())
    assert np.all(g > 0)  # at (1, 2, 3) every phase wants to be longer: beta < 1, dt up


def test_beta_gradient_matches_finite_difference_frequency() -> None:
    """Paper 1: J*(omega) changes through dt, the reference and x0 = x_ref(0); check at omega = 2."""
    task = temporal_task(120)
    model = Pendulum()
    from planners import tracking_problem

    def make(scale):
        t = task.with_frequency(2.0 * float(scale[0]))
        return tracking_problem(model, t, t.initial_state())

    res = solve(make(np.ones(1)))
    g, _ = beta_gradient(make, np.ones(1), res, method="policy")
    ref = _fd_of_optimum(make, np.ones(1), res)
    assert g[0] == pytest.approx(ref[0], rel=1e-5)
    assert g[0] < 0  # omega = 2 is below the optimum


def test_time_cost_gradient_is_analytic() -> None:
    problem = complete_problem((1.0, 2.0, 3.0), steps=30)
    res = solve(problem)
    g0, _ = beta_gradient(problem.with_time_scaling, np.ones(3), res)
    g1, _ = beta_gradient(problem.with_time_scaling, np.ones(3), res, time_weights=[2.0, 0.0, 1.0])
    # d/dbeta_j of w_j N_j dt_j / beta_j at beta = 1 is -w_j * duration_j
    np.testing.assert_allclose(g1 - g0, [-2.0, 0.0, -1.0], rtol=1e-8)
    assert time_cost(problem, 3.0) == pytest.approx(9.0)


def test_optimize_times_decreases_cost_and_keeps_step_counts() -> None:
    problem = complete_problem((1.0, 2.0, 3.0), steps=30)
    out = optimize_times(problem, options=TemporalOptions(max_iter=15))
    assert out.iterations == 15 and out.status == "max_iter"
    assert np.all(np.diff(out.cost_history) < 0)
    assert out.problem.n_steps == problem.n_steps
    np.testing.assert_allclose(out.problem.dts, problem.dts / out.scale)
    np.testing.assert_allclose(out.switch_times, out.result.switch_times)
    assert out.cost < 0.3 * out.cost_history[0]


def test_time_cost_stops_the_lengthening() -> None:
    """With a large w_T the optimal final time is shorter than without."""
    problem = complete_problem((1.0, 2.0, 3.0), steps=30)
    free = optimize_times(problem, options=TemporalOptions(max_iter=40))
    paid = optimize_times(problem, options=TemporalOptions(max_iter=40, time_weights=20.0))
    assert paid.t_final < free.t_final
    assert paid.cost == pytest.approx(paid.ilqr_cost + 20.0 * paid.t_final, rel=1e-12)


def test_optimize_only_selected_phases() -> None:
    problem = complete_problem((1.0, 2.0, 3.0), steps=30)
    out = optimize_times(problem, options=TemporalOptions(max_iter=5, optimize=[False, True, False]))
    assert out.scale[0] == 1.0 and out.scale[2] == 1.0 and out.scale[1] != 1.0


def test_frequency_optimisation_reaches_the_paper_optimum() -> None:
    """Paper 1 Sec. III-A-1: omega from 1.0 converges to about 3.083 (natural frequency 3.132)."""
    out = optimize_frequency(Pendulum(), temporal_task(204))
    assert out.converged, out.message
    assert out.omega == pytest.approx(3.083, rel=0.01)
    assert out.omega_history[0] == 1.0 and np.all(np.diff(out.cost_history) < 0)
    assert out.task.reference.omega == pytest.approx(out.omega)
    np.testing.assert_allclose(out.result.x[0], [0.0, 0.5 * out.omega])  # starts on the reference



def test_inner_solves_at_their_iteration_limit_do_not_stop_the_descent() -> None:
    """A step that lowers the cost is taken even when its inner iLQR stops at ``max_iter``: it used to be
    rejected, the step shrunk 12 times and the loop reported ``converged`` after 0 steps with |dJ/dbeta| = 180.
    The result now says that the inner solve did not converge. A first solve that does not converge no longer
    stops the loop before its first step either."""
    from planners import ILQROptions

    problem = complete_problem((1.0, 2.0, 3.0), steps=30)
    capped = ILQROptions(max_iter=0)  # every inner solve away from the optimum stops at its limit
    start = solve(problem)
    out = optimize_times(problem, u_init=start, options=TemporalOptions(max_iter=4, ilqr=capped))
    assert out.iterations >= 1 and np.all(np.diff(out.cost_history) < 0)
    assert not out.converged and not out.result.converged and out.status == "ilqr_not_converged"
    assert "did not converge" in out.message
    cold = optimize_times(problem, u_init=0.5 * start.u, options=TemporalOptions(max_iter=2, ilqr=capped))
    assert cold.iterations >= 1 and cold.cost < cold.cost_history[0] and not cold.converged
    # with converging inner solves nothing changes: converged, and the status says so
    done = optimize_times(problem, options=TemporalOptions(max_iter=100, tol_cost=1e-4))
    assert done.converged and done.status == "converged" and done.result.converged


def test_per_phase_step_sizes_converge_where_one_step_size_crawls() -> None:
    """``step_scaling="per_phase"``: each phase's gradient over the RMS of its own. On Table I's complete problem
    (phase gradients of 0.005-0.04 at the end) one global step size is still 1e-3 above the optimum after 200 steps
    (measured: 6.58998); per phase it converges in 17 (6.5889945, |dJ/dbeta| 9e-5) and is 7e-12 from there at 20."""
    problem = complete_problem((1.0, 2.0, 3.0), steps=30)
    glob = optimize_times(problem, options=TemporalOptions(max_iter=200, tol_cost=1e-12))
    per = optimize_times(problem, options=TemporalOptions(max_iter=20, step_scaling="per_phase"))
    best = optimize_times(problem, options=TemporalOptions(max_iter=200, tol_cost=1e-14, step_scaling="per_phase"))
    assert np.all(np.diff(per.cost_history) < 0) and np.all(np.diff(best.cost_history) < 0)
    assert glob.cost - best.cost > 5e-4
    assert best.converged and 0 <= per.cost - best.cost < 1e-10
    assert float(np.abs(best.gradient).max()) < 2e-4 and float(np.abs(glob.gradient).max()) > 1e-2
    with pytest.raises(ValueError, match="step_scaling"):
        TemporalOptions(step_scaling="adam")


def test_polish_solves_a_capped_inner_solve_on_until_it_converges_or_wins() -> None:
    """``polish``: an inner solve stopped at its iteration limit is solved on from itself (the rule the loop applies
    to its start and to a trial that did not lower the cost), up to ``polish`` solves, and not once it beats the
    cost it has to beat."""
    from planners import ILQROptions, tracking_problem
    from planners.temporal import _polished

    task = temporal_task(120)
    problem = tracking_problem(Pendulum(), task, np.array([0.3, 0.0]))
    full = solve(problem)
    capped = ILQROptions(max_iter=1)
    first = solve(problem, options=capped)
    assert first.status == "max_iter" and full.converged and full.iterations > 2
    res, n = _polished(problem, first, TemporalOptions(polish=50, ilqr=capped), -np.inf)
    assert res.converged and 1 <= n < 50
    assert res.cost == pytest.approx(full.cost, rel=1e-9)
    same, n0 = _polished(problem, first, TemporalOptions(polish=50, ilqr=capped), first.cost + 1.0)
    assert same is first and n0 == 0
    none, n1 = _polished(problem, first, TemporalOptions(polish=0, ilqr=capped), -np.inf)
    assert none is first and n1 == 0
