"""Fast versions of the paper reproductions, asserting the targets that are reproducible.

Reliable: paper 1's optimal frequency (3.083) and the ratio J(omega = 1) / J(omega*); paper 2's
Table I costs (within 1-2 %), also at the paper's switching times. Not asserted: paper 1's absolute J
values (off by a roughly constant 2 pi in III-A-1 and 5-6x in III-A-2 with the stated weights) and
the paper's early-stopped switching times beyond +-0.1 s.
"""

from __future__ import annotations

import json

import pytest

from scripts import reproduce_paper1_pendulum as p1
from scripts import reproduce_paper2_linear as p2


def _get(records, case, quantity):
    (r,) = [r for r in records if r["case"].startswith(case) and r["quantity"] == quantity]
    return r


@pytest.fixture(scope="module")
def paper2():
    return p2.run(fast=True)[0]


@pytest.fixture(scope="module")
def paper1_temporal():
    return p1.temporal(fast=True, integrator="rk4")[0]


@pytest.mark.parametrize(
    "case",
    ["(1) individual, no time opt", "(2) individual, time opt", "(3) complete, no time opt", "(4) complete, time opt"],
)
def test_table1_costs(paper2, case) -> None:
    r = _get(paper2, case, "J")
    assert r["ours"] == pytest.approx(r["paper"], rel=0.015)


@pytest.mark.parametrize("case", ["(2) individual, time opt", "(4) complete, time opt"])
def test_table1_costs_at_paper_times(paper2, case) -> None:
    r = _get(paper2, case, "J at paper's times")
    assert r["ours"] == pytest.approx(r["paper"], rel=0.01)


@pytest.mark.parametrize("case", ["(2) individual, time opt", "(4) complete, time opt"])
@pytest.mark.parametrize("quantity", ["T1", "T2", "Tf"])
def test_table1_times_within_early_stopping_band(paper2, case, quantity) -> None:
    r = _get(paper2, case, quantity)
    assert abs(r["ours"] - r["paper"]) < 0.1


def test_paper1_optimal_frequency(paper1_temporal) -> None:
    assert _get(paper1_temporal, "III-A-1", "omega*")["ours"] == pytest.approx(3.083, rel=0.01)
    ratio = _get(paper1_temporal, "III-A-1", "J(1) / J(omega*)")
    assert ratio["ours"] == pytest.approx(ratio["paper"], rel=0.05)


def test_scripts_write_json_and_figures(tmp_path) -> None:
    out = tmp_path / "fig"
    path = tmp_path / "t.json"
    assert p2.main(["--fast", "--json", str(path), "--out", str(out)]) == 0
    recs = json.loads(path.read_text())
    assert {"case", "quantity", "paper", "ours", "settings"} <= set(recs[0])
    assert (out / "paper2_fig2_linear_switching.png").stat().st_size > 10_000


@pytest.mark.slow
def test_paper1_full_reproduction(tmp_path) -> None:
    recs, data = p1.run(fast=False)
    assert _get(recs, "III-A-1", "omega*")["ours"] == pytest.approx(3.083, rel=0.005)
    r = _get(recs, "III-A-3 kbar = 10", "J(const) / J(k(t))")
    assert r["ours"] > 3
    assert len(p1.figures(data, tmp_path)) == 3


@pytest.mark.slow
def test_paper2_full_reproduction() -> None:
    recs, _ = p2.run(fast=False)
    for case in ("(1)", "(2)", "(3)", "(4)"):
        r = _get(recs, case, "J")
        assert r["ours"] == pytest.approx(r["paper"], rel=0.01)
