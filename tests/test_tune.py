"""Hyperparameter search (baselines.tune) and per-seed training with learning curves (baselines.train)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from baselines.hyperparams import ALGOS, config_for, registered_env_ids  # noqa: E402
from baselines.train import (  # noqa: E402
    CURVE_EVAL_SEED,
    evaluate_cost,
    model_path,
    train,  # noqa: E402
)
from baselines.train import main as train_main  # noqa: E402

ENV = "vsa_envs/PendulumVSA-v0"
TUNING = Path(__file__).resolve().parents[1] / "baselines" / "tuning"
TINY_PPO = {"n_steps": 32, "batch_size": 32, "n_epochs": 1}  # 4 envs x 32 steps per update


@pytest.mark.parametrize("algo", ALGOS)
def test_search_space_maps_to_config_fields(algo):
    from baselines.tune import SEARCH_SPACES, to_overrides

    point = {k: (v[1][0] if v[0] == "categorical" else v[1]) for k, v in SEARCH_SPACES[algo].items()}
    cfg = config_for(ENV, algo, **to_overrides(algo, point))  # every name is a config field
    assert cfg.net_arch == (64, 64)
    if algo == "sac":
        assert cfg.gradient_steps == cfg.train_freq == point["train_freq"]


@pytest.mark.parametrize("env_id", registered_env_ids())
@pytest.mark.parametrize("algo", ALGOS)
def test_trial_zero_is_the_hand_set_config(env_id, algo):
    """The hand-set config is a point of the space, so trial 0 measures it (no field is left to the sampler)."""
    from baselines.tune import SEARCH_SPACES, _defaults_as_params, to_overrides

    point = _defaults_as_params(env_id, algo)
    assert set(point) == set(SEARCH_SPACES[algo])
    assert config_for(env_id, algo, **to_overrides(algo, point)) == config_for(env_id, algo)


def test_study_runs_resumes_and_records(tmp_path):
    pytest.importorskip("optuna")
    from baselines.tune import main

    # SAC with 200 steps: before learning_starts (500 or 1000), so the trials are seconds (PPO's rollouts are 4096);
    # on SB3 (the shipped config trains on SBX, an extra the tests do not need)
    argv = ["--env", ENV, "--algo", "sac", "--trials", "2", "--timesteps", "200", "--evaluations", "2",
            "--eval-episodes", "1", "--out", str(tmp_path), "--storage", f"sqlite:///{tmp_path / 's.db'}",
            "--set", "impl=sb3"]  # fmt: skip
    assert main(argv) == 0
    rec = json.loads((tmp_path / "PendulumVSA-v0_sac.json").read_text())
    assert [t["number"] for t in rec["trials"]] == [0, 1]
    assert rec["trials"][0]["hand_set"] and rec["trials"][0]["params"]["learning_rate"] == 1e-3
    values = [t["value"] for t in rec["trials"]]
    assert rec["best"]["value"] == min(values) and rec["hand_set_value"] == values[0]
    assert set(rec["trials"][0]["intermediate"]) == {"1", "2"}
    assert rec["trials"][0]["intermediate"]["2"] == values[0]  # the value is the last evaluation
    assert "| PendulumVSA-v0_sac | 2 / 0 / 0 | 200 | 1 |" in (tmp_path / "summary.md").read_text()
    assert main([*argv[:5], "3", *argv[6:]]) == 0  # resumes the stored study: one more trial
    rec = json.loads((tmp_path / "PendulumVSA-v0_sac.json").read_text())
    assert len(rec["trials"]) == 3 and rec["trials"][0]["value"] == values[0]


def test_a_trial_on_two_seeds_is_their_mean_and_fixed_settings_reach_every_trial(tmp_path):
    pytest.importorskip("optuna")
    from baselines.tune import main

    argv = ["--env", ENV, "--algo", "sac", "--trials", "2", "--timesteps", "200", "--evaluations", "2",
            "--eval-episodes", "1", "--out", str(tmp_path), "--storage", f"sqlite:///{tmp_path / 's.db'}",
            "--seeds-per-trial", "2", "--set", "buffer_size=5000", "--set", "impl=sb3"]  # fmt: skip
    assert main(argv) == 0
    rec = json.loads((tmp_path / "PendulumVSA-v0_sac.json").read_text())
    assert rec["budget"]["seeds_per_trial"] == 2 and rec["budget"]["fixed"] == {"buffer_size": 5000, "impl": "sb3"}
    for t in rec["trials"]:
        a, b = t["seed_values"]
        assert a != b  # two trainings (untrained within 200 steps: two initial policies)
        assert t["value"] == pytest.approx((a + b) / 2, rel=1e-15)
        # each seed's two evaluations, in turn: the value of seed k is its last (step 2 k + 2)
        assert set(t["intermediate"]) == {"1", "2", "3", "4"}
        assert (t["intermediate"]["2"], t["intermediate"]["4"]) == (a, b)
    with pytest.raises(SystemExit):  # a fixed field the search samples
        main([*argv, "--set", "gamma=0.99"])


@pytest.mark.parametrize("path", sorted(TUNING.glob("*.json")), ids=lambda p: p.stem)
def test_shipped_configs_use_their_studies_adopted_config(path):
    """baselines/hyperparams.py carries the configuration each study adopts (its best trial, or the hand-set
    trial 0 where the best lost at the final budget; copied by hand: this keeps them equal)."""
    from baselines.tune import adopted_overrides

    rec = json.loads(path.read_text())
    cfg = config_for(rec["env"], rec["algo"])
    later = set(rec.get("superseded", {}).get("fields", ()))  # chosen since, by longer trainings (the record says why)
    assert all(rec["superseded"][k] for k in ("by", "why")) if later else True
    for name, value in adopted_overrides(rec).items():
        if name in later:
            assert getattr(cfg, name) != (tuple(value) if isinstance(value, list) else value), name
            continue
        got = getattr(cfg, name)
        assert (list(got) if isinstance(got, tuple) else got) == value, name
    sel = rec.get("selection")
    if sel:  # the evidence: trainings of the best trial's config at the final budget
        assert sel["adopted"] in ("best", "hand_set") and sel["validation"]
        assert all(v["hyperparams"][k] == rec["best"]["overrides"][k] for v in sel["validation"]
                   for k in rec["best"]["overrides"])  # fmt: skip


def test_select_records_the_choice(tmp_path):
    from baselines.tune import adopted_overrides, select

    rec = {"env": ENV, "algo": "ppo", "budget": {"timesteps": 1, "eval_episodes": 1, "wall_s": 0, "command": "c"},
           "hand_set_value": 2.0, "best": {"number": 1, "value": 1.0, "overrides": {"gamma": 0.95}},
           "trials": [{"number": 0, "state": "COMPLETE", "value": 2.0, "hand_set": True, "params": {"gamma": 0.98}},
                      {"number": 1, "state": "COMPLETE", "value": 1.0, "params": {"gamma": 0.95}}]}  # fmt: skip
    path = tmp_path / "PendulumVSA-v0_ppo.json"
    path.write_text(json.dumps(rec))
    assert adopted_overrides(rec) == {"gamma": 0.95}
    val = [{"seed": 0, "total_timesteps": 9, "eval_cost_mean": 3.0, "eval_cost_std": 0.5}]
    out = select(path, "hand_set", "lost.", val)
    assert adopted_overrides(out) == {"gamma": 0.98} and json.loads(path.read_text())["selection"]["validation"] == val
    text = (tmp_path / "summary.md").read_text()
    assert "| hand-set |" in text and "seed 0, 9 steps: J 3 ± 0.5" in text
    with pytest.raises(ValueError):
        select(path, "other", "", val)


def test_per_seed_training_writes_model_and_learning_curve(tmp_path):
    model, rec = train(ENV, "ppo", 256, seed=1, out=tmp_path, eval_episodes=1, per_seed=True, curve_points=2,
                       curve_episodes=1, **TINY_PPO)  # fmt: skip
    assert rec["file"] == "seeds/PendulumVSA-v0_ppo_seed1.zip" and (tmp_path / rec["file"]).exists()
    assert not model_path(ENV, "ppo", tmp_path).exists()  # only seed 0 is also the default model
    lines = (tmp_path / rec["curve"]).read_text().splitlines()
    assert lines[0] == "timesteps,J_mean,J_std,episodes"
    rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    assert rows[:, 0].tolist() == [0, 128, 256] and rows[:, 3].tolist() == [1, 1, 1]
    assert rows[-1, 1] == pytest.approx(evaluate_cost(model, ENV, 1, seed=CURVE_EVAL_SEED)[0], rel=1e-12)


def test_seeds_cli_writes_each_seed_and_seed_zero_as_default(tmp_path):
    argv = ["--env", ENV, "--algo", "ppo", "--seeds", "0", "1", "--timesteps", "128", "--eval-episodes", "1",
            "--curve-points", "1", "--curve-episodes", "1", "--out", str(tmp_path), "--no-progress"]  # fmt: skip
    import baselines.hyperparams as hp

    old = hp.OVERRIDES[ENV]
    hp.OVERRIDES[ENV] = {**old, "ppo": {**old.get("ppo", {}), **TINY_PPO}}
    try:
        assert train_main(argv) == 0
    finally:
        hp.OVERRIDES[ENV] = old
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    names = {"seeds/PendulumVSA-v0_ppo_seed0.zip", "seeds/PendulumVSA-v0_ppo_seed1.zip", "PendulumVSA-v0_ppo.zip"}
    assert set(manifest) == names and all((tmp_path / n).exists() for n in names)
    import baselines

    default = baselines.load(ENV, "ppo", tmp_path / "PendulumVSA-v0_ppo.zip").policy.state_dict()
    seed0 = baselines.load(ENV, "ppo", tmp_path / "seeds/PendulumVSA-v0_ppo_seed0.zip").policy.state_dict()
    assert all(np.array_equal(default[k].numpy(), seed0[k].numpy()) for k in seed0)
    assert manifest["seeds/PendulumVSA-v0_ppo_seed1.zip"]["command"].endswith(
        f"--seeds 1 --timesteps 128 --curve-points 1 --out {tmp_path}"
    )
    assert manifest["PendulumVSA-v0_ppo.zip"]["seed"] == 0


def test_manifest_records_match_the_shipped_files_and_configs():
    """Every record of the shipped manifest names a file that exists; a per-seed model's hyperparameters are
    config_for's (less the budget, which a command may cut): the seeds of one (env, algo) are one config."""
    import baselines

    manifest = json.loads((baselines.MODELS_DIR / "manifest.json").read_text())
    for name, rec in manifest.items():
        assert (baselines.MODELS_DIR / name).exists(), name
        if name.startswith("seeds/"):
            assert name == f"seeds/{rec['env'].split('/')[-1]}_{rec['algo']}_seed{rec['seed']}.zip"
            want = {k: (list(v) if isinstance(v, tuple) else v)
                    for k, v in vars(config_for(rec["env"], rec["algo"])).items() if k != "total_timesteps"}
            got = {k: v for k, v in rec["hyperparams"].items() if k in want}
            assert got == {k: v for k, v in want.items() if k in rec["hyperparams"]}, name  # fmt: skip
