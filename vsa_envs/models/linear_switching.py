"""The linear switching system of paper 2, Sec. IV-A, eqs. (31)-(32).

Three modes ``x' = A_i x + B_i u`` with ``A_i = [[0, 1], [-k_i, 0]]``, ``B_i = [0, 1]^T`` and
``k = (1, 2, 5)``; the switches ``1 -> 2`` and ``2 -> 3`` apply the jump ``x+ = Gamma x-`` with
``Gamma = diag(1, 0.5)``.

Paper 2 switches this system at given times (the planners' time-based schedule). For an
event-based run the model also carries guards: transition ``j`` fires when state component
``guard_states[j]`` crosses ``guard_levels[j]`` in direction ``guard_directions[j]``, i.e.
``g_j(x) = x[guard_states[j]] - guard_levels[j]`` (defaults: ``x1`` upwards through the via-points
``x1 = 2`` and ``x1 = 5`` of eq. 33). One external force ``w`` acts on ``x2``: ``x2' += w``.

The vector field, the guards and the jump are kernels (:class:`~vsa_envs.models.hybrid.ModelKernels`, numpy and
the compiled env step run them), with the constants ``c = [k_1, k_2, k_3, Gamma_11, Gamma_22, level_1, level_2,
state_1, state_2]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsa_envs.models.hybrid import Array, KernelModel, ModelKernels, Transition

__all__ = ["LinearSwitchingParams", "LinearSwitchingSystem"]


@dataclass(frozen=True)
class LinearSwitchingParams:
    """Parameters of eqs. (31)-(32).

    Attributes:
        stiffnesses: ``k_i`` of ``A_i`` for the three modes (1/s^2).
        jump_gains: diagonal of ``Gamma`` (eq. 32).
        guard_levels: levels of the two event guards (event-based runs only).
        guard_directions: crossing directions of the guards (+1 upwards, -1 downwards, 0 both).
        guard_states: the state component (0 for ``x1``, 1 for ``x2``) each guard reads.
    """

    stiffnesses: tuple[float, float, float] = (1.0, 2.0, 5.0)
    jump_gains: tuple[float, float] = (1.0, 0.5)
    guard_levels: tuple[float, float] = (2.0, 5.0)
    guard_directions: tuple[int, int] = (1, 1)
    guard_states: tuple[int, int] = (0, 0)

    def __post_init__(self) -> None:
        if len(self.stiffnesses) != 3 or not np.all(np.isfinite(self.stiffnesses)):
            raise ValueError("stiffnesses must be three finite numbers")
        if len(self.jump_gains) != 2 or len(self.guard_levels) != 2 or len(self.guard_directions) != 2:
            raise ValueError("jump_gains, guard_levels and guard_directions must have two entries")
        if not np.all(np.isfinite(self.jump_gains)) or not np.all(np.isfinite(self.guard_levels)):
            raise ValueError("jump_gains and guard_levels must be finite")
        if len(self.guard_states) != 2 or any(s not in (0, 1) or isinstance(s, bool) for s in self.guard_states):
            raise ValueError(f"guard_states must be two state indices in (0, 1), got {self.guard_states!r}")
        if any(d not in (-1, 0, 1) for d in self.guard_directions):
            raise ValueError(f"guard_directions must be -1, 0 or +1, got {self.guard_directions!r}")


# --- kernels: c = [k_1, k_2, k_3, Gamma_11, Gamma_22, level_1, level_2, state_1, state_2] -------------------
def linear_f(mode, x, u, c, out):
    """Eq. (31): ``x' = A_i x + B_i u`` with ``A_i = [[0, 1], [-k_i, 0]]``, ``B_i = [0, 1]^T``."""
    out[0] = x[1]
    out[1] = -c[mode] * x[0] + u[0]


def linear_disturbance(mode, x, w, c, out):
    """``[0, w]``."""
    out[0] = 0.0
    out[1] = w[0]


def linear_guard(k, x, c):
    """``x[state_k] - level_k``."""
    return x[int(c[7 + k])] - c[5 + k]


def linear_guard_gradient(k, x, c, out):
    """The unit vector ``e_{state_k}``."""
    for i in range(out.shape[0]):
        out[i] = 0.0
    out[int(c[7 + k])] = 1.0


def linear_jump(k, x, c, out):
    """Eq. (32): ``x+ = Gamma x-`` with ``Gamma = diag(Gamma_11, Gamma_22)``."""
    out[0] = c[3] * x[0]
    out[1] = c[4] * x[1]


LINEAR_KERNELS = ModelKernels("linear_switching", linear_f, linear_disturbance, linear_guard, linear_guard_gradient,
                              linear_jump, source=(__file__,))


class LinearSwitchingSystem(KernelModel):
    """Paper 2 eqs. (31)-(32): state ``[x1, x2]``, input ``[u]``, modes ``k = 1, 2, 5``."""

    state_names = ("x1", "x2")
    control_names = ("u",)
    mode_names = ("k1", "k2", "k3")
    state_units, control_units = ("m", "m/s"), ("N",)  # a unit mass on a switching spring (the env docstring)
    disturbance_names = ("force",)
    kernels = LINEAR_KERNELS

    def __init__(self, params: LinearSwitchingParams | None = None) -> None:
        self.params = params if params is not None else LinearSwitchingParams()
        d = self.params.guard_directions
        self.transitions = (Transition("switch_1_2", 0, 1, d[0]), Transition("switch_2_3", 1, 2, d[1]))
        self._gamma = np.diag(np.asarray(self.params.jump_gains, dtype=np.float64))
        self._set_constants()

    def kernel_constants(self) -> Array:
        """``[k_1, k_2, k_3, Gamma_11, Gamma_22, level_1, level_2, state_1, state_2]``."""
        p = self.params
        return np.array([*p.stiffnesses, *p.jump_gains, *p.guard_levels, *p.guard_states], dtype=np.float64)

    def A(self, mode: int) -> Array:
        """``A_i`` of eq. (31), shape (2, 2)."""
        k = self.params.stiffnesses[self.check_mode(mode)]
        return np.array([[0.0, 1.0], [-k, 0.0]])

    def B(self, mode: int) -> Array:
        """``B_i`` of eq. (31), shape (2, 1)."""
        return np.array([[0.0], [1.0]])

    def jacobians(self, mode: int, x: Array, u: Array) -> tuple[Array, Array]:
        batch = np.broadcast_shapes(np.shape(x)[:-1], np.shape(u)[:-1])
        return (
            np.broadcast_to(self.A(mode), batch + (2, 2)).copy(),
            np.broadcast_to(self.B(mode), batch + (2, 1)).copy(),
        )

    def jump_jacobian(self, transition: int, x: Array) -> Array:
        batch = np.shape(x)[:-1]
        return np.broadcast_to(self._gamma, batch + (2, 2)).copy()

    def energy(self, mode: int, x: Array) -> Array:
        """``x2^2/2 + k_i x1^2/2`` (conserved in mode i with u = 0)."""
        x = np.asarray(x, dtype=np.float64)
        k = self.params.stiffnesses[self.check_mode(mode)]
        return 0.5 * x[..., 1] ** 2 + 0.5 * k * x[..., 0] ** 2
