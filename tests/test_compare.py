"""scripts.compare: a tiny run writes the table, the CSV and the plots."""

from __future__ import annotations

import csv

import gymnasium as gym
import pytest

import vsa_envs  # noqa: F401

try:
    import vsa_envs.registration  # noqa: F401
except ImportError:
    pass

ENV = "vsa_envs/PendulumTrack-v0"
pytestmark = pytest.mark.skipif(ENV not in gym.registry, reason=f"{ENV} not registered")


def test_compare_quick_tiny(tmp_path):
    pytest.importorskip("matplotlib")
    from scripts.compare import main

    assert (
        main(["--quick", "--env", ENV, "--agents", "oc_open,oc_closed,zero", "--episodes", "1", "--out", str(tmp_path)])
        == 0
    )
    md = (tmp_path / "results.md").read_text()
    assert "oc_closed" in md and "nominal" in md and "push" in md
    rows = list(csv.DictReader(open(tmp_path / "results.csv")))
    families = {r["family"] for r in rows}
    assert {"nominal", "push", "mass", "length", "action_noise", "obs_noise"} <= families
    nominal = {r["agent"]: float(r["J_mean"]) for r in rows if r["family"] == "nominal"}
    # the planned feedback law beats doing nothing on its own task
    assert nominal["oc_closed"] < nominal["zero"]
    assert (tmp_path / "cost_vs_push.png").exists()
    assert (tmp_path / "trajectories_PendulumTrack-v0.png").exists()
