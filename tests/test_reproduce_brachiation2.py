"""``scripts/reproduce_paper2_brachiation.py`` (paper 2 Sec. IV-B, Figs. 4-5), run as a subprocess: the layout of
its JSON records, that the complete optimisation beats the sequential individual one (paper 2: J = 33.10 vs
94.65), and (full run, dt 0.01) the converged plans' J and grasp misses and the event-based closed loop. The
paper's absolute J and times are not asserted: its weights are not given (models.md §3.4), so the script only
reports them."""

from __future__ import annotations

import json

import numpy as np
import pytest

from planners.initial_guess import pumping_controls
from tests._cli import run_cli

SCRIPT = "scripts/reproduce_paper2_brachiation.py"
KEYS = {"case", "quantity", "paper", "ours", "settings"}


def _records(tmp_path, *args: str, timeout: float) -> list[dict]:
    path = tmp_path / "out.json"
    proc = run_cli(SCRIPT, *args, "--no-figures", "--json", str(path), timeout=timeout)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Paper 2, Sec. IV-B" in proc.stdout
    return json.loads(path.read_text())


def _get(recs: list[dict], case: str, quantity: str) -> dict:
    hits = [r for r in recs if r["case"] == case and r["quantity"] == quantity]
    assert len(hits) == 1, (case, quantity)
    return hits[0]


def _check(recs: list[dict]) -> None:
    assert recs and all(set(r) == KEYS for r in recs)
    assert all(isinstance(r["ours"], float) and np.isfinite(r["ours"]) for r in recs)
    ind = _get(recs, "individual, fixed times", "J")
    comp = _get(recs, "complete, time opt", "J")
    assert ind["paper"] == 94.65 and comp["paper"] == 33.10
    times = [_get(recs, "complete, time opt", q) for q in ("T1", "T2", "T3", "Tf")]
    assert [t["paper"] for t in times] == [2.073, 2.852, 3.463, 4.230]
    assert np.all(np.diff([t["ours"] for t in times]) > 0)
    ratio = _get(recs, "ratio", "J individual / J complete time opt")
    assert ratio["ours"] == pytest.approx(ind["ours"] / comp["ours"])
    assert comp["ours"] < ind["ours"]  # the complete optimisation beats the sequential one
    assert _get(recs, "complete, fixed times", "J")["ours"] < ind["ours"]
    for case in ("individual, fixed times", "complete, fixed times", "complete, time opt"):
        for j in range(1, 5):
            _get(recs, case, f"bar {j} miss (mm)")
    for switching in ("time", "event"):
        _get(recs, f"OC agent, env switching={switching}", "J (env)")
        _get(recs, f"OC agent, env switching={switching}", "bars reached (of 4)")
    # time-based switching with the plan's integrator scores the agent's plan (float32 observations)
    assert _get(recs, "OC agent, env switching=time", "bars reached (of 4)")["ours"] == 4
    assert _get(recs, "OC agent, env switching=time", "|J env - J plan| / J plan")["ours"] < 1e-5


def _misses(recs, case) -> list[tuple[float, float]]:
    return [(_get(recs, case, f"bar {j} miss (mm)")["ours"], _get(recs, case, f"bar {j} speed (m/s)")["ours"])
            for j in range(1, 5)]  # fmt: skip


def test_pumping_controls_leave_the_stationary_point() -> None:
    t = np.arange(0.0, 1.0, 0.01)
    u = pumping_controls(t, amplitude=2.0, u_min=(-np.pi / 2, 0.0), u_max=(np.pi / 2, np.pi / 2))
    assert u.shape == (100, 2)
    assert np.all(u[:, 1] == np.pi / 4) and np.abs(u[:, 0]).max() == pytest.approx(np.pi / 2)
    assert u[1, 0] == pytest.approx(2.0 * np.sin(5.7 * 0.01))


@pytest.mark.slow  # ~90 s on 2 cores: CI's slow job runs it
def test_fast_run_records(tmp_path) -> None:
    """--fast: dt 0.05, <= 40 iterations (not converged); the event grasps with the plan's integrator."""
    recs = _records(tmp_path, "--fast", timeout=300)
    _check(recs)
    ev = "OC agent, env switching=event"
    assert "substeps 1" in _get(recs, ev, "J (env)")["settings"]
    assert 0 <= _get(recs, ev, "bars reached (of 4)")["ours"] <= 4


@pytest.mark.full  # 2.8 min (the temporal optimisation to convergence 2.7 of them): `pytest -m full`
def test_full_run(tmp_path) -> None:
    """dt 0.01, every iLQR to convergence; the complete plan at fixed times on the event-based env; the temporal
    optimisation of every switching time and T_f run to convergence (issue 19 item 6)."""
    recs = _records(tmp_path, timeout=3600)
    _check(recs)
    # measured since the compiled rollout became the default (issue 20; round-off moves the non-convex swings to
    # other local optima: 41.11, 32.33 and 0.3688 below with the Newton rollout, 37.07 and 33.93 before that)
    assert _get(recs, "individual, fixed times", "J")["ours"] == pytest.approx(40.43, rel=2e-3)
    fix = _get(recs, "complete, fixed times", "J")
    assert fix["ours"] == pytest.approx(32.46, rel=2e-3) and "converged" in fix["settings"]
    # the converged plan arrives inside the 2 cm capture disc below the 0.5 m/s grasp limit at every bar
    misses = _misses(recs, "complete, fixed times")
    assert all(m < 15.0 and v < 0.3 for m, v in misses), misses
    ev = "OC agent, env switching=event"
    assert "substeps 2" in _get(recs, ev, "J (env)")["settings"]
    # every bar on the event-based env (the held servo command mirrored with the grasp's flip, control_jump);
    # measured: J_env = 49.94 vs J_plan = 32.46, the grasps at the closest approach inside the disc (bar 3 at
    # 0.42 m/s against the plan's 0.26)
    assert _get(recs, ev, "bars reached (of 4)")["ours"] == 4
    assert _get(recs, ev, "|J env - J plan| / J plan")["ours"] == pytest.approx(0.5384, abs=0.002)
    # the temporal optimisation converged (93 steps, |dJ/dbeta| 0.15) at T = (1.608, 2.296, 2.847, 3.530), J 17.454
    # (paper: 2.073, 2.852, 3.463, 4.230 and 33.10 with its unknown weights); at the paper's times J = 136.8
    t_opt = _get(recs, "complete, time opt", "J")
    assert "converged (|dJ/dbeta|" in t_opt["settings"] and t_opt["ours"] == pytest.approx(17.454, rel=2e-3)
    times = [_get(recs, "complete, time opt", q)["ours"] for q in ("T1", "T2", "T3", "Tf")]
    np.testing.assert_allclose(times, [1.6083, 2.2961, 2.8475, 3.5299], atol=5e-3)
    assert all(m < 3.0 and v < 0.03 for m, v in _misses(recs, "complete, time opt"))
    assert _get(recs, "complete, paper's times", "J")["ours"] == pytest.approx(136.84, rel=2e-3)
