"""Initial control sequences for the iLQR where the zero control is a trap.

At the hanging rest state with zero pretension, the MACCEPA brachiator (paper 2 Sec. IV-B, models.md
§3.1-3.2) has zero joint stiffness, and the elbow torque is insensitive to both servo commands
(``tau ~ sin(qm1 - q2) F`` with ``F = 0`` and ``sin(qm1 - q2) = 0``): ``u = 0`` is a stationary point of
the swing-up problem and an iLQR started there stops at once (models.md §3.2, "note for the
optimiser"). :func:`pumping_controls` is the documented way out: a pretensioned command ``u2 > 0`` with
a pumping oscillation of the equilibrium command ``u1`` near the arm's natural frequency (about 5.7
rad/s, models.md §5 item 8), clipped to the command box.

:func:`resample_controls` carries a solution over to another step count per phase (a coarse solve refined on
a fine grid, a plan on an env's grid): the warm start of the next solve.
"""

from __future__ import annotations

import numpy as np

from vsa_envs.models.hybrid import Array

__all__ = ["MACCEPA_PUMP_FREQUENCY", "pumping_controls", "resample_controls"]

#: the MACCEPA arm's first natural frequency about hanging, servos locked (rad/s): 5.650 at zero and
#: 5.786 at full pretension (models.md §5 item 8); the pumping default
MACCEPA_PUMP_FREQUENCY = 5.7


def pumping_controls(
    t: Array,
    amplitude: float = 0.5,
    omega: float = MACCEPA_PUMP_FREQUENCY,
    pretension: float = np.pi / 4,
    phase: float = 0.0,
    u_min: Array | None = None,
    u_max: Array | None = None,
) -> Array:
    """``u(t) = [amplitude sin(omega t + phase), pretension]`` at the step times ``t (N,)``: shape (N, 2).

    Args:
        t: step times (s), e.g. ``problem.times()[:-1]``.
        amplitude: of the equilibrium command ``u1`` (rad).
        omega: pumping frequency (rad/s); default the arm's first natural frequency.
        pretension: the constant pretension command ``u2`` (rad), > 0 to leave the stationary point.
        phase: of the oscillation (rad).
        u_min, u_max: command box (2,), applied by clipping; ``None``: none.
    """
    t = np.asarray(t, dtype=np.float64).reshape(-1)
    u = np.empty((t.size, 2))
    u[:, 0] = amplitude * np.sin(omega * t + phase)
    u[:, 1] = pretension
    if u_min is not None or u_max is not None:
        lo = -np.inf if u_min is None else np.asarray(u_min, dtype=np.float64)
        hi = np.inf if u_max is None else np.asarray(u_max, dtype=np.float64)
        u = np.clip(u, lo, hi)
    return u


def resample_controls(u: Array, starts_from: Array, starts_to: Array) -> Array:
    """The controls ``u`` of a multi-phase plan on another step count per phase: piecewise linear in each
    phase's normalised time, phase by phase (no phase borrows from its neighbours).

    Step ``k`` of a phase of ``n`` steps sits at its midpoint ``s = (k + 1/2) / n``; the new steps are
    interpolated between those points (``numpy.interp``), and those before the first midpoint or after the
    last take the end values. A sequence with the same step counts comes back unchanged.

    Args:
        u: controls, shape ``(N, m)``.
        starts_from: the step index where each phase of ``u`` starts, plus ``N``, shape ``(P+1,)``
            (:attr:`planners.ILQRResult.phase_starts`).
        starts_to: the same for the new grid, shape ``(P+1,)``, e.g. ``[0, *cumsum(task.phase_steps)]``.

    Returns:
        the resampled controls, shape ``(starts_to[-1] - starts_to[0], m)``.
    """
    u = np.asarray(u, dtype=np.float64)
    if len(starts_from) != len(starts_to):
        raise ValueError(f"the two grids have different phase counts ({len(starts_from) - 1} and {len(starts_to) - 1})")
    out = []
    for j in range(len(starts_to) - 1):
        seg = u[starts_from[j] : starts_from[j + 1]]
        n_to = int(starts_to[j + 1] - starts_to[j])
        s_from = (np.arange(len(seg)) + 0.5) / len(seg)
        s_to = (np.arange(n_to) + 0.5) / n_to
        out.append(np.stack([np.interp(s_to, s_from, seg[:, i]) for i in range(u.shape[1])], -1))
    return np.concatenate(out)
