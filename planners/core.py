"""Functional core of the hybrid iLQR (paper 2 Sec. III-A): rollout, linearize, quadratize, backward pass.

Every function takes a :class:`~planners.problem.HybridProblem` and plain arrays; the dynamics and
costs are always those of the problem's ``vsa_envs`` objects. Shapes (``N`` steps, ``K = P - 1`` jumps,
``n`` states, ``m`` inputs):

* ``x (N+1, n)``: nodes; node ``k_j`` of phase ``j >= 1`` holds the post-jump state ``x(T_j^+)``;
* ``x_minus (K, n)``: the pre-jump states ``x(T_j^-)`` (paper 2 eq. 2);
* ``u (N, m)``; ``A (N, n, n)``, ``B (N, n, m)``: Jacobians of the discrete map of each step (eq. 15);
  ``G (K, n, n)``: jump Jacobians ``Gamma_j`` (eq. 16/18) of the time-based map that the rollouts
  solve. :func:`jump_linearization` gives the jump Jacobians the *feedback gains* are computed with:
  ``Gamma_j``, or with ``problem.jump_linearization == "saltation"`` the saltation matrices ``Xi_j``
  of state-triggered switching (:func:`vsa_envs.sim.saltation_matrix`, with the control of the step
  ending at the jump; ``Gamma`` where the nominal's flow is tangent to the guard).

Three forward rollouts give the same trajectory (to round-off):

* ``sequential``: one integrator step after the other (the definition), in numpy;
* ``compiled`` (the default, ``ILQROptions(rollout="compiled")``; a model whose kernels have Jacobians, the numba
  backend): the same steps in one compiled call per rollout (:mod:`planners._rollout`: the feedback law with
  clipping, the RK4 or Euler step and its Jacobians, the time-based switches and their jumps, node by node);
  on these CPUs it beats Newton, which needs at least one linearisation of the whole trajectory and more
  (BrachiationVSA-v0's four swings: ~7 instead of ~150 ms per iteration). It equals the sequential rollout to
  round-off. A model without compiled Jacobians (a plug-in robot of plain numpy methods) runs Newton instead;
* ``parallel`` (``newton``): Newton's method on the whole trajectory at once. The residuals
  ``x_{k+1} - Delta(F(x_k, u_k))`` are evaluated with one batched integrator call per phase, and the
  Newton correction is the linear recursion of the linearised hybrid system (a compiled kernel).
  The first guess is the linear prediction of the nominal's linearisation, so near convergence one
  or two evaluations suffice; the Jacobians of the last evaluation are the next linearisation.
  Iterates are accepted only when every residual is below ``newton_tol``; otherwise the rollout is
  finished sequentially from the first step that is off (the prefix before it is already exact).
"""

from __future__ import annotations

import copy
import dataclasses
from typing import NamedTuple

import numpy as np

from planners import _rollout
from planners._kernels import REG_QUU, REG_VXX, feedback, get_backend
from planners.problem import HybridProblem
from vsa_envs.costs import QuadraticRunningCost
from vsa_envs.models.hybrid import Array
from vsa_envs.sim.integrators import euler, euler_with_jacobians, rk4, rk4_with_jacobians
from vsa_envs.sim.saltation import saltation_matrix

__all__ = [
    "CostDerivatives",
    "NonFiniteError",
    "Trajectory",
    "backward_pass",
    "check_convexity",
    "jump_k",
    "jump_linearization",
    "jumps",
    "linearize",
    "quadratize",
    "rollout",
    "rollout_policy",
    "trajectory_cost",
    "with_cached_references",
]

_STEP = {"rk4": rk4, "euler": euler}
_STEP_JAC = {"rk4": rk4_with_jacobians, "euler": euler_with_jacobians}


class NonFiniteError(FloatingPointError):
    """The dynamics, their Jacobians or a cost returned NaN or infinity."""


class Trajectory(NamedTuple):
    """A hybrid trajectory and the linearisation of its discrete maps (``None`` if not computed); the compiled
    rollout of a problem whose running costs are all quadratic also gives their sum and, with the Jacobians, their
    dt-scaled gradients (:func:`_quadratic_running`)."""

    x: Array  # (N+1, n)
    x_minus: Array  # (K, n)
    u: Array  # (N, m)
    A: Array | None = None  # (N, n, n)
    B: Array | None = None  # (N, n, m)
    G: Array | None = None  # (K, n, n)
    running: float | None = None  # the running cost sum_j dt_j sum_k h(x_k, u_k, t_k)
    lx: Array | None = None  # (N, n) its gradients, dt-scaled (as CostDerivatives.lx)
    lu: Array | None = None  # (N, m)


class CostDerivatives(NamedTuple):
    """dt-scaled running-cost derivatives per step and the via-point / terminal derivatives."""

    lx: Array  # (N, n)
    lu: Array  # (N, m)
    lxx: Array  # (N, n, n)
    luu: Array  # (N, m, m)
    lux: Array  # (N, m, n)
    px: Array  # (K, n)    via-point costs at x_minus
    pxx: Array  # (K, n, n)
    fx: Array  # (n,)      terminal cost (plus the last phase's via-point cost) at x_N
    fxx: Array  # (n, n)


def jump_k(problem: HybridProblem) -> Array:
    """Step index ``k`` of each jump (node ``k+1`` is post-jump), shape (K,), int64."""
    return np.ascontiguousarray(problem.phase_starts[1:-1] - 1, dtype=np.int64)


class _Static(NamedTuple):
    """What the iterations of a solve read of a problem and never change (:func:`_static`)."""

    lo: Array  # (m,) ``problem.bounds()``
    hi: Array
    bounded: bool  # ``problem.has_bounds``
    jump_k: Array  # (K,) :func:`jump_k`
    compiled: bool  # the model can run the compiled rollout (:func:`planners._rollout.available`)
    slices: list  # ``problem.phase_slices()``


def _static(problem: HybridProblem) -> _Static:
    """The problem's :class:`_Static`, remembered on the problem (its arrays are shared: never written to, and not
    flagged read-only, which would make numba compile a second variant of each kernel)."""
    cached = problem.__dict__.get("_static")
    if cached is None:
        lo, hi = problem.bounds()
        cached = _Static(lo, hi, problem.has_bounds, jump_k(problem), _rollout.available(problem.model),
                         problem.phase_slices())  # fmt: skip
        object.__setattr__(problem, "_static", cached)
    return cached


# --- dynamics -------------------------------------------------------------------------------------
def linearize(problem: HybridProblem, x: Array, u: Array) -> tuple[Array, Array, Array]:
    """Discrete maps of every step and their Jacobians, one batched call per phase.

    Args:
        x: states at the start of each step, shape (N, n) (``x[:-1]`` of a trajectory).
        u: controls, shape (N, m).

    Returns:
        ``(x_next (N, n), A (N, n, n), B (N, n, m))``; ``x_next`` is pre-jump at a phase's last step.
    """
    N, n, m = problem.n_steps, problem.state_dim, problem.control_dim
    step = _STEP_JAC[problem.integrator]
    if problem.n_phases == 1:
        ph = problem.phases[0]
        return step(problem.model, ph.mode, x, u, ph.dt)
    x_next = np.empty((N, n))
    A = np.empty((N, n, n))
    B = np.empty((N, n, m))
    for ph, s in zip(problem.phases, problem.phase_slices(), strict=True):
        x_next[s], A[s], B[s] = step(problem.model, ph.mode, x[s], u[s], ph.dt)
    return x_next, A, B


def jumps(
    problem: HybridProblem, x_minus: Array, u: Array | None = None, linearization: str = "time"
) -> tuple[Array, Array]:
    """Jump maps ``x+ = Delta(x-)`` (eq. 2) and their linearisation at every switch.

    Args:
        x_minus: pre-jump states, shape (K, n).
        u: the controls (N, m); needed for ``"saltation"`` (row ``jump_k[j]``, the step that ends
            at jump ``j``, is held across it).
        linearization: ``"time"`` (``Gamma``, eq. 18; the Jacobian of the time-based map) or
            ``"saltation"`` (``Xi``, the event-based flow's).

    Returns ``(x_plus (K, n), G (K, n, n))``.
    """
    K, n = problem.n_phases - 1, problem.state_dim
    lin = linearization
    if lin not in ("time", "saltation"):
        raise ValueError(f"linearization must be 'time' or 'saltation', got {lin!r}")
    x_plus = np.empty((K, n))
    G = np.empty((K, n, n))
    model = problem.model
    if lin == "saltation" and K:
        if u is None:
            raise ValueError("jumps: the saltation linearisation needs the controls u (N, m)")
        uj = np.asarray(u)[jump_k(problem)]
    for j in range(K):
        tr = problem.phases[j].transition
        if not np.all(np.isfinite(x_minus[j])):  # a diverged iterate: no jump (it is not defined there)
            x_plus[j] = G[j] = np.nan
            continue
        x_plus[j] = model.jump(tr, x_minus[j])
        if lin == "saltation":
            G[j] = saltation_matrix(model, tr, x_minus[j], uj[j], on_tangent="gamma")
        else:
            G[j] = model.jump_jacobian(tr, x_minus[j])
    return x_plus, G


def jump_linearization(problem: HybridProblem, traj: Trajectory) -> Array:
    """The jump Jacobians for the feedback gains, per ``problem.jump_linearization``: ``(K, n, n)``.

    ``"time"``: ``traj.G`` (``Gamma``); ``"saltation"``: the saltation matrices at ``traj.x_minus``
    with the controls ``traj.u``.
    """
    if problem.jump_linearization == "time" or problem.n_phases == 1:
        return traj.G
    return jumps(problem, traj.x_minus, traj.u, "saltation")[1]


def _rollout_sequential(
    problem: HybridProblem,
    xbar: Array,
    ubar: Array,
    l: Array | None,
    L: Array | None,
    alpha: float,
    x_init: Array,
    k_start: int = 0,
) -> Trajectory | None:
    """Step-by-step closed-loop rollout from node ``k_start`` of ``x_init`` (nodes before it kept).

    Returns the trajectory without linearisation, or ``None`` at the first non-finite state.
    """
    N, K = problem.n_steps, problem.n_phases - 1
    lo, hi = problem.bounds()
    model = problem.model
    step = _STEP[problem.integrator]
    x = np.array(x_init, dtype=np.float64)
    u = np.empty_like(ubar)
    x_minus = np.empty((K, problem.state_dim))
    starts = problem.phase_starts
    phase_of_step = np.repeat(np.arange(problem.n_phases), np.diff(starts))
    for j in range(K):  # pre-jump states of switches before k_start are recomputed below
        if starts[j + 1] - 1 < k_start:
            k = int(starts[j + 1] - 1)
            ph = problem.phases[j]
            x_minus[j] = step(model, ph.mode, x[k], _policy_row(xbar, ubar, l, L, alpha, lo, hi, x[k], k), ph.dt)
    for k in range(k_start):
        u[k] = _policy_row(xbar, ubar, l, L, alpha, lo, hi, x[k], k)
    for k in range(k_start, N):
        j = int(phase_of_step[k])
        ph = problem.phases[j]
        u[k] = _policy_row(xbar, ubar, l, L, alpha, lo, hi, x[k], k)
        xn = step(model, ph.mode, x[k], u[k], ph.dt)
        if not np.all(np.isfinite(xn)):
            return None
        if k + 1 == starts[j + 1] and j < K:
            x_minus[j] = xn
            xn = model.jump(ph.transition, xn)
            if not np.all(np.isfinite(xn)):
                return None
        x[k + 1] = xn
    return Trajectory(x, x_minus, u)


def _policy_row(xbar, ubar, l, L, alpha, lo, hi, xk, k):
    """The one feedback law (:func:`planners._kernels.policy_row`) at node ``k`` from state ``xk``."""
    m, n = ubar.shape[1], xk.shape[0]
    return feedback(xk[None], xbar[k : k + 1], ubar[k : k + 1], np.zeros((1, m, n)) if L is None else L[k : k + 1],
                    lo, hi, None if l is None else l[k : k + 1], alpha)[0]  # fmt: skip


def _with_linearization(problem: HybridProblem, traj: Trajectory) -> Trajectory:
    _, A, B = linearize(problem, traj.x[:-1], traj.u)
    _, G = jumps(problem, traj.x_minus)
    return traj._replace(A=A, B=B, G=G)


#: the rollout methods: "compiled" (the default: one compiled call where the model has compiled kernels with
#: Jacobians, else Newton), "parallel" (Newton), "newton" (the same), "sequential" (the step-by-step numpy definition)
ROLLOUT_METHODS = ("parallel", "compiled", "newton", "sequential")


def uses_compiled_rollout(problem: HybridProblem, method: str = "compiled", backend: str = "auto") -> bool:
    """Whether :func:`rollout` and :func:`rollout_policy` with ``method`` run the compiled forward pass
    (:mod:`planners._rollout`): ``method == "compiled"``, a numba backend, and a model that runs its kernels with
    Jacobians (:func:`vsa_envs.models.hybrid.runs_kernels`). Its trajectories equal the sequential numpy rollout's
    to round-off (the Newton rollout's are accepted at residuals of ``newton_tol``)."""
    if method != "compiled" or get_backend(backend).name != "numba":
        return False
    return _static(problem).compiled


def _rollout_compiled(
    problem: HybridProblem, xbar: Array, ubar: Array, l: Array | None, L: Array | None, alpha: float, x0: Array,
    with_jacobians: bool = True,
) -> Trajectory | None:
    """The closed-loop rollout of eq. (21) with its linearisation in one compiled call
    (:func:`planners._rollout.rollout_closed_loop`); ``None`` at a non-finite state or Jacobian. Without
    ``with_jacobians`` the Jacobians are skipped (``A = B = G = None``); the states are bitwise the same (the step's
    arithmetic does not depend on them), so a trial can be linearised by running it again."""
    N, n, m, K = problem.n_steps, problem.state_dim, problem.control_dim, problem.n_phases - 1
    model = problem.model
    fn = _rollout.compile_rollout(model.kernels)
    mode, h, tr, slot = _rollout.schedule(problem)
    lo, hi = _static(problem)[:2]
    quad, Qs, Rs, step_phase, x_ref, has_ref = _quadratic_running(problem)
    x = np.empty((N + 1, n))
    u = np.empty((N, m))
    x_minus = np.empty((K, n))
    rows = N if with_jacobians else 1  # (without Jacobians the kernel writes row 0 only)
    A = np.empty((rows, n, n))
    B = np.empty((rows, n, m))
    grads = quad and with_jacobians
    lx = np.empty((N if grads else 1, n))
    lu = np.empty((N if grads else 1, m))
    run = np.zeros(1)
    bad = fn(
        np.ascontiguousarray(x0, dtype=np.float64), np.ascontiguousarray(xbar), np.ascontiguousarray(ubar),
        np.zeros((N, m)) if l is None else np.ascontiguousarray(l),
        np.zeros((N, m, n)) if L is None else np.ascontiguousarray(L),
        float(alpha), lo, hi, mode, h, tr, slot, problem.integrator == "rk4", bool(with_jacobians), model.constants, x, u,
        x_minus, A, B, quad, Qs, Rs, step_phase, x_ref, has_ref, lx, lu, run,
    )  # fmt: skip
    if bad >= 0:
        return None
    running = float(run[0]) if quad else None
    if not with_jacobians:
        return Trajectory(x, x_minus, u, running=running)
    G = np.empty((K, n, n))
    for j in range(K):
        G[j] = model.jump_jacobian(problem.phases[j].transition, x_minus[j])
    traj = Trajectory(x, x_minus, u, A, B, G, running, lx if grads else None, lu if grads else None)
    return traj if _finite_linearization(traj) else None


def _quadratic_running(problem: HybridProblem) -> tuple:
    """``(quad, Qs (P, n, n), Rs (P, m, m), step_phase (N,), x_ref (N, n), has_ref)`` of the compiled rollout's
    running cost, remembered on the problem: ``quad`` when every phase's running cost is a
    :class:`~vsa_envs.costs.QuadraticRunningCost` (the rollout then evaluates it and its gradients with the env step's
    :func:`~vsa_envs.sim.compiled.quadratic_terms`; the reference tabulated at the step times, zeros in a phase
    without one: ``x - 0`` is ``x``); otherwise ``quad`` is False and the arrays are one-row placeholders it does not
    read."""
    if "_quadratic_running" in problem.__dict__:
        return problem.__dict__["_quadratic_running"]
    N, n, m = problem.n_steps, problem.state_dim, problem.control_dim
    costs = [ph.running_cost for ph in problem.phases]
    if all(type(c) is QuadraticRunningCost for c in costs):
        t = problem.times()
        step_phase = np.empty(N, dtype=np.int64)
        x_ref = np.zeros((N, n))
        has_ref = any(c.reference is not None for c in costs)
        for j, (c, s) in enumerate(zip(costs, problem.phase_slices(), strict=True)):
            step_phase[s] = j
            if c.reference is not None:
                x_ref[s] = np.broadcast_to(np.asarray(c.reference(t[s]), dtype=np.float64), (s.stop - s.start, n))
        out = (True, np.ascontiguousarray([c.Q for c in costs], dtype=np.float64),
               np.ascontiguousarray([c.R for c in costs], dtype=np.float64), step_phase,
               x_ref if has_ref else np.zeros((1, n)), bool(has_ref))  # fmt: skip
    else:
        out = (False, np.zeros((1, n, n)), np.zeros((1, m, m)), np.zeros(1, dtype=np.int64), np.zeros((1, n)), False)
    object.__setattr__(problem, "_quadratic_running", out)
    return out


def rollout(
    problem: HybridProblem,
    u: Array,
    x_guess: Array | None = None,
    method: str = "compiled",
    backend: str = "auto",
    newton_tol: float = 1e-11,
    newton_max_iter: int = 30,
) -> Trajectory:
    """Open-loop rollout of ``u (N, m)`` (clipped to the box) from ``problem.x0``, with linearisation.

    Args:
        u: controls, shape (N, m).
        x_guess: first guess of the states (N+1, n) for the parallel method (default: ``x0`` at
            every node); a previous solution's states make a good warm start.
        method: ``"compiled"`` (the default: one compiled call where the model runs its kernels with Jacobians and
            the backend is numba, else Newton), ``"parallel"`` (Newton on the whole trajectory; ``"newton"`` the
            same) or ``"sequential"`` (the step-by-step numpy definition).

    Raises:
        NonFiniteError: if a state or a Jacobian becomes non-finite.
    """
    lo, hi = _static(problem)[:2]
    u = np.clip(np.asarray(u, dtype=np.float64), lo, hi)
    N, n = problem.n_steps, problem.state_dim
    traj = None
    if uses_compiled_rollout(problem, method, backend):
        traj = _rollout_compiled(problem, np.zeros((N + 1, n)), u, None, None, 0.0, problem.x0)
        if traj is not None:
            return traj
        method = "sequential"  # not finite: the numpy rollout below says where
    x = np.empty((N + 1, n))
    if x_guess is None:
        x[:] = problem.x0
    else:
        x[:] = x_guess
        x[0] = problem.x0
    if method != "sequential" and np.all(np.isfinite(x)):
        guess = Trajectory(x, x[problem.phase_starts[1:-1]], u)  # no linearisation: Newton starts at x
        traj, _ = rollout_policy(
            problem, guess, None, None, 0.0, None, "newton", backend, newton_tol, newton_max_iter
        )
    if traj is None:
        x[0] = problem.x0
        traj = _rollout_sequential(problem, x, u, None, None, 0.0, x)
        if traj is not None:
            traj = _with_linearization(problem, traj)
    if traj is None:
        bad = _first_nonfinite_step(problem, u)
        raise NonFiniteError(
            f"the dynamics returned a non-finite state in the initial rollout at step {bad} "
            f"(t = {problem.times()[bad]:.6g} s); check x0, u_init and the model"
        )
    _check_finite_linearization(problem, traj)
    return traj


def _first_nonfinite_step(problem: HybridProblem, u: Array) -> int:
    x = np.empty((problem.n_steps + 1, problem.state_dim))
    x[0] = problem.x0
    lo, hi = problem.bounds()
    step = _STEP[problem.integrator]
    starts = problem.phase_starts
    for j, ph in enumerate(problem.phases):
        for k in range(int(starts[j]), int(starts[j + 1])):
            xn = step(problem.model, ph.mode, x[k], np.clip(u[k], lo, hi), ph.dt)
            if np.all(np.isfinite(xn)) and k + 1 == starts[j + 1] and ph.transition is not None:
                xn = problem.model.jump(ph.transition, xn)
            if not np.all(np.isfinite(xn)):
                return k
            x[k + 1] = xn
    return -1


def _check_finite_linearization(problem: HybridProblem, traj: Trajectory) -> None:
    for name in ("A", "B", "G"):
        a = getattr(traj, name)
        if not np.all(np.isfinite(a)):
            idx = np.argwhere(~np.isfinite(a))[0]
            raise NonFiniteError(f"non-finite Jacobian {name} at step/switch {int(idx[0])}")


def rollout_policy(
    problem: HybridProblem,
    nominal: Trajectory,
    l: Array | None,
    L: Array | None,
    alpha: float = 1.0,
    x0: Array | None = None,
    method: str = "compiled",
    backend: str = "auto",
    newton_tol: float = 1e-11,
    newton_max_iter: int = 10,
    with_jacobians: bool = True,
) -> tuple[Trajectory | None, int]:
    """Closed-loop rollout of ``u_k = clip(ubar_k + alpha l_k + L_k (x_k - xbar_k))`` (eq. 21).

    Args:
        problem: the problem whose dynamics are rolled out (it may differ from the nominal's
            problem in ``dt``, ``x0`` or costs, with the same step structure).
        nominal: ``xbar, ubar`` and, for the parallel method, the linearisation used for the first
            guess (its linear prediction); without one (``A`` is ``None``), Newton starts at ``xbar``.
        l, L: feedforward (N, m) and feedback (N, m, n) terms; ``None`` for zero.
        alpha: line-search step on ``l``.
        x0: initial state; default ``problem.x0``.
        method: ``"compiled"`` (the default: the compiled rollout where available, :func:`uses_compiled_rollout`,
            else Newton), ``"parallel"`` (Newton on the whole trajectory; ``"newton"`` the same) or ``"sequential"``.
        backend: kernel backend for the parallel method (``"python"``: the kernels uncompiled, no compiled rollout).
        newton_tol: accepted residual ``|x_{k+1} - Delta(F(x_k, u_k))| / (1 + |x_{k+1}|)``.
        newton_max_iter: Newton iterations before the sequential fallback.
        with_jacobians: ``False`` lets the compiled rollout skip the Jacobians (``A = B = G = None``: a
            line-search trial that may be rejected; run it again with ``True`` to linearise it, bitwise the same
            states); the other methods linearise anyway.

    Returns:
        ``(trajectory with linearisation, number of batched evaluations)``; the trajectory is
        ``None`` if a state became non-finite.
    """
    x0 = problem.x0 if x0 is None else np.asarray(x0, dtype=np.float64)
    xbar, ubar = nominal.x, nominal.u
    if method == "sequential":
        xs = np.empty_like(xbar)
        xs[0] = x0
        traj = _rollout_sequential(problem, xbar, ubar, l, L, alpha, xs)
        if traj is None:
            return None, 0
        traj = _with_linearization(problem, traj)
        return (traj if _finite_linearization(traj) else None), 1
    if method not in ROLLOUT_METHODS:
        raise ValueError(f"method must be one of {ROLLOUT_METHODS}, got {method!r}")
    if uses_compiled_rollout(problem, method, backend):
        return _rollout_compiled(problem, xbar, ubar, l, L, alpha, x0, with_jacobians), 1
    kern = get_backend(backend)
    st = _static(problem)
    lo, hi, bounded, jk = st.lo, st.hi, st.bounded, st.jump_k
    N, m, n = problem.n_steps, problem.control_dim, problem.state_dim
    K = problem.n_phases - 1
    l_arr = np.zeros((N, m)) if l is None else l
    L_arr = np.zeros((N, m, n)) if L is None else L
    if bounded:
        du_lo = np.ascontiguousarray(np.broadcast_to(lo, (N, m)) - ubar)
        du_hi = np.ascontiguousarray(np.broadcast_to(hi, (N, m)) - ubar)
    else:
        du_lo, du_hi = _unbounded(N, m)
    if nominal.A is not None:  # first guess: the linear prediction around the nominal
        dx, _, _ = kern.predict(
            nominal.A, nominal.B, jk, nominal.G, x0 - xbar[0], l_arr, L_arr, float(alpha), du_lo, du_hi
        )
        x = xbar + dx
    else:  # first guess: the nominal states themselves
        x = np.array(xbar)
        x[0] = x0
    prev = np.inf
    k_start = 0
    x_eval = x  # the iterate whose residuals were checked last
    G = nominal.G if nominal.G is not None else np.zeros((K, n, n))
    for it in range(1, newton_max_iter + 1):
        u, free = kern.policy(x, xbar, ubar, l_arr, L_arr, float(alpha), lo, hi)
        xn, A, B = linearize(problem, x[:-1], u)
        if K:
            x_minus = xn[jk]
            xn[jk], G = jumps(problem, x_minus)
        else:
            x_minus = np.zeros((0, n))
        r, err = kern.residual(xn, x)
        worst = float(err.max())
        if worst <= newton_tol:
            x[1:] = xn
            traj = Trajectory(x, x_minus, u, A, B, G)
            return (traj if _finite_linearization(traj) else None), it
        x_eval = x
        bad = np.flatnonzero(~(err <= newton_tol))
        k_start = int(bad[0])  # nodes 0..k_start of x_eval satisfy the dynamics
        if not np.isfinite(worst) or (it >= 3 and worst > prev):  # not contracting: finish sequentially
            break
        prev = worst
        Lf = L_arr * free[:, :, None] if bounded else L_arr
        x = x + kern.newton(A, B, jk, G, Lf, r)
    # sequential fallback from the first node that is off (the nodes before it are kept)
    xs = np.array(x_eval)
    xs[0] = x0
    if not np.all(np.isfinite(xs[: k_start + 1])):
        k_start = 0
    traj = _rollout_sequential(problem, xbar, ubar, l, L, alpha, xs, k_start)
    if traj is None:
        return None, newton_max_iter
    traj = _with_linearization(problem, traj)
    return (traj if _finite_linearization(traj) else None), newton_max_iter + 1


_UNBOUNDED: dict[tuple[int, int], tuple[Array, Array]] = {}


def _unbounded(N: int, m: int) -> tuple[Array, Array]:
    """(N, m) arrays of -inf and +inf, the box of an unbounded problem (shared: never written to;
    not flagged read-only, which would make numba compile a second variant of each kernel)."""
    pair = _UNBOUNDED.get((N, m))
    if pair is None:
        pair = _UNBOUNDED[(N, m)] = (np.full((N, m), -np.inf), np.full((N, m), np.inf))
    return pair


def _finite_linearization(traj: Trajectory) -> bool:
    """The states are known finite here; check the Jacobians (one reduction each)."""
    return bool(
        np.isfinite(traj.A.sum()) and np.isfinite(traj.B.sum()) and (traj.G is None or np.isfinite(traj.G.sum()))
    )


# --- costs ----------------------------------------------------------------------------------------
class _GridReference:
    """A reference ``x_ref(t)`` memoised on one time grid; other times are passed through."""

    def __init__(self, fn, t: Array) -> None:
        self.fn = fn
        self.t = np.array(t)
        self.value = np.asarray(fn(self.t))
        self.value.flags.writeable = False

    def __call__(self, t):
        t = np.asarray(t)
        if t.shape == self.t.shape and bool((t == self.t).all()):
            return self.value
        return self.fn(t)


def with_cached_references(problem: HybridProblem) -> HybridProblem:
    """The same problem with every running cost's ``reference`` memoised on its phase's step times.

    Applies to cost dataclasses with a callable ``reference`` field (such as
    :class:`~vsa_envs.costs.QuadraticRunningCost`); the cost itself is evaluated unchanged. The
    copies are shallow (no re-validation) and the result is remembered on ``problem``.
    """
    cached = problem.__dict__.get("_cached_references")
    if cached is not None:
        return cached
    t = problem.times()
    phases = []
    for ph, s in zip(problem.phases, problem.phase_slices(), strict=True):
        c = ph.running_cost
        ref = getattr(c, "reference", None)
        if callable(ref) and not isinstance(ref, _GridReference) and dataclasses.is_dataclass(c):
            c = copy.copy(c)
            object.__setattr__(c, "reference", _GridReference(ref, t[s]))
            ph = copy.copy(ph)
            object.__setattr__(ph, "running_cost", c)
        phases.append(ph)
    fast = copy.copy(problem)
    object.__setattr__(fast, "phases", tuple(phases))
    object.__setattr__(fast, "_cached_references", fast)
    object.__setattr__(problem, "_cached_references", fast)
    return fast


def trajectory_cost(problem: HybridProblem, x: Array, x_minus: Array, u: Array,
                    running: float | None = None) -> tuple[float, dict[str, float]]:  # fmt: skip
    """Composite cost (paper 2 eq. 12 discretised as eq. 19) and its three parts; ``running``: the running part
    where it is known (a compiled rollout's :attr:`Trajectory.running`).

    Returns ``(J, {"running": ..., "via": ..., "terminal": ...})``.
    """
    t = problem.times()
    known = running is not None
    running = float(running) if known else 0.0
    via = 0.0
    for j, (ph, s) in enumerate(zip(problem.phases, _static(problem).slices, strict=True)):
        if not known:
            running += float(ph.running_cost.cost(x[s], u[s], t[s]).sum()) * ph.dt
        if ph.via_cost is not None:
            xv = x_minus[j] if j < problem.n_phases - 1 else x[-1]
            via += float(ph.via_cost.cost(xv))
    terminal = 0.0 if problem.terminal_cost is None else float(problem.terminal_cost.cost(x[-1]))
    return running + via + terminal, {"running": running, "via": via, "terminal": terminal}


class _ConstantHessians(NamedTuple):
    """The Hessians of a problem's costs that are the same at every iterate (costs with ``constant_hessians`` /
    ``constant_hessian``, :mod:`vsa_envs.costs`), built once per problem (:func:`_constant_hessians`); the arrays
    are shared by every :class:`CostDerivatives` of the problem, never written to (and not flagged read-only,
    which would make numba compile a second variant of the backward pass)."""

    running: tuple[bool, ...]  # per phase: its running cost has constant Hessians
    lxx: Array  # (N, n, n) dt-scaled, filled on the steps of those phases
    luu: Array  # (N, m, m)
    lux: Array  # (N, m, n)
    via: tuple[bool, ...]  # per jump: its via-point cost is absent or has a constant Hessian
    pxx: Array  # (K, n, n), filled on those jumps
    final: bool  # the terminal cost and the last phase's via-point cost are absent or have constant Hessians
    final_costs: tuple  # the terminal cost and the last phase's via-point cost, those that are not None
    fxx: Array  # (n, n) their sum where ``final``
    checked: set  # the parts whose convexity check passed, (part, tol)


def _constant_hessians(problem: HybridProblem) -> _ConstantHessians:
    """The problem's :class:`_ConstantHessians` (remembered on the problem)."""
    cached = problem.__dict__.get("_constant_hessians")
    if cached is not None:
        return cached
    N, n, m, K = problem.n_steps, problem.state_dim, problem.control_dim, problem.n_phases - 1
    lxx, luu, lux = np.zeros((N, n, n)), np.zeros((N, m, m)), np.zeros((N, m, n))
    running = []
    for ph, s in zip(problem.phases, problem.phase_slices(), strict=True):
        const = _running_constant(ph.running_cost)
        running.append(const)
        if const:
            nj = s.stop - s.start
            for out, a in zip((lxx, luu, lux), ph.running_cost.constant_hessians(), strict=True):
                out[s] = np.broadcast_to(a, (nj,) + out.shape[1:]) * ph.dt
    pxx = np.zeros((K, n, n))
    via = []
    for j in range(K):
        vc = problem.phases[j].via_cost
        via.append(vc is None or _state_constant(vc))
        if vc is not None and via[-1]:
            pxx[j] = vc.constant_hessian()
    fxx = np.zeros((n, n))
    final_costs = [sc for sc in (problem.terminal_cost, problem.phases[-1].via_cost) if sc is not None]
    final = all(_state_constant(sc) for sc in final_costs)
    if final:
        for sc in final_costs:
            fxx += sc.constant_hessian()
    out = _ConstantHessians(tuple(running), lxx, luu, lux, tuple(via), pxx, final,
                            tuple(final_costs), fxx, set())  # fmt: skip
    hess = CostDerivatives(*(np.zeros(0),) * 2, lxx, luu, lux, np.zeros(0), pxx, np.zeros(0), fxx)
    _check_finite(hess, [lxx, luu, lux, pxx, fxx])
    object.__setattr__(problem, "_constant_hessians", out)
    return out


def _running_constant(cost) -> bool:
    return callable(getattr(cost, "constant_hessians", None)) and callable(getattr(cost, "gradients", None))


def _state_constant(cost) -> bool:
    return callable(getattr(cost, "constant_hessian", None)) and callable(getattr(cost, "gradient", None))


def quadratize(problem: HybridProblem, traj: Trajectory) -> CostDerivatives:
    """Quadratic model of the composite cost along ``traj`` (paper 2 eq. 19), dt-scaled per step.

    The Hessians of costs that declare them constant are the problem's, built once (:func:`_constant_hessians`);
    of those costs only the gradients are evaluated here."""
    x, u = traj.x, traj.u
    N, n, m, K = problem.n_steps, problem.state_dim, problem.control_dim, problem.n_phases - 1
    const = _constant_hessians(problem)
    t = problem.times()
    trailing = ((n,), (m,), (n, n), (m, m), (m, n))
    all_const = all(const.running)
    if all_const and traj.lx is not None:  # the compiled rollout's (quadratic costs)
        outs = [traj.lx, traj.lu]
        phases = ()
    else:
        outs = [np.empty((N,) + tr) for tr in (trailing[:2] if all_const else trailing)]
        phases = zip(problem.phases, _static(problem).slices, const.running, strict=True)
    for ph, s, c in phases:
        nj = s.stop - s.start
        cost = ph.running_cost
        d = cost.gradients(x[s], u[s], t[s]) if c else cost.derivatives(x[s], u[s], t[s])
        for out, a, tr in zip(outs, d, trailing, strict=False):
            out[s] = (a if a.shape == (nj,) + tr else np.broadcast_to(a, (nj,) + tr)) * ph.dt
        if c and not all_const:
            for out, a in zip(outs[2:], (const.lxx, const.luu, const.lux), strict=True):
                out[s] = a[s]
    lx, lu, lxx, luu, lux = (*outs, const.lxx, const.luu, const.lux) if all_const else outs
    px = np.zeros((K, n))
    fresh = outs + [px]  # the arrays evaluated here (the problem's constant Hessians were checked once)
    pxx = const.pxx
    if not all(const.via):
        pxx = np.array(pxx)
        fresh.append(pxx)
    for j in range(K):
        vc = problem.phases[j].via_cost
        if vc is not None:
            if const.via[j]:
                px[j] = vc.gradient(traj.x_minus[j])
            else:
                px[j], pxx[j] = vc.derivatives(traj.x_minus[j])
    fx = np.zeros(n)
    fresh.append(fx)
    if const.final:
        fxx = const.fxx
        for sc in const.final_costs:
            fx += sc.gradient(x[-1])
    else:
        fxx = np.zeros((n, n))
        fresh.append(fxx)
        for sc in const.final_costs:
            gx, gxx = sc.derivatives(x[-1])
            fx += gx
            fxx += gxx
    out = CostDerivatives(lx, lu, lxx, luu, lux, px, pxx, fx, fxx)
    _check_finite(out, fresh)
    return out


def _check_finite(derivs: CostDerivatives, arrays: list) -> None:
    """Raise :class:`NonFiniteError` naming the first non-finite array of ``derivs`` if one of ``arrays`` is not
    finite (one reduction per array)."""
    if not np.isfinite(sum(float(a.sum()) for a in arrays)):
        for name, a in zip(derivs._fields, derivs, strict=True):
            if not np.all(np.isfinite(a)):
                raise NonFiniteError(f"non-finite cost derivative {name}")


def check_convexity(derivs: CostDerivatives, tol: float = 1e-9, problem: HybridProblem | None = None) -> None:
    """Raise ``ValueError`` unless every cost Hessian is positive semi-definite.

    Checked: the joint running-cost Hessian ``[[l_xx, l_xu], [l_ux, l_uu]]`` of every step, every
    via-point Hessian and the terminal Hessian. With the ``problem`` whose :func:`quadratize` made ``derivs``, the
    Hessians that are the problem's constant ones (:func:`_constant_hessians`) are checked once per problem.
    """
    const = None if problem is None else _constant_hessians(problem)
    N, n = derivs.lx.shape
    m = derivs.lu.shape[1]
    checks = []
    if const is None or not (derivs.lxx is const.lxx and ("running", tol) in const.checked):
        blocks = [derivs.lxx, derivs.luu, derivs.lux]
        if N > 1 and all(bool((b == b[:1]).all()) for b in blocks):  # constant Hessian (quadratic costs)
            blocks = [b[:1] for b in blocks]
        lxx, luu, lux = blocks
        H = np.empty((lxx.shape[0], n + m, n + m))
        H[:, :n, :n] = lxx
        H[:, n:, n:] = luu
        H[:, n:, :n] = lux
        H[:, :n, n:] = np.swapaxes(lux, 1, 2)
        checks.append(("running cost", H, "running", derivs.lxx))
    if const is None or not (derivs.pxx is const.pxx and ("via", tol) in const.checked):
        checks.append(("via-point cost", derivs.pxx, "via", derivs.pxx))
    if const is None or not (derivs.fxx is const.fxx and ("terminal", tol) in const.checked):
        checks.append(("terminal cost", derivs.fxx[None], "terminal", derivs.fxx))
    for name, mats, part, src in checks:
        if mats.shape[0]:
            _check_psd(name, mats, tol)
        if const is not None and src is getattr(const, {"running": "lxx", "via": "pxx", "terminal": "fxx"}[part]):
            const.checked.add((part, tol))


def _check_psd(name: str, mats: Array, tol: float) -> None:
    scale = max(1.0, float(np.abs(mats).max()))
    asym = np.abs(mats - np.swapaxes(mats, 1, 2)).max()
    if asym > 1e-9 * scale:
        raise ValueError(f"{name} Hessian is not symmetric (asymmetry {asym:.3g})")
    ev = np.linalg.eigvalsh(0.5 * (mats + np.swapaxes(mats, 1, 2)))
    worst = int(np.argmin(ev.min(axis=1)))
    if ev[worst].min() < -tol * scale:
        raise ValueError(
            f"{name} Hessian is not positive semi-definite at index {worst} "
            f"(smallest eigenvalue {ev[worst].min():.3g}); iLQR needs convex cost models"
        )


# --- backward pass --------------------------------------------------------------------------------
_NO_VXX = np.zeros((0, 0))  # (backward_pass without vxx0: the kernel writes nothing)


def backward_pass(
    problem: HybridProblem,
    traj: Trajectory,
    derivs: CostDerivatives,
    mu: float = 0.0,
    regularization: str = "quu",
    l_warm: Array | None = None,
    backend: str = "auto",
    vxx0: Array | None = None,
) -> tuple[Array, Array, Array, int]:
    """Riccati recursion of the local LQ problem with the jump update of eqs. (23)-(24).

    Levenberg-Marquardt regularisation ``mu`` on ``Q_uu`` (``"quu"``) or on ``V_xx`` (``"vxx"``,
    Tassa et al. 2012). With a control box, each step solves the box-constrained QP in ``du``
    (projected Newton) and the feedback rows of clamped inputs are zero.

    ``vxx0``: an ``(n, n)`` array that receives the value function's Hessian ``V_xx`` at the first node (a
    periodic design closes the recursion with it, :func:`planners.gains.feedback_gains`); ``None``: not asked.

    Returns:
        ``(l (N, m), L (N, m, n), dV (2,), fail_k)`` with the expected cost change
        ``dV[0] alpha + dV[1] alpha^2`` and ``fail_k = -1``, or the step whose ``Q_uu`` was not
        positive definite.
    """
    reg = {"quu": REG_QUU, "vxx": REG_VXX}[regularization]
    N, m = problem.n_steps, problem.control_dim
    st = _static(problem)
    lo, hi, bounded, jk = st.lo, st.hi, st.bounded, st.jump_k
    if bounded:
        du_lo = np.ascontiguousarray(np.broadcast_to(lo, (N, m)) - traj.u)
        du_hi = np.ascontiguousarray(np.broadcast_to(hi, (N, m)) - traj.u)
    else:
        du_lo = du_hi = np.zeros((N, m))
    lw = np.zeros((N, m)) if l_warm is None else np.ascontiguousarray(l_warm)
    kern = get_backend(backend)
    d = derivs
    return kern.backward(
        traj.A, traj.B, jk, traj.G, d.lx, d.lu, d.lxx, d.luu, d.lux, d.px, d.pxx, d.fx, d.fxx,
        du_lo, du_hi, lw, float(mu), reg, bounded, _NO_VXX if vxx0 is None else vxx0,
    )  # fmt: skip
