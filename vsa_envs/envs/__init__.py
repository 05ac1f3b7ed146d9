"""Gymnasium environments of this package (registered as ``vsa_envs/...`` on ``import vsa_envs``)."""

from vsa_envs.envs.pendulum import (
    PendulumTrackEnv,
    PendulumTrackVectorEnv,
    PendulumVSAEnv,
    PendulumVSAVectorEnv,
    PeriodicPendulumEnv,
    PeriodicPendulumVectorEnv,
)

__all__ = [
    "PendulumTrackEnv",
    "PendulumTrackVectorEnv",
    "PendulumVSAEnv",
    "PendulumVSAVectorEnv",
    "PeriodicPendulumEnv",
    "PeriodicPendulumVectorEnv",
]
