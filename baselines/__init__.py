"""Stable-Baselines3 baselines (SAC, PPO) for every registered env, and the shipped models.

* :mod:`baselines.hyperparams`: every hyperparameter, one frozen dataclass per algorithm.
* :mod:`baselines.train`: ``python -m baselines.train --env ID --algo sac|ppo ...``.
* :func:`load`: a shipped model (``baselines/models/<EnvName>_<algo>.zip``).
"""

from __future__ import annotations

from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent / "models"

__all__ = ["MODELS_DIR", "load", "shipped_model_path", "trained_with"]


def shipped_model_path(env_id: str, algo: str) -> Path:
    """Path of the shipped zip for ``env_id`` (``vsa_envs/<EnvName>``) and ``algo``."""
    return MODELS_DIR / f"{env_id.split('/')[-1]}_{algo.lower()}.zip"


def trained_with(path: str | Path) -> str:
    """The library that saved the model zip ``path``: ``"sbx"`` where its policy class is SBX's, else ``"sb3"``
    (SB3's ``data`` entry records the class's module)."""
    import json
    import zipfile

    with zipfile.ZipFile(path) as z:
        data = json.loads(z.read("data"))
    module = str(data.get("policy_class", {}).get("__module__", ""))
    return "sbx" if module.split(".")[0] == "sbx" else "sb3"


def load(env_id: str, algo: str, path: str | Path | None = None):
    """Load a shipped (or the given) model on the CPU, without an env: an SB3 model (every shipped one is), or an
    SBX one where ``path`` is a zip SBX saved (a long run's checkpoint; :func:`trained_with`; needs the ``sbx``
    extra)."""
    import torch

    from baselines.implementations import algorithm_class

    torch.set_num_threads(1)
    path = Path(path) if path is not None else shipped_model_path(env_id, algo)
    if not path.exists():
        raise FileNotFoundError(
            f"no model at {path}; train one with python -m baselines.train --env {env_id} --algo {algo}"
        )
    return algorithm_class(algo, trained_with(path)).load(path, device="cpu")
