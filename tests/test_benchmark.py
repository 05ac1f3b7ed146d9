"""baselines.benchmark (vsa-benchmark) and baselines.stats: a tiny config runs to episodes.csv, report.md and the
figures, the same with 1 and 2 worker processes (and on Ray: slow), resumes where it stopped; the envs' success
definitions on real rollouts, the normalised cost and the README's headline table on hand-made rows, the per-seed RL
models and their content hash in the cells' keys; the IQM and the bootstrap intervals against hand-computed values
and rliable."""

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
    # the env's success: the planned feedback law tracks within 0.05 rad RMS, doing nothing does not
    ok = {(r["agent"], r["condition"]): r["success"] for r in rows}
    assert {ok["oc_closed", c] for c in ("nominal", "push", "action_noise")} == {"1.0"}
    assert {ok["zero", c] for c in ("nominal", "push", "action_noise")} == {"0.0"}
    q_rms = {r["agent"]: float(r["q_rms"]) for r in rows if r["condition"] == "nominal" and r["episode"] == "0"}
    assert q_rms["oc_closed"] < 0.01 and q_rms["zero"] > 0.5  # measured: 0.0004 and 0.72 rad
    assert {r["model"] for r in rows} == {""}  # no RL agent here
    md = (one_worker / "report.md").read_text()
    assert "## PendulumVSA-v0" in md and "| condition | zero action | OC closed loop | overlapping CIs |" in md
    assert "each number: 2 seeds x 2 episodes = 4 episodes" in md and "interquartile mean [95 %" in md
    assert "Success (the env's `success_criterion`): RMS tracking error of the joint angle" in md
    line = next(x for x in md.splitlines() if x.startswith("| push 1 rad/s |"))
    assert line.endswith("| none |")  # the planned feedback law is far below doing nothing
    assert "(100 %) |" in line and "(0 %) |" in line  # OC closed loop, zero action: success fractions
    # the sweep table: success fraction and J / J_ref; the reference agent's nominal normalised cost is 1
    sweep = next(x for x in md.splitlines() if x.startswith("| nominal | - |"))
    assert sweep.startswith("| nominal | - | 0 % · ") and "| 100 % · 1.00 [" in sweep
    assert next(x for x in md.splitlines() if x.startswith("| push | 1 |")).startswith("| push | 1 | 0 % ·")
    assert (one_worker / "benchmark_PendulumVSA-v0.png").exists()
    assert (one_worker / "benchmark_PendulumVSA-v0_summary.png").exists()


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
    assert full.seeds == (0, 1, 2, 3, 4) and full.episodes == 1  # the shipped training seeds; sized to ~1 h


def test_full_sweeps_have_five_magnitudes_or_more():
    from baselines.compare import DEFAULT_ENVS, ENV_KWARGS, condition_families, condition_sizes

    for env_id in DEFAULT_ENVS:
        env = gym.make(env_id, **ENV_KWARGS.get(env_id, {}))
        sizes = condition_sizes(env)
        for family in condition_families(env):
            n = sum(f == family for f, _ in sizes)
            assert n == 1 if family in ("nominal", "paper_pushes") else n >= 5, (env_id, family, n)
        factors = [1 + s for f, s in sizes if f in env.unwrapped.mismatch_parameters]
        assert 0.5 <= min(factors) and max(factors) <= 2.5, env_id  # the MACCEPA's servos at 10 .. 50 1/s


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
    assert "| nominal | 1.000 [0.9000, 1.200] (100 %) | 1.100 [1.000, 1.300] (100 %) | 9.000 [8.000, 10.00] (100 %) " \
           "| OC closed loop ~ SAC |" in md  # fmt: skip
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


# -------------------------------------------------------------------------------------------- success definitions
def _episode(env_id, agent_name, **kwargs):
    from baselines.compare import episode_success, initial_states, make_agents, rollout

    env = gym.make(env_id, **kwargs)
    agents, _ = make_agents(env, env_id, [agent_name])
    r = rollout(env, agents[agent_name], initial_states(env, 1, 0)[0], 0)
    return r, episode_success(env, r)


def test_success_of_the_brachiator_is_every_bar_grasped():
    r, ok = _episode("vsa_envs/Brachiation-v0", "oc_closed")
    assert ok and r["reached"] == r["goal"] >= 1 and r["failure"] is None  # the planned swing grasps the bar
    r, ok = _episode("vsa_envs/Brachiation-v0", "zero")
    assert not ok and r["reached"] < r["goal"]


def test_success_of_the_hopper_is_every_hop():
    from baselines.compare import episode_success

    env = gym.make("vsa_envs/HopperVSA-v0", n_hops=2)
    r, ok = _episode("vsa_envs/HopperVSA-v0", "zero", n_hops=2)
    assert not ok and r["failure"] is not None  # the passive leg falls
    assert r["goal"] == env.unwrapped.n_goal_events == 4  # 2 touchdowns and 2 lift-offs
    done = {"failure": None, "goal": 4, "terminated": True, "q_rms": float("nan")}
    assert episode_success(env, {**done, "reached": 4}) and not episode_success(env, {**done, "reached": 3})
    assert "all n_hops hops" in env.unwrapped.success_criterion


def test_tracking_success_needs_the_bound_and_no_failure():
    from baselines.compare import episode_success

    env = gym.make(ENV)
    bound = env.unwrapped.success_rms_bound
    assert bound == 0.05 and f"below {bound:g} rad" in env.unwrapped.success_criterion
    r = {"failure": None, "goal": 0, "reached": 0, "terminated": False}
    assert episode_success(env, {**r, "q_rms": 0.049}) and not episode_success(env, {**r, "q_rms": 0.051})
    assert not episode_success(env, {**r, "q_rms": 0.0, "failure": "state_out_of_range"})


# ------------------------------------------------------------------------------------ normalised cost, README table
def _rows():
    """Hand-made episode rows: 2 seeds x 1 episode of two agents under nominal and two pushes."""
    j = {("oc_closed", "nominal", 0.0): (2.0, 2.0), ("oc_closed", "push", 0.5): (4.0, 6.0),
         ("oc_closed", "push", 1.0): (8.0, 10.0), ("zero", "nominal", 0.0): (100.0, 100.0),
         ("zero", "push", 0.5): (200.0, 200.0), ("zero", "push", 1.0): (300.0, 300.0)}  # fmt: skip
    rows = []
    for (agent, cond, mag), js in j.items():
        for seed, value in enumerate(js):
            rows.append({"env": ENV, "agent": agent, "condition": cond, "magnitude": mag, "label": f"{cond} {mag:g}",
                         "seed": seed, "episode": 0, "J": value, "success": float(agent == "oc_closed" and value < 9),
                         "reached": 0, "goal": 0, "model": ""})  # fmt: skip
    return rows


def test_normalised_cost_by_hand():
    rows = _rows()
    summary = bm.summarise(rows, reps=200)
    ref = bm.reference_costs(summary)
    assert ref == {ENV: 2.0}  # the OC closed loop's nominal IQM
    sw = {(w["agent"], w["condition"]): w for w in bm.sweep_summary(rows, ref, reps=200)}
    assert sw["oc_closed", "nominal"]["norm"] == 1.0
    # push: J / 2 of (4, 6) and (8, 10) over 2 seeds x 2 magnitudes; the IQM of 4 drops one at each end
    assert sw["oc_closed", "push"]["norm"] == pytest.approx((3.0 + 4.0) / 2)
    assert sw["oc_closed", "push"]["success"] == 0.75 and sw["oc_closed", "push"]["magnitudes"] == (0.5, 1.0)
    assert sw["zero", "push"]["norm"] == pytest.approx(125.0) and sw["zero", "push"]["success"] == 0.0
    assert sw["zero", "nominal"]["norm_low"] == sw["zero", "nominal"]["norm_high"] == 50.0  # no spread over seeds
    assert bm.sweep_summary(rows, {}, reps=10)[0]["norm"] != bm.sweep_summary(rows, {}, reps=10)[0]["norm"]  # nan
    md = bm.report(summary, ["oc_closed", "zero"], sweeps=list(sw.values()), ref=ref)
    assert "| push | 0.5, 1 | 75 % · 3.50 [" in md and "Here J_ref = 2.000." in md


def test_readme_table_from_a_small_fake_report(tmp_path):
    rows = _rows()
    summary = bm.summarise(rows, reps=200)
    ref = bm.reference_costs(summary)
    cfg = bm.parse_config({**TINY, "name": "fake", "agents": ["oc_closed", "zero"], "seeds": [0, 1], "episodes": 1})
    lines = bm.headline(rows, summary, cfg.agents, ref, reps=200)
    block = bm.readme_table(lines, cfg, rows, "vsa-benchmark fake --readme README.md")
    got = block.splitlines()
    assert got[0] == "<!-- benchmark-table: fake (generated: vsa-benchmark fake --readme README.md) -->"
    assert got[-1] == bm.README_END and tuple(got[3:5]) == bm.README_HEADER
    assert "2 seeds x 1 episode per (agent, condition); `PendulumVSA-v0` 3 conditions" in got[1]
    assert "[baselines/reports/fake.md](baselines/reports/fake.md)" in got[1]
    # nominal IQM [CI]; success of all 6 episodes; IQM of J / 2 over all of them: (1, 1, 2, 3, 4, 5) -> mean of 2, 3
    assert got[5] == "| PendulumVSA-v0 | OC closed loop | 2.000 [2.000, 2.000] | 83 % | 2.50 | - |"
    assert got[6] == "| PendulumVSA-v0 | zero action | 100.0 [100.0, 100.0] | 0 % | 100 | - |"
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- benchmark-table: fake (old) -->\nold table\n<!-- /benchmark-table -->\nrest\n")
    bm.write_readme(readme, block, "fake")
    assert readme.read_text() == "intro\n" + block + "rest\n"
    bm.write_readme(readme, block, "fake")  # again: the same file
    assert readme.read_text() == "intro\n" + block + "rest\n"
    with pytest.raises(ValueError, match="no '<!-- benchmark-table: quick"):
        bm.write_readme(readme, block, "quick")


# ---------------------------------------------------------------------------------------------- per-seed RL models
def test_per_seed_models_and_their_hash_in_the_cell(tmp_path):
    from baselines.compare import model_file

    name = ENV.split("/")[-1]
    (tmp_path / "seeds").mkdir()
    (tmp_path / f"{name}_ppo.zip").write_bytes(b"default")
    (tmp_path / "seeds" / f"{name}_ppo_seed1.zip").write_bytes(b"seed one")
    assert model_file(ENV, "ppo", tmp_path, 1) == tmp_path / "seeds" / f"{name}_ppo_seed1.zip"
    assert model_file(ENV, "ppo", tmp_path, 0) == model_file(ENV, "ppo", tmp_path) == tmp_path / f"{name}_ppo.zip"
    cfg = bm.parse_config({**TINY, "agents": ["ppo", "zero"], "conditions": {"nominal": [0]}, "models": str(tmp_path)})
    specs = {(s.agent, s.seed): s for s in bm.cells(cfg)[0]}
    import hashlib

    assert specs["ppo", 0].model == f"{name}_ppo.zip"
    assert specs["ppo", 0].model_sha == hashlib.sha256(b"default").hexdigest()[:12]
    assert specs["ppo", 1].model == f"seeds/{name}_ppo_seed1.zip"
    assert (specs["zero", 0].model, specs["zero", 0].model_sha) == ("", "")
    before = specs["ppo", 1].key()
    (tmp_path / "seeds" / f"{name}_ppo_seed1.zip").write_bytes(b"seed one, retrained")
    after = {(s.agent, s.seed): s for s in bm.cells(cfg)[0]}
    assert after["ppo", 1].key() != before  # a changed model is another cell: recomputed
    assert after["ppo", 0].key() == specs["ppo", 0].key() and after["zero", 1].key() == specs["zero", 1].key()
    rows = [{"env": ENV, "agent": "ppo", "seed": s.seed, "model": s.model} for s in after.values() if s.agent == "ppo"]
    assert bm.training_seeds(rows)[ENV, "ppo"].startswith("PPO: 1 per-seed models and the default model")
    assert bm.training_seeds(rows[:1])[ENV, "ppo"] == f"PPO: 1 training seed (the default model {name}_ppo.zip) " \
                                                      "under 1 evaluation seed"  # fmt: skip
    both = [{**r, "seed": k, "model": f"seeds/{name}_ppo_seed{k}.zip"} for k, r in enumerate(rows + rows)]
    want = "PPO: 4 training seeds (per-seed models seeds/) under 4 evaluation seeds"
    assert bm.training_seeds(both)[ENV, "ppo"] == want


def test_an_rl_cell_runs_the_per_seed_model(tmp_path):
    pytest.importorskip("stable_baselines3")
    import baselines

    name = ENV.split("/")[-1]
    shipped = baselines.MODELS_DIR / f"{name}_ppo.zip"
    (tmp_path / "a" / "seeds").mkdir(parents=True)
    (tmp_path / "b").mkdir()
    shutil.copy(shipped, tmp_path / "a" / "seeds" / f"{name}_ppo_seed1.zip")  # a's per-seed model is b's default
    shutil.copy(shipped, tmp_path / "b" / f"{name}_ppo.zip")
    res = {}
    for d in "ab":
        cfg = bm.parse_config({**TINY, "agents": ["ppo"], "seeds": [1], "episodes": 1, "conditions": {"nominal": [0]},
                               "models": str(tmp_path / d)})  # fmt: skip
        (spec,), _ = bm.cells(cfg)
        res[d] = bm.run_cell(spec)["episodes"][0]
    assert res["a"]["model"] == f"seeds/{name}_ppo_seed1.zip" and res["b"]["model"] == f"{name}_ppo.zip"
    assert res["a"]["model_sha"] == res["b"]["model_sha"] and res["a"]["J"] == res["b"]["J"]  # the same model
    cfg = bm.parse_config({**TINY, "agents": ["ppo"], "seeds": [1], "episodes": 1, "conditions": {"nominal": [0]},
                           "models": str(tmp_path / "a")})  # fmt: skip
    shutil.rmtree(tmp_path / "a" / "seeds")  # no per-seed model, no default model in this folder: skipped with a note
    (spec,), _ = bm.cells(cfg)
    res = bm.run_cell(spec)
    assert res["episodes"] == [] and "no ppo model" in res["notes"][0]


# ---------------------------------------------------------------------------------------------- the code's hash
def test_the_code_fingerprint_is_in_every_cell_and_follows_the_code_not_the_docs(tmp_path, monkeypatch):
    import subprocess
    import sys

    fp = bm.code_fingerprint()
    assert len(fp) == 16
    # the same in another interpreter with another hash seed (set literals are frozensets: their order varies)
    code = "from baselines import benchmark as bm; print(bm.code_fingerprint())"
    other = subprocess.run([sys.executable, "-c", code], cwd=bm._ROOT, capture_output=True, text=True, timeout=120,
                           check=True, env={**__import__("os").environ, "PYTHONHASHSEED": "12345"})  # fmt: skip
    assert other.stdout.strip() == fp
    cfg = bm.parse_config({**TINY, "agents": ["zero"], "conditions": {"nominal": [0]}})
    specs = bm.cells(cfg)[0]
    assert specs and all(s.code == fp for s in specs)
    assert bm.CellSpec.from_json(specs[0].to_json()) == specs[0]
    monkeypatch.setattr(bm, "code_fingerprint", lambda: "0123456789abcdef")
    assert [s.key() for s in bm.cells(cfg)[0]] != [s.key() for s in specs]  # other code: other cells
    monkeypatch.undo()

    # on a package of its own: docstrings, comments and layout do not count, code does
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    src = 'def f(x):\n    """Doc."""\n    return x + 1  # one\n\n\nS = {"a", "b", "c"}\n'
    monkeypatch.setattr(bm, "_ROOT", tmp_path)
    monkeypatch.setattr(bm, "CODE_PACKAGES", ("pkg",))

    def fingerprint(text):
        (pkg / "mod.py").write_text(text)
        bm.code_fingerprint.cache_clear()
        return bm.code_fingerprint()

    try:
        base = fingerprint(src)
        assert fingerprint(src.replace('"""Doc."""', '"""Another docstring."""').replace("# one", "# two")) == base
        assert fingerprint("\n\n" + src.replace("x + 1", "x+1")) == base
        (pkg / "README.md").write_text("docs")
        assert fingerprint(src) == base
        assert fingerprint(src.replace("x + 1", "x + 2")) != base
        assert fingerprint(src.replace('"c"', '"d"')) != base
        (pkg / "sub").mkdir()
        (pkg / "sub" / "new.py").write_text("Y = 1\n")
        assert fingerprint(src) != base  # a new module
    finally:
        bm.code_fingerprint.cache_clear()


# ------------------------------------------------------------------------------------------------- graded score
def _graded_episode(env_id, agent_name, **kwargs):
    """One nominal episode through :class:`GradedScore`, and the same episode's J without it."""
    from baselines.compare import initial_states, make_agents, rollout

    env = gym.make(env_id, **kwargs)
    agents, _ = make_agents(env, env_id, [agent_name])
    x0 = initial_states(env, 1, 0)[0]
    plain = rollout(env, agents[agent_name], x0, 0)
    graded = bm.GradedScore(gym.make(env_id, **kwargs))
    r = rollout(graded, agents[agent_name], x0, 0)
    assert r["J"] == plain["J"] and r["reached"] == plain["reached"]  # an observer: the same episode
    return r, graded.score(r), graded


def test_graded_score_of_the_brachiator_ranks_the_misses():
    """The zero action misses the bar by 0.136 m (the observation's gripper features say so too); the planned
    swing grasps it (done 100 %, miss 0); a push halves the zero action's miss."""
    r, score, env = _graded_episode("vsa_envs/Brachiation-v0", "zero")
    assert env.brachiator and r["failure"] == "missed_switch"
    assert score["progress"] == 0.0 and score["gripper_miss"] == pytest.approx(0.13618, abs=1e-4)
    # the same distance from the observation's (float32) gripper_dx, gripper_dy over the episode
    base = env.unwrapped
    ix = [list(base.observation_names).index(k) for k in ("gripper_dx", "gripper_dy")]
    obs, _ = env.reset(seed=0, options={"state": base.initial_state})
    closest = float(np.hypot(*obs[ix]))
    done = False
    while not done:
        obs, _, term, trunc, _ = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        closest, done = min(closest, float(np.hypot(*obs[ix]))), term or trunc
    assert env.score({**r, "reached": 0}) == {"progress": 0.0, "gripper_miss": pytest.approx(closest, abs=1e-6)}
    r, score, _ = _graded_episode("vsa_envs/Brachiation-v0", "oc_closed")
    assert r["reached"] == r["goal"] == 1 and score == {"progress": 1.0, "gripper_miss": 0.0}
    cell = bm.run_cell(bm.CellSpec("vsa_envs/Brachiation-v0", "zero", "push", 0.5, 0, 1))
    assert 0.05 < cell["episodes"][0]["gripper_miss"] < 0.1  # measured 0.082 m
    assert cell["episodes"][0]["progress"] == 0.0


def test_graded_score_of_a_ladder_is_the_bars_grasped_and_the_next_bars_miss():
    """A 4-bar ladder (BrachiationVSA-v0) that grasps nothing: done 0 %, the miss is to the first bar; grasps of
    some bars: the fraction done, the miss to the first bar not grasped (here from hand-made closest distances)."""
    r, score, env = _graded_episode("vsa_envs/BrachiationVSA-v0", "zero")
    assert r["goal"] == 4 and score["progress"] == 0.0 and 0.5 < score["gripper_miss"] < 0.8  # measured 0.673 m
    targets = env._targets
    assert len(targets) == 4 and len(set(targets)) == 4  # one bar (grasp) per swing
    env._closest = {targets[0]: 0.01, targets[1]: 0.02, targets[2]: 0.3}
    assert env.score({**r, "reached": 2, "failure": "missed_switch"}) == {"progress": 0.5, "gripper_miss": 0.3}
    assert env.score({**r, "reached": 4, "failure": None}) == {"progress": 1.0, "gripper_miss": 0.0}


def test_graded_score_of_the_hopper_and_of_a_tracking_task():
    r, score, env = _graded_episode("vsa_envs/HopperVSA-v0", "zero", n_hops=2)
    assert not env.brachiator and r["goal"] == 4 and r["failure"] is not None
    assert score["progress"] == r["reached"] / 4 and np.isnan(score["gripper_miss"])
    assert env.score({**r, "reached": 3})["progress"] == 0.75  # three of the four events (2 touchdowns, 2 lift-offs)
    r, score, env = _graded_episode(ENV, "zero")
    assert r["goal"] == 0 and r["failure"] is None and score["progress"] == 1.0 and np.isnan(score["gripper_miss"])
    env._steps = 25  # a failure a quarter into the horizon of 100 steps
    assert env.score({**r, "failure": "state_out_of_range"})["progress"] == 0.25


def _graded_rows():
    """Hand-made rows of a 4-bar brachiator: 2 seeds x 2 episodes of two agents that fail, one grasps more bars."""
    env = "vsa_envs/BrachiationVSA-v0"
    rows = []
    for agent, done, miss in (("sac", (0.25, 0.5, 0.25, 0.75), (0.03, 0.01, 0.02, 0.04)),
                              ("ppo", (0.0, 0.0, 0.0, 0.25), (0.2, 0.3, 0.25, 0.1))):  # fmt: skip
        for k, (p, m) in enumerate(zip(done, miss, strict=True)):
            rows.append({"env": env, "agent": agent, "condition": "nominal", "magnitude": 0.0, "label": "nominal",
                         "seed": k // 2, "episode": k % 2, "J": 100.0 + k, "success": 0.0, "reached": int(4 * p),
                         "goal": 4, "progress": p, "gripper_miss": m, "model": ""})  # fmt: skip
    return rows


def test_graded_score_is_aggregated_as_j_and_shown_in_the_report():
    rows = _graded_rows()
    summary = {r["agent"]: r for r in bm.summarise(rows, reps=300)}
    for agent in ("sac", "ppo"):
        rs = [r for r in rows if r["agent"] == agent]
        for col, key in bm.GRADED:
            want = stats.estimate(np.array([[r[col] for r in rs[:2]], [r[col] for r in rs[2:]]]), reps=300)
            got = summary[agent]
            assert (got[key], got[f"{key}_low"], got[f"{key}_high"]) == (want.iqm, want.low, want.high)
    assert summary["sac"]["progress"] == pytest.approx(0.375) and summary["ppo"]["progress"] == 0.0
    assert summary["sac"]["miss"] == pytest.approx(0.025) and summary["ppo"]["miss"] == pytest.approx(0.225)
    sweeps = bm.sweep_summary(rows, {}, reps=300)
    md = bm.report(list(summary.values()), ["sac", "ppo"], sweeps=sweeps)
    assert "Graded score (ranks the agents that fail" in md and "### Per condition: graded score" in md
    line = next(x for x in md.splitlines() if x.startswith("| nominal | - |"))
    assert "· done 38 % · miss 0.025 m |" in line and "· done 0 % · miss 0.225 m |" in line
    line = next(x for x in md.splitlines() if x.startswith("| nominal | done"))
    assert line.startswith("| nominal | done 38 % [") and "· miss 0.025 [" in line
    # a tracking task (no switches) has no graded table; rows of an older run (no columns) give nan
    plain = bm.report(bm.summarise(_rows(), reps=50), ["oc_closed", "zero"])
    assert "graded score" not in plain and "done" not in plain
    assert np.isnan(bm.graded_estimates([{"seed": 0, "condition": "c", "magnitude": 0, "episode": 0}])["progress"])


def test_the_episodes_csv_has_the_graded_score(one_worker):
    rows = bm.read_episodes_csv(one_worker / "episodes.csv")
    assert all(r["progress"] == 1.0 and np.isnan(r["gripper_miss"]) for r in rows)  # the pendulum never fails here
    md = (one_worker / "report.md").read_text()
    assert "graded score" not in md  # a tracking task: success and J rank it
