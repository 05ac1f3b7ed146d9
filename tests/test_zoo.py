"""baselines.zoo: the RL Baselines3 Zoo YAML files equal baselines.hyperparams, are up to date, and the zoo
(rl_zoo3, where installed) builds the same SB3 model and env from them, and trains."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

yaml = pytest.importorskip("yaml")

from baselines import zoo  # noqa: E402
from baselines.hyperparams import ALGOS, config_for, registered_env_ids  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "baselines" / "zoo"


def _load(algo: str) -> dict:
    return yaml.safe_load((SHIPPED / f"{algo}.yml").read_text())


def _wrappers(cfg) -> list[tuple[str, dict]]:
    """The training wrappers of baselines.train.make_train_env, innermost first."""
    out = [("baselines.train.PerturbInitialState", {"q_std": cfg.init_q_std, "qdot_std": cfg.init_qdot_std})]
    if cfg.energy_shaping:
        out.append(("baselines.train.PotentialShaping", {"gamma": cfg.gamma, "gripper_weight": cfg.gripper_shaping,
                                                         "energy_weight": cfg.energy_shaping}))
    elif cfg.gripper_shaping:
        out.append(("baselines.train.GripperShaping", {"weight": cfg.gripper_shaping, "gamma": cfg.gamma}))
    return [*out, ("baselines.train.ScaleReward", {"scale": cfg.reward_scale})]


@pytest.mark.parametrize("algo", ALGOS)
def test_shipped_yaml_equals_config_for(algo):
    data = _load(algo)
    assert list(data) == registered_env_ids()
    assert (SHIPPED / f"{algo}.yml").read_text().startswith("# RL Baselines3 Zoo")  # the header comment
    for env_id, entry in data.items():
        cfg = config_for(env_id, algo)
        kw = cfg.sb3_kwargs()
        policy_kwargs = kw.pop("policy_kwargs")
        assert entry["n_timesteps"] == cfg.total_timesteps
        assert entry["policy"] == "MlpPolicy"
        assert entry["n_envs"] == cfg.n_envs
        for key, value in kw.items():
            assert entry[key] == value, (env_id, key)
            assert type(entry[key]) is type(value), (env_id, key)  # 0.0003 stays a float, "auto" a string
        assert entry["policy_kwargs"].startswith(f"dict(net_arch={list(cfg.net_arch)}")
        assert eval(entry["policy_kwargs"]) == policy_kwargs  # as the zoo reads it
        assert [next(iter(w.items())) for w in entry["env_wrapper"]] == _wrappers(cfg)
        extra = set(entry) - set(kw) - {"n_timesteps", "policy", "n_envs", "policy_kwargs", "env_wrapper"}
        assert not extra, (env_id, extra)


def test_zoo_hyperparams_brachiation_has_shaping_pendulum_not():
    names = lambda e: [next(iter(w)) for w in e["env_wrapper"]]
    assert "baselines.train.GripperShaping" in names(zoo.zoo_hyperparams("vsa_envs/Brachiation-v0", "ppo"))
    pend = zoo.zoo_hyperparams("vsa_envs/PendulumVSA-v0", "sac")
    assert names(pend) == ["baselines.train.PerturbInitialState", "baselines.train.ScaleReward"]
    assert pend["env_wrapper"][-1]["baselines.train.ScaleReward"] == {"scale": 0.01}
    assert pend["policy_kwargs"] == "dict(net_arch=[64, 64])"  # the shipped models' (SBX, baselines.long_run)
    hop = zoo.zoo_hyperparams("vsa_envs/HopperVSA-v0", "ppo")
    assert hop["policy_kwargs"] == "dict(net_arch=[64, 64], log_std_init=-2.0)"


def test_shipped_files_up_to_date(capsys):
    assert zoo.stale_zoo_files(SHIPPED) == []
    assert zoo.main(["--check", "--out", str(SHIPPED)]) == 0


def test_check_flags_stale_and_missing(tmp_path):
    zoo.write_zoo_files(tmp_path)
    assert zoo.main(["--check", "--out", str(tmp_path)]) == 0
    (tmp_path / "ppo.yml").write_text((tmp_path / "ppo.yml").read_text().replace("n_epochs: 10", "n_epochs: 11"))
    (tmp_path / "sac.yml").unlink()
    assert set(zoo.stale_zoo_files(tmp_path)) == {tmp_path / "ppo.yml", tmp_path / "sac.yml"}
    assert zoo.main(["--check", "--out", str(tmp_path)]) == 1


def _chain(env) -> list[str]:
    """Wrapper class names from the outside in."""
    names = []
    while hasattr(env, "env"):
        names.append(type(env).__name__)
        env = env.env
    return names


def _zoo_model(algo: str, env_id: str, log_folder: Path):
    """The model and env rl_zoo3's ExperimentManager builds from the shipped file (as rl_zoo3.train does)."""
    pytest.importorskip("rl_zoo3")
    from rl_zoo3.exp_manager import ExperimentManager

    registered_env_ids()  # as rl_zoo3.train's --gym-packages vsa_envs
    args = argparse.Namespace(algo=algo, env=env_id)
    em = ExperimentManager(
        args, algo, env_id, str(log_folder), eval_freq=-1, seed=0, verbose=0, device="cpu",
        config=str(SHIPPED / f"{algo}.yml"),
    )  # fmt: skip
    model, saved = em.setup_experiment()
    return em, model, saved


@pytest.fixture
def one_torch_thread():
    """torch on one thread, as baselines.train and rl_zoo3.train --num-threads 1 (two run ~10x slower here)."""
    torch = pytest.importorskip("torch")
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _weights(model) -> dict:
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


def _assert_same_weights(a: dict, b: dict) -> None:
    import torch

    assert list(a) == list(b)
    for k in a:
        assert torch.equal(a[k], b[k]), k


@pytest.mark.parametrize(
    ("algo", "env_id"),
    [("ppo", "vsa_envs/PendulumVSA-v0"), ("sac", "vsa_envs/PendulumVSA-v0"), ("ppo", "vsa_envs/Brachiation-v0")],
)
def test_rl_zoo_builds_the_same_model(algo, env_id, tmp_path, one_torch_thread):
    """rl_zoo3's ExperimentManager on the shipped file: the SB3 settings and the env's wrappers of
    config_for, and (seed 0) the initial weights and first observations of baselines.train's model; on
    PendulumVSA-v0 also the weights after a little training (PPO: one rollout and its epochs; SAC: 50 updates)."""
    pytest.importorskip("stable_baselines3")
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.monitor import Monitor

    from baselines.train import GripperShaping, PerturbInitialState, ScaleReward, make_train_env

    em, model, _ = _zoo_model(algo, env_id, tmp_path)
    cfg = config_for(env_id, algo)
    assert em.n_timesteps == cfg.total_timesteps
    assert model.n_envs == cfg.n_envs
    assert isinstance(model, PPO if algo == "ppo" else SAC)
    assert model.lr_schedule(1.0) == model.lr_schedule(0.0) == cfg.learning_rate
    assert model.gamma == cfg.gamma
    assert model.batch_size == cfg.batch_size
    assert model.policy.net_arch == list(cfg.net_arch)
    if algo == "ppo":
        assert (model.n_steps, model.n_epochs, model.gae_lambda) == (cfg.n_steps, cfg.n_epochs, cfg.gae_lambda)
        assert model.clip_range(1.0) == cfg.clip_range and model.ent_coef == cfg.ent_coef
    else:
        assert (model.buffer_size, model.learning_starts, model.tau) == (
            cfg.buffer_size, cfg.learning_starts, cfg.tau)  # fmt: skip
        assert model.train_freq.frequency == cfg.train_freq and model.gradient_steps == cfg.gradient_steps
    assert model.use_sde == cfg.use_sde

    # the wrappers, with our values: ScaleReward(GripperShaping?(PerturbInitialState(Monitor(env))))
    env0 = model.env.envs[0]
    want = ["ScaleReward", *(["GripperShaping"] if cfg.gripper_shaping else []), "PerturbInitialState", "Monitor"]
    assert _chain(env0)[: len(want)] == want
    assert isinstance(env0, ScaleReward) and env0.scale == cfg.reward_scale
    inner = env0.env
    if cfg.gripper_shaping:
        assert isinstance(inner, GripperShaping) and (inner.weight, inner.gamma) == (cfg.gripper_shaping, cfg.gamma)
        inner = inner.env
    assert isinstance(inner, PerturbInitialState) and inner.std == (cfg.init_q_std, cfg.init_qdot_std)
    assert isinstance(inner.env, Monitor)

    # baselines.train's model with the same seed, built after the zoo's has trained (both seed the global RNGs
    # when built, and training draws from them)
    train = env_id == "vsa_envs/PendulumVSA-v0"
    n = cfg.n_envs * cfg.n_steps if algo == "ppo" else cfg.learning_starts + 50
    zoo_w0, zoo_obs = _weights(model), model.env.reset()
    if train:
        model.learn(n)
    zoo_w1 = _weights(model)
    model.env.close()
    ours_env = make_train_env(env_id, cfg, seed=0)
    ours = (PPO if algo == "ppo" else SAC)("MlpPolicy", ours_env, seed=0, device="cpu", **cfg.sb3_kwargs())
    _assert_same_weights(zoo_w0, _weights(ours))
    np.testing.assert_array_equal(zoo_obs, ours_env.reset())
    if train:
        ours.learn(n)
        assert any(not torch.equal(zoo_w0[k], zoo_w1[k]) for k in zoo_w0)  # it did train
        _assert_same_weights(zoo_w1, _weights(ours))
    ours_env.close()


@pytest.mark.parametrize("algo", ["ppo", pytest.param("sac", marks=pytest.mark.slow)])
def test_rl_zoo_train_cli_runs(algo, tmp_path):
    """``python -m rl_zoo3.train`` with the shipped file trains a tiny budget to the end and saves the model
    (~15 s each on 2 busy cores, most of it the zoo's imports; SAC's is marked slow)."""
    pytest.importorskip("rl_zoo3")
    n = 2048 if algo == "ppo" else 1200  # PPO: one rollout (4 x 1024) and its 10 epochs; SAC: 200 updates
    cmd = [
        sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", "vsa_envs/PendulumVSA-v0",
        "--gym-packages", "vsa_envs", "--conf-file", str(SHIPPED / f"{algo}.yml"), "-n", str(n),
        "--eval-freq", "-1", "--log-folder", str(tmp_path), "--seed", "0", "--device", "cpu", "--num-threads", "1",
    ]  # fmt: skip
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    run = tmp_path / algo / "vsa_envs-PendulumVSA-v0_1"
    assert (run / "vsa_envs-PendulumVSA-v0.zip").is_file()
    assert "baselines.train.ScaleReward" in (run / "vsa_envs-PendulumVSA-v0" / "config.yml").read_text()
