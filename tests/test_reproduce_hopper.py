"""``scripts/reproduce_paper2_hopper.py`` (paper 2 Sec. IV-C, Fig. 7), run as a subprocess with ``--fast``: the layout
of its JSON records, that the complete-cycle optimisation beats the individual one (paper 2: J = 1.624 vs 1.686),
that the optimised times come out where measured, and that the complete-cycle controller completes 100 hops on the
event-based ``HopperVSA-v0`` and survives paper 2's pushes (with the gains designed for the periodic orbit), while
the individual one fails with the solver's one-cycle gains (paper 2: after 25 hops). The paper's absolute J is not
asserted: its weights are not given (models.md §4.7), so the script only reports it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests._cli import run_cli

SCRIPT = "scripts/reproduce_paper2_hopper.py"
KEYS = {"case", "quantity", "paper", "ours", "settings"}
ENV = "vsa_envs/HopperVSA-v0"


def _get(recs: list[dict], case: str, quantity: str) -> dict:
    hits = [r for r in recs if r["case"] == case and r["quantity"] == quantity]
    assert len(hits) == 1, (case, quantity)
    return hits[0]


@pytest.mark.slow  # ~2.5 min on 2 cores (100 event-based hops): CI's slow job runs it
def test_fast_run_records(tmp_path) -> None:
    path = tmp_path / "out.json"
    proc = run_cli(SCRIPT, "--fast", "--no-figures", "--json", str(path), timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Paper 2, Sec. IV-C" in proc.stdout
    recs = json.loads(path.read_text())
    assert recs and all(set(r) == KEYS for r in recs)
    assert all(isinstance(r["ours"], float) and np.isfinite(r["ours"]) for r in recs)

    comp = _get(recs, "complete, time opt", "J")
    ind = _get(recs, "individual, 0.410 + 0.080 s", "J")
    assert comp["paper"] == 1.624 and ind["paper"] == 1.686
    # measured: complete 0.011978 at (0.410027, 0.489934), individual 0.012049, complete at the individual's times
    # 0.011992; the complete optimisation beats the individual one, at its own times and at the same times
    assert comp["ours"] < _get(recs, "complete, at the individual's times", "J")["ours"] < ind["ours"]
    assert comp["ours"] == pytest.approx(0.011978, rel=2e-4) and ind["ours"] == pytest.approx(0.0120495, rel=1e-4)
    ratio = _get(recs, "ratio", "J individual / J complete time opt")
    assert ratio["ours"] == pytest.approx(ind["ours"] / comp["ours"]) and ratio["paper"] == pytest.approx(1.686 / 1.624)
    T1, Tf = _get(recs, "complete, time opt", "T1 (s)"), _get(recs, "complete, time opt", "Tf (s)")
    assert (T1["paper"], Tf["paper"]) == (0.410, 0.487)
    assert T1["ours"] == pytest.approx(0.41003, abs=5e-5) and Tf["ours"] == pytest.approx(0.48993, abs=5e-5)
    assert _get(recs, "complete, at the paper's times (0.410, 0.487)", "J")["ours"] == pytest.approx(0.01439, rel=1e-3)

    # closed loop on the event-based env, with the agent's gains (designed for the periodic orbit, issue 19 item 5):
    # both controllers run all hops (the paper's individual one fails after 25); with the solver's one-cycle gains the
    # individual one fails (the paper's contrast), by its stance feedback pulling on the ground
    hops = "hops completed (of 100)"
    assert _get(recs, f"OC agent, complete cycle, {ENV}", hops)["ours"] == 100
    assert _get(recs, f"OC agent, individual, {ENV}", hops)["ours"] == 100
    assert _get(recs, f"OC agent, complete cycle, one-cycle gains, {ENV}", hops)["ours"] == 100
    assert _get(recs, f"OC agent, individual, one-cycle gains, {ENV}", hops)["ours"] == 1  # negative normal force
    assert _get(recs, f"OC agent, individual, one-cycle gains, {ENV}, no normal-force rule", hops)["ours"] == 5
    # the open loop: 9 (8 before the agent applied the stance feedforward from the touchdown step on)
    assert _get(recs, f"OC agent, complete cycle, open loop, {ENV}", hops)["ours"] == 9
    # the passive gait is unstable (models.md §5 item 15: ~30 strides for +1e-3 m/s)
    assert _get(recs, "passive gait (models.md 4.8, polished)", "strides until failure, y0' +0.001 m/s")["ours"] == 31
    assert _get(recs, f"passive command, {ENV}", "hops completed (of 100), y0' +1e-3 m/s")["ours"] == 31
    # the pushes of Fig. 7: the agent's law survives them (9 hops in 6 s); the one-cycle gains survive none of
    # 0.25, 0.5 or 1 times them
    fig7 = "pushes (Fig. 7), complete cycle"
    assert _get(recs, fig7, "survived 6 s (1 = yes)")["ours"] == 1 and _get(recs, fig7, "hops in 6 s")["ours"] == 9
    assert _get(recs, fig7, "largest push scale survived")["ours"] == 1.0
    assert _get(recs, f"{fig7}, one-cycle gains", "largest push scale survived")["ours"] == 0.0
