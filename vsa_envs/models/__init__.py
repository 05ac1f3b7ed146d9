"""Pure dynamics of each robot as a hybrid system (no Gymnasium here)."""

from vsa_envs.models.brachiation import (
    MACCEPABrachiator,
    MACCEPABrachiatorParams,
    TorqueBrachiator,
    TorqueBrachiatorParams,
    TwoLinkArm,
    TwoLinkParams,
    maccepa_arm_set_a,
    maccepa_arm_set_a_flipped,
    paper1_arm,
)
from vsa_envs.models.constants import GRAVITY
from vsa_envs.models.hopper import HopperParams, PassiveGait, VSAHopper, passive_gait, run_strides
from vsa_envs.models.hybrid import Array, HybridModel, KernelModel, ModelKernels, Transition, runs_kernels
from vsa_envs.models.linear_switching import LinearSwitchingParams, LinearSwitchingSystem
from vsa_envs.models.pendulum import Pendulum, PendulumParams, VSAPendulum

__all__ = [
    "GRAVITY",
    "Array",
    "HopperParams",
    "HybridModel",
    "KernelModel",
    "LinearSwitchingParams",
    "LinearSwitchingSystem",
    "MACCEPABrachiator",
    "MACCEPABrachiatorParams",
    "ModelKernels",
    "PassiveGait",
    "Pendulum",
    "PendulumParams",
    "TorqueBrachiator",
    "TorqueBrachiatorParams",
    "Transition",
    "TwoLinkArm",
    "TwoLinkParams",
    "VSAHopper",
    "VSAPendulum",
    "maccepa_arm_set_a",
    "maccepa_arm_set_a_flipped",
    "paper1_arm",
    "passive_gait",
    "run_strides",
    "runs_kernels",
]
