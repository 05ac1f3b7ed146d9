"""Feedback gains designed for the periodic orbit of a cycle run cycle after cycle (issue 19 item 5).

The hybrid iLQR's gains of a one-cycle plan (paper 2 Algorithm 1's output, eq. 21) are those of a *finite* horizon
that ends at the cycle's last switch with the periodicity cost as its terminal cost: whatever deviation is left at
the end of the cycle is charged there and never again, so late in the cycle the law corrects within the few steps
left, an almost deadbeat design (the hopper's stance gains reach 1e4 on the leg force and 6e6 on the leg stiffness,
models.md §4.8c). Run hop after hop on the event-based plant, the cycle's end is not an end: the next cycle corrects
what this one leaves. :func:`periodic_gains` computes the gains of that infinite horizon instead: the Riccati
recursion of the LQ model around the plan (paper 2 eqs. 22-24, the same discretisation, jump Jacobians and cost
Hessians as the solver's) over the cycle, closed by the jump that starts the next cycle, iterated to its periodic
fixed point::

    S_N = Gamma_c^T S_0 Gamma_c + w_c Phi_xx        (eq. 24 at the closing switch, the next cycle's S_0 for phi_xx)
    S_k = Q_xx + L_k^T Q_uu L_k + L_k^T Q_ux + Q_ux^T L_k,   L_k = -Q_uu^-1 Q_ux   (eqs. 22-23, free inputs)

repeated from ``S_0 = 0`` until ``S_0`` stops changing. The cycle's own via-point costs (the hopper's touchdown
cost Psi, eq. 45) stay in every cycle; the periodicity cost at the closing switch (``Phi``, eq. 44's first term)
is weighted ``w_c`` (1: the cost an env that charges it at every closing switch pays, as the hopper's does at every
lift-off; 0: none, the next cycle's value function alone carries the future) and the control weight ``R`` of the
gains is the task's times ``r_scale``. One cycle from ``S_0 = 0`` with ``w_c = 1`` and ``r_scale = 1`` is the
solver's backward pass at its converged nominal (the same gains to 4e-12 on the hopper,
``tests/test_periodic_gains.py``). As in the box-constrained solver, an input whose feedforward is
on a bound of the control box has no gain there. The feedforward, the nominal and the plan's cost are the plan's:
only ``L`` changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners import core
from planners.problem import HybridProblem
from vsa_envs.models.hybrid import Array

__all__ = ["PeriodicGains", "periodic_gains"]


@dataclass(frozen=True)
class PeriodicGains:
    """The periodic design's gains and what the recursion did.

    Attributes:
        L: feedback gains ``(N, m, n)`` on the plan's grid.
        S0: the value function's Hessian at the cycle's start, ``(n, n)``.
        iterations: cycles of the recursion run; change: the last cycle's relative change of ``S0``.
        converged: ``change <= tol``.
        multipliers: eigenvalues of the closed loop's linearised cycle map (the time-based model the gains are
            designed on: the steps' ``A + B L``, the jumps' ``Gamma``), sorted by modulus, descending.
    """

    L: Array
    S0: Array
    iterations: int
    change: float
    converged: bool
    multipliers: Array


def periodic_gains(
    problem: HybridProblem,
    x: Array,
    u: Array,
    closing: int,
    r_scale: float = 1.0,
    closing_weight: float = 0.0,
    max_iter: int = 500,
    tol: float = 1e-10,
) -> PeriodicGains:
    """Gains of the infinite horizon that repeats ``problem``'s cycle around its nominal ``(x, u)`` (module docstring).

    Args:
        problem: the one-cycle problem the plan solves (phases, steps, costs, control box, integrator).
        x: the nominal ``(N+1, n)`` (post-jump at a phase start, as the solver's and :class:`planners.agent.Plan`'s),
            u: its feedforward ``(N, m)``.
        closing: the model transition from the last phase's end to the next cycle's start (the task's
            ``final_transition``, the hopper's lift-off).
        r_scale: the gains' control weight is the running cost's ``l_uu`` times this (> 0).
        closing_weight: weight of the problem's terminal cost Hessian at every closing switch (>= 0).
        max_iter, tol: at most ``max_iter`` cycles of the recursion, until the relative change of ``S_0`` is
            ``<= tol``.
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
    jk = core.jump_k(problem)
    x_minus = x_next[jk]
    _, G = core.jumps(problem, x_minus)  # Gamma of each switch inside the cycle (eq. 18)
    d = core.quadratize(problem, core.Trajectory(x, x_minus, u, A, B, G))
    Gc = np.asarray(problem.model.jump_jacobian(closing, x[-1]), dtype=np.float64)
    lo, hi = problem.bounds()
    span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    clamped = (u <= lo + 1e-9 * span) | (u >= hi - 1e-9 * span)  # on a bound: no gain (the box-constrained iLQR's)
    luu = r_scale * d.luu
    S0 = np.zeros((n, n))
    L = np.zeros((N, m, n))
    change, it = np.inf, 0
    for it in range(1, max_iter + 1):
        S = Gc.T @ S0 @ Gc + closing_weight * d.fxx  # eq. (24) at the closing switch: the next cycle's S_0
        jj = len(jk) - 1
        for k in range(N - 1, -1, -1):
            if jj >= 0 and jk[jj] == k:
                S = G[jj].T @ S @ G[jj] + d.pxx[jj]  # eq. (24): S- = psi_xx + Gamma^T S+ Gamma
                jj -= 1
            Ak, Bk = A[k], B[k]
            SA = S @ Ak
            Qxx = d.lxx[k] + Ak.T @ SA  # eq. (22)'s Q-function, second order
            Qux = d.lux[k] + Bk.T @ SA
            Quu = luu[k] + Bk.T @ S @ Bk
            free = ~clamped[k]
            Lk = np.zeros((m, n))
            if free.any():
                Lk[free] = -np.linalg.solve(Quu[np.ix_(free, free)], Qux[free])
            L[k] = Lk
            S = Qxx + Lk.T @ Quu @ Lk + Lk.T @ Qux + Qux.T @ Lk
            S = 0.5 * (S + S.T)
        change = float(np.abs(S - S0).max() / max(1.0, float(np.abs(S).max())))
        S0 = S
        if change <= tol:
            break
    M = np.eye(n)
    jj = 0
    for k in range(N):
        M = (A[k] + B[k] @ L[k]) @ M
        if jj < len(jk) and jk[jj] == k:
            M = G[jj] @ M
            jj += 1
    ev = np.linalg.eigvals(Gc @ M)
    ev = ev[np.argsort(-np.abs(ev), kind="stable")]
    return PeriodicGains(L=L, S0=S0, iterations=it, change=change, converged=change <= tol, multipliers=ev)
