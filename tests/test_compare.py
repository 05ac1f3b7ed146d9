"""baselines.compare (vsa-compare): a tiny run without torch writes the table, the CSV and the plots; --quick runs
the benchmark config quick.toml; the sweeps' sizes (the quick ones unchanged)."""

from __future__ import annotations

import csv

import gymnasium as gym
import pytest
from _cli import run_cli

import vsa_envs  # noqa: F401

ENV = "vsa_envs/PendulumTrack-v0"
pytestmark = pytest.mark.skipif(ENV not in gym.registry, reason=f"{ENV} not registered")


def test_compare_tiny_without_torch(tmp_path):
    pytest.importorskip("matplotlib")
    argv = ["--env", ENV, "--agents", "oc_open,oc_closed,zero", "--episodes", "1", "--out", str(tmp_path)]
    res = run_cli("scripts.compare", *argv, "--no-progress", block=("torch", "stable_baselines3"))
    assert res.returncode == 0, res.stderr
    assert "| env | condition | OC open loop | OC closed loop | zero action |" in res.stdout
    md = (tmp_path / "results.md").read_text()
    assert "OC closed loop" in md and "| PendulumTrack-v0 | nominal |" in md and "push 2 rad/s" in md
    assert "scripts.compare --env" in md  # the command line that ran
    rows = list(csv.DictReader(open(tmp_path / "results.csv")))
    families = {r["family"] for r in rows}
    assert families == {"nominal", "push", "mass", "length", "damping", "action_noise", "obs_noise", "delay", "lag"}
    assert len(rows) == 3 * 44  # agents x (1 + 5 pushes + 3 x 6 mismatches + 4 x 5 noise, delay, lag)
    nominal = {r["agent"]: float(r["J_mean"]) for r in rows if r["family"] == "nominal"}
    # the planned feedback law beats doing nothing on its own task
    assert nominal["oc_closed"] < nominal["zero"]
    assert (tmp_path / "cost_vs_push.png").exists()
    assert (tmp_path / "trajectories_PendulumTrack-v0.png").exists()


def test_rl_agent_without_torch_is_a_one_line_error(tmp_path):
    res = run_cli("baselines.compare", "--agents", "sac", "--out", str(tmp_path), block=("torch",))
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [
        'error: agent(s) sac needs torch (not installed): pip install -e ".[rl]"'
    ]


def test_table_layout_and_numbers_format():
    from baselines.compare import cell, markdown

    assert cell(2886.2, 251.0) == "2886 ± 250"
    assert cell(21720.4, 372.0) == "21720 ± 370"
    assert cell(0.40841, 0.3612) == "0.4084 ± 0.36"
    rows = [
        {"env": ENV, "agent": a, "family": "nominal", "size": 0.0, "condition": "nominal", "episodes": 3,
         "J_mean": 1.0, "J_std": 0.1, "J_tracking": 0.5, "J_control": 0.5}
        for a in ("oc_closed", "sac")
    ]  # fmt: skip
    md = markdown(rows, ["oc_open", "oc_closed", "sac"])
    assert "| env | condition | OC closed loop | SAC |" in md
    assert "| PendulumTrack-v0 | nominal | 1.000 ± 0.10 | 1.000 ± 0.10 |" in md


def test_brachiation_conditions_and_success_column():
    from baselines.compare import conditions, markdown

    env = gym.make("vsa_envs/BrachiationVSA-v0")
    labels = [c.label for c in conditions(env, quick=False)]
    assert "servo bandwidth x2.5" in labels  # the plant's servos at 50 1/s, the model's at 20
    assert {"length -10 %", "length +10 %", "mass -20 %", "damping +20 %"} <= set(labels)
    quick = [c.label for c in conditions(gym.make("vsa_envs/Brachiation-v0"), quick=True)]
    assert "length -10 %" in quick and "length -5 %" not in quick and not any("damping" in q for q in quick)
    # a push of 1 rad/s on the shoulder: torque * duration = M_11(q0) * 1 rad/s
    push = next(c for c in conditions(env, quick=True) if c.label == "push 1 rad/s").wrap(env)
    assert push.torque[0] * push.duration == pytest.approx(env.unwrapped.push_inertia)
    rows = [
        {"env": "vsa_envs/BrachiationVSA-v0", "agent": "oc_closed", "family": "nominal", "size": 0.0,
         "condition": "nominal", "episodes": 2, "J_mean": 40.0, "J_std": 1.0, "J_tracking": 1.0, "J_control": 39.0,
         "goal_events": 4, "success": 0.875}
    ]  # fmt: skip
    assert "| BrachiationVSA-v0 | nominal | 40.00 ± 1.0 (88 %) |" in markdown(rows, ["oc_closed"])


def test_hopper_conditions_include_the_papers_pushes():
    from baselines.compare import ENV_KWARGS, conditions

    env = gym.make("vsa_envs/HopperVSA-v0", **ENV_KWARGS["vsa_envs/HopperVSA-v0"])
    conds = {c.label: c for c in conditions(env, quick=True)}
    paper = conds["paper's push schedule"]
    assert paper.kwargs == {"push_schedule": ((1.0, 150.0, 0.05), (2.0, -250.0, 0.05))}  # paper 2 Sec. IV-C-3b
    assert "push 1 m/s" in conds and {"mass +20 %", "length -5 %", "length +5 %"} <= set(conds)
    push = conds["push 1 m/s"].wrap(env)
    assert push.torque[0] * push.duration == pytest.approx(13.5)  # 1 m/s on the whole robot's 13.5 kg


def test_quick_is_the_benchmark_config(tmp_path):
    pytest.importorskip("matplotlib")
    argv = ["--quick", "--env", ENV, "--agents", "oc_closed,zero", "--episodes", "1", "--seed", "0", "--workers", "1"]
    res = run_cli("scripts.compare", *argv, "--out", str(tmp_path), "--no-progress", block=("torch",))
    assert res.returncode == 0, res.stderr
    md = (tmp_path / "report.md").read_text()
    assert md.startswith("# Benchmark: quick")
    assert "| condition | OC closed loop | zero action | overlapping CIs |" in md
    rows = list(csv.DictReader(open(tmp_path / "episodes.csv")))
    env = gym.make(ENV)
    from baselines.compare import condition_sizes

    want = {(f, round(m, 12)) for f, m in condition_sizes(env, quick=True)}
    assert {(r["condition"], float(r["magnitude"])) for r in rows} == want and len(rows) == 2 * len(want)
    assert {r["seed"] for r in rows} == {"0"}
    assert (tmp_path / "benchmark_PendulumTrack-v0_summary.png").exists()


def test_quick_sizes_are_unchanged():
    from baselines.compare import condition_sizes

    def sizes(env_id, **kw):
        return [(f, round(s, 12)) for f, s in condition_sizes(gym.make(env_id, **kw), quick=True)]

    assert sizes(ENV) == [("nominal", 0.0), ("push", 0.5), ("push", 1.0), ("mass", -0.2), ("mass", 0.2),
                          ("length", -0.2), ("length", 0.2), ("action_noise", 0.1), ("obs_noise", 0.02)]  # fmt: skip
    vsa = sizes("vsa_envs/BrachiationVSA-v0")
    assert ("servo_bandwidth", 1.5) in vsa and [s for f, s in vsa if f == "servo_bandwidth"] == [1.5]
    assert [s for f, s in vsa if f == "length"] == [-0.1, 0.1]
    hop = sizes("vsa_envs/HopperVSA-v0", n_hops=10)
    assert [s for f, s in hop if f == "length"] == [-0.05, 0.05] and ("paper_pushes", 0.0) in hop
