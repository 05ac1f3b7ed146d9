"""Optimal-control planners for the vsa-envs models: hybrid iLQR, temporal and stiffness optimisation.

The planners read the models and costs of :mod:`vsa_envs` (never the reverse) and import no
Gymnasium. Public API:

* :class:`HybridProblem`, :class:`Phase`, :func:`tracking_problem`: multi-phase problems (paper 2 eq. 12);
* :func:`solve`, :class:`ILQROptions`, :class:`ILQRResult`, :func:`evaluate_policy`: hybrid iLQR;
* :mod:`planners.temporal`: switching-time / final-time optimisation (paper 2 Algorithm 1) and
  frequency optimisation of periodic tasks (paper 1 Algorithm 1);
* :mod:`planners.stiffness`: stiffness optimisation by state augmentation and the constant-optimal
  stiffness baseline (paper 1 Sec. II-D, III-A-2/3).
"""

from planners.core import NonFiniteError, Trajectory
from planners.ilqr import ILQROptions, ILQRResult, evaluate_policy, solve
from planners.problem import HybridProblem, Phase, multiphase_problem, task_problem, tracking_problem
from planners.stiffness import ConstantStiffnessResult, optimize_constant_stiffness, solve_stiffness, stiffness_problem
from planners.temporal import (
    FrequencyResult,
    TemporalOptions,
    TemporalResult,
    beta_gradient,
    optimize_frequency,
    optimize_scale,
    optimize_times,
)

__all__ = [
    "ConstantStiffnessResult",
    "FrequencyResult",
    "HybridProblem",
    "ILQROptions",
    "ILQRResult",
    "NonFiniteError",
    "Phase",
    "TemporalOptions",
    "TemporalResult",
    "Trajectory",
    "beta_gradient",
    "evaluate_policy",
    "optimize_constant_stiffness",
    "optimize_frequency",
    "optimize_scale",
    "optimize_times",
    "solve",
    "solve_stiffness",
    "stiffness_problem",
    "task_problem",
    "multiphase_problem",
    "tracking_problem",
]
