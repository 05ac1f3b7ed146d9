"""The saltation matrix: the linearisation of the event-based flow across a jump.

With *time-based* switching (paper 2, where the switching instants are decision variables) a
perturbation ``dx-`` of the pre-jump state maps to ``dx+ = Gamma dx-`` (eq. 18). With *state-triggered*
switching the perturbation also moves the event time, by ``dT = -g_x . dx- / (g_x . f_minus)``, and
the linearised map from a fixed time just before the event to a fixed time just after it is the
saltation matrix (e.g. Kong et al., "Saltation matrices: the essential tool for linearizing hybrid
dynamical systems")::

    Xi = Gamma + (f_plus - Gamma f_minus) g_x^T / (g_x^T f_minus)

with ``f_minus = f_i(x-, u)`` in the source mode, ``f_plus = f_j(Delta(x-), u)`` in the target mode,
``Gamma = dDelta/dx (x-)`` and ``g_x`` the guard gradient at ``x-`` (this form assumes a guard and a
jump map that do not depend on time).
"""

from __future__ import annotations

import numpy as np

from vsa_envs.models.hybrid import Array, HybridModel
from vsa_envs.sim.integrators import field

__all__ = ["saltation_matrix"]


#: relative size of ``|g_x . f_minus|`` against ``|g_x| |f_minus|`` below which the flow counts as tangent
TANGENT_TOL = 1e-12


def saltation_matrix(
    model: HybridModel,
    transition: int,
    x_minus: Array,
    u: Array,
    w: Array | None = None,
    on_tangent: str = "raise",
) -> Array:
    """Saltation matrix ``Xi`` of ``transition`` at the pre-jump state ``x_minus``.

    Args:
        model: the hybrid model.
        transition: index into ``model.transitions``.
        x_minus: pre-jump state(s), shape ``(..., n)``.
        u: the input held across the event, shape ``(..., m)`` (broadcast with ``x_minus``).
        w: optional external generalised force, shape ``(..., n_w)``, included in both fields.
        on_tangent: what to do where the flow is tangent to the guard
            (``|g_x . f_minus| <= TANGENT_TOL |g_x| |f_minus|``; the event time is then not a
            differentiable function of the state): ``"raise"`` (``ValueError``) or ``"gamma"``
            (return ``Gamma`` there, the time-based linearisation).

    Returns:
        ``Xi``, shape ``(..., n, n)``.

    Raises:
        ValueError: at a tangency with ``on_tangent="raise"``, or if a term is not finite.
    """
    if on_tangent not in ("raise", "gamma"):
        raise ValueError(f"on_tangent must be 'raise' or 'gamma', got {on_tangent!r}")
    tr = model.transitions[transition]
    x_minus = np.asarray(x_minus, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    x_plus = np.asarray(model.jump(transition, x_minus), dtype=np.float64)
    gamma = np.asarray(model.jump_jacobian(transition, x_minus), dtype=np.float64)
    f_minus = field(model, tr.source, x_minus, u, w)
    f_plus = field(model, tr.target, x_plus, u, w)
    g_x = np.asarray(model.guard_gradient(transition, x_minus), dtype=np.float64)
    g_x = np.broadcast_to(g_x, f_minus.shape)
    rate = np.sum(g_x * f_minus, axis=-1)  # dg/dt at the event, (...)
    tangent = np.abs(rate) <= TANGENT_TOL * np.linalg.norm(g_x, axis=-1) * np.linalg.norm(f_minus, axis=-1)
    if np.any(tangent) and on_tangent == "raise":
        raise ValueError(
            f"saltation matrix of {tr.name!r}: the flow is tangent to the guard (g_x . f = {rate}); "
            "the event time is not differentiable there"
        )
    jump_of_field = f_plus - np.einsum("...ij,...j->...i", gamma, f_minus)  # f_plus - Gamma f_minus
    safe_rate = np.where(tangent, 1.0, rate)
    xi = gamma + jump_of_field[..., :, None] * g_x[..., None, :] / safe_rate[..., None, None]
    if np.any(tangent):
        xi = np.where(tangent[..., None, None], gamma, xi)
    if not np.all(np.isfinite(xi)):
        raise ValueError(f"saltation matrix of {tr.name!r} is not finite")
    return xi
