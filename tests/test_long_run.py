"""``baselines.long_run``: resumable trainings that keep the best model by held-out success and J."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from baselines.long_run import Evaluation, plateau, run, run_dir


def _ev(t: int, J: float, success: float = 0.0) -> Evaluation:
    return Evaluation(t, J, 0.0, success, 0.0, 5)


def test_the_best_model_is_chosen_by_success_first_then_cost() -> None:
    assert _ev(1, 50.0, 0.6).better_than(_ev(2, 10.0, 0.5))
    assert _ev(1, 9.0, 0.5).better_than(_ev(2, 10.0, 0.5))
    assert not _ev(1, 10.0, 0.5).better_than(_ev(2, 10.0, 0.5))
    assert _ev(1, 1e9).better_than(None)


def test_the_plateau_test_compares_the_mean_of_the_last_fifth_with_the_fifth_before() -> None:
    curve = [_ev(0, 100.0), _ev(500, 50.0), _ev(700, 21.0), _ev(800, 19.0), _ev(900, 19.5), _ev(1000, 19.1)]
    p = plateau(curve, 1000)
    # before: (21 + 19) / 2 = 20 at 700 and 800; last: (19.5 + 19.1) / 2 = 19.3 at 900 and 1000
    assert p["plateau"] is True and p["relative_improvement"] == pytest.approx(0.7 / 20.0, rel=1e-12)
    assert p["J_mean_before"] == 20.0 and p["J_mean_last"] == pytest.approx(19.3, rel=1e-15)
    assert p["evaluations"] == [2, 2]
    # the interval: 1.96 hypot(se_before, se_last) / 20, each se the evaluations' std (ddof 1) / sqrt(2)
    se0, se1 = abs(21.0 - 19.0) / 2.0, abs(19.5 - 19.1) / 2.0
    half = 1.96 * float(np.hypot(se0, se1)) / 20.0
    assert p["improvement_ci95"] == pytest.approx([0.035 - half, 0.035 + half], rel=1e-12)
    p = plateau([*curve[:-1], _ev(1000, 15.0)], 1000)
    assert p["plateau"] is False and p["relative_improvement"] == pytest.approx(2.75 / 20.0, rel=1e-12)
    assert plateau(curve[:3], 1000)["plateau"] is None  # not at the budget yet


def test_one_good_evaluation_in_a_noisy_flat_curve_is_not_progress() -> None:
    """Evaluations that scatter around a flat mean: the best of the last fifth beats the fifth's first evaluation
    by 30 %, which the old test (best against the window's start) read as progress; the window means are equal."""
    J = [10.0, 13.0, 7.0, 10.0, 13.0, 10.0, 7.0, 10.0]
    curve = [_ev(t, j) for t, j in zip(range(650, 1001, 50), J, strict=True)]
    p = plateau(curve, 1000)
    assert p["plateau"] is True and p["relative_improvement"] == 0.0
    lo, hi = p["improvement_ci95"]
    assert lo < 0.0 < hi
    # one evaluation per window: its own spread over the episodes gives the standard error
    p = plateau([Evaluation(800, 10.0, 4.0, 0.0, 0.0, 16), Evaluation(1000, 9.0, 2.0, 0.0, 0.0, 4)], 1000)
    assert p["relative_improvement"] == pytest.approx(0.1, rel=1e-12)
    assert p["improvement_ci95"][1] - 0.1 == pytest.approx(1.96 * float(np.hypot(1.0, 1.0)) / 10.0, rel=1e-12)


def test_a_run_resumes_where_it_stopped_and_keeps_its_best_checkpoint(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    kw = dict(out=tmp_path, eval_every=128, eval_episodes=1, say=lambda s: None, n_envs=1, n_steps=64,
              batch_size=64, n_epochs=1)
    meta = run("vsa_envs/PendulumTrack-v0", "ppo", 0, 128, **kw)
    folder = run_dir(tmp_path, "vsa_envs/PendulumTrack-v0", "ppo", 0)
    assert meta["timesteps_done"] == 128 and [e["timesteps"] for e in meta["curve"]] == [0, 128]
    assert {p.name for p in folder.iterdir()} >= {"best.zip", "latest.zip", "curve.csv", "run.json"}
    meta = run("vsa_envs/PendulumTrack-v0", "ppo", 0, 256, **kw)  # the same command with a larger budget resumes
    assert [e["timesteps"] for e in meta["curve"]] == [0, 128, 256]
    assert json.loads((folder / "run.json").read_text())["timesteps_done"] == 256
    best = min((e for e in meta["curve"]), key=lambda e: (-e["success"], e["J_mean"]))
    assert meta["best"] == best and meta["plateau"]["plateau"] is not None
    assert len((folder / "curve.csv").read_text().splitlines()) == 4
    assert [s["from_timesteps"] for s in meta["stages"]] == [0]  # one stage: the same settings resumed


@pytest.mark.parametrize("vec_env", ["dummy", "native"])
def test_a_capture_radius_curriculum_reaches_the_training_envs_only(vec_env: str) -> None:
    """``capture_radius`` (training only) widens the training envs' grasp disc; the evaluation env is the
    registered one (5 cm on Brachiation-v0)."""
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym

    from baselines.hyperparams import config_for
    from baselines.train import make_train_env

    cfg = config_for("vsa_envs/Brachiation-v0", "ppo", n_envs=2, capture_radius=0.15)
    assert "capture_radius" not in cfg.sb3_kwargs()
    env = make_train_env("vsa_envs/Brachiation-v0", cfg, 0, vec_env)
    radii = env.get_attr("model") if vec_env == "dummy" else None
    if vec_env == "dummy":
        assert [m.params.capture_radius for m in radii] == [0.15, 0.15]
    else:  # the wrappers' .venv down to the package's vector env
        inner = env
        while not hasattr(inner, "template"):
            inner = inner.venv
        assert inner.template.model.params.capture_radius == 0.15
    env.close()
    assert gym.make("vsa_envs/Brachiation-v0").unwrapped.model.params.capture_radius == 0.05


@pytest.mark.parametrize("vec_env", ["dummy", "native"])
def test_fewer_hops_reach_the_training_envs_only_and_log_std_init_the_policy(vec_env: str) -> None:
    """``n_hops`` (training only) sets the hopper's training episodes' hops; the evaluations keep the benchmark's
    (``baselines.compare.ENV_KWARGS``: 10). ``log_std_init`` is PPO's policy keyword, passed only when set."""
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym

    from baselines.hyperparams import config_for
    from baselines.train import make_train_env, train_env_kwargs

    cfg = config_for("vsa_envs/HopperVSA-v0", "ppo", n_envs=2, n_hops=3, log_std_init=-2.0)
    kw = cfg.sb3_kwargs()
    assert "n_hops" not in kw and "log_std_init" not in kw and kw["policy_kwargs"]["log_std_init"] == -2.0
    unset = config_for("vsa_envs/HopperVSA-v0", "ppo", n_hops=0, log_std_init=0.0)  # (the shipped config sets both)
    assert "log_std_init" not in unset.sb3_kwargs()["policy_kwargs"]
    assert train_env_kwargs(cfg) == {"n_hops": 3} and train_env_kwargs(unset) == {}
    env = make_train_env("vsa_envs/HopperVSA-v0", cfg, 0, vec_env)
    if vec_env == "dummy":
        assert env.get_attr("n_hops") == [3, 3]
    else:
        inner = env
        while not hasattr(inner, "template"):
            inner = inner.venv
        assert inner.template.n_hops == 3
    env.close()
    assert gym.make("vsa_envs/HopperVSA-v0").unwrapped.n_hops == 100


def test_a_resumed_run_with_other_settings_records_its_stage(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    kw = dict(out=tmp_path, eval_every=128, eval_episodes=1, say=lambda s: None, n_envs=1, n_steps=64,
              batch_size=64, n_epochs=1)
    run("vsa_envs/PendulumTrack-v0", "ppo", 0, 128, **kw)
    meta = run("vsa_envs/PendulumTrack-v0", "ppo", 0, 256, **{**kw, "ent_coef": 0.01})
    assert [(s["from_timesteps"], s["overrides"].get("ent_coef")) for s in meta["stages"]] == [(0, None), (128, 0.01)]


def test_a_fewer_hops_stage_resumes_on_the_full_task(tmp_path) -> None:
    """A hop curriculum: a stage of 1-hop training episodes, then the env's own; the observation space's bounds
    change with the hops (the phase index), its shape does not, and the run resumes on it (it raised before)."""
    pytest.importorskip("stable_baselines3")
    kw = dict(out=tmp_path, eval_every=128, eval_episodes=1, say=lambda s: None, n_envs=1, n_steps=64,
              batch_size=64, n_epochs=1)
    run("vsa_envs/HopperVSA-v0", "ppo", 0, 128, **{**kw, "n_hops": 1})
    meta = run("vsa_envs/HopperVSA-v0", "ppo", 0, 256, **{**kw, "n_hops": 3})
    assert meta["timesteps_done"] == 256
    assert [(s["from_timesteps"], s["overrides"]["n_hops"]) for s in meta["stages"]] == [(0, 1), (128, 3)]


def test_shipping_a_run_copies_its_best_model_and_records_it(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    from baselines.long_run import ship

    kw = dict(out=tmp_path / "runs", eval_every=128, eval_episodes=1, say=lambda s: None, n_envs=1, n_steps=64,
              batch_size=64, n_epochs=1)
    meta = run("vsa_envs/PendulumTrack-v0", "ppo", 3, 128, **kw)
    folder = run_dir(tmp_path / "runs", "vsa_envs/PendulumTrack-v0", "ppo", 3)
    rec = ship(folder, tmp_path / "models", eval_episodes=1)
    assert (tmp_path / "models" / "PendulumTrack-v0_ppo.zip").read_bytes() == (folder / "best.zip").read_bytes()
    manifest = json.loads((tmp_path / "models" / "manifest.json").read_text())
    assert manifest["PendulumTrack-v0_ppo.zip"] == rec and rec["seed"] == 3
    assert rec["long_run"]["best"] == meta["best"] and rec["total_timesteps"] == meta["best"]["timesteps"]
    assert (tmp_path / "models" / "manifest.md").exists()
    rec = ship(folder, tmp_path / "models", eval_episodes=1, as_seed=True)
    assert rec["file"] == "seeds/PendulumTrack-v0_ppo_seed3.zip" and (tmp_path / "models" / rec["file"]).exists()


def test_an_sbx_run_ships_one_export_as_its_per_seed_and_default_model(tmp_path) -> None:
    """An SBX checkpoint ships exported to SB3; shipped twice (per seed, then as the default) it is one file, so the
    benchmark counts one training seed behind both (an SB3 zip's bytes carry the time it was written)."""
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("sbx")
    from baselines.long_run import ship

    kw = dict(out=tmp_path / "runs", eval_every=64, eval_episodes=1, say=lambda s: None, impl="sbx", net_arch=[8, 8],
              learning_starts=32)
    run("vsa_envs/PendulumTrack-v0", "sac", 2, 64, **kw)
    folder = run_dir(tmp_path / "runs", "vsa_envs/PendulumTrack-v0", "sac", 2)
    seed = ship(folder, tmp_path / "models", eval_episodes=1, as_seed=True)
    time.sleep(2.1)  # past the zip's 2 s time stamps: a second export would differ in its bytes
    default = ship(folder, tmp_path / "models", eval_episodes=1)
    assert (tmp_path / "models" / default["file"]).read_bytes() == (tmp_path / "models" / seed["file"]).read_bytes()
    assert default["trained_with"] == "sbx" and default["eval_cost_mean"] == seed["eval_cost_mean"]


def test_replateau_skips_a_folder_without_a_run(tmp_path, capsys) -> None:
    pytest.importorskip("stable_baselines3")
    from baselines.long_run import main

    assert main(["--replateau", str(tmp_path)]) == 0
    assert "no run.json" in capsys.readouterr().out


def test_set_items_parse_as_json_where_they_are_json() -> None:
    from baselines.hyperparams import parse_settings

    assert parse_settings(["n_envs=16", "net_arch=[64,64]", "impl=sbx", "capture_radius=0.15"]) == {
        "n_envs": 16, "net_arch": [64, 64], "impl": "sbx", "capture_radius": 0.15}
    with pytest.raises(ValueError, match="KEY=VALUE"):
        parse_settings(["n_envs"])
