"""Fixed-step discretisations of a model's vector field, with the Jacobians of the discrete maps.

The simulator steps with :func:`rk4`; the planners linearise the same maps with
:func:`rk4_with_jacobians` or :func:`euler_with_jacobians` (paper 2 eq. 17). Everything is batched
over leading dimensions: ``x: (..., n)``, ``u: (..., m)``, ``h`` a float or an array of shape ``(...)``.

:func:`rk4` optionally takes an external generalised force ``w (..., n_w)``, held over the step like
``u``; it then integrates ``f(x, u) + model.disturbance_field(x, w)``. With ``w = None`` the
arithmetic is exactly that of the undisturbed field.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from vsa_envs.models.hybrid import Array, HybridModel, runs_kernels

__all__ = ["euler", "euler_with_jacobians", "field", "rk4", "rk4_with_jacobians"]


def _h(h: float | Array) -> float | Array:
    return h if np.ndim(h) == 0 else np.asarray(h)[..., None]


def euler(model: HybridModel, mode: int, x: Array, u: Array, h: float | Array) -> Array:
    """Explicit Euler ``x + h f(x, u)``."""
    return x + _h(h) * model.f(mode, x, u)


def euler_with_jacobians(
    model: HybridModel, mode: int, x: Array, u: Array, h: float | Array
) -> tuple[Array, Array, Array]:
    """Explicit Euler step and its Jacobians ``A = I + h f_x``, ``B = h f_u`` (paper 2 eq. 17).

    Returns ``(x_next (..., n), A (..., n, n), B (..., n, m))``.
    """
    fx, fu = model.jacobians(mode, x, u)
    hh = h if np.ndim(h) == 0 else np.asarray(h)[..., None, None]
    n = fx.shape[-1]
    return euler(model, mode, x, u, h), np.eye(n) + hh * fx, hh * fu


def field(model: HybridModel, mode: int, x: Array, u: Array, w: Array | None = None) -> Array:
    """``f(x, u)``, plus ``disturbance_field(x, w)`` unless ``w`` is ``None``: shape ``(..., n)``."""
    if w is None:
        return model.f(mode, x, u)
    return model.f(mode, x, u) + model.disturbance_field(mode, x, w)


def rk4(model: HybridModel, mode: int, x: Array, u: Array, h: float | Array, w: Array | None = None) -> Array:
    """One classical Runge-Kutta step with the input ``u`` (and the force ``w``) held constant over the step."""
    hv = _h(h)
    if w is None:
        k1 = model.f(mode, x, u)
        k2 = model.f(mode, x + 0.5 * hv * k1, u)
        k3 = model.f(mode, x + 0.5 * hv * k2, u)
        k4 = model.f(mode, x + hv * k3, u)
    else:
        k1 = field(model, mode, x, u, w)
        k2 = field(model, mode, x + 0.5 * hv * k1, u, w)
        k3 = field(model, mode, x + 0.5 * hv * k2, u, w)
        k4 = field(model, mode, x + hv * k3, u, w)
    return x + (hv / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _compiled_rows(model: HybridModel, x: Array, u: Array, h: float | Array, jacobians: bool) -> Any:
    """The robot's compiled template when ``x (N, n)``, ``u (N, m)`` and a scalar ``h`` can run compiled (the model
    has kernels, with ``jacobians`` if asked, and numba is there), else ``None``."""
    if not runs_kernels(model, jacobians) or np.ndim(h) != 0:
        return None
    if x.ndim != 2 or u.ndim != 2 or x.shape[0] != u.shape[0] or x.shape[0] < 8:  # a few rows: numpy is as fast
        return None
    from vsa_envs.sim import compiled

    return compiled.compile_kernels(model.kernels) if compiled.compiled_available() else None


def rk4_with_jacobians(
    model: HybridModel, mode: int, x: Array, u: Array, h: float | Array, backend: str = "auto"
) -> tuple[Array, Array, Array]:
    """RK4 step and the exact Jacobians of the discrete RK4 map (chain rule through the stages).

    Returns ``(x_next (..., n), A = dx_next/dx (..., n, n), B = dx_next/du (..., n, m))``. ``backend="auto"`` runs a
    batch ``(N, n)`` of a model with kernel Jacobians compiled (:func:`vsa_envs.sim.compiled.linearize_rk4`, the same
    arithmetic to round-off), ``"numpy"`` always the code below.
    """
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    fns = _compiled_rows(model, x, u, h, True) if backend == "auto" else None
    if fns is not None:
        N, n = x.shape
        m = u.shape[1]
        out = (np.empty((N, n)), np.empty((N, n, n)), np.empty((N, n, m)))
        fns.linearize_rk4(int(mode), np.ascontiguousarray(x), np.ascontiguousarray(u), model.constants, float(h), *out)
        return out
    hv = _h(h)
    hm = h if np.ndim(h) == 0 else np.asarray(h)[..., None, None]
    n = x.shape[-1]
    eye = np.eye(n)

    k1 = model.f(mode, x, u)
    a1, b1 = model.jacobians(mode, x, u)
    x2 = x + 0.5 * hv * k1
    k2 = model.f(mode, x2, u)
    a2, b2 = model.jacobians(mode, x2, u)
    dk2_dx = a2 @ (eye + 0.5 * hm * a1)
    dk2_du = a2 @ (0.5 * hm * b1) + b2
    x3 = x + 0.5 * hv * k2
    k3 = model.f(mode, x3, u)
    a3, b3 = model.jacobians(mode, x3, u)
    dk3_dx = a3 @ (eye + 0.5 * hm * dk2_dx)
    dk3_du = a3 @ (0.5 * hm * dk2_du) + b3
    x4 = x + hv * k3
    k4 = model.f(mode, x4, u)
    a4, b4 = model.jacobians(mode, x4, u)
    dk4_dx = a4 @ (eye + hm * dk3_dx)
    dk4_du = a4 @ (hm * dk3_du) + b4

    x_next = x + (hv / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    A = eye + (hm / 6.0) * (a1 + 2.0 * dk2_dx + 2.0 * dk3_dx + dk4_dx)
    B = (hm / 6.0) * (b1 + 2.0 * dk2_du + 2.0 * dk3_du + dk4_du)
    return x_next, A, B
