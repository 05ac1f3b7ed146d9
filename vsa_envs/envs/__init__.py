"""Gymnasium environments of this package (registered as ``vsa_envs/...`` on ``import vsa_envs``).

:class:`HybridTaskEnv` / :class:`HybridTaskVectorEnv` (``base.py``) are the generic env and vector env
every robot stands on; each robot's file holds its task family.
"""

from vsa_envs.envs.base import HybridTaskEnv, HybridTaskVectorEnv, ObservationLayout
from vsa_envs.envs.pendulum import (
    PendulumTrackEnv,
    PendulumTrackVectorEnv,
    PendulumVSAEnv,
    PendulumVSAVectorEnv,
    PeriodicPendulumEnv,
)

__all__ = [
    "HybridTaskEnv",
    "HybridTaskVectorEnv",
    "ObservationLayout",
    "PendulumTrackEnv",
    "PendulumTrackVectorEnv",
    "PendulumVSAEnv",
    "PendulumVSAVectorEnv",
    "PeriodicPendulumEnv",
]
