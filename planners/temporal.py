"""Temporal optimisation around the hybrid iLQR (paper 2 Sec. III-B, Algorithm 1; paper 1 Sec. II-C).

Time is scaled per phase: ``dt'_j = dt_j / beta_j`` (paper 2 eq. 27) with the step counts kept, so
the switching instants and the final time follow from eqs. (29)-(30). The outer loop alternates a
converged iLQR solve (warm-started from the previous controls, i.e. the time-scaled control of
paper 1 eq. 19) with a gradient-descent step on ``beta`` (eq. 28)::

    beta = 1 - eta * dJ*/dbeta,     dt_j <- dt_j / beta_j

A step is accepted when it lowers the total cost; an inner solve that stops at its iteration limit
(``options.ilqr.max_iter``) does not stop the descent (its trajectory's cost is a true cost at those
times), but the result is only ``converged`` when the inner solve at the final times converged.

The gradient ``dJ*/dbeta`` of the optimised cost is computed by **central finite differences**
(relative step ``fd_step``), in one of two ways (``TemporalOptions.gradient``):

* ``"policy"`` (default): the cost of the converged feedback law ``u = u* + L (x - x*)``, run
  time-scaled (same step index, scaled ``dt``), at ``beta_j = 1 +- h``. By the envelope theorem this
  has the same first derivative as the re-optimised cost, at the price of 2P rollouts instead of
  2P solves; the feedback keeps the perturbed runs close to the optimum, and the central difference
  cancels the curvature bias that a forward difference of the open-loop control would keep;
* ``"resolve"``: central differences of the re-optimised cost ``J*(beta +- h e_j)``.

Gradient descent uses a learning rate ``eta`` that adapts (grows after a successful step, shrinks
and retries after a failed one), a cap ``max_step`` on ``|beta_j - 1|``, and an optional time cost
``sum_j w_j (T_{j+1} - T_j)`` (``w_T T_f`` for a scalar ``w``; paper 1 Sec. III-B-2, paper 2 eq. 39).
With ``step_scaling="per_phase"`` each phase gets its own step size: the gradient is divided by a running
root mean square of its own past values (``beta = 1 - eta g_j / rms_j``), so a phase whose gradient is small
(the hopper's stance against its flight) moves as fast as the others instead of waiting for them.

The inner solves are warm-started from the previous optimum. With ``polish > 0`` a trial whose inner solve
stopped at its iteration limit without lowering the cost is solved on (warm-started from itself, up to
``polish`` more solves) before it is rejected: comparing a half-converged trial with a converged current
optimum would reject descent steps and stop the loop early. The start is polished the same way.

For periodic tasks (paper 1 Algorithm 1) :func:`optimize_frequency` runs the same loop on the
single scale ``beta = omega'/omega`` (eq. 19): each step re-derives the reference
(``task.with_frequency``), the initial state on it, and the cost, then re-solves.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from planners.ilqr import ILQROptions, ILQRResult, evaluate_policy, solve
from planners.problem import HybridProblem, tracking_problem
from vsa_envs.models.hybrid import Array, HybridModel
from vsa_envs.tasks import PeriodicTrackingTask

__all__ = [
    "FrequencyResult",
    "TemporalOptions",
    "TemporalResult",
    "beta_gradient",
    "optimize_frequency",
    "optimize_scale",
    "optimize_times",
    "time_cost",
]


@dataclass(frozen=True)
class TemporalOptions:
    """Settings of the outer (temporal) loop.

    Attributes:
        max_iter: outer iterations (gradient steps).
        learning_rate: ``eta`` of eq. (28); ``None`` sizes the first step to ``max_step``.
        max_step: cap on ``|beta_j - 1|`` per step.
        grow, shrink: ``eta`` is multiplied by ``grow`` after a step that lowered the cost and by
            ``shrink`` (and the step retried) after one that did not.
        max_backtracks: retries of one step before the loop stops (no descent found).
        tol_beta: stop when ``max |beta_j - 1|`` of an accepted step is below this.
        tol_cost: stop when an accepted step lowers the cost by less than ``tol_cost * |J|``.
        gradient: ``"policy"`` or ``"resolve"`` (see the module docstring).
        step_scaling: ``"global"`` (one ``eta`` for every phase) or ``"per_phase"`` (each phase's gradient
            divided by the running RMS of its own, see the module docstring).
        polish: extra inner solves (each ``ilqr.max_iter`` iterations at most) of the start and of a trial that
            stopped at its iteration limit without lowering the cost; 0: none.
        fd_step: relative central-difference step ``h`` in ``beta``.
        time_weights: ``w`` of the time cost: a scalar (``w T_f``) or one weight per phase duration.
        optimize: which phases' durations are free (mask of length P); default all.
        ilqr: options of the inner iLQR solves.
    """

    max_iter: int = 100
    learning_rate: float | None = None
    max_step: float = 0.1
    grow: float = 1.5
    shrink: float = 0.4
    max_backtracks: int = 12
    tol_beta: float = 1e-6
    tol_cost: float = 1e-10
    gradient: str = "policy"
    step_scaling: str = "global"
    polish: int = 0
    fd_step: float = 1e-5
    time_weights: float | Sequence[float] = 0.0
    optimize: Sequence[bool] | None = None
    ilqr: ILQROptions = field(default_factory=ILQROptions)

    def __post_init__(self) -> None:
        if self.gradient not in ("policy", "resolve"):
            raise ValueError("gradient must be 'policy' or 'resolve'")
        if self.step_scaling not in ("global", "per_phase"):
            raise ValueError("step_scaling must be 'global' or 'per_phase'")
        if self.polish < 0:
            raise ValueError("polish must be >= 0")
        if not (0 < self.max_step < 1) or not (0 < self.shrink < 1 <= self.grow) or self.fd_step <= 0:
            raise ValueError("need 0 < max_step < 1, 0 < shrink < 1 <= grow and fd_step > 0")


def time_cost(problem: HybridProblem, weights: float | Sequence[float]) -> float:
    """``sum_j w_j N_j dt_j``; a scalar ``w`` gives ``w (T_f - T_0)``."""
    w = np.broadcast_to(np.asarray(weights, dtype=np.float64), (problem.n_phases,))
    return float(w @ problem.durations)


@dataclass(frozen=True, eq=False)
class TemporalResult:
    """Outcome of :func:`optimize_times` / :func:`optimize_frequency`.

    Attributes:
        problem: the problem at the optimised times; result: its iLQR solution.
        scale: accumulated time scaling per phase, ``dt_initial / dt_final`` (product of the betas).
        switch_times, t_final: ``T_1..T_K`` and ``T_f`` (eqs. 29-30).
        cost: ``J* + time cost`` at the end; ilqr_cost: ``J*`` alone.
        cost_history, scale_history: per accepted step (the first entry is the start).
        gradient: the last ``dJ/dbeta``; iterations: gradient steps taken; solves: iLQR solves run.
        converged, status, message: how the loop ended (``status``: ``"converged"``, ``"max_iter"``,
            ``"ilqr_not_converged"``: the outer test was met but the inner solve at the final times hit its
            limit, ``"gradient_failed"``, ``"ilqr_failed"``: a non-finite cost); ``converged`` also needs
            the final inner solve converged; wall_time: seconds.
    """

    problem: HybridProblem
    result: ILQRResult
    scale: Array
    switch_times: Array
    t_final: float
    cost: float
    ilqr_cost: float
    cost_history: Array
    scale_history: Array
    gradient: Array
    iterations: int
    solves: int
    converged: bool
    status: str
    message: str
    wall_time: float


def beta_gradient(
    make_problem: Callable[[Array], HybridProblem],
    scale: Array,
    result: ILQRResult,
    time_weights: float | Sequence[float] = 0.0,
    method: str = "policy",
    fd_step: float = 1e-5,
    mask: Array | None = None,
    ilqr_options: ILQROptions | None = None,
) -> tuple[Array, int]:
    """``dJ/dbeta`` at ``beta = 1`` by central differences (``J`` includes the time cost).

    Args:
        make_problem: maps a positive scale vector (P,) to the problem at those time scalings.
        scale: the current scale (P,); ``result`` is the converged solve of ``make_problem(scale)``.
        result: the converged iLQR solution at ``scale``.
        method: ``"policy"`` (time-scaled feedback law) or ``"resolve"`` (re-optimised cost).
        fd_step: relative step ``h``.
        mask: phases to differentiate (others get 0).

    Returns:
        ``(gradient (P,), number of iLQR solves used)``.
    """
    scale = np.asarray(scale, dtype=np.float64)
    P = scale.size
    mask = np.ones(P, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    g = np.zeros(P)
    solves = 0
    for j in np.flatnonzero(mask):
        vals = []
        for sgn in (1.0, -1.0):
            beta = np.ones(P)
            beta[j] += sgn * fd_step
            prob = make_problem(scale * beta)
            if method == "policy":
                J, _ = evaluate_policy(prob, result)
            else:
                J = solve(prob, u_init=result, options=ilqr_options).cost
                solves += 1
            vals.append(J + time_cost(prob, time_weights))
        g[j] = (vals[0] - vals[1]) / (2.0 * fd_step)
    return g, solves


def _polished(problem: HybridProblem, result: ILQRResult, opt: TemporalOptions, beat: float) -> tuple[ILQRResult, int]:
    """``result`` solved on from itself while it stopped at its iteration limit, up to ``opt.polish`` more solves,
    or until its cost (with the time cost) is below ``beat``. Returns ``(result, solves run)``."""
    n = 0
    tc = time_cost(problem, opt.time_weights)
    while n < opt.polish and result.status == "max_iter" and not result.cost + tc < beat:
        result = solve(problem, u_init=result, options=opt.ilqr)
        n += 1
    return result, n


def optimize_scale(
    make_problem: Callable[[Array], HybridProblem],
    scale0: Array,
    options: TemporalOptions | None = None,
    u_init: Array | ILQRResult | None = None,
    callback: Callable[[int, Array, float], None] | None = None,
) -> TemporalResult:
    """The outer loop of paper 2 Algorithm 1 on any scale vector: gradient descent on ``scale`` for the
    family of problems ``make_problem(scale)``, the iLQR inside (see the module docstring).

    :func:`optimize_times` runs it on the per-phase time scalings (``problem.with_time_scaling``),
    :func:`optimize_frequency` on the frequency ratio, and
    :func:`planners.stiffness.optimize_constant_stiffness` on ``k / k0``.

    Args:
        make_problem: the problem at a scale vector.
        scale0: the starting scale vector, one entry per phase of ``make_problem(scale0)`` (the size of
            ``options.optimize`` and of the gradient).
        options: outer-loop settings (``options.ilqr`` for the inner solves; ``time_weights`` adds the
            time cost of :func:`time_cost`).
        u_init: initial controls or a previous result (warm start) of the first solve.
        callback: called as ``callback(iteration, scale, cost)`` after each accepted step.
    """
    opt = options if options is not None else TemporalOptions()
    t_start = time.perf_counter()
    scale = np.asarray(scale0, dtype=np.float64).copy()
    problem = make_problem(scale)
    P = problem.n_phases
    mask = np.ones(P, dtype=bool) if opt.optimize is None else np.asarray(opt.optimize, dtype=bool)
    if mask.shape != (P,):
        raise ValueError(f"optimize must have {P} entries")
    result = solve(problem, u_init, opt.ilqr)
    result, n = _polished(problem, result, opt, -np.inf)
    solves = 1 + n
    J = result.cost + time_cost(problem, opt.time_weights)
    sq = np.zeros(P)  # running mean of g^2 per phase (step_scaling="per_phase")
    costs, scales = [J], [scale.copy()]
    eta = opt.learning_rate
    status, message, converged = "max_iter", f"iteration limit {opt.max_iter} reached", False
    g = np.zeros(P)
    it = 0
    # an inner solve stopped by its iteration limit still yields a trajectory and its true cost at those times:
    # the descent goes on from it (the gradient is then that of its feedback law's cost, an upper bound on J*);
    # only a non-finite cost stops the loop, and the result says whether its inner solve converged (below)
    if not np.isfinite(J):
        status, message = "ilqr_failed", f"the inner iLQR's cost is not finite: {result.message}"
    while np.isfinite(J) and it < opt.max_iter:
        g, n = beta_gradient(make_problem, scale, result, opt.time_weights, opt.gradient, opt.fd_step, mask, opt.ilqr)
        solves += n
        if not np.all(np.isfinite(g)):
            status, message = "gradient_failed", "the beta-gradient is not finite"
            break
        gmax = float(np.abs(g).max())
        if gmax == 0.0:
            converged, status, message = True, "converged", "zero gradient"
            break
        d = g  # the descent direction's gradient: scaled per phase or not
        if opt.step_scaling == "per_phase":
            sq = g**2 if it == 0 else 0.9 * sq + 0.1 * g**2
            rms = np.sqrt(sq)
            d = np.divide(g, rms, out=np.zeros(P), where=rms > 0)
        if eta is None:
            eta = opt.max_step / float(np.abs(d).max())
        accepted = False
        for _ in range(opt.max_backtracks + 1):
            step = np.clip(-eta * d, -opt.max_step, opt.max_step)  # eq. (28), beta = 1 + step
            if float(np.abs(step).max()) < opt.tol_beta:
                break
            cand_scale = scale * (1.0 + step)
            cand_problem = make_problem(cand_scale)
            cand = solve(cand_problem, u_init=result, options=opt.ilqr)
            cand, n = _polished(cand_problem, cand, opt, J)
            solves += 1 + n
            J_new = cand.cost + time_cost(cand_problem, opt.time_weights)
            if np.isfinite(J_new) and J_new < J:  # a lower cost is a descent, converged inner solve or not
                accepted = True
                break
            eta *= opt.shrink
        if not accepted:
            converged, status = True, "converged"
            message = f"no beta step larger than tol_beta = {opt.tol_beta:g} lowers the cost (|dJ/dbeta| = {gmax:.3g})"
            break
        it += 1
        rel = (J - J_new) / max(abs(J), 1e-300)
        scale, problem, result, J = cand_scale, cand_problem, cand, J_new
        costs.append(J)
        scales.append(scale.copy())
        eta *= opt.grow
        if callback is not None:
            callback(it, scale, J)
        if float(np.abs(step).max()) < opt.tol_beta or rel < opt.tol_cost:
            converged, status = True, "converged"
            message = f"step {float(np.abs(step).max()):.3g} / relative decrease {rel:.3g} below tolerance"
            break
    if not result.converged:  # the times may be fine, but the controls at them are not an optimum
        converged = False
        if status == "converged":
            status = "ilqr_not_converged"
        message += f"; the inner iLQR at the final times did not converge ({result.status}: {result.message})"
    return TemporalResult(
        problem=problem,
        result=result,
        scale=scale,
        switch_times=problem.switch_times,
        t_final=problem.t_final,
        cost=float(J),
        ilqr_cost=float(result.cost),
        cost_history=np.asarray(costs),
        scale_history=np.asarray(scales),
        gradient=g,
        iterations=it,
        solves=solves,
        converged=converged,
        status=status,
        message=message,
        wall_time=time.perf_counter() - t_start,
    )


def optimize_times(
    problem: HybridProblem,
    u_init: Array | ILQRResult | None = None,
    options: TemporalOptions | None = None,
    callback: Callable[[int, Array, float], None] | None = None,
) -> TemporalResult:
    """Optimise the switching instants and the final time of ``problem`` (paper 2 Algorithm 1).

    The step counts stay fixed; phase ``j``'s step becomes ``dt_j / scale_j``.

    Args:
        problem: the multi-phase problem at the initial times.
        u_init: initial controls or a previous result (warm start).
        options: outer-loop settings (``options.ilqr`` for the inner solves).
        callback: called as ``callback(iteration, scale, cost)`` after each accepted step.
    """
    opt = options if options is not None else TemporalOptions()
    return optimize_scale(problem.with_time_scaling, np.ones(problem.n_phases), opt, u_init, callback)


@dataclass(frozen=True, eq=False)
class FrequencyResult(TemporalResult):
    """:class:`TemporalResult` of a periodic task, plus the frequency path.

    Attributes:
        omega: the optimised frequency (rad/s); omega_history: per accepted step.
        task: the task at ``omega``.
    """

    omega: float = 0.0
    omega_history: Array = field(default_factory=lambda: np.zeros(0))
    task: PeriodicTrackingTask | None = None


def optimize_frequency(
    model: HybridModel,
    task: PeriodicTrackingTask,
    x0_extra: Array | None = None,
    options: TemporalOptions | None = None,
    integrator: str = "rk4",
    u_init: Array | ILQRResult | None = None,
    callback: Callable[[int, Array, float], None] | None = None,
    u_min: Array | None = None,
    u_max: Array | None = None,
) -> FrequencyResult:
    """Paper 1 Algorithm 1 (temporal part): optimise the frequency ``omega`` of a periodic task.

    Each outer step solves the tracking problem at the current ``omega`` (``N = task.n_steps`` steps
    kept; ``dt`` scaled, eq. 19), differentiates the optimal cost with respect to the time scaling
    ``beta = omega'/omega``, steps ``omega <- beta omega``, and recomputes the reference, the initial
    state on it (``task.initial_state(x0_extra)``) and the cost.

    Args:
        model: the plant.
        task: the task at the initial frequency.
        x0_extra: the initial values of the untracked state components (e.g. a stiffness).
        options: outer-loop settings (``time_weights`` adds ``w T`` for the period).
        integrator: ``"rk4"`` or ``"euler"``.
    """
    opt = options if options is not None else TemporalOptions()
    omega0 = task.reference.omega

    def make_problem(scale: Array) -> HybridProblem:
        t = task.with_frequency(omega0 * float(scale[0]), keep_steps=True)
        return tracking_problem(model, t, t.initial_state(x0_extra), integrator, u_min, u_max)

    res = optimize_scale(make_problem, np.ones(1), opt, u_init, callback)
    omegas = omega0 * res.scale_history[:, 0]
    return FrequencyResult(
        **{f: getattr(res, f) for f in TemporalResult.__dataclass_fields__},
        omega=float(omega0 * res.scale[0]),
        omega_history=omegas,
        task=task.with_frequency(omega0 * float(res.scale[0]), keep_steps=True),
    )
