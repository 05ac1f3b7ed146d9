"""baselines.benchmark (vsa-benchmark) and baselines.stats: a tiny config runs to episodes.csv, report.md and a figure,
the same with 1 and 2 worker processes (and on Ray: slow), resumes where it stopped; the IQM and the bootstrap
intervals against hand-computed values and rliable."""

from __future__ import annotations

import csv
import shutil

import gymnasium as gym
import numpy as np
import pytest

import vsa_envs  # noqa: F401
from baselines import benchmark as bm
from baselines import stats

ENV = "vsa_envs/PendulumVSA-v0"
TINY = {
    "name": "tiny",
    "envs": [ENV],
    "agents": ["zero", "oc_closed"],
    "seeds": [0, 1],
    "episodes": 2,
    "conditions": {"nominal": [0], "push": [1.0], "action_noise": [0.1]},
}
N_CELLS = 2 * 3 * 2  # agents x conditions x seeds


def _write_config(path, data=TINY):
    lines = [f"name = {data['name']!r}", f"envs = {data['envs']!r}", f"agents = {data['agents']!r}",
             f"seeds = {data['seeds']!r}", f"episodes = {data['episodes']}", "[conditions]"]  # fmt: skip
    lines += [f"{k} = {v!r}" for k, v in data["conditions"].items()]
    path.write_text("\n".join(lines).replace("'", '"') + "\n")
    return path


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory):
    """The tiny config run by the CLI in this process with one worker: (out dir, stdout)."""
    pytest.importorskip("matplotlib")
    d = tmp_path_factory.mktemp("bench1")
    cfg = _write_config(d / "tiny.toml")
    out = d / "run"
    assert bm.main([str(cfg), "--workers", "1", "--out", str(out), "--no-progress", "--json", str(d / "s.json")]) == 0
    return out


def _csv(path):
    return list(csv.DictReader(open(path, newline="")))


def test_tiny_config_writes_the_episodes_the_report_and_a_figure(one_worker):
    rows = _csv(one_worker / "episodes.csv")
    assert len(rows) == N_CELLS * 2 and tuple(rows[0]) == bm.EPISODE_COLUMNS
    assert {(r["agent"], r["condition"], r["magnitude"], r["seed"]) for r in rows} == {
        (a, c, m, s) for a in ("zero", "oc_closed") for c, m in (("nominal", "0.0"), ("push", "1.0"),
                                                                 ("action_noise", "0.1")) for s in "01"
    }  # fmt: skip
    assert len(list((one_worker / "cells").glob("*.json"))) == N_CELLS
    # episode 0 of every seed starts from the env's nominal start: the deterministic conditions repeat it
    j = {(r["agent"], r["label"], r["seed"], r["episode"]): float(r["J"]) for r in rows}
    assert j["zero", "nominal", "0", "0"] == j["zero", "nominal", "1", "0"]
    assert j["zero", "nominal", "0", "1"] != j["zero", "nominal", "1", "1"]  # seeded perturbed starts
    assert j["zero", "action noise 0.1", "0", "0"] != j["zero", "action noise 0.1", "1", "0"]  # seeded noise
    md = (one_worker / "report.md").read_text()
    assert "## PendulumVSA-v0" in md and "| condition | zero action | OC closed loop | overlapping CIs |" in md
    assert "each number: 2 seeds x 2 episodes = 4 episodes" in md and "interquartile mean [95 %" in md
    line = next(x for x in md.splitlines() if x.startswith("| push 1 rad/s |"))
    assert line.endswith("| none |")  # the planned feedback law is far below doing nothing
    assert (one_worker / "benchmark_PendulumVSA-v0.png").exists()


def test_benchmark_cells_are_compares_episodes():
    """Seed 0's cells are vsa-compare's episodes (same starts; deterministic conditions, so the same J)."""
    from baselines.compare import evaluate

    rows, _, _ = evaluate(ENV, ["zero"], 2, 0, quick=True, log=lambda s: None, show_progress=False)
    for label, family, mag in (("nominal", "nominal", 0.0), ("push 1 rad/s", "push", 1.0)):
        cell = bm.run_cell(bm.CellSpec(ENV, "zero", family, mag, 0, 2))
        want = next(r["J_mean"] for r in rows if r["condition"] == label)
        assert np.mean([e["J"] for e in cell["episodes"]]) == pytest.approx(want, rel=1e-12)


def test_same_results_with_two_workers(one_worker, tmp_path):
    summary, _ = bm.run_benchmark(bm.parse_config(TINY), tmp_path, workers=2, show_progress=False, log=lambda s: None)
    assert summary.run == N_CELLS and summary.resumed == 0
    assert (tmp_path / "episodes.csv").read_bytes() == (one_worker / "episodes.csv").read_bytes()


def test_a_rerun_resumes_where_it_stopped(one_worker, tmp_path, monkeypatch):
    out = tmp_path / "run"
    shutil.copytree(one_worker / "cells", out / "cells")
    gone = sorted((out / "cells").glob("*.json"))[:3]  # as if the run had stopped before these
    for p in gone:
        p.unlink()
    ran = []
    real = bm.run_cell
    monkeypatch.setattr(bm, "run_cell", lambda spec: ran.append(spec.key()) or real(spec))
    summary, _ = bm.run_benchmark(bm.parse_config(TINY), out, workers=1, show_progress=False, log=lambda s: None)
    assert sorted(ran) == sorted(p.stem for p in gone)
    assert (summary.run, summary.resumed, summary.cells) == (3, N_CELLS - 3, N_CELLS)
    assert (out / "episodes.csv").read_bytes() == (one_worker / "episodes.csv").read_bytes()
    ran.clear()
    bm.run_benchmark(bm.parse_config(TINY), out, workers=1, show_progress=False, log=lambda s: None)
    assert ran == []  # all done
    bm.run_benchmark(bm.parse_config({**TINY, "episodes": 1}), out, workers=1, show_progress=False, log=lambda s: None)
    assert len(ran) == N_CELLS  # another spec, other cells


@pytest.mark.slow
def test_ray_gives_the_same_results(one_worker, tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        cfg = bm.parse_config({**TINY, "agents": ["zero"]})
        summary, _ = bm.run_benchmark(cfg, tmp_path, ray_address="auto", show_progress=False, log=lambda s: None)
    finally:
        ray.shutdown()
    assert summary.run == N_CELLS // 2
    want = [r for r in _csv(one_worker / "episodes.csv") if r["agent"] == "zero"]
    assert _csv(tmp_path / "episodes.csv") == want


def test_cell_spec_key_and_seeds_are_stable():
    spec = bm.CellSpec(ENV, "zero", "push", 1.0, 3, 2, (("n_hops", 10),))
    assert bm.CellSpec.from_json(spec.to_json()) == spec
    assert spec.key() == bm.CellSpec.from_json(spec.to_json()).key() and len(spec.key()) == 16
    assert spec.key() != bm.CellSpec(ENV, "zero", "push", 1.0, 4, 2, (("n_hops", 10),)).key()
    assert bm.episode_seeds(3, 4)[:2] == bm.episode_seeds(3, 2) and bm.episode_seeds(3, 2) != bm.episode_seeds(4, 2)


def test_shipped_configs():
    from baselines.compare import ALL_AGENTS, DEFAULT_ENVS, QUICK_ENVS, condition_sizes

    quick, full = bm.load_config("quick"), bm.load_config("full")
    assert quick.envs == QUICK_ENVS and quick.agents == ALL_AGENTS and quick.episodes == 3
    assert full.envs == DEFAULT_ENVS and full.agents == ALL_AGENTS
    for cfg, is_quick in ((quick, True), (full, False)):
        specs, notes = bm.cells(cfg)
        assert notes == []
        for env_id in cfg.envs:
            env = gym.make(env_id, **cfg.kwargs_of(env_id))
            want = [(f, round(s, 12)) for f, s in condition_sizes(env, quick=is_quick)]
            got = list(dict.fromkeys((s.condition, s.magnitude) for s in specs if s.env == env_id))
            assert sorted(got) == sorted(want), env_id  # vsa-compare's conditions (--quick's for quick.toml)
    assert full.kwargs_of("vsa_envs/HopperVSA-v0") == {"n_hops": 10}


def test_config_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown config key"):
        bm.parse_config({**TINY, "episode": 3})
    with pytest.raises(ValueError, match="unknown agent"):
        bm.parse_config({**TINY, "agents": ["dqn"]})
    with pytest.raises(FileNotFoundError, match="shipped config"):
        bm.load_config(tmp_path / "nope.toml")
    specs, notes = bm.cells(bm.parse_config({**TINY, "conditions": {"servo_bandwidth": [1.5], "nominal": [0]}}))
    assert {s.condition for s in specs} == {"nominal"} and "no condition family 'servo_bandwidth'" in notes[0]
    assert bm.main([str(tmp_path / "nope.toml")]) == 2


# ------------------------------------------------------------------------------------------------------ statistics
def test_iqm_by_hand_and_as_scipy():
    import scipy.stats

    assert stats.iqm([1, 2, 3, 4]) == 2.5  # drops 1 of 4 at each end
    assert stats.iqm(np.arange(1, 9)) == 4.5  # mean of 3, 4, 5, 6
    assert stats.iqm([0, 1, 2, 3, 100]) == 2.0  # 5 // 4 = 1 dropped at each end: the outlier is gone
    assert stats.iqm([[7.0]]) == 7.0
    rng = np.random.default_rng(0)
    for n in range(1, 20):
        x = rng.lognormal(size=(n, 3))
        assert stats.iqm(x) == pytest.approx(scipy.stats.trim_mean(x, 0.25, axis=None), rel=1e-12)
    stack = rng.normal(size=(4, 3, 5))
    assert np.allclose(stats.iqm(stack, axis=(-2, -1)), [stats.iqm(s) for s in stack])


def test_bootstrap_by_hand():
    # two runs of one stratum, 0 and 1: a replicate's IQM (= mean of 2) is 0, 0.5 or 1 with p = 1/4, 1/2, 1/4
    assert stats.stratified_bootstrap_ci([0.0, 1.0], reps=4000, seed=1) == (0.0, 1.0)
    assert stats.stratified_bootstrap_ci(np.full((5, 3), 2.5)) == (2.5, 2.5)
    assert stats.stratified_bootstrap_ci([[1.0, 5.0, 9.0]]) == (5.0, 5.0)  # one seed: no spread over seeds
    # a stratum constant over the runs adds no spread; the runs are resampled within each stratum
    x = np.array([[0.0, 10.0], [0.0, 20.0], [0.0, 30.0]])
    lo, hi = stats.stratified_bootstrap_ci(x, statistic=lambda s: s[..., 1].mean(axis=-1), reps=4000, seed=0)
    assert 10 <= lo < 20 < hi <= 30
    a = stats.estimate(np.random.default_rng(1).normal(size=(4, 3)), seed=5)
    assert a == stats.estimate(np.random.default_rng(1).normal(size=(4, 3)), seed=5)  # seeded
    assert (a.seeds, a.episodes) == (4, 12) and a.low <= a.iqm <= a.high


def test_overlaps():
    assert stats.intervals_overlap((0, 1), (1, 2)) and not stats.intervals_overlap((0, 1), (1.5, 2))
    recs = [
        {"env": ENV, "agent": a, "condition": "nominal", "magnitude": 0.0, "label": "nominal", "iqm": m,
         "ci_low": lo, "ci_high": hi, "seeds": 3, "episodes": 9, "success": 1.0, "goal_events": 0}
        for a, m, lo, hi in (("oc_closed", 1.0, 0.9, 1.2), ("sac", 1.1, 1.0, 1.3), ("zero", 9.0, 8.0, 10.0))
    ]  # fmt: skip
    md = bm.report(recs, ["oc_closed", "sac", "zero"])
    assert "| nominal | 1.000 [0.9000, 1.200] | 1.100 [1.000, 1.300] | 9.000 [8.000, 10.00] | " \
           "OC closed loop ~ SAC |" in md  # fmt: skip
    assert "3 seeds x 3 episodes = 9 episodes" in md


def test_numpy_bootstrap_agrees_with_rliable():
    pytest.importorskip("rliable")
    x = np.random.default_rng(0).lognormal(size=(5, 4))
    # with a RandomState the resamples are rliable's own: the same interval
    lo, hi = stats.rliable_ci(x, reps=300, seed=3)
    assert stats.stratified_bootstrap_ci(x, reps=300, seed=np.random.RandomState(3)) == pytest.approx((lo, hi))
    # the vectorised draws (a Generator) resample the same way: the same interval up to the bootstrap's own noise
    # (the bounds' std over seeds is ~0.004 and ~0.01 here: compare means over 10 seeds each)
    theirs = np.mean([stats.stratified_bootstrap_ci(x, reps=4000, seed=np.random.RandomState(s)) for s in range(10)], 0)
    mine = np.mean([stats.stratified_bootstrap_ci(x, reps=4000, seed=s) for s in range(10)], 0)
    assert mine == pytest.approx(theirs, abs=0.02)
