"""Pure dynamics of each robot as a hybrid system (no Gymnasium here)."""

from vsa_envs.models.hybrid import Array, HybridModel, Transition
from vsa_envs.models.linear_switching import LinearSwitchingParams, LinearSwitchingSystem
from vsa_envs.models.pendulum import GRAVITY, Pendulum, PendulumParams, VSAPendulum

__all__ = [
    "GRAVITY",
    "Array",
    "HybridModel",
    "LinearSwitchingParams",
    "LinearSwitchingSystem",
    "Pendulum",
    "PendulumParams",
    "Transition",
    "VSAPendulum",
]
