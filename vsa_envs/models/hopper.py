"""Paper 2's one-legged hopper with a variable-stiffness hip and leg (Sec. IV-C, eqs. 40-46).

Everything here follows ``models.md`` §4; (D) marks what was derived there, (A) what was assumed.

Coordinates (models.md §4.1, D, fixed by paper 2 eq. 46): planar, x forward, y up, ground at
``y = 0``. ``(x, y)`` is the hip, which is the body's COM (paper 2's ``x_com, y_com``). ``theta`` is
the **absolute leg angle from the downward vertical, CCW positive** (``theta > 0``: foot ahead of the
hip), ``phi`` the absolute body angle in the same convention, ``r`` the hip-to-foot leg length. The
foot is at ``(x + r sin(theta), y - r cos(theta))``. The leg's COM sits ``d`` below the hip on the leg
(default ``d = 0``, A), the foot is massless, the leg is locked at ``r0`` in flight.

One 10-dim state in both modes (paper 2 uses one state): ``x = [q, q']`` with
``q = [x, y, theta, phi, r]``. Modes ``flight`` (paper 2's ``i = 1``, ``q1 = [x, y, theta, phi]``,
``r = r0`` and ``r' = 0`` held) and ``stance`` (``i = 2``, ``q2 = [theta, phi, r]`` about the fixed foot;
``x, y, x', y'`` follow kinematically: ``x'', y''`` are the time derivatives of the hip velocity
``(-r' s - r c theta', r' c - r s theta')``, so with the consistent ``x', y'`` the touchdown map leaves, the
foot point ``(x + r sin(theta), y - r cos(theta)) = (x_f, 0)`` is an invariant of the stance flow and
needs no state of its own).

Inputs (paper 2 eqs. 41-42, Table II; no motor dynamics): ``u = [u1, u2, u3, u4]``, the hip torque
(N m), the leg force (N), the hip stiffness (N m/rad) and the leg stiffness (N/m)::

    tau_hip = u1 - u3 (phi - theta)      # paper 2 eq. 41: +tau on the body, -tau on the leg
    tau_leg = u2 - u4 (r - r0)           # paper 2 eq. 42: along the leg, positive extends it

The dynamics evaluate these formulas as they stand for any ``u``: a negative stiffness is *not*
clipped inside ``f``. Keeping ``u`` in ``[u_low, u_high]`` (A, models.md §4.7) is the caller's job
(:meth:`VSAHopper.clip_control`, :meth:`VSAHopper.stiffness_ok`).

Transitions (models.md §4.4-4.5, D): ``touchdown`` (flight -> stance) when the foot height
``y - r0 cos(theta)`` falls through 0; the rigid no-slip impact map (the ground impulse is normal to
the leg) with ``mu+ = 0``. ``liftoff`` (stance -> flight) when ``r - r0`` rises through 0; the hip
velocity is kept and ``r = r0``, ``r' = 0``.

Disturbance (models.md §4.6, A): one horizontal force ``F_push`` (N) at the hip.

Kernels (:class:`~vsa_envs.models.hybrid.ModelKernels`, :data:`HOPPER_KERNELS`): the vector field of both modes
(:func:`hopper_f`), the push's field (:func:`hopper_disturbance`), the guards (:func:`hopper_guard`), their
gradients (:func:`hopper_guard_gradient`) and the jumps (:func:`hopper_jump`) are written once, component first,
and numpy runs them batched (:class:`VSAHopper`'s ``f``, ``disturbance_field``, ``guard``, ``guard_gradient``,
``jump``) while numba compiles them into the env step (:mod:`vsa_envs.sim.compiled`). The equations they share
with the numpy-only methods (``jacobians``, ``energy``, the outputs) are the kernel helpers :func:`_hip_torque`,
:func:`_leg_force`, :func:`_stance_inertia`, :func:`_mu`, :func:`_flight_acc` and :func:`_stance_acc`. The
constants vector ``c`` (:meth:`VSAHopper.kernel_constants`) is::

    c = [M, J, m, I, d, r0, g, M_t, k, I_eff, sigma, w_theta, w_xy]
    #    0  1  2  3  4  5   6  7    8  9      10     11       12

with ``M_t = M + m``, ``k = m d / M_t`` (hip to the robot's COM along the leg), ``I_eff = I + m M d^2 / M_t``,
``sigma = 1/M_t + (r0 - k)^2 / I_eff`` and the impact direction ``w = M1^-1 a = [w_xy c, w_xy s, w_theta, 0]``,
``w_theta = (r0 - k) / I_eff``, ``w_xy = (1 - m d w_theta) / M_t`` (models.md §4.4).

Also here: :func:`passive_gait`, the passive periodic gait of models.md §4.8 (a reconstruction of the
Hyon-Emura synchronisation condition, D), with an optional Newton polish on the return map, and
:func:`run_strides`, a scipy event integration that counts passive strides until a failure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from vsa_envs.models.constants import GRAVITY
from vsa_envs.models.hybrid import (
    Array,
    KernelModel,
    ModelKernels,
    Transition,
    component_first,
    kernel_helper,
)

__all__ = ["FLIGHT", "HOPPER_KERNELS", "LIFTOFF", "STANCE", "TOUCHDOWN", "HopperParams", "PassiveGait", "VSAHopper",
           "passive_gait", "run_strides"]  # fmt: skip

#: mode indices
FLIGHT, STANCE = 0, 1
#: transition indices
TOUCHDOWN, LIFTOFF = 0, 1


def _finite(v: float) -> bool:
    return isinstance(v, int | float | np.floating | np.integer) and math.isfinite(float(v))


@dataclass(frozen=True)
class HopperParams:
    """Physical parameters, nominal stiffness, command limits and failure thresholds (models.md §4.7).

    All physical values are A/D placeholders chosen so that an exact passive gait exists at paper 2's
    lift-off condition (the Ahmadi-Buehler table was not retrieved, models.md §4.9).

    Attributes:
        M: body mass (kg), its COM at the hip, > 0.
        J: body inertia about the hip (kg m^2), > 0.
        m: leg mass (kg), >= 0.
        I: leg inertia about the leg's COM (kg m^2), >= 0.
        d: hip to leg COM along the leg (m), in ``[0, r0)``; 0 by default (A).
        r0: leg spring rest length = flight leg length (m), > 0.
        g: gravity (m/s^2), >= 0.
        k_hip: nominal hip stiffness ``u3`` (N m/rad), the flight synchronisation of §4.8 (D).
        k_leg: nominal leg stiffness ``u4`` (N/m), the stance synchronisation of §4.8 (D).
        u_low, u_high: command limits of ``[u1, u2, u3, u4]``; *assumed* (models.md §4.7: not in paper 2).
            Stored for the env / planner, not applied in the dynamics.
        max_leg_angle: :func:`run_strides` counts ``|theta|`` at or above this as a fall (rad), 60 deg (A).
        min_hip_height: ... a hip height ``y`` at or below this as a fall (m), ``r0 / 2`` (A).
        min_phase: ... a flight or stance phase shorter than this as a failure (s), 1 ms (models.md §4.8b).
        max_phase: ... no event within this time as a failure (s), 3 s (A).
    """

    M: float = 12.0
    J: float = 0.5
    m: float = 1.5
    I: float = 0.1  # noqa: E741
    d: float = 0.0
    r0: float = 0.75
    g: float = GRAVITY
    k_hip: float = 13.681912119099964
    k_leg: float = 22061.214046499706
    u_low: tuple[float, float, float, float] = (-10.0, -200.0, 0.0, 1e4)
    u_high: tuple[float, float, float, float] = (10.0, 200.0, 50.0, 4e4)
    max_leg_angle: float = math.pi / 3
    min_hip_height: float = 0.375
    min_phase: float = 1e-3
    max_phase: float = 3.0

    def __post_init__(self) -> None:
        for name in ("M", "J", "r0", "max_leg_angle", "min_phase", "max_phase"):
            v = getattr(self, name)
            if not _finite(v) or v <= 0:
                raise ValueError(f"HopperParams.{name} must be a positive finite number, got {v!r}")
        for name in ("m", "I", "d", "g", "k_hip", "k_leg", "min_hip_height"):
            v = getattr(self, name)
            if not _finite(v) or v < 0:
                raise ValueError(f"HopperParams.{name} must be a non-negative finite number, got {v!r}")
        if not self.d < self.r0:
            raise ValueError(f"HopperParams.d must be below r0, got d={self.d}, r0={self.r0}")
        if not self.I_eff > 0:
            raise ValueError("HopperParams: the leg needs inertia (I > 0, or m > 0 and d > 0)")
        for name in ("u_low", "u_high"):
            v = tuple(float(a) for a in getattr(self, name))
            if len(v) != 4 or not all(math.isfinite(a) for a in v):
                raise ValueError(f"HopperParams.{name} must be four finite numbers, got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        if not all(lo < hi for lo, hi in zip(self.u_low, self.u_high, strict=True)):
            raise ValueError(f"HopperParams: u_low must be below u_high, got {self.u_low!r}, {self.u_high!r}")

    @property
    def M_total(self) -> float:
        """``M_t = M + m`` (kg)."""
        return self.M + self.m

    @property
    def I_eff(self) -> float:
        """``I + m M d^2 / M_t`` (kg m^2), the leg's inertia about the whole robot's COM (models.md §4.4)."""
        return self.I + self.m * self.M * self.d**2 / (self.M + self.m)

    @property
    def sigma(self) -> float:
        """Impact coefficient ``sigma = 1/M_t + (r0 - m d/M_t)^2 / I_eff`` (1/kg, models.md §4.4)."""
        return 1.0 / self.M_total + (self.r0 - self.m * self.d / self.M_total) ** 2 / self.I_eff

    @property
    def u_nominal(self) -> Array:
        """The passive command ``[0, 0, k_hip, k_leg]``, shape (4,)."""
        return np.array([0.0, 0.0, self.k_hip, self.k_leg])


# ================================================================================================
# kernels: component first (x[i] a float compiled, an array over the batch in numpy), c in the module docstring
# ================================================================================================
_M, _J, _LEG_M, _LEG_I, _D, _R0, _G, _MT, _KC, _IEFF, _SIGMA, _W_THETA, _W_XY = range(13)


@kernel_helper
def _hip_torque(x, u):
    """``tau_hip = u1 - u3 (phi - theta)`` (N m): +tau on the body, -tau on the leg."""
    return u[0] - u[2] * (x[3] - x[2])  # paper 2 eq. 41


@kernel_helper
def _leg_force(x, u, c):
    """``tau_leg = u2 - u4 (r - r0)`` (N), along the leg, positive extends it."""
    return u[1] - u[3] * (x[4] - c[_R0])  # paper 2 eq. 42


@kernel_helper
def _stance_inertia(r, c):
    """``(A, M_theta) = (M r + m (r - d), M r^2 + m (r - d)^2 + I)`` at the leg length ``r`` (models.md §4.3)."""
    rl = r - c[_D]
    return c[_M] * r + c[_LEG_M] * rl, c[_M] * r * r + c[_LEG_M] * (rl * rl) + c[_LEG_I]


@kernel_helper
def _mu(x, c):
    """``mu = x' cos(theta) + y' sin(theta) + r0 theta'`` (m/s): the touchdown's energy-dissipation coefficient."""
    return x[5] * np.cos(x[2]) + x[6] * np.sin(x[2]) + c[_R0] * x[7]  # paper 2 eq. 46


@kernel_helper
def _flight_acc(x, u, c):
    """``(x'', y'', theta'', phi'')`` of models.md §4.2 solved in closed form (gravity drops out of theta'')."""
    s, co, thd = np.sin(x[2]), np.cos(x[2]), x[7]
    tau = _hip_torque(x, u)
    thdd = -tau / c[_IEFF]
    xdd = c[_KC] * (s * thd * thd - co * thdd)
    ydd = -c[_G] - c[_KC] * (co * thd * thd + s * thdd)
    return xdd, ydd, thdd, tau / c[_J]


@kernel_helper
def _stance_acc(x, u, c):
    """``(x'', y'', theta'', phi'', r'', A, M_theta)``: ``theta'', phi'', r''`` of models.md §4.3 and the kinematic
    ``x'', y''`` (the time derivatives of the hip velocity about the fixed foot)."""
    s, co = np.sin(x[2]), np.cos(x[2])
    r, thd, rd = x[4], x[7], x[9]
    A, Mth = _stance_inertia(r, c)
    tau = _hip_torque(x, u)
    thdd = (-tau - 2.0 * A * rd * thd + A * c[_G] * s) / Mth
    rdd = (_leg_force(x, u, c) + A * thd * thd - c[_MT] * c[_G] * co) / c[_MT]
    xdd = -rdd * s - 2.0 * rd * co * thd + r * s * thd * thd - r * co * thdd
    ydd = rdd * co - 2.0 * rd * s * thd - r * co * thd * thd - r * s * thdd
    return xdd, ydd, thdd, tau / c[_J], rdd, A, Mth


def hopper_f(mode, x, u, c, out):
    """``x' = f_i(x, u)`` (paper 2 eq. 40; models.md §4.2-4.3): ``[q', q'']``; flight holds the leg (``r' = r'' =
    0``)."""
    if mode == FLIGHT:
        for i in range(4):
            out[i] = x[5 + i]
        xdd, ydd, thdd, phdd = _flight_acc(x, u, c)
        out[4] = 0.0
        out[9] = 0.0
    else:
        for i in range(5):
            out[i] = x[5 + i]
        xdd, ydd, thdd, phdd, rdd, _, _ = _stance_acc(x, u, c)
        out[9] = rdd
    out[5] = xdd
    out[6] = ydd
    out[7] = thdd
    out[8] = phdd


def hopper_jacobians(mode, x, u, c, fx, fu):
    """Analytic ``f_x (10, 10)``, ``f_u (10, 4)`` of :func:`hopper_f` (paper 2 eqs. 40-42; models.md §4.2-4.3).

    The hip torque's ``d tau/d[theta, phi] = [u3, -u3]``, ``d tau/d[u1, u3] = [1, -(phi - theta)]``. Row 7 holds
    ``d theta''/dx`` (and row 9 of stance ``d r''/dx``) before rows 5-6, the kinematic ``x'', y''``, read them."""
    s, co = np.sin(x[2]), np.cos(x[2])
    u3, dphi = u[2], x[3] - x[2]
    for i in range(10):
        for j in range(10):
            fx[i, j] = 0.0
        for j in range(4):
            fu[i, j] = 0.0
    if mode == FLIGHT:
        for i in range(4):
            fx[i, 5 + i] = 1.0
        xdd, ydd, thdd, _ = _flight_acc(x, u, c)
        thd, k = x[7], c[_KC]
        fx[7, 2] = -u3 / c[_IEFF]  # d theta'' / dx
        fx[7, 3] = u3 / c[_IEFF]
        fu[7, 0] = -1.0 / c[_IEFF]  # d theta'' / du
        fu[7, 2] = dphi / c[_IEFF]
        for j in range(10):
            fx[5, j] = -(k * co) * fx[7, j]
            fx[6, j] = -(k * s) * fx[7, j]
        fx[5, 2] += k * (co * thd * thd + s * thdd)
        fx[5, 7] += 2.0 * k * s * thd
        fx[6, 2] += -k * (-s * thd * thd + co * thdd)
        fx[6, 7] += -2.0 * k * co * thd
        for j in range(4):
            fu[5, j] = -(k * co) * fu[7, j]
            fu[6, j] = -(k * s) * fu[7, j]
    else:
        for i in range(5):
            fx[i, 5 + i] = 1.0
        _, _, thdd, _, rdd, A, Mth = _stance_acc(x, u, c)
        r, thd, rd, Mt, g = x[4], x[7], x[9], c[_MT], c[_G]
        fx[7, 2] = (-u3 + A * g * co) / Mth  # d theta'' / dx
        fx[7, 3] = u3 / Mth
        fx[7, 4] = (-2.0 * Mt * rd * thd + Mt * g * s - 2.0 * A * thdd) / Mth  # dM_theta/dr = 2 A
        fx[7, 7] = -2.0 * A * rd / Mth
        fx[7, 9] = -2.0 * A * thd / Mth
        fu[7, 0] = -1.0 / Mth
        fu[7, 2] = dphi / Mth
        fx[9, 2] = g * s  # d r'' / dx
        fx[9, 4] = (-u[3] + Mt * thd * thd) / Mt  # dA/dr = M_t
        fx[9, 7] = 2.0 * A * thd / Mt
        fu[9, 1] = 1.0 / Mt
        fu[9, 3] = -(r - c[_R0]) / Mt
        # x'' = -r'' s - 2 r' c theta' + r s theta'^2 - r c theta'',  y'' = r'' c - 2 r' s theta' - ...
        for j in range(10):
            fx[5, j] = -s * fx[9, j] - (r * co) * fx[7, j]
            fx[6, j] = co * fx[9, j] - (r * s) * fx[7, j]
        fx[5, 2] += -rdd * co + 2.0 * rd * s * thd + r * co * thd * thd + r * s * thdd
        fx[5, 4] += s * thd * thd - co * thdd
        fx[5, 7] += -2.0 * rd * co + 2.0 * r * s * thd
        fx[5, 9] += -2.0 * co * thd
        fx[6, 2] += -rdd * s - 2.0 * rd * co * thd + r * s * thd * thd - r * co * thdd
        fx[6, 4] += -co * thd * thd - s * thdd
        fx[6, 7] += -2.0 * rd * s - 2.0 * r * co * thd
        fx[6, 9] += -2.0 * s * thd
        for j in range(4):
            fu[5, j] = -s * fu[9, j] - (r * co) * fu[7, j]
            fu[6, j] = co * fu[9, j] - (r * s) * fu[7, j]
    fx[8, 2] = u3 / c[_J]  # phi'' = tau_hip / J
    fx[8, 3] = -u3 / c[_J]
    fu[8, 0] = 1.0 / c[_J]
    fu[8, 2] = -dphi / c[_J]


def hopper_disturbance(mode, x, w, c, out):
    """Accelerations of the push ``w = [F_push]`` (N, horizontal at the hip; models.md §4.6).

    Flight: generalised force ``[F, 0, 0, 0]`` on ``q1``, i.e. ``M1^-1 [F, 0, 0, 0]``. Stance:
    ``[-r cos(theta) F, 0, -sin(theta) F]`` on ``q2``, mapped to ``x'', y''`` by the kinematic rows.
    """
    F = w[0]
    s, co = np.sin(x[2]), np.cos(x[2])
    for i in range(out.shape[0]):
        out[i] = 0.0
    if mode == FLIGHT:
        thdd = -c[_KC] * co * F / c[_IEFF]
        out[5] = F / c[_MT] - c[_KC] * co * thdd
        out[6] = -c[_KC] * s * thdd
    else:
        r = x[4]
        _, Mth = _stance_inertia(r, c)
        thdd = -r * co * F / Mth
        rdd = -s * F / c[_MT]
        out[5] = -s * rdd - r * co * thdd
        out[6] = co * rdd - r * s * thdd
        out[9] = rdd
    out[7] = thdd


def hopper_guard(k, x, c):
    """``touchdown``: the foot height ``y - r0 cos(theta)`` (m); ``liftoff``: ``r - r0`` (m)."""
    if k == TOUCHDOWN:
        return x[1] - c[_R0] * np.cos(x[2])
    return x[4] - c[_R0]


def hopper_guard_gradient(k, x, c, out):
    """Analytic ``dg/dx`` of :func:`hopper_guard`."""
    for i in range(out.shape[0]):
        out[i] = 0.0
    if k == TOUCHDOWN:
        out[1] = 1.0
        out[2] = c[_R0] * np.sin(x[2])
    else:
        out[4] = 1.0


def hopper_jump(k, x, c, out):
    """``touchdown``: the impact map (models.md §4.4); ``liftoff``: the reset (§4.5).

    Touchdown: ``q1'+ = q1'- - w mu- / sigma`` with ``w = M1^-1 a``, ``a = [c, s, r0, 0]``, so
    ``mu+ = 0`` and ``phi'`` is unchanged; ``r'+ = -s x' + c y'`` (the hip's velocity along the leg,
    the same before and after); positions unchanged. Lift-off: ``x' = -r' s - r0 c theta'``,
    ``y' = r' c - r0 s theta'`` (the hip velocity at ``r = r0``), then ``r = r0``, ``r' = 0``.
    """
    s, co = np.sin(x[2]), np.cos(x[2])
    for i in range(out.shape[0]):
        out[i] = x[i]
    if k == TOUCHDOWN:
        mu = _mu(x, c) / c[_SIGMA]
        out[5] = x[5] - c[_W_XY] * co * mu
        out[6] = x[6] - c[_W_XY] * s * mu
        out[7] = x[7] - c[_W_THETA] * mu
        out[9] = -s * x[5] + co * x[6]
    else:
        r0, thd, rd = c[_R0], x[7], x[9]
        out[5] = -rd * s - r0 * co * thd
        out[6] = rd * co - r0 * s * thd
        out[4] = r0
        out[9] = 0.0


HOPPER_KERNELS = ModelKernels("vsa_hopper", hopper_f, hopper_disturbance, hopper_guard, hopper_guard_gradient,
                              hopper_jump, source=(__file__,), jacobians=hopper_jacobians)  # fmt: skip


class VSAHopper(KernelModel):
    """Paper 2's VSA hopper (Sec. IV-C; models.md §4) as a two-mode hybrid system, batched.

    State ``[x, y, theta, phi, r, x', y', theta', phi', r']`` (m, rad, m/s, rad/s), input
    ``[u1, u2, u3, u4]`` (N m, N, N m/rad, N/m). Modes ``flight``, ``stance``; transitions
    ``touchdown`` (0 -> 1, guard ``y - r0 cos(theta)``, direction -1) and ``liftoff`` (1 -> 0, guard
    ``r - r0``, direction +1). Both vector fields have the form ``x' = [q', q'']``, except that flight
    holds the leg: ``r' = r'' = 0`` (row 4 and 9 of ``f`` are 0 in flight).

    ``f``, ``disturbance_field``, ``guard``, ``guard_gradient`` and ``jump`` are :data:`HOPPER_KERNELS` run by numpy
    (:class:`~vsa_envs.models.hybrid.KernelModel`), the equations the compiled env step runs.
    """

    state_names = ("x", "y", "theta", "phi", "r", "xdot", "ydot", "thetadot", "phidot", "rdot")
    control_names = ("u1", "u2", "u3", "u4")
    mode_names = ("flight", "stance")
    state_units = ("m", "m", "rad", "rad", "m", "m/s", "m/s", "rad/s", "rad/s", "m/s")
    control_units = ("N m", "N", "N m/rad", "N/m")
    transitions = (Transition("touchdown", FLIGHT, STANCE, -1), Transition("liftoff", STANCE, FLIGHT, 1))
    disturbance_names = ("F_push",)
    kernels = HOPPER_KERNELS

    def __init__(self, params: HopperParams | None = None) -> None:
        self.params = params if params is not None else HopperParams()

    @property
    def params(self) -> HopperParams:
        return self._params

    @params.setter
    def params(self, value: HopperParams) -> None:
        self._params = p = value
        self._Mt = p.M_total
        self._k = p.m * p.d / p.M_total  # hip to robot COM offset along the leg (m)
        self._Ieff = p.I_eff
        self._sigma = p.sigma
        self._w_theta = (p.r0 - self._k) / p.I_eff  # w = M1^-1 a (models.md §4.4)
        self._w_xy = (1.0 - p.m * p.d * self._w_theta) / p.M_total
        self._u_low, self._u_high = np.array(p.u_low), np.array(p.u_high)
        self._set_constants()

    def kernel_constants(self) -> Array:
        """``c = [M, J, m, I, d, r0, g, M_t, k, I_eff, sigma, w_theta, w_xy]`` (module docstring), shape (13,)."""
        p = self._params
        return np.array([p.M, p.J, p.m, p.I, p.d, p.r0, p.g, self._Mt, self._k, self._Ieff, self._sigma,
                         self._w_theta, self._w_xy])  # fmt: skip

    # --- VSA (paper 2 eqs. 41-42) ----------------------------------------------------------------
    def hip_torque(self, x: Array, u: Array) -> Array:
        """``tau_hip = u1 - u3 (phi - theta)`` (N m), ``(...)``."""
        x, u = np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64)
        return np.asarray(_hip_torque(component_first(x), component_first(u)))  # paper 2 eq. 41

    def leg_force(self, x: Array, u: Array) -> Array:
        """``tau_leg = u2 - u4 (r - r0)`` (N), ``(...)``."""
        x, u = np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64)
        return np.asarray(_leg_force(component_first(x), component_first(u), self._c))  # paper 2 eq. 42

    def stiffness_ok(self, u: Array) -> Array:
        """Whether both stiffness commands are physical (``u3 >= 0`` and ``u4 >= 0``): ``(..., 4) -> (...)``."""
        u = np.asarray(u, dtype=np.float64)
        return (u[..., 2] >= 0.0) & (u[..., 3] >= 0.0)

    def clip_control(self, u: Array) -> Array:
        """``u`` clipped to ``[u_low, u_high]`` (the assumed limits, models.md §4.7)."""
        return np.clip(np.asarray(u, dtype=np.float64), self._u_low, self._u_high)

    # --- dynamics ----------------------------------------------------------------------------------
    def f(self, mode: int, x: Array, u: Array) -> Array:
        """``x' = f_i(x, u)``: ``(..., 10), (..., 4) -> (..., 10)`` (paper 2 eq. 40; models.md §4.2-4.3; the kernel
        :func:`hopper_f`)."""
        return super().f(self.check_mode(mode), x, u)

    def jacobians(self, mode: int, x: Array, u: Array) -> tuple[Array, Array]:
        """Analytic ``(f_x (..., 10, 10), f_u (..., 10, 4))`` (the kernel :func:`hopper_jacobians`)."""
        return super().jacobians(self.check_mode(mode), x, u)

    def disturbance_field(self, mode: int, x: Array, w: Array) -> Array:
        """Accelerations of the push ``w = [F_push]`` (N, horizontal at the hip; models.md §4.6), ``(..., 10)``
        (the kernel :func:`hopper_disturbance`)."""
        return super().disturbance_field(self.check_mode(mode), x, w)

    # --- transitions: guard, guard_gradient and jump are the kernels hopper_guard, hopper_guard_gradient and
    # hopper_jump (KernelModel) --------------------------------------------------------------------------------
    def jump_jacobian(self, transition: int, x: Array) -> Array:
        """``Gamma = dDelta/dx`` of :meth:`jump`, ``(..., 10, 10)``.

        On the velocities ``[x', y', theta', phi']`` the touchdown block is ``I_4 - w a^T / sigma`` plus the
        ``theta`` column; row ``r'`` is ``[-s, c]`` on ``[x', y']`` (S2's 5x5 matrix, models.md §4.4).
        """
        x = np.asarray(x, dtype=np.float64)
        s, c = np.sin(x[..., 2]), np.cos(x[..., 2])
        xd, yd, thd, rd = x[..., 5], x[..., 6], x[..., 7], x[..., 9]
        r0 = self._params.r0
        out = np.zeros(x.shape + (10,))
        for i in range(10):
            out[..., i, i] = 1.0
        if transition == TOUCHDOWN:
            sig, wxy, wth = self._sigma, self._w_xy, self._w_theta
            mu = c * xd + s * yd + r0 * thd
            vr = -s * xd + c * yd  # d mu / d theta, also r'+
            w = (wxy * c, wxy * s, wth)
            dw = (-wxy * s, wxy * c, 0.0)  # d w / d theta
            da = (c, s, r0)  # d mu / d[x', y', theta']
            for i in range(3):
                out[..., 5 + i, 2] = -(dw[i] * mu + w[i] * vr) / sig
                for j in range(3):
                    out[..., 5 + i, 5 + j] = (i == j) - w[i] * da[j] / sig
            out[..., 9, 2] = -c * xd - s * yd
            out[..., 9, 5], out[..., 9, 6], out[..., 9, 9] = -s, c, 0.0
        else:
            out[..., 5, 2] = -rd * c + r0 * s * thd
            out[..., 5, 5], out[..., 5, 7], out[..., 5, 9] = 0.0, -r0 * c, -s
            out[..., 6, 2] = -rd * s - r0 * c * thd
            out[..., 6, 6], out[..., 6, 7], out[..., 6, 9] = 0.0, -r0 * s, c
            out[..., 4, 4] = out[..., 9, 9] = 0.0
        return out

    # --- energy and outputs ------------------------------------------------------------------------
    def energy(self, mode: int, x: Array, u: Array | None = None) -> Array:
        """Total energy (J, datum: the ground) with the springs at the stiffness ``u3, u4`` of ``u``.

        ``u = None``: the nominal ``k_hip, k_leg``. Flight: ``E1`` of models.md §4.2; stance: ``E2`` of
        §4.3 (both include ``u3 (phi - theta)^2 / 2``, ``E2`` also ``u4 (r - r0)^2 / 2``). Conserved with
        ``u1 = u2 = 0`` and constant ``u3, u4``; the constant parts ``u1, u2`` are not counted.
        """
        x = np.asarray(x, dtype=np.float64)
        p = self._params
        k3, k4 = (p.k_hip, p.k_leg) if u is None else (np.asarray(u)[..., 2], np.asarray(u)[..., 3])
        s, c = np.sin(x[..., 2]), np.cos(x[..., 2])
        xd, yd, thd, phd, r, rd = x[..., 5], x[..., 6], x[..., 7], x[..., 8], x[..., 4], x[..., 9]
        hip = 0.5 * k3 * (x[..., 3] - x[..., 2]) ** 2 + 0.5 * p.J * phd * phd
        if self.check_mode(mode) == FLIGHT:
            return (0.5 * self._Mt * (xd * xd + yd * yd) + p.m * p.d * thd * (xd * c + yd * s)
                    + 0.5 * (p.I + p.m * p.d**2) * thd * thd + self._Mt * p.g * x[..., 1]
                    - p.m * p.g * p.d * c + hip)  # fmt: skip
        A, Mth = _stance_inertia(r, self._c)
        return 0.5 * self._Mt * rd * rd + 0.5 * Mth * thd * thd + A * p.g * c + 0.5 * k4 * (r - p.r0) ** 2 + hip

    def foot_position(self, x: Array) -> Array:
        """``(x + r sin(theta), y - r cos(theta))`` (m), ``(..., 2)``; in stance ``(x_f, 0)``, constant."""
        x = np.asarray(x, dtype=np.float64)
        out = np.empty(x.shape[:-1] + (2,))
        out[..., 0] = x[..., 0] + x[..., 4] * np.sin(x[..., 2])
        out[..., 1] = x[..., 1] - x[..., 4] * np.cos(x[..., 2])
        return out

    def mu(self, x: Array) -> Array:
        """Energy-dissipation coefficient ``mu = x' cos(theta) + y' sin(theta) + r0 theta'`` (m/s), ``(...)``."""
        x = np.asarray(x, dtype=np.float64)
        return np.asarray(_mu(component_first(x), self._c))  # paper 2 eq. 46

    def touchdown_outputs(self, x: Array) -> Array:
        """``[y_foot, mu]``: the foot height ``y - r cos(theta)`` (m) and ``mu`` (m/s, eq. 46), the two outputs
        paper 2's touchdown cost (eq. 45) weighs, ``(..., 2)``."""
        x = np.asarray(x, dtype=np.float64)
        out = np.empty(x.shape[:-1] + (2,))
        out[..., 0] = x[..., 1] - x[..., 4] * np.cos(x[..., 2])
        out[..., 1] = self.mu(x)
        return out

    def touchdown_outputs_jacobian(self, x: Array) -> Array:
        """``d[y_foot, mu]/dx``, ``(..., 2, 10)``."""
        x = np.asarray(x, dtype=np.float64)
        s, c = np.sin(x[..., 2]), np.cos(x[..., 2])
        out = np.zeros(x.shape[:-1] + (2, 10))
        out[..., 0, 1] = 1.0
        out[..., 0, 2] = x[..., 4] * s
        out[..., 0, 4] = -c
        out[..., 1, 2] = -x[..., 5] * s + x[..., 6] * c
        out[..., 1, 5] = c
        out[..., 1, 6] = s
        out[..., 1, 7] = self._params.r0
        return out

    def impact_sigma(self) -> float:
        """``sigma = a^T M1^-1 a`` (1/kg), constant; 5.6991 for the defaults (models.md §4.4)."""
        return self._sigma

    def impact_energy_loss(self, x: Array) -> Array:
        """Energy lost at a touchdown from ``x-``: ``mu-^2 / (2 sigma)`` (J), ``(...)`` (models.md §4.4)."""
        return self.mu(x) ** 2 / (2.0 * self._sigma)

    def com_position(self, x: Array) -> Array:
        """Whole-robot COM ``p_G = hip + (m d / M_t) (sin(theta), -cos(theta))`` (m), ``(..., 2)``."""
        x = np.asarray(x, dtype=np.float64)
        out = x[..., 0:2].copy()
        out[..., 0] += self._k * np.sin(x[..., 2])
        out[..., 1] -= self._k * np.cos(x[..., 2])
        return out

    def com_velocity(self, x: Array) -> Array:
        """``p_G'`` (m/s), ``(..., 2)``."""
        x = np.asarray(x, dtype=np.float64)
        out = x[..., 5:7].copy()
        out[..., 0] += self._k * np.cos(x[..., 2]) * x[..., 7]
        out[..., 1] += self._k * np.sin(x[..., 2]) * x[..., 7]
        return out

    def angular_momentum_com(self, x: Array) -> Array:
        """Angular momentum about the whole COM, ``I_eff theta' + J phi'`` (kg m^2/s), ``(...)``, both modes."""
        x = np.asarray(x, dtype=np.float64)
        return self._Ieff * x[..., 7] + self._params.J * x[..., 8]

    def angular_momentum_about(self, x: Array, point: Array) -> Array:
        """Angular momentum about a fixed ``point (..., 2)``: ``L_G + M_t (p_G - point) x p_G'``, ``(...)``."""
        rel = self.com_position(x) - np.asarray(point, dtype=np.float64)
        v = self.com_velocity(x)
        return self.angular_momentum_com(x) + self._Mt * (rel[..., 0] * v[..., 1] - rel[..., 1] * v[..., 0])

    def ground_reaction(self, x: Array, u: Array, w: Array | None = None) -> Array:
        """Stance ground reaction ``M_t p_G'' + M_t g y_hat - F_push x_hat`` (N), ``(..., 2)`` (models.md §4.3).

        ``w``: the push ``[F_push]`` acting at the same time (its force is not the ground's). The normal
        force is ``[..., 1]``; it should stay ``>= 0``.
        """
        x = np.asarray(x, dtype=np.float64)
        acc = self.f(STANCE, x, u)
        F = 0.0
        if w is not None:
            acc = acc + self.disturbance_field(STANCE, x, w)
            F = np.asarray(w, dtype=np.float64)[..., 0]
        s, c, thd, thdd = np.sin(x[..., 2]), np.cos(x[..., 2]), x[..., 7], acc[..., 7]
        out = np.empty(acc.shape[:-1] + (2,))
        out[..., 0] = self._Mt * (acc[..., 5] + self._k * (c * thdd - s * thd * thd)) - F
        out[..., 1] = self._Mt * (acc[..., 6] + self._k * (s * thdd + c * thd * thd) + self._params.g)
        return out


# ================================================================================================
# passive running (models.md §4.8): scipy event integration, a model utility (not the env simulator)
# ================================================================================================
@dataclass(frozen=True)
class _Stride:
    """One lift-off-to-lift-off stride; ``failure`` is '' or why it failed."""

    failure: str
    t_touchdown: float = math.nan
    x_touchdown: Array | None = None  # x(T1-), (10,)
    x_impact: Array | None = None  # x(T1+)
    t_liftoff: float = math.nan  # from the start of the stride
    x_liftoff: Array | None = None  # after the lift-off reset
    max_compression: float = math.nan
    peak_leg_force: float = math.nan


def _event(fn, direction, terminal=True):
    fn.direction, fn.terminal = direction, terminal
    return fn


def _stride(
    model: VSAHopper, x0: Array, u: Array, rtol: float = 1e-12, atol: float = 1e-12, normal_force: bool = False
) -> _Stride:
    """Integrate flight then stance from the lift-off state ``x0 (10,)`` with DOP853 and the guards as events."""
    from scipy.integrate import solve_ivp

    p = model.params
    falls = [_event(lambda t, x: abs(x[2]) - p.max_leg_angle, 1), _event(lambda t, x: x[1] - p.min_hip_height, -1)]
    touchdown = _event(lambda t, x: model.guard(TOUCHDOWN, x), -1)
    kw = dict(method="DOP853", rtol=rtol, atol=atol)
    fl = solve_ivp(lambda t, x: model.f(FLIGHT, x, u), (0.0, p.max_phase), x0, events=[touchdown, *falls], **kw)
    if not fl.t_events[0].size:
        return _Stride("leg angle" if fl.t_events[1].size else "hip height" if fl.t_events[2].size else "no touchdown")
    t1, xm = float(fl.t_events[0][0]), fl.y_events[0][0]
    xp = model.jump(TOUCHDOWN, xm)
    if t1 < p.min_phase or xp[9] >= 0.0:
        return _Stride("degenerate touchdown")
    liftoff = _event(lambda t, x: model.guard(LIFTOFF, x), 1)
    normal = _event((lambda t, x: model.ground_reaction(x, u)[1]) if normal_force else (lambda t, x: 1.0), -1)
    bottom = _event(lambda t, x: x[9], 1, terminal=False)
    st = solve_ivp(lambda t, x: model.f(STANCE, x, u), (t1, t1 + p.max_phase), xp,
                   events=[liftoff, *falls, normal, bottom], **kw)  # fmt: skip
    if not st.t_events[0].size:
        why = ("leg angle", "hip height", "negative normal force")
        return _Stride(next((w for w, e in zip(why, st.t_events[1:4], strict=True) if e.size), "no lift-off"))
    t2 = float(st.t_events[0][0])
    if t2 - t1 < p.min_phase:
        return _Stride("short stance")
    r_min = float(st.y_events[4][0][4]) if st.t_events[4].size else math.nan
    return _Stride("", t1, xm, xp, t2, model.jump(LIFTOFF, st.y_events[0][0]), p.r0 - r_min,
                   float(model.leg_force(st.y_events[4][0], u)) if st.t_events[4].size else math.nan)  # fmt: skip


def _liftoff_state(p: HopperParams, z: Array) -> Array:
    """The lift-off state ``(10,)`` from ``z = [theta, phi, x', y', theta', phi']``: foot on the ground at x = 0."""
    th, ph, xd, yd, thd, phd = z
    return np.array([0.0, p.r0 * math.cos(th), th, ph, p.r0, xd, yd, thd, phd, 0.0])


_Z = [2, 3, 5, 6, 7, 8]  # the components of the return map's coordinates z in the state


@dataclass(frozen=True, eq=False)
class PassiveGait:
    """A passive periodic gait (models.md §4.8) and its stride.

    Attributes:
        params: the hopper's parameters with ``k_hip, k_leg`` set to the gait's springs.
        x0: lift-off state ``[0, y0, theta0, phi0, r0, x0', y0', theta0', phi0', 0]``, shape (10,).
        k_hip, k_leg: the gait's stiffness (N m/rad, N/m); the passive command is ``[0, 0, k_hip, k_leg]``.
        t_flight, t_stance, period: phase durations (s).
        stride: x advance over one stride (m).
        max_compression: ``r0 - min r`` in stance (m); peak_leg_force: ``k_leg`` times it (N).
        energy: total energy (J, datum: the ground).
        residual: ``max |x(T) - x0|`` after one stride, on every component but ``x``.
        multipliers: eigenvalues of the return map on ``z = [theta, phi, x', y', theta', phi']`` at lift-off
            (``y = r0 cos(theta)``, ``x = 0``, ``r = r0``, ``r' = 0``), shape (6,), sorted by modulus
            (descending); ``None`` if not computed.
        polished: whether the Newton polish (step 6) was applied.
    """

    params: HopperParams
    x0: Array
    k_hip: float
    k_leg: float
    t_flight: float
    t_stance: float
    period: float
    stride: float
    max_compression: float
    peak_leg_force: float
    energy: float
    residual: float
    multipliers: Array | None
    polished: bool


def _return_map(p: HopperParams, z: Array) -> Array:
    s = _stride(VSAHopper(p), _liftoff_state(p, z), p.u_nominal)
    if s.failure:
        raise RuntimeError(f"passive_gait: the stride failed ({s.failure})")
    return s.x_liftoff[_Z]


def _fd_columns(fn, z: Array, steps: Array) -> Array:
    cols = []
    for j, h in enumerate(steps):
        e = np.zeros(len(z))
        e[j] = h
        cols.append((fn(z + e) - fn(z - e)) / (2.0 * h))
    return np.stack(cols, axis=-1)


def passive_gait(
    params: HopperParams | None = None,
    xdot0: float = 2.0,
    theta0: float = math.radians(-6.0),
    t_flight: float = 0.41,
    variant: str = "B",
    polish: bool = True,
    multipliers: bool = True,
) -> PassiveGait:
    """The passive gait of models.md §4.8 from the lift-off speed and leg angle ``(x0', theta0)`` (paper 2 Sec. IV-C-3).

    Steps (for any ``d``: the flight step uses ``I_eff`` and the COM's vertical speed):

    1. foot on the ground at lift-off: ``x0 = 0``, ``y0 = r0 cos(theta0)``, ``r = r0``, ``r' = 0``;
    2. ``mu = 0`` (eq. 46) gives ``theta0'``;
    3. zero angular momentum about the COM: ``phi0 = -(I_eff/J) theta0``, ``phi0' = -(I_eff/J) theta0'``;
    4. flight synchronisation ``theta0'/theta0 = -w_h cot(w_h T_fl / 2)``, ``w_h T_fl / 2 in (pi/2, pi)``,
       ``w_h^2 = k_h (I_eff + J) / (I_eff J)``, ``T_fl = 2 y_G0' / g``: variant ``"B"`` solves it for ``k_h``
       at the given ``t_flight``; variant ``"A"`` keeps ``params.k_hip`` and solves for ``y0'``
       (``t_flight`` is then ignored);
    5. stance synchronisation (variant B): ``k_l`` such that ``theta = 0`` where ``r' = 0``; variant A keeps
       ``params.k_leg``;
    6. ``polish``: Gauss-Newton on the lift-off-to-lift-off return map. Variant B keeps ``x0', theta0,
       y0'`` (so ``T_fl``) and adjusts ``phi0, phi0', k_h, k_l``; variant A keeps the springs and ``x0'``
       and adjusts ``theta0, phi0, y0', phi0'``.

    Uses ``scipy.integrate.solve_ivp`` (DOP853, tol 1e-12) with the guards as events and ``brentq``.
    """
    from scipy.optimize import brentq

    p = params if params is not None else HopperParams()
    if variant not in ("A", "B"):
        raise ValueError(f"variant must be 'A' or 'B', got {variant!r}")
    ie, J, g, r0, kc = p.I_eff, p.J, p.g, p.r0, p.m * p.d / p.M_total
    s0, c0 = math.sin(theta0), math.cos(theta0)

    def state(yG):  # steps 1-3 for the COM's vertical lift-off speed yG
        thd = -(c0 * xdot0 + s0 * yG) / (r0 - kc * s0 * s0)  # mu = 0 with the hip's y' = yG - kc s theta'
        return np.array([theta0, -ie / J * theta0, xdot0, yG - kc * s0 * thd, thd, -ie / J * thd])

    reduced = ie * J / (ie + J)
    if variant == "B":
        yG = g * t_flight / 2.0
        ratio = state(yG)[4] / theta0
        half = 0.5 * t_flight  # step 4: solve for w_h in (pi / T, 2 pi / T)
        lo, hi = (math.pi + 1e-9) / t_flight, (2 * math.pi - 1e-9) / t_flight
        wh = brentq(lambda w: w / math.tan(w * half) + ratio, lo, hi, xtol=1e-15)
        p = replace(p, k_hip=wh * wh * reduced)
    else:
        wh = math.sqrt(p.k_hip / reduced)
        yG = brentq(lambda v: math.tan(wh * v / g) * state(v)[4] / theta0 + wh,
                    (math.pi / 2 + 1e-9) * g / wh, (math.pi - 1e-9) * g / wh, xtol=1e-15)  # fmt: skip
    z = state(yG)
    if variant == "B":  # step 5: theta = 0 at maximum compression
        from scipy.integrate import solve_ivp

        model = VSAHopper(p)
        first = _stride(model, _liftoff_state(p, z), p.u_nominal)
        x_td = first.x_impact

        def theta_at_bottom(kl):
            u = np.array([0.0, 0.0, p.k_hip, kl])
            sol = solve_ivp(lambda t, x: model.f(STANCE, x, u), (0.0, 1.0), x_td, method="DOP853", rtol=1e-12,
                            atol=1e-12, events=_event(lambda t, x: x[9], 1))  # fmt: skip
            return float(sol.y_events[0][0][2])

        grid = np.geomspace(2e3, 2e5, 25)
        vals = [theta_at_bottom(k) for k in grid]
        j = next(i for i in range(len(grid) - 1) if vals[i] * vals[i + 1] < 0)
        p = replace(p, k_leg=brentq(theta_at_bottom, grid[j], grid[j + 1], xtol=1e-12, rtol=1e-15))

    if polish:
        free = [1, 5] if variant == "B" else [0, 1, 3, 5]  # indices into z (variant B adds k_h, k_l)

        def unpack(v):
            zz = z.copy()
            zz[free] = v[: len(free)]
            pp = replace(p, k_hip=v[len(free)], k_leg=v[len(free) + 1]) if variant == "B" else p
            th, xd, yd = zz[0], zz[2], zz[3]
            zz[4] = -(xd * math.cos(th) + yd * math.sin(th)) / r0  # mu = 0 at lift-off
            return pp, zz

        def residual(v):
            pp, zz = unpack(v)
            return _return_map(pp, zz) - zz

        v = np.r_[z[free], [p.k_hip, p.k_leg]] if variant == "B" else z[free].copy()
        res = residual(v)
        for _ in range(8):
            if np.max(np.abs(res)) < 1e-12:
                break
            jac = _fd_columns(residual, v, 1e-6 * np.maximum(1.0, np.abs(v)))
            v_new = v - np.linalg.lstsq(jac, res, rcond=None)[0]
            res_new = residual(v_new)
            if not np.max(np.abs(res_new)) < np.max(np.abs(res)):
                break
            v, res = v_new, res_new
        p, z = unpack(v)

    model = VSAHopper(p)
    x0 = _liftoff_state(p, z)
    s = _stride(model, x0, p.u_nominal)
    if s.failure:
        raise RuntimeError(f"passive_gait: the stride failed ({s.failure})")
    mults = None
    if multipliers:
        dP = _fd_columns(lambda zz: _return_map(p, zz), z, np.full(6, 1e-6))
        ev = np.linalg.eigvals(dP)
        mults = ev[np.argsort(-np.abs(ev), kind="stable")]
    return PassiveGait(
        params=p, x0=x0, k_hip=p.k_hip, k_leg=p.k_leg, t_flight=s.t_touchdown, t_stance=s.t_liftoff - s.t_touchdown,
        period=s.t_liftoff, stride=float(s.x_liftoff[0]), max_compression=s.max_compression,
        peak_leg_force=s.peak_leg_force, energy=float(model.energy(FLIGHT, x0)),
        residual=float(np.max(np.abs((s.x_liftoff - x0)[1:]))), multipliers=mults, polished=polish,
    )  # fmt: skip


def run_strides(
    params: HopperParams,
    x0: Array,
    max_strides: int = 200,
    u: Array | None = None,
    rtol: float = 1e-11,
    normal_force: bool = False,
) -> tuple[int, str]:
    """Run passive (constant ``u``, default ``params.u_nominal``) strides from the lift-off state ``x0 (10,)``.

    Returns ``(completed strides, why it stopped)``; the reason is ``"ok"`` after ``max_strides``, else one
    of ``"no touchdown"``, ``"degenerate touchdown"`` (``r'+ >= 0`` or a flight shorter than
    ``params.min_phase``, models.md §4.8b), ``"leg angle"``, ``"hip height"``, ``"negative normal force"``,
    ``"no lift-off"``, ``"short stance"`` (thresholds in :class:`HopperParams`). ``normal_force=True`` adds the
    rule "the normal ground force falls through 0 in stance" (the ground would have to pull on the foot). It
    is off by default: at touchdown and lift-off the spring is unloaded and the normal force is ~0 (mN), so
    the rule fires on tiny dips at the ends of stance, some strides before the gait visibly fails.
    """
    model = VSAHopper(params)
    u = params.u_nominal if u is None else np.asarray(u, dtype=np.float64)
    x = np.asarray(x0, dtype=np.float64)
    for n in range(max_strides):
        s = _stride(model, x, u, rtol=rtol, atol=rtol, normal_force=normal_force)
        if s.failure:
            return n, s.failure
        x = s.x_liftoff
    return max_strides, "ok"
