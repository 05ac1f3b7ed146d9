"""The papers' reproducible numbers, computed with the library (the scripts only print and plot them).

Paper 2, Table I (all four rows, to 0.2 %): sequential individual and complete optimisation of the linear
switching system, without and with temporal optimisation. Paper 1: the optimal frequency (3.083) and the
ratio J(omega = 1) / J(omega*). Not asserted: paper 1's absolute J values (off by a roughly constant 2 pi
in III-A-1 and 5-6x in III-A-2 with the stated weights) and the paper's early-stopped switching times beyond
+-0.1 s.
"""

from __future__ import annotations

import numpy as np
import pytest

from planners import multiphase_problem, solve
from planners.individual import solve_individually
from planners.temporal import TemporalOptions, optimize_frequency, optimize_times
from vsa_envs.envs.linear_switching import linear_switching_task
from vsa_envs.envs.pendulum import pendulum_temporal_task
from vsa_envs.models import LinearSwitchingSystem, Pendulum

#: paper 2 Table I: J and (T_1, T_2, T_f)
TABLE_I = {
    "individual": (41.7, (1.0, 2.0, 3.0)),
    "individual, time opt": (8.31, (3.07, 4.57, 5.98)),
    "complete": (34.4, (1.0, 2.0, 3.0)),
    "complete, time opt": (6.59, (1.43, 2.65, 4.05)),
}
#: the paper's times are early-stopped points of a descent in a flat valley: stop once a step gains < 1e-6
EARLY = TemporalOptions(tol_cost=1e-6, max_iter=600)


def _table_i(steps: int) -> dict[str, tuple[float, np.ndarray]]:
    model, task = LinearSwitchingSystem(), linear_switching_task((1.0, 2.0, 3.0))
    out = {}
    r = solve_individually(model, task, steps_per_phase=steps)
    out["individual"] = (r.cost, r.times)
    r = solve_individually(model, task, steps_per_phase=steps, temporal=EARLY)
    out["individual, time opt"] = (r.cost, r.times)
    problem = multiphase_problem(model, task, steps_per_phase=steps)
    out["complete"] = (solve(problem).cost, np.r_[problem.switch_times, problem.t_final])
    t = optimize_times(problem, options=EARLY)
    out["complete, time opt"] = (t.cost, np.r_[t.switch_times, t.t_final])
    return out


@pytest.fixture(scope="module")
def table_i():
    return _table_i(steps=50)


@pytest.mark.parametrize("row", list(TABLE_I))
def test_table_i_costs(table_i, row) -> None:
    assert table_i[row][0] == pytest.approx(TABLE_I[row][0], rel=2e-3)


@pytest.mark.parametrize("row", ["individual, time opt", "complete, time opt"])
def test_table_i_times_within_early_stopping_band(table_i, row) -> None:
    np.testing.assert_allclose(table_i[row][1], TABLE_I[row][1], atol=0.1)


def test_table_i_cost_at_the_papers_times() -> None:
    """The complete optimisation at the paper's optimised times gives the paper's J."""
    problem = multiphase_problem(LinearSwitchingSystem(), linear_switching_task(TABLE_I["complete, time opt"][1]))
    assert solve(problem).cost == pytest.approx(6.59, rel=2e-3)


def test_paper1_optimal_frequency() -> None:
    out = optimize_frequency(Pendulum(), pendulum_temporal_task(204), options=TemporalOptions(max_iter=200))
    assert out.omega == pytest.approx(3.083, rel=0.01)
    ratio = float(out.cost_history[0]) / out.cost
    assert ratio == pytest.approx(35.598 / 0.001787, rel=0.05)


@pytest.mark.slow
def test_table_i_full_resolution() -> None:
    for row, (cost, _) in _table_i(steps=100).items():
        assert cost == pytest.approx(TABLE_I[row][0], rel=2e-3), row


def test_individual_optimisation_takes_an_initial_guess() -> None:
    """A warm start at the solution changes nothing (each phase is already optimal), a zero start is the default."""
    model, task = LinearSwitchingSystem(), linear_switching_task((1.0, 2.0, 3.0))
    cold = solve_individually(model, task, steps_per_phase=20)
    warm = solve_individually(model, task, steps_per_phase=20, u_init=[r.u for r in cold.results])
    assert warm.cost == pytest.approx(cold.cost, rel=1e-10)
    with pytest.raises(ValueError, match="reshape"):  # a guess of the wrong length for its phase
        solve_individually(model, task, steps_per_phase=20, u_init=[np.zeros((3, 1)), None, None])


def test_individual_optimisation_takes_the_ilqr_options(monkeypatch) -> None:
    """``options`` reaches every phase's solve; with ``temporal`` the settings are ``temporal.ilqr``."""
    import planners.individual
    from planners import ILQROptions

    seen, solve_ = [], planners.individual.solve
    monkeypatch.setattr(planners.individual, "solve", lambda *a, **k: seen.append(k["options"]) or solve_(*a, **k))
    model, task = LinearSwitchingSystem(), linear_switching_task((1.0, 2.0, 3.0))
    opt = ILQROptions(max_iter=7)
    assert solve_individually(model, task, steps_per_phase=20, options=opt).cost == pytest.approx(
        solve_individually(model, task, steps_per_phase=20).cost, rel=1e-12
    )
    assert seen[:3] == [opt] * 3 and seen[3:] == [None] * 3
    with pytest.raises(ValueError, match="temporal.ilqr"):
        solve_individually(model, task, steps_per_phase=20, temporal=EARLY, options=opt)
