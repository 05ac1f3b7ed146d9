"""Stable-Baselines3 baselines (SAC, PPO) for every registered env, and the shipped models.

* :mod:`baselines.hyperparams`: every hyperparameter, one frozen dataclass per algorithm.
* :mod:`baselines.train`: ``python -m baselines.train --env ID --algo sac|ppo ...``.
* :func:`load`: a shipped model (``baselines/models/<EnvName>_<algo>.zip``).
"""

from __future__ import annotations

from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent / "models"

__all__ = ["MODELS_DIR", "load", "shipped_model_path"]


def shipped_model_path(env_id: str, algo: str) -> Path:
    """Path of the shipped zip for ``env_id`` (``vsa_envs/<EnvName>``) and ``algo``."""
    return MODELS_DIR / f"{env_id.split('/')[-1]}_{algo.lower()}.zip"


def load(env_id: str, algo: str, path: str | Path | None = None):
    """Load a shipped (or the given) SB3 model on the CPU, without an env."""
    import torch
    from stable_baselines3 import PPO, SAC

    torch.set_num_threads(1)
    cls = {"sac": SAC, "ppo": PPO}[algo.lower()]
    path = Path(path) if path is not None else shipped_model_path(env_id, algo)
    if not path.exists():
        raise FileNotFoundError(
            f"no model at {path}; train one with python -m baselines.train --env {env_id} --algo {algo}"
        )
    return cls.load(path, device="cpu")
