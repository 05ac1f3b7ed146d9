"""Sequential individual optimisation of a multi-phase task (paper 2 Sec. II-B, eqs. 13-14).

The baseline the paper compares the complete (multi-phase) optimisation with: each phase is optimised
alone, from where the previous one ended (after its jump), with only its own goal: its via-point cost
``psi_j`` as terminal cost (the task's terminal cost for the last phase). Its feedback gains look only
as far as the end of their own phase.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planners.ilqr import ILQROptions, ILQRResult, solve
from planners.problem import HybridProblem, Phase
from planners.temporal import TemporalOptions, optimize_times
from vsa_envs.models.hybrid import Array, HybridModel
from vsa_envs.tasks import MultiPhaseTask

__all__ = ["IndividualResult", "phase_problem", "solve_individually"]


@dataclass(frozen=True, eq=False)
class IndividualResult:
    """Outcome of :func:`solve_individually`.

    Attributes:
        cost: ``J``, the sum of the phases' costs (each: running + its own goal).
        times: ``(T_1, ..., T_K, T_f)`` at which the phases ended (s), shape (P,).
        results: the iLQR solution of each phase.
        problems: the one-phase problem of each phase (at its final duration).
    """

    cost: float
    times: Array
    results: tuple[ILQRResult, ...]
    problems: tuple[HybridProblem, ...]


def phase_problem(
    model: HybridModel,
    task: MultiPhaseTask,
    j: int,
    x0: Array,
    t0: float,
    steps: int | None = None,
    integrator: str = "rk4",
    u_min: Array | None = None,
    u_max: Array | None = None,
) -> HybridProblem:
    """Phase ``j`` of ``task`` alone (eqs. 13-14): its running cost, its via-point cost (the task's terminal
    cost for the last phase) as terminal cost, from ``x0`` at ``t0``, ``steps`` steps (default
    ``task.phase_steps[j]``) over its duration."""
    ph = task.phases[j]
    n = task.phase_steps[j] if steps is None else int(steps)
    goal = task.terminal_cost if j == task.n_phases - 1 else ph.via_cost
    return HybridProblem(
        model,
        (Phase(ph.mode, n, ph.duration / n, ph.running_cost),),
        x0=x0,
        terminal_cost=goal,
        t0=t0,
        integrator=integrator,
        u_min=u_min,
        u_max=u_max,
    )


def solve_individually(
    model: HybridModel,
    task: MultiPhaseTask,
    steps_per_phase: int | Sequence[int] | None = None,
    integrator: str = "rk4",
    temporal: TemporalOptions | None = None,
    u_min: Array | None = None,
    u_max: Array | None = None,
    u_init: Sequence[Array | None] | None = None,
    options: ILQROptions | None = None,
) -> IndividualResult:
    """Optimise the phases of ``task`` one after the other (paper 2 eqs. 13-14); with ``temporal``, each
    phase's duration is optimised too (paper 2 Algorithm 1 on the one-phase problem, Table I row 2).

    ``u_init``: an initial control sequence ``(N_j, m)`` (or ``None``) per phase, e.g. a pumping start for a
    swing-up whose ``u = 0`` is a stationary point; default zeros everywhere.

    ``options``: the iLQR settings of each phase's solve (default :class:`ILQROptions`); with ``temporal``
    they are ``temporal.ilqr`` instead, and giving both is an error.

    The state passed on is ``Delta_j(x(T_j^-))``, the jump of the phase's end state (eq. 2).
    """
    if temporal is not None and options is not None:
        raise ValueError("with temporal, give the iLQR settings as temporal.ilqr, not options")
    P = task.n_phases
    steps = [None] * P if steps_per_phase is None else list(np.broadcast_to(np.asarray(steps_per_phase), (P,)))
    x0, t0, J = task.initial_state(), 0.0, 0.0
    results, problems, ends = [], [], []
    for j in range(P):
        prob = phase_problem(model, task, j, x0, t0, steps[j], integrator, u_min, u_max)
        guess = None if u_init is None else u_init[j]
        if temporal is None:
            res = solve(prob, u_init=guess, options=options)
        else:
            out = optimize_times(prob, u_init=guess, options=temporal)
            res, prob = out.result, out.problem
        results.append(res)
        problems.append(prob)
        J += float(res.cost)
        t0 = float(res.t_final)
        ends.append(t0)
        if j < P - 1:
            x0 = np.asarray(model.jump(task.phases[j].transition, res.x[-1]), dtype=np.float64)  # eq. (2)
    return IndividualResult(J, np.array(ends), tuple(results), tuple(problems))
