"""Paper 1 Sec. III-B (the torque-driven brachiator): ``scripts/reproduce_paper1_brachiation.py`` run as a
subprocess (``--fast`` here, the full run in the slow job), and the ``J*(T)`` helpers of :mod:`planners.sweeps`.

Asserted with the weights chosen before the runs (models.md §2.3: ``P_T = diag(1e3, 1e3, 1e2, 1e2)``,
``R = 0.1``): the locomotion numbers of Fig. 4 (J at T = 1.3 and 1.4 s to 1 %, T* to 1 %, J at T* to 2 %). The
swing-up's T* does not reproduce with these weights (2.39 s against the paper's 4.437 s: ``-dJ*/dT`` at 4.437 s
is about 1, not ``w_T = 10``); the test pins our number so that a change shows.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from _cli import run_cli

from planners import solve, task_problem
from planners.sweeps import cost_slope, duration_sweep
from vsa_envs.envs.brachiation import brachiation_task
from vsa_envs.models.brachiation import TorqueBrachiator, TorqueBrachiatorParams

SCRIPT = "scripts/reproduce_paper1_brachiation.py"
MODEL = TorqueBrachiator(TorqueBrachiatorParams(bars=(1.2,)))


def _loco(T: float):
    return task_problem(MODEL, brachiation_task(MODEL, T=T, dt=T / 142))


def _run(tmp_path, *args: str, timeout: float) -> list[dict]:
    path = tmp_path / "records.json"
    res = run_cli(SCRIPT, *args, "--no-figures", "--json", str(path), timeout=timeout)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "Paper 1, Sec. III-B" in res.stdout
    return json.loads(path.read_text())


def _one(recs: list[dict], case: str, quantity: str) -> dict:
    rows = [r for r in recs if r["case"] == case and r["quantity"] == quantity]
    assert len(rows) == 1, (case, quantity, [(r["case"], r["quantity"]) for r in recs])
    return rows[0]


def _check_layout(recs: list[dict]) -> None:
    assert recs
    for r in recs:
        assert set(r) == {"case", "quantity", "paper", "ours", "settings"}
        assert isinstance(r["case"], str) and isinstance(r["quantity"], str) and isinstance(r["settings"], str)
        assert r["paper"] is None or isinstance(r["paper"], float)
        assert isinstance(r["ours"], float) and np.isfinite(r["ours"]), r


def _check_common(recs: list[dict]) -> None:
    _check_layout(recs)
    fixed = "Fig. 4 locomotion, fixed T"
    for T, paper in (("1.3", 50.44), ("1.4", 1.444)):
        r = _one(recs, fixed, f"J at T = {T} s")
        assert r["paper"] == paper
        assert r["ours"] == pytest.approx(paper, rel=0.01)
    opt = "Fig. 4 locomotion, time opt from T0 = 1.30 s"
    assert _one(recs, opt, "T* (s)")["ours"] == pytest.approx(1.421, rel=0.01)
    assert _one(recs, opt, "J at T*")["ours"] == pytest.approx(0.0067, rel=0.02)
    tau_max = _one(recs, opt, "tau max (N m)")["ours"]
    assert tau_max == pytest.approx(0.425, rel=0.05)
    # the swing-up does not reproduce the paper's 4.437 s with these weights: pin our number
    swing = [r for r in recs if r["case"].startswith("Fig. 5 swing-up, time opt") and r["quantity"] == "T* (s)"]
    assert swing and all(r["paper"] == 4.437 for r in swing)
    for r in swing:
        assert r["ours"] == pytest.approx(2.391, rel=0.01), r
    w = _one(recs, "Fig. 5 swing-up, diagnosis", "w_T making T = 4.437 s stationary (-dJ*/dT)")["ours"]
    assert 0.5 < w < 2.0
    # T* of the locomotion barely moves with the weights
    for name in ("P_T x10", "R x10"):
        assert _one(recs, f"weights, locomotion, {name}", "T* (s)")["ours"] == pytest.approx(1.421, rel=0.01)
    # the OC agent closed loop on the event-based env at the paper's T* grasps, J within 2 % of the plan
    case = "OC agent closed loop, locomotion at the paper's T*"
    planned = _one(recs, case, "planned J (agent, +-20 N m box)")["ours"]
    closed = _one(recs, case, "closed-loop J (env rewards)")
    assert "success True" in closed["settings"]
    assert closed["ours"] == pytest.approx(planned, rel=0.02)
    assert _one(recs, case, "grasp time (s)")["ours"] == pytest.approx(1.421, abs=0.01)
    case = "OC agent closed loop, swing-up at our T*"
    closed = _one(recs, case, "closed-loop J + w_T T (env rewards)")
    assert "success True" in closed["settings"]
    assert closed["ours"] == pytest.approx(
        _one(recs, case, "planned J + w_T T (agent, +-20 N m box)")["ours"], rel=0.02
    )


def test_fast_run_records_and_numbers(tmp_path) -> None:
    recs = _run(tmp_path, "--fast", timeout=300)
    _check_common(recs)


@pytest.mark.slow
def test_full_run(tmp_path) -> None:
    recs = _run(tmp_path, timeout=1200)
    _check_common(recs)
    opt = "Fig. 4 locomotion, time opt from T0 = 1.55 s"
    assert _one(recs, opt, "T* (s)")["ours"] == pytest.approx(1.421, rel=0.01)
    assert _one(recs, "Fig. 4 locomotion, fixed T", "argmin of J on the T grid (s)")["ours"] == pytest.approx(1.42)
    starts = [r for r in recs if r["case"].startswith("Fig. 5 swing-up, time opt") and r["quantity"] == "T* (s)"]
    assert len(starts) >= 3  # the grid's best point, 3.0 s, 4.437 s and 5.0 s
    for name in ("P_T x10", "R x10", "w_T /10"):
        assert np.isfinite(_one(recs, f"weights, swing-up, {name}", "T* (s)")["ours"])
    # found after the runs, not a chosen weight: R x10 (equivalently w_T / 10 with P_T / 10) puts the swing-up's
    # T* at the paper's 4.437 s
    assert _one(recs, "weights, swing-up, R x10", "T* (s)")["ours"] == pytest.approx(4.437, rel=0.01)


def test_duration_sweep_matches_single_solves() -> None:
    Ts = (1.40, 1.421)
    sw = duration_sweep(_loco, Ts)
    np.testing.assert_array_equal(sw.durations, Ts)
    for T, J in zip(Ts, sw.ilqr_cost, strict=True):
        assert J == pytest.approx(solve(_loco(T)).cost, rel=1e-12)
    assert sw.converged.all()
    assert sw.best() == 1
    np.testing.assert_allclose(sw.cost, sw.ilqr_cost)  # no time cost
    w = duration_sweep(_loco, Ts, time_weight=10.0)
    np.testing.assert_allclose(w.cost, w.ilqr_cost + 10.0 * np.asarray(Ts), rtol=1e-9)


def test_cost_slope_brackets_the_locomotion_optimum() -> None:
    assert cost_slope(_loco, 1.40) < 0.0 < cost_slope(_loco, 1.45)
    with pytest.raises(ValueError):
        cost_slope(_loco, 1.40, h=0.0)
