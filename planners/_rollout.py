"""Compiled forward passes of the hybrid iLQR: one numba call per rollout (issue 20 item 1).

:func:`rollout_closed_loop` runs the closed-loop rollout of :func:`planners.core.rollout_policy` (and the open-loop
one of :func:`planners.core.rollout`) node by node in compiled code, on the model's
:class:`~vsa_envs.models.hybrid.ModelKernels`: at every step the feedback law with clipping
``u_k = clip(ubar_k + alpha l_k + L_k (x_k - xbar_k), lo, hi)`` (the arithmetic of the numba backend's policy
kernel), the integrator step of the step's phase (RK4 or explicit Euler) with the exact Jacobians of the discrete
map (RK4: the env step's compiled :func:`vsa_envs.sim.compiled._rk4_jac_row`, the one that
:func:`~vsa_envs.sim.compiled.linearize_rk4` runs; Euler: :func:`vsa_envs.sim.integrators.euler_with_jacobians`'
arithmetic), and at a phase's last step the time-based switch: the pre-jump state kept, the jump map of the phase's
transition applied. The model's kernels are the compiled ones of the env step
(:func:`vsa_envs.sim.compiled.compile_kernels`): one definition of each robot for the env, the numpy methods and
the planner.

Available when the model runs its kernels, Jacobians included (:func:`vsa_envs.models.hybrid.runs_kernels`), and
numba imports (neither ``VSA_ENVS_NO_NUMBA`` nor ``VSA_PLANNERS_NO_NUMBA`` set); otherwise the planner keeps its
Python paths (the parallel Newton rollout and the sequential one).

The functions of :data:`TEMPLATE` call the kernels by the global names ``model_f``, ``model_jacobians`` and
``model_jump`` (and the env step's ``_rk4_jac_row``); :func:`compile_rollout` compiles one copy per robot with
those names bound to the robot's compiled kernels, cached on disk under a tag that hashes the template's and the
kernels' code (the env step's scheme:
:mod:`vsa_envs.sim.compiled`).
"""

from __future__ import annotations

import hashlib
import inspect
import os
import sys
import types
from typing import Any

import numpy as np

from planners._kernels import policy_row
from vsa_envs.models.hybrid import Array, HybridModel, runs_kernels

__all__ = ["available", "compile_rollout", "rollout_closed_loop", "schedule"]

try:
    if os.environ.get("VSA_PLANNERS_NO_NUMBA") or os.environ.get("VSA_ENVS_NO_NUMBA"):
        raise ImportError("numba disabled")
    import numba

    from vsa_envs.sim import compiled as _sim

    HAVE_NUMBA = _sim.compiled_available()
except ImportError:  # pragma: no cover - numba is optional
    numba = None
    _sim = None
    HAVE_NUMBA = False


# ================================================================================================
# the template: compiled once per robot with model_f, model_jacobians, model_jump bound to its kernels
# ================================================================================================
def _step_jac(mode, x, u, c, h, rk4, want, xn, A, B, k, y, a, b, dx, du, eye_dx, zeros, y2):
    """One step of the discrete map from ``x`` with ``u`` held into ``xn``, with its Jacobians into ``A (n, n)``,
    ``B (n, m)`` when ``want``. RK4: the env step's compiled :func:`vsa_envs.sim.compiled._rk4_jac_row` (bound by
    :func:`compile_rollout`); Euler: ``x + h f``, ``I + h f_x``, ``h f_u``. Scratch as ``_rk4_jac_row``'s."""
    if rk4:
        _rk4_jac_row(mode, x, u, c, h, want, xn, A, B, k, y, a, b, dx, du, eye_dx, zeros, y2)  # noqa: F821
        return
    n = x.shape[0]
    m = u.shape[0]
    model_f(mode, x, u, c, k[0])  # noqa: F821 - bound by compile_rollout
    for i in range(n):
        xn[i] = x[i] + h * k[0, i]
    if want:
        model_jacobians(mode, x, u, c, a[0], b[0])  # noqa: F821
        for i in range(n):
            for j in range(n):
                A[i, j] = (1.0 if i == j else 0.0) + h * a[0, i, j]
            for j in range(m):
                B[i, j] = h * b[0, i, j]


def rollout_closed_loop(x0, xbar, ubar, l, L, alpha, lo, hi, step_mode, step_h, jump_tr, jump_slot, rk4, want, c,
                        X, U, XM, A, B, quad, Qs, Rs, step_phase, X_ref, has_ref, LX, LU, run):  # fmt: skip
    """The closed-loop rollout from ``x0`` into ``X (N+1, n)``, ``U (N, m)``, the pre-jump states ``XM (K, n)`` and,
    when ``want``, the step Jacobians ``A (N, n, n)``, ``B (N, n, m)``. Step ``k`` runs mode ``step_mode[k]`` for
    ``step_h[k]``; where ``jump_tr[k] >= 0`` the step ends its phase: ``XM[jump_slot[k]]`` is the state it reaches
    and node ``k + 1`` the jump of transition ``jump_tr[k]`` from it. Returns ``-1``, or the first step whose state
    is not finite (the nodes after it are not written).

    With ``quad`` (every phase's running cost quadratic, paper 1 eq. 8: ``Qs[j]``, ``Rs[j]`` of phase ``j`` =
    ``step_phase[k]``, the reference tabulated by step in ``X_ref`` where ``has_ref``), the running cost
    ``sum_j dt_j sum_k (e^T Q e + u^T R u)`` goes into ``run[0]`` (the env step's :func:`quadratic_terms`, per phase
    summed then times its step ``step_h``), and when ``want`` its dt-scaled gradients ``2 Q e dt`` into ``LX (N, n)``
    and ``2 R u dt`` into ``LU (N, m)``."""
    N, m = ubar.shape
    n = x0.shape[0]
    total = 0.0
    acc = 0.0
    k = np.empty((4, n))
    y = np.empty(n)
    a = np.empty((4, n, n))
    b = np.empty((4, n, m))
    dx = np.empty((4, n, n))
    du = np.empty((4, n, m))
    eye_dx = np.empty((n, n))
    zeros = np.zeros((n, max(n, m)))
    xn = np.empty(n)
    y2 = np.empty(max(n, m))
    free = np.empty(m, dtype=np.bool_)
    for i in range(n):
        X[0, i] = x0[i]
    for t in range(N):
        x = X[t]
        u = U[t]
        policy_row(x, xbar[t], ubar[t], l[t], L[t], alpha, lo, hi, u, free)  # the one feedback law
        if quad:
            ph = step_phase[t]
            xr = X_ref[t if has_ref else 0]
            tr_c, co_c = quadratic_terms(x, xr, has_ref, u, Qs[ph], Rs[ph])  # noqa: F821 - the env step's
            acc += tr_c + co_c
            if t == N - 1 or step_phase[t + 1] != ph:  # the phase's sum times its dt (as trajectory_cost)
                total += acc * step_h[t]
                acc = 0.0
            if want:
                h = step_h[t]
                Q, R = Qs[ph], Rs[ph]
                for i in range(n):
                    g = 0.0
                    for j in range(n):
                        e = x[j] - xr[j] if has_ref else x[j]
                        g += (2.0 * e) * Q[j, i]
                    LX[t, i] = g * h
                for i in range(m):
                    g = 0.0
                    for j in range(m):
                        g += (2.0 * u[j]) * R[j, i]
                    LU[t, i] = g * h
        r = t if want else 0  # (without Jacobians A and B may have one row)
        _step_jac(step_mode[t], x, u, c, step_h[t], rk4, want, xn, A[r], B[r], k, y, a, b, dx, du, eye_dx, zeros,
                  y2)
        tr = jump_tr[t]
        ok = True
        if tr >= 0:
            slot = jump_slot[t]
            for i in range(n):
                XM[slot, i] = xn[i]
                if not np.isfinite(xn[i]):
                    ok = False
            model_jump(tr, xn, c, X[t + 1])  # noqa: F821
        else:
            for i in range(n):
                X[t + 1, i] = xn[i]
        for i in range(n):
            if not np.isfinite(X[t + 1, i]):
                ok = False
        if not ok:
            return t
    run[0] = total
    return -1


#: the template's functions, in dependency order
TEMPLATE = (_step_jac, rollout_closed_loop)
_PRIVATE = dict(no_cpython_wrapper=True, no_cfunc_wrapper=True)


def _template_text() -> str:
    """The template's source and the feedback law's it calls (numba's cache does not see a callee change)."""
    fns = (*TEMPLATE, getattr(policy_row, "py_func", policy_row), _sim.quadratic_terms)
    return "\n".join(inspect.getsource(getattr(fn, "py_func", fn)) for fn in fns)


def _tag(kernels) -> str:
    """The kernels' name and a hash of the template's code and the kernels' (the env step's hash of them when its
    helper is there, else this module's source and the kernel functions' bytecode)."""
    h = hashlib.sha256(_template_text().encode())
    try:
        h.update(_sim._source_hash(kernels).encode())
    except AttributeError:  # pragma: no cover - the env step's helper moved: hash the kernels' bytecode
        for slot in ("f", "jacobians", "jump"):
            h.update(getattr(kernels, slot).__code__.co_code)
    return f"{kernels.name}_rollout_{h.hexdigest()[:10]}"


def _copy(fn, tag: str, ns: dict) -> types.FunctionType:
    name = f"{fn.__name__}__{tag}"
    code = fn.__code__.replace(co_name=name, co_qualname=name)
    out = types.FunctionType(code, ns, name, fn.__defaults__, fn.__closure__)
    out.__qualname__ = name
    out.__module__ = __name__
    out.__doc__ = fn.__doc__
    stamp = getattr(_sim, "_STAMP_ATTR", None)
    if stamp is not None:  # numba's cache stamped with the tag (vsa_envs.sim.compiled._TaggedLocator)
        setattr(out, stamp, tag)
    return out


_COMPILED: dict[tuple, Any] = {}


def compile_rollout(kernels) -> Any:
    """The compiled :func:`rollout_closed_loop` for ``kernels`` (one per robot and process)."""
    key = (kernels.name, kernels.f, kernels.jacobians, kernels.jump)
    done = _COMPILED.get(key)
    if done is not None:
        return done
    base = _sim.compile_kernels(kernels)  # the env step's compiled kernels
    kernel_ns = base.linearize_rk4.py_func.__globals__
    tag = _tag(kernels)
    ns: dict[str, Any] = dict(vars(sys.modules[__name__]))
    for name in ("model_f", "model_jacobians", "model_jump", "_rk4_jac_row", "quadratic_terms"):
        ns[name] = kernel_ns[name]
    fns = {}
    for fn in TEMPLATE:
        opts = dict(cache=True, **(_PRIVATE if fn.__name__.startswith("_") else {}))
        ns[fn.__name__] = fns[fn.__name__] = numba.njit(**opts)(_copy(fn, tag, ns))
    _COMPILED[key] = done = fns["rollout_closed_loop"]
    return done


def available(model: HybridModel) -> bool:
    """Whether the compiled rollout can run ``model``: numba, and the model runs its kernels with Jacobians."""
    return HAVE_NUMBA and runs_kernels(model, jacobians=True)


def schedule(problem) -> tuple[Array, Array, Array, Array]:
    """``(step_mode (N,), step_h (N,), jump_tr (N,), jump_slot (N,))`` of the problem's time-based switching
    schedule (remembered on the problem)."""
    cached = problem.__dict__.get("_compiled_schedule")
    if cached is not None:
        return cached
    N = problem.n_steps
    mode = np.empty(N, dtype=np.int64)
    h = np.empty(N)
    tr = np.full(N, -1, dtype=np.int64)
    slot = np.zeros(N, dtype=np.int64)
    starts = problem.phase_starts
    for j, ph in enumerate(problem.phases):
        s, e = int(starts[j]), int(starts[j + 1])
        mode[s:e] = ph.mode
        h[s:e] = ph.dt
        if j < problem.n_phases - 1:
            tr[e - 1] = ph.transition
            slot[e - 1] = j
    out = (mode, h, tr, slot)
    object.__setattr__(problem, "_compiled_schedule", out)
    return out
