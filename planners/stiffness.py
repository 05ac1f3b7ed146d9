"""Stiffness optimisation (paper 1 Sec. II-D, III-A-2/3).

* Time-varying stiffness by **state augmentation** (eqs. 26-28): the stiffness ``k`` is a state
  and its rate ``k'`` an input, which is exactly :class:`vsa_envs.models.VSAPendulum`; optimising
  the augmented controls ``[u, k']`` with the iLQR gives ``u(t)`` and ``k(t)`` together
  (:func:`solve_stiffness`). The task's ``R`` weighs ``[u, k']`` (paper: ``diag(0.1, 1e-4)``).
* The **constant-optimal stiffness** baseline (Sec. III-A-3): gradient descent
  ``k <- k - alpha dJ*/dk`` on the spring constant of a :class:`vsa_envs.models.Pendulum`
  (``PendulumParams.stiffness = k`` via ``dataclasses.replace``) with the iLQR inside
  (:func:`optimize_constant_stiffness`). ``dJ*/dk`` is a central difference of the cost of the
  converged feedback law at ``k (1 +- h)`` (envelope theorem, as for ``beta`` in
  :mod:`planners.temporal`), and the step uses the same adaptive learning rate.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from planners.ilqr import ILQROptions, ILQRResult, solve
from planners.problem import HybridProblem, tracking_problem
from planners.temporal import TemporalOptions, optimize_scale
from vsa_envs.models.hybrid import Array
from vsa_envs.models.pendulum import Pendulum, PendulumParams, VSAPendulum
from vsa_envs.tasks import PeriodicTrackingTask

__all__ = [
    "ConstantStiffnessResult",
    "optimize_constant_stiffness",
    "solve_stiffness",
    "stiffness_problem",
]


def stiffness_problem(
    model: VSAPendulum, task: PeriodicTrackingTask, k0: float, integrator: str = "rk4"
) -> HybridProblem:
    """The augmented problem (eq. 27-28): state ``[q, q', k]`` starting on the reference with ``k(0) = k0``.

    ``task`` must track ``(q, q')`` with ``state_dim = 3`` and ``R`` of size 2 (on ``[u, k']``).
    """
    if model.state_dim != task.state_dim:
        raise ValueError("the task must be defined on the augmented state [q, q', k]")
    extra = np.zeros(model.state_dim)
    extra[model.state_names.index("k")] = k0
    return tracking_problem(model, task, x0=task.initial_state(extra), integrator=integrator)


def solve_stiffness(
    model: VSAPendulum,
    task: PeriodicTrackingTask,
    k0: float,
    integrator: str = "rk4",
    options: ILQROptions | None = None,
    u_init: Array | ILQRResult | None = None,
) -> ILQRResult:
    """Optimal ``u(t)`` and stiffness profile ``k(t) = result.x[:, 2]`` of the augmented plant."""
    return solve(stiffness_problem(model, task, k0, integrator), u_init=u_init, options=options)


@dataclass(frozen=True, eq=False)
class ConstantStiffnessResult:
    """Outcome of :func:`optimize_constant_stiffness`.

    Attributes:
        k: the optimised constant stiffness (N m/rad); k_history: per accepted step.
        cost: ``J*`` at ``k``; cost_history: per accepted step.
        result: the iLQR solution at ``k``; problem: its problem.
        gradient: the last ``dJ*/dk``; iterations, solves, converged, status, message.
    """

    k: float
    k_history: Array
    cost: float
    cost_history: Array
    result: ILQRResult
    problem: HybridProblem
    gradient: float
    iterations: int
    solves: int
    converged: bool
    status: str
    message: str


def optimize_constant_stiffness(
    params: PendulumParams,
    task: PeriodicTrackingTask,
    k0: float,
    integrator: str = "rk4",
    options: TemporalOptions | None = None,
) -> ConstantStiffnessResult:
    """Constant-optimal stiffness by gradient descent on ``k`` with the iLQR inside (Sec. III-A-3).

    Args:
        params: the pendulum (its ``stiffness`` is replaced by the optimised ``k``).
        task: the tracking task on ``[q, q']`` with ``R`` on the torque.
        k0: initial stiffness (> 0).
        options: outer-loop settings (``max_step`` caps ``|dk / k|`` per step).
    """
    if not k0 > 0:
        raise ValueError("k0 must be positive (the descent is on k / k0)")
    opt = options if options is not None else TemporalOptions()

    def make_problem(scale: Array) -> HybridProblem:
        model = Pendulum(replace(params, stiffness=float(k0 * scale[0])))
        return tracking_problem(model, task, integrator=integrator)

    res = optimize_scale(make_problem, np.ones(1), replace(opt, time_weights=0.0, optimize=None))
    k = float(k0 * res.scale[0])
    return ConstantStiffnessResult(
        k=k,
        k_history=k0 * res.scale_history[:, 0],
        cost=res.ilqr_cost,
        cost_history=res.cost_history,
        result=res.result,
        problem=res.problem,
        gradient=float(res.gradient[0] / k),  # dJ/dbeta = k dJ/dk
        iterations=res.iterations,
        solves=res.solves,
        converged=res.converged,
        status=res.status,
        message=res.message,
    )
