"""The single pendulum of paper 1, Sec. III-A, torque-driven or with a variable stiffness actuator.

Equation of motion (paper 1 eqs. 29, 31, 33 in one)::

    m l^2 q'' + d q' + m g l sin q + k q + kbar q^3 = tau

* :class:`Pendulum`: state ``[q, q']``, input ``[tau]``; ``k`` (a fixed linear spring, 0 in eq. 29)
  and ``kbar`` (the nonlinear spring of eq. 33) are parameters. With ``m = l = 1`` this is eq. (30).
* :class:`VSAPendulum`: the VSA pendulum ``tau = -k q + u`` (eqs. 22, 31) with the stiffness ``k``
  augmented into the state and its rate as an input (eq. 32): state ``[q, q', k]``, input ``[u, k']``.

Both have one mode and no transitions. Both take one external generalised force, a torque
``tau_ext`` on ``q`` (:meth:`~vsa_envs.models.HybridModel.disturbance_field`: ``q'' += tau_ext / (m l^2)``).

The vector fields are written once, as kernels (:class:`~vsa_envs.models.hybrid.ModelKernels`:
:func:`pendulum_f`, :func:`vsa_pendulum_f`, :func:`pendulum_disturbance`), which numpy runs batched and numba
compiles into the env step; the constants vector ``c`` is ``[m g l, m l^2, d, k, kbar]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vsa_envs.models.constants import GRAVITY
from vsa_envs.models.hybrid import Array, KernelModel, ModelKernels, kernel_helper

__all__ = ["Pendulum", "PendulumParams", "VSAPendulum"]


@dataclass(frozen=True)
class PendulumParams:
    """Physical parameters of the pendulum (paper 1 Sec. III-A defaults).

    Attributes:
        mass: point mass m (kg), > 0.
        length: rod length l (m), > 0.
        damping: viscous friction d (N m s/rad), >= 0.
        gravity: g (m/s^2), >= 0.
        stiffness: fixed linear spring k (N m/rad); used by :class:`Pendulum` only (the constant
            stiffness of paper 1 Sec. III-A-2/3); :class:`VSAPendulum` carries k in its state.
        cubic_stiffness: nonlinear spring kbar (N m/rad^3) of eq. (33); 0 for eqs. (29)-(32).
    """

    mass: float = 1.0
    length: float = 1.0
    damping: float = 0.01
    gravity: float = GRAVITY
    stiffness: float = 0.0
    cubic_stiffness: float = 0.0

    def __post_init__(self) -> None:
        for name in ("mass", "length"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"PendulumParams.{name} must be a positive finite number, got {v}")
        for name in ("damping", "gravity"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"PendulumParams.{name} must be a non-negative finite number, got {v}")
        for name in ("stiffness", "cubic_stiffness"):
            if not np.isfinite(getattr(self, name)):
                raise ValueError(f"PendulumParams.{name} must be finite")

    @property
    def inertia(self) -> float:
        """m l^2 (kg m^2)."""
        return self.mass * self.length**2

    @property
    def natural_frequency(self) -> float:
        """sqrt((m g l + k) / (m l^2)) (rad/s), the small-amplitude frequency with d = 0."""
        return float(np.sqrt((self.mass * self.gravity * self.length + self.stiffness) / self.inertia))


# --- kernels: component first, c = [m g l, m l^2, d, k, kbar] (module docstring) ------------------------
_MGL, _INERTIA, _DAMPING, _STIFFNESS, _CUBIC = range(5)


@kernel_helper
def _restoring_torque(q, qd, k, c):
    """``d q' + m g l sin q + k q + kbar q^3``, eqs. (29), (31), (33)."""
    return c[_DAMPING] * qd + c[_MGL] * np.sin(q) + k * q + c[_CUBIC] * (q * q * q)


def pendulum_f(mode, x, u, c, out):
    """Eq. (30) (with the springs of eqs. 29, 33): ``[q', (tau - torque) / (m l^2)]``."""
    out[0] = x[1]
    out[1] = (u[0] - _restoring_torque(x[0], x[1], c[_STIFFNESS], c)) / c[_INERTIA]


def vsa_pendulum_f(mode, x, u, c, out):
    """Eq. (32): ``[q', (u - torque(k)) / (m l^2), k' = u2]``."""
    out[0] = x[1]
    out[1] = (u[0] - _restoring_torque(x[0], x[1], x[2], c)) / c[_INERTIA]
    out[2] = u[1]


def pendulum_disturbance(mode, x, w, c, out):
    """``[0, tau_ext / (m l^2)]`` (and ``0`` for ``k``)."""
    for i in range(out.shape[0]):
        out[i] = 0.0
    out[1] = w[0] / c[_INERTIA]


@kernel_helper
def _dtorque_dq(q, k, c):
    """Derivative of the restoring torque w.r.t. ``q`` (eqs. 29, 31, 33)."""
    return c[_MGL] * np.cos(q) + k + 3.0 * c[_CUBIC] * q**2


def pendulum_jacobians(mode, x, u, c, fx, fu):
    """Jacobians of eq. (30): ``f_x = [[0, 1], [-dtorque/dq, -d] / (m l^2)]``, ``f_u = [0, 1 / (m l^2)]``."""
    inv_i = 1.0 / c[_INERTIA]
    fx[0, 0] = 0.0
    fx[0, 1] = 1.0
    fx[1, 0] = -_dtorque_dq(x[0], c[_STIFFNESS], c) * inv_i
    fx[1, 1] = -c[_DAMPING] * inv_i
    fu[0, 0] = 0.0
    fu[1, 0] = inv_i


def vsa_pendulum_jacobians(mode, x, u, c, fx, fu):
    """Jacobians of eq. (32), state ``[q, q', k]``, input ``[u, k']``."""
    inv_i = 1.0 / c[_INERTIA]
    for i in range(3):
        for j in range(3):
            fx[i, j] = 0.0
        for j in range(2):
            fu[i, j] = 0.0
    fx[0, 1] = 1.0
    fx[1, 0] = -_dtorque_dq(x[0], x[2], c) * inv_i
    fx[1, 1] = -c[_DAMPING] * inv_i
    fx[1, 2] = -x[0] * inv_i
    fu[1, 0] = inv_i
    fu[2, 1] = 1.0


_SOURCE = (__file__,)
PENDULUM_KERNELS = ModelKernels("pendulum", pendulum_f, pendulum_disturbance, source=_SOURCE,
                                jacobians=pendulum_jacobians)
VSA_PENDULUM_KERNELS = ModelKernels("vsa_pendulum", vsa_pendulum_f, pendulum_disturbance, source=_SOURCE,
                                    jacobians=vsa_pendulum_jacobians)


class _PendulumBase(KernelModel):
    disturbance_names = ("tau_ext",)

    def __init__(self, params: PendulumParams | None = None) -> None:
        self.params = params if params is not None else PendulumParams()

    @property
    def params(self) -> PendulumParams:
        return self._params

    @params.setter
    def params(self, value: PendulumParams) -> None:
        # the derived constants are cached here, once, instead of in every call of f
        self._params = value
        self._mgl = value.mass * value.gravity * value.length  # m g l (N m)
        self._inertia = value.inertia  # m l^2 (kg m^2)
        self._set_constants()

    def kernel_constants(self) -> Array:
        """``[m g l, m l^2, d, k, kbar]``; ``k`` is 0 for the VSA pendulum (its stiffness is a state)."""
        p = self._params
        return np.array([self._mgl, self._inertia, p.damping, p.stiffness, p.cubic_stiffness])

    def _potential(self, q: Array, k: Array | float) -> Array:
        p = self.params
        return (
            p.mass * p.gravity * p.length * (1.0 - np.cos(q))
            + 0.5 * k * q**2
            + 0.25 * p.cubic_stiffness * q**4
        )


class Pendulum(_PendulumBase):
    """Torque-driven pendulum, paper 1 eqs. (29)-(30) (and (33) with ``cubic_stiffness``).

    State ``x = [q, q']`` (rad, rad/s), input ``u = [tau]`` (N m).
    """

    state_names = ("q", "qdot")
    control_names = ("tau",)
    state_units, control_units = ("rad", "rad/s"), ("N m",)
    kernels = PENDULUM_KERNELS

    def energy(self, mode: int, x: Array) -> Array:
        """Kinetic + gravitational + spring energy (J); conserved for d = 0, u = 0."""
        x = np.asarray(x, dtype=np.float64)
        q, qd = x[..., 0], x[..., 1]
        return 0.5 * self.params.inertia * qd**2 + self._potential(q, self.params.stiffness)


class VSAPendulum(_PendulumBase):
    """Pendulum driven by the VSA ``tau = -k q + u`` with stiffness in the state, paper 1 eq. (32).

    State ``x = [q, q', k]`` (rad, rad/s, N m/rad), input ``u = [u, k']`` (N m, N m/(rad s)).
    ``params.stiffness`` is unused (the stiffness is the state ``k``); ``params.cubic_stiffness``
    adds the nonlinear spring of eq. (33).
    """

    state_names = ("q", "qdot", "k")
    control_names = ("u", "kdot")
    state_units, control_units = ("rad", "rad/s", "N m/rad"), ("N m", "N m/(rad s)")
    kernels = VSA_PENDULUM_KERNELS

    def __init__(self, params: PendulumParams | None = None) -> None:
        super().__init__(params)
        if self.params.stiffness != 0.0:
            raise ValueError("VSAPendulum carries the stiffness in its state: leave params.stiffness at 0")

    def energy(self, mode: int, x: Array) -> Array:
        """Energy including the spring ``k q^2 / 2`` (J); conserved for d = 0, u = 0, k' = 0."""
        x = np.asarray(x, dtype=np.float64)
        q, qd, k = x[..., 0], x[..., 1], x[..., 2]
        return 0.5 * self.params.inertia * qd**2 + self._potential(q, k)
