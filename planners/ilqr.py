"""Hybrid iLQR with jumps and via-points (paper 2 Sec. III-A, Algorithm 1 inner loop).

:func:`solve` iterates: linearise the hybrid dynamics around the nominal (eqs. 15-18), build the
quadratic cost model (eq. 19), run the Riccati recursion with the jump update (eqs. 20-25), and
update the nominal by a closed-loop rollout of ``u = ubar + alpha l + L (x - xbar)`` with a
backtracking line search on ``alpha``. It returns the locally optimal feedback law
``u(x, t) = u_opt(t) + L(t) (x - x_opt(t))`` (paper 2 eq. 21, paper 1 eq. 10).

Design choices (stated, as the papers leave them open):

* discretisation: the discrete RK4 map and its exact Jacobians (default), or explicit Euler
  (paper 2 eq. 17); the running cost is integrated as ``sum h(x_k, u_k, t_k) dt_j`` (eq. 19);
* regularisation: Levenberg-Marquardt ``mu`` on ``Q_uu`` or on ``V_xx``, with the increase /
  decrease schedule of Tassa et al. (2012); ``mu`` starts at 0, so an LQ problem is solved exactly
  in one step;
* control limits: a box-constrained QP per step in the backward pass (projected Newton, Tassa et al.
  2014); clamped inputs get zero feedback; the forward pass clips to the box;
* line search: ``alpha`` in ``1, 1/2, 1/4, ...``, accepted when the actual decrease is at least
  ``armijo`` times the expected decrease ``-(alpha dV_1 + alpha^2 dV_2)``;
* convergence: relative cost decrease below ``tol_cost``, or the feedforward step
  ``max |l| / (1 + max |u|)`` below ``tol_grad``; after a cost-converged step one more backward
  pass makes ``l, L`` belong to the returned nominal. An initial guess whose cost model expects no decrease
  from a step that is not small is a stationary point but not a minimum: ``status = "stationary"``, not
  converged.

Failures never pass silently: a non-finite initial rollout or Jacobian raises
:class:`~planners.core.NonFiniteError`, a non-convex cost model raises ``ValueError``, and a line
search or regularisation that fails ends with ``converged = False`` and ``status`` saying why.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from planners._kernels import feedback, get_backend
from planners.core import (
    NonFiniteError,
    Trajectory,
    backward_pass,
    check_convexity,
    jump_linearization,
    quadratize,
    rollout,
    rollout_policy,
    trajectory_cost,
    with_cached_references,
)
from planners.problem import HybridProblem
from vsa_envs.models.hybrid import Array

__all__ = ["ILQROptions", "ILQRResult", "evaluate_policy", "solve"]


@dataclass(frozen=True)
class ILQROptions:
    """Every setting of :func:`solve`.

    Attributes:
        max_iter: iteration limit.
        tol_cost: converged when an accepted step lowers J by less than ``tol_cost * |J|``.
        tol_grad: converged when ``max |l| / (1 + max |u|) < tol_grad``.
        regularization: ``"quu"`` (``Q_uu + mu I``) or ``"vxx"`` (``V_xx + mu I``).
        mu_init, mu_min, mu_max, mu_factor: LM schedule: on failure
            ``delta = max(f, delta f), mu = max(mu_min, mu delta)``; on success
            ``delta = min(1/f, delta/f), mu = mu delta`` (0 once below ``mu_min``); ``mu > mu_max``
            ends the solve.
        alphas: line-search steps, tried in order.
        armijo: minimum ratio of actual to expected decrease.
        rollout: ``"compiled"`` (the default: one compiled call per rollout where the model's kernels have
            Jacobians and the backend is numba, else Newton; ~20x faster on the robots, equal to ``"sequential"`` to
            round-off), ``"parallel"`` (Newton on the whole trajectory, see :mod:`planners.core`; ``"newton"`` the
            same) or ``"sequential"`` (the step-by-step numpy definition).
        newton_tol, newton_max_iter: tolerance and iteration limit of the parallel rollout.
        backend: kernels, ``"auto"`` (numba when importable), ``"numba"`` or ``"python"`` (the same kernels run as
            Python; ``"numpy"`` is accepted for it).
        check_convexity: check that the cost Hessians are PSD: ``"first"`` (initial trajectory),
            ``"always"`` (every iteration) or ``"never"``; the constant Hessians of a problem (quadratic costs,
            :func:`planners.core.quadratize`) pass it once per problem, not at every solve.
    """

    max_iter: int = 200
    tol_cost: float = 1e-10
    tol_grad: float = 1e-8
    regularization: str = "quu"
    mu_init: float = 0.0
    mu_min: float = 1e-6
    mu_max: float = 1e10
    mu_factor: float = 1.6
    alphas: tuple[float, ...] = tuple(0.5**i for i in range(12))
    armijo: float = 1e-4
    rollout: str = "compiled"
    newton_tol: float = 1e-11
    newton_max_iter: int = 8
    backend: str = "auto"
    check_convexity: str = "first"

    def __post_init__(self) -> None:
        if self.regularization not in ("quu", "vxx"):
            raise ValueError("regularization must be 'quu' or 'vxx'")
        if self.rollout not in ("parallel", "compiled", "newton", "sequential"):
            raise ValueError("rollout must be 'parallel', 'compiled', 'newton' or 'sequential'")
        if self.check_convexity not in ("first", "always", "never"):
            raise ValueError("check_convexity must be 'first', 'always' or 'never'")
        if self.max_iter < 0 or not self.alphas or self.mu_factor <= 1:
            raise ValueError("need max_iter >= 0, at least one alpha and mu_factor > 1")


def _frozen(a: Array) -> Array:
    a = np.array(a, dtype=np.float64 if np.asarray(a).dtype.kind == "f" else None)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class ILQRResult:
    """The optimised nominal and its feedback law ``u = u[k] + L[k] (x - x[k])`` (clipped to the box).

    Attributes:
        t: node times, shape (N+1,); ``t[phase_starts[j]]`` is the switching instant ``T_j``.
        x: nominal states, shape (N+1, n); post-jump at phase starts.
        x_minus: pre-jump states ``x(T_j^-)``, shape (K, n).
        u: nominal (feedforward) controls ``u_opt``, shape (N, m).
        l: last feedforward step of the backward pass, shape (N, m) (~0 at convergence).
        L: feedback gains (paper 2 eq. 21), shape (N, m, n); with
            ``problem.jump_linearization == "saltation"`` from the LQ model with the saltation
            matrices at the jumps (gains for state-triggered switching; the nominal is unchanged).
        modes: active mode of each step, shape (N,).
        phase_starts: step index where each phase starts, plus N, shape (P+1,).
        switch_times: ``T_1..T_K`` (s); t_final: ``T_f`` (s).
        cost: composite cost J (eq. 12); cost_terms: its running / via / terminal parts.
        cost_history: J of the initial and of every accepted iterate.
        iterations: iterations run (backward pass + line search).
        converged: whether a convergence test was met.
        status: ``"converged"``, ``"max_iter"``, ``"line_search_failed"``, ``"regularization_failed"`` or
            ``"stationary"`` (at the initial guess the cost model expects no decrease although its step is not
            small: a saddle, e.g. a symmetric start; ``converged`` is False).
        message: a readable account of ``status``.
        grad_norm: ``max |l| / (1 + max |u|)`` at the end; mu: final regularisation.
        backend: kernel backend used; solve_time: wall time (s).
        problem: the problem solved.
    """

    t: Array
    x: Array
    x_minus: Array
    u: Array
    l: Array
    L: Array
    modes: Array
    phase_starts: Array
    switch_times: Array
    t_final: float
    cost: float
    cost_terms: dict[str, float]
    cost_history: Array
    iterations: int
    converged: bool
    status: str
    message: str
    grad_norm: float
    mu: float
    backend: str
    solve_time: float
    problem: HybridProblem = field(repr=False)
    trajectory: Trajectory = field(repr=False)

    def control(self, k: int, x: Array) -> Array:
        """Feedback law at step ``k``: ``clip(u[k] + L[k] (x - x[k]))``, shape (m,)."""
        lo, hi = self.problem.bounds()
        return feedback(np.asarray(x, dtype=np.float64)[None], self.x[k : k + 1], self.u[k : k + 1],
                        self.L[k : k + 1], lo, hi)[0]  # fmt: skip


def _schedule(problem: HybridProblem) -> tuple[Array, Array, Array, Array, float]:
    """The result's read-only ``(t, modes, phase_starts, switch_times, t_final)`` of ``problem`` (remembered on the
    problem: every result of it shares them)."""
    cached = problem.__dict__.get("_result_schedule")
    if cached is None:
        cached = (_frozen(problem.times()), _frozen(problem.step_modes()), _frozen(problem.phase_starts),
                  _frozen(problem.switch_times), problem.t_final)  # fmt: skip
        object.__setattr__(problem, "_result_schedule", cached)
    return cached


def _grad_norm(l: Array, u: Array) -> float:
    return float(np.abs(l).max() / (1.0 + np.abs(u).max())) if l.size else 0.0


def solve(
    problem: HybridProblem,
    u_init: Array | ILQRResult | None = None,
    options: ILQROptions | None = None,
    x_guess: Array | None = None,
) -> ILQRResult:
    """Optimise the controls of ``problem`` with hybrid iLQR.

    Args:
        problem: the multi-phase problem.
        u_init: initial controls (N, m), default zeros (clipped into the box); or a previous
            :class:`ILQRResult` of a problem with the same step counts (warm start: its controls,
            and its states as the first guess of the initial rollout).
        options: solver settings.
        x_guess: first guess (N+1, n) of the initial rollout's states (parallel rollout only; it
            changes the speed, not the result).

    Raises:
        NonFiniteError: the initial rollout or its linearisation is not finite.
        ValueError: a cost Hessian is not PSD (``options.check_convexity``).
    """
    opt = options if options is not None else ILQROptions()
    backend = get_backend(opt.backend).name
    t_start = time.perf_counter()
    N, m = problem.n_steps, problem.control_dim
    if isinstance(u_init, ILQRResult):
        if x_guess is None and u_init.x.shape == (N + 1, problem.state_dim):
            x_guess = u_init.x
        u_init = u_init.u
    u0 = np.zeros((N, m)) if u_init is None else np.array(u_init, dtype=np.float64).reshape(N, m)
    if not np.all(np.isfinite(u0)):
        raise ValueError("u_init must be finite")
    original, problem = problem, with_cached_references(problem)
    traj = rollout(problem, u0, x_guess, opt.rollout, backend, opt.newton_tol)
    J, terms = trajectory_cost(problem, traj.x, traj.x_minus, traj.u, traj.running)
    if not np.isfinite(J):
        raise NonFiniteError("the cost of the initial trajectory is not finite")
    history = [J]
    mu, delta = opt.mu_init, 1.0
    l = np.zeros((N, m))
    L = np.zeros((N, m, problem.state_dim))
    status, message = "max_iter", f"iteration limit {opt.max_iter} reached"
    converged = False
    cost_converged = False
    it = 0
    derivs = None
    while True:
        if derivs is None:  # the nominal changed (a failed line search keeps it)
            derivs = quadratize(problem, traj)
            if opt.check_convexity == "always" or (opt.check_convexity == "first" and len(history) == 1):
                check_convexity(derivs, problem=problem)  # a problem's constant Hessians once
        # backward pass, increasing mu until Q_uu is positive definite
        while True:
            l_new, L_new, dV, fail_k = backward_pass(problem, traj, derivs, mu, opt.regularization, l, backend)
            if fail_k < 0 and math.isfinite(dV[0]) and math.isfinite(dV[1]):
                break
            delta = max(opt.mu_factor, delta * opt.mu_factor)
            mu = max(opt.mu_min, mu * delta)
            if mu > opt.mu_max:
                break
        if mu > opt.mu_max:
            status = "regularization_failed"
            message = f"Q_uu not positive definite at step {fail_k} even with mu > mu_max = {opt.mu_max:g}"
            break
        l, L = l_new, L_new
        gnorm = _grad_norm(l, traj.u)
        if cost_converged:
            converged, status = True, "converged"
            message = f"relative cost decrease below tol_cost = {opt.tol_cost:g}"
            break
        if gnorm < opt.tol_grad:
            converged, status = True, "converged"
            message = f"feedforward step {gnorm:.3g} below tol_grad = {opt.tol_grad:g}"
            break
        if -(dV[0] + dV[1]) <= opt.tol_cost * max(abs(J), 1e-300):
            if len(history) > 1:
                converged, status = True, "converged"
                message = f"expected decrease {-(dV[0] + dV[1]):.3g} below tol_cost * |J|"
                break
            # at the initial guess the cost model promises nothing, yet its step is not small: a stationary point
            # of the model that is not a minimum (a saddle such as the hanging MACCEPA arm at u = 0, where every
            # first-order change vanishes by symmetry); not converged, and said so, so that a caller can leave it
            status = "stationary"
            message = (f"expected decrease {-(dV[0] + dV[1]):.3g} below tol_cost * |J| with a feedforward step "
                       f"{gnorm:.3g} >= tol_grad = {opt.tol_grad:g}: a stationary point that is not a minimum "
                       f"(start elsewhere, e.g. with a pumping control)")
            break
        if it >= opt.max_iter:
            break
        it += 1
        # forward pass with backtracking line search on alpha
        accepted = None
        for i_alpha, alpha in enumerate(opt.alphas):
            # the first (full) step is linearised as it is rolled out; a shorter one only once it is accepted (the
            # compiled rollout then skips the Jacobians of the trials that the line search rejects)
            trial, _ = rollout_policy(
                problem, traj, l, L, alpha, method=opt.rollout, backend=backend,
                newton_tol=opt.newton_tol, newton_max_iter=opt.newton_max_iter, with_jacobians=i_alpha == 0,
            )  # fmt: skip
            if trial is None:
                continue
            J_new, terms_new = trajectory_cost(problem, trial.x, trial.x_minus, trial.u, trial.running)
            expected = -(alpha * dV[0] + alpha**2 * dV[1])
            if np.isfinite(J_new) and J_new < J and (J - J_new) >= opt.armijo * expected:
                if trial.A is None:  # the same rollout again, with its Jacobians (bitwise the same states)
                    trial, _ = rollout_policy(problem, traj, l, L, alpha, method=opt.rollout, backend=backend)
                    if trial is None:  # a non-finite Jacobian
                        continue
                accepted = (trial, J_new, terms_new)
                break
        if accepted is None:
            delta = max(opt.mu_factor, delta * opt.mu_factor)
            mu = max(opt.mu_min, mu * delta)
            if mu > opt.mu_max:
                status = "line_search_failed"
                message = f"no step in alphas decreased the cost (iteration {it}); mu exceeded mu_max = {opt.mu_max:g}"
                break
            continue
        trial, J_new, terms_new = accepted
        rel = (J - J_new) / max(abs(J), 1e-300)
        traj, J, terms = trial, J_new, terms_new
        derivs = None
        history.append(J)
        delta = min(1.0 / opt.mu_factor, delta / opt.mu_factor)
        mu = mu * delta if mu * delta > opt.mu_min else 0.0
        if rel < opt.tol_cost:
            cost_converged = True  # one more backward pass for gains of this nominal
    if problem.jump_linearization != "time" and problem.n_phases > 1:
        L, mu, status, message = _event_gains(problem, traj, derivs, l, L, mu, opt, backend, status, message)
    problem = original
    t, modes, phase_starts, switch_times, t_final = _schedule(problem)
    return ILQRResult(
        t=t,
        x=_frozen(traj.x),
        x_minus=_frozen(traj.x_minus),
        u=_frozen(traj.u),
        l=_frozen(l),
        L=_frozen(L),
        modes=modes,
        phase_starts=phase_starts,
        switch_times=switch_times,
        t_final=t_final,
        cost=float(J),
        cost_terms=terms,
        cost_history=_frozen(history),
        iterations=it,
        converged=converged,
        status=status,
        message=message,
        grad_norm=_grad_norm(l, traj.u),
        mu=float(mu),
        backend=backend,
        solve_time=time.perf_counter() - t_start,
        problem=problem,
        trajectory=traj,
    )


def _event_gains(problem, traj, derivs, l, L, mu, opt, backend, status, message):
    """Feedback gains of the converged nominal from the LQ model with the saltation matrices at the jumps.

    The nominal is the time-based optimum (its rollouts and iterations use ``Gamma``, the Jacobian of
    the map they solve); only the gains see the event-based flow's linearisation. ``mu`` is raised
    (the solver's schedule) if ``Q_uu`` is not positive definite.
    """
    if derivs is None:
        derivs = quadratize(problem, traj)
    event_traj = traj._replace(G=jump_linearization(problem, traj))
    delta = 1.0
    while True:
        _, L_new, dV, fail_k = backward_pass(problem, event_traj, derivs, mu, opt.regularization, l, backend)
        if fail_k < 0 and np.all(np.isfinite(dV)):
            return L_new, mu, status, message
        delta = max(opt.mu_factor, delta * opt.mu_factor)
        mu = max(opt.mu_min, mu * delta)
        if mu > opt.mu_max:
            return L, mu, "regularization_failed", (
                f"{message}; the saltation-matrix gains failed (Q_uu not positive definite at step {fail_k} "
                f"even with mu > mu_max = {opt.mu_max:g})"
            )


def evaluate_policy(
    problem: HybridProblem,
    result: ILQRResult,
    x0: Array | None = None,
    method: str = "compiled",
    backend: str = "auto",
) -> tuple[float, Trajectory]:
    """Cost of running ``result``'s feedback law ``u = u[k] + L[k] (x - x[k])`` on ``problem``.

    ``problem`` must have the same step structure as ``result.problem``; it may differ in step
    lengths, ``x0`` and costs (this is how the temporal optimiser scores time-scaled policies).

    Returns ``(J, trajectory)``; ``J`` is ``inf`` if the rollout is not finite.
    """
    if problem.n_steps != result.problem.n_steps or list(problem.phase_starts) != list(result.phase_starts):
        raise ValueError("the problem must have the same phases and step counts as the result's")
    L = np.array(result.L)  # a writable copy: numba types read-only arrays apart
    traj, _ = rollout_policy(problem, result.trajectory, None, L, 0.0, x0, method, backend)
    if traj is None:
        return float("inf"), result.trajectory
    J, _ = trajectory_cost(problem, traj.x, traj.x_minus, traj.u)
    return float(J), traj
