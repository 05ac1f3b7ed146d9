"""Feedback gains designed apart from the plan: the tracking law around a converged nominal (issues 19 item 5 and 19's
robustness), on the solver's own backward pass (:func:`planners.core.backward_pass`), with its control weight scaled
and, for a cycle run cycle after cycle, closed over the cycle.

The hybrid iLQR's gains (paper 2 Algorithm 1's output, eq. 21) are those of the problem the plan solves: a *finite*
horizon that ends at the last switch with the terminal cost, and the task's control weight ``R``, chosen for the
plan, not for the law that tracks it. Two things follow on these robots:

* a cycle run cycle after cycle (the hopper): whatever deviation is left at the end of the cycle is charged there and
  never again, so late in the cycle the law corrects within the few steps left, an almost deadbeat design (the
  hopper's stance gains reach 1e4 on the leg force and 6e6 on the leg stiffness, models.md §4.8c). On the event-based
  plant the cycle's end is not an end: the next cycle corrects what this one leaves. With ``closing`` (the switch
  that starts the next cycle) :func:`feedback_gains` computes the gains of that infinite horizon: the backward pass
  over the cycle closed by the jump that starts the next one, iterated to its periodic fixed point::

      V_xx(N) = Gamma_c^T V_xx(0) Gamma_c + w_c Phi_xx      (eq. 24 at the closing switch)

  repeated from ``V_xx(0) = 0`` until ``V_xx(0)`` stops changing. The cycle's own via-point costs (the hopper's
  touchdown cost, eq. 45) stay in every cycle; the terminal (periodicity) cost is weighted ``w_c`` at every closing
  switch (1: what an env that charges it at every closing switch pays, as the hopper's does at every lift-off).
  One cycle from ``V_xx(0) = 0`` with ``w_c = 1`` and ``r_scale = 1`` is the solver's own last backward pass.
* a plan that rides its control bounds (the MACCEPA brachiator's servo commands are on the box 85 % of the time):
  the box-constrained backward pass gives those inputs no gain, so the closed loop is nearly the open loop, and its
  free rows are high-gain (via-point weights against a small ``R``). ``box=False`` designs the gains without the box
  (the env clips the command), ``r_scale`` softens them.

The feedforward, the nominal and the plan's cost stay the plan's: only ``L`` changes.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from planners import core
from planners.problem import HybridProblem
from vsa_envs.models.hybrid import Array

__all__ = ["FeedbackGains", "feedback_gains"]


@dataclass(frozen=True)
class FeedbackGains:
    """Designed feedback gains and what the design did.

    Attributes:
        L: feedback gains ``(N, m, n)`` on the plan's grid.
        S0: the value function's Hessian at the first node, ``(n, n)``.
        iterations: backward passes run (1 without ``closing``); change: the last one's relative change of ``S0``.
        converged: ``change <= tol``.
        multipliers: with ``closing``, the eigenvalues of the closed loop's linearised cycle map (the time-based
            model the gains are designed on: the steps' ``A + B L``, the jumps), by modulus, descending; else
            ``None``.
    """

    L: Array
    S0: Array
    iterations: int
    change: float
    converged: bool
    multipliers: Array | None


def feedback_gains(
    problem: HybridProblem,
    x: Array,
    u: Array,
    r_scale: float = 1.0,
    box: bool = True,
    closing: int | None = None,
    closing_weight: float = 1.0,
    max_iter: int = 500,
    tol: float = 1e-10,
    backend: str = "auto",
) -> FeedbackGains:
    """Feedback gains of ``problem``'s LQ model around its nominal ``(x, u)`` (module docstring).

    Args:
        problem: the problem the plan solves (phases, steps, costs, control box, integrator, jump linearisation).
        x: the nominal ``(N+1, n)`` (post-jump at a phase start, as the solver's and :class:`planners.agent.Plan`'s),
            u: its feedforward ``(N, m)``.
        r_scale: the gains' control weight is the cost's ``l_uu`` times this (> 0).
        box: design with the problem's control box (the inputs it clamps get no gain) or without it.
        closing: the model transition from the last phase's end to the next cycle's start (the task's
            ``final_transition``, the hopper's lift-off): the periodic design; ``None``: the problem's horizon.
        closing_weight: with ``closing``, the weight of the terminal cost at every closing switch (>= 0).
        max_iter, tol: with ``closing``, at most ``max_iter`` backward passes, until the relative change of ``S0``
            is ``<= tol``.
        backend: :func:`planners.core.backward_pass`'s.

    Raises:
        ValueError: bad arguments, or a backward pass whose ``Q_uu`` is not positive definite.
    """
    if not (np.isfinite(r_scale) and r_scale > 0):
        raise ValueError(f"r_scale must be a positive number, got {r_scale!r}")
    if not (np.isfinite(closing_weight) and closing_weight >= 0):
        raise ValueError(f"closing_weight must be a non-negative number, got {closing_weight!r}")
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    N, n, m = problem.n_steps, problem.state_dim, problem.control_dim
    if x.shape != (N + 1, n) or u.shape != (N, m):
        raise ValueError(f"x must be ({N + 1}, {n}) and u ({N}, {m}), got {x.shape}, {u.shape}")
    x_next, A, B = core.linearize(problem, x[:-1], u)
    x_minus = x_next[core.jump_k(problem)]
    _, Gamma = core.jumps(problem, x_minus)  # eq. (18)
    traj = core.Trajectory(x, x_minus, u, A, B, Gamma)
    d = core.quadratize(problem, traj)
    traj = traj._replace(G=core.jump_linearization(problem, traj))  # the gains' jumps, as the solver's
    d = d._replace(luu=r_scale * d.luu)  # (a new array: the problem's shared Hessians stay as they are)
    design = problem if box else replace(problem, u_min=None, u_max=None)
    S0 = np.zeros((n, n))
    vxx = np.empty((n, n))
    Gc = None if closing is None else np.asarray(problem.model.jump_jacobian(closing, x[-1]), dtype=np.float64)
    change, iterations, L = np.inf, 0, None
    while iterations < (max_iter if Gc is not None else 1):
        iterations += 1
        dd = d if Gc is None else d._replace(fxx=Gc.T @ S0 @ Gc + closing_weight * d.fxx)  # eq. (24), closing switch
        _, L, _, fail = core.backward_pass(design, traj, dd, 0.0, backend=backend, vxx0=vxx)
        if fail >= 0:
            raise ValueError(f"feedback_gains: Q_uu is not positive definite at step {fail} (r_scale {r_scale:g})")
        change = float(np.abs(vxx - S0).max() / max(1.0, float(np.abs(vxx).max())))
        S0 = vxx.copy()
        if Gc is None or change <= tol:
            break
    if Gc is None:
        return FeedbackGains(L=L, S0=S0, iterations=1, change=0.0, converged=True, multipliers=None)
    M = np.eye(n)
    jk, jj = core.jump_k(problem), 0
    for k in range(N):
        M = (A[k] + B[k] @ L[k]) @ M
        if jj < len(jk) and jk[jj] == k:
            M = traj.G[jj] @ M
            jj += 1
    ev = np.linalg.eigvals(Gc @ M)
    ev = ev[np.argsort(-np.abs(ev), kind="stable")]
    return FeedbackGains(L=L, S0=S0, iterations=iterations, change=change, converged=change <= tol, multipliers=ev)
