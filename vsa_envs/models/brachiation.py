"""Two-link brachiating robots: paper 1's torque-driven arm and paper 2's MACCEPA arm.

One rigid two-link arm (:class:`TwoLinkParams`, :class:`TwoLinkArm`) serves both robots
(``models.md`` §2.1-2.2; paper 1 eq. 11, paper 2 eqs. 6 and 34)::

    M(q) q'' + C(q, q') q' + g(q) + D q' = tau

Conventions (models.md §2.1, *assumed* for paper 1, C1's for paper 2): joint 1 is the gripper on the
current bar, at the origin; ``q1`` is the absolute angle of link 1 from the **downward vertical**,
CCW positive; ``q2`` is link 2's angle relative to link 1; hanging straight down is ``q = (0, 0)``;
x forward, y up. ``lc_i`` is the distance from the proximal joint to the link's COM, ``I_i`` the
inertia about the COM. The free gripper is the tip of link 2.

Robots (both :class:`~vsa_envs.models.HybridModel` subclasses, batched over leading dims):

* :class:`TorqueBrachiator` (paper 1 Sec. III-B): state ``[q1, q2, q1', q2']``, input the elbow
  torque ``[tau]``; one mode; transitions ``grasp_1 .. grasp_K`` (0 -> 0).
* :class:`MACCEPABrachiator` (paper 2 Sec. IV-B, eqs. 6-11, 34-38; models.md §3): state
  ``[q1, q2, q1', q2', qm1, qm2, qm1', qm2']``, input the servo position commands ``[u1, u2]`` (rad);
  modes ``set_1`` / ``set_2`` (the link set before the first grasp and the flipped one,
  models.md §3.2); ``grasp_j`` goes from mode ``(j-1) % 2`` to ``j % 2``.

Grasp guard (both): ``g_j(x) = |r(q) - p_j| - capture_radius`` with ``p_j = (d_j, h_j)`` the next bar
relative to the current handhold (``h_j = 0`` by default: bars at the same height, *assumed*,
models.md §3.4); direction -1, i.e. the gripper enters the capture disc. The grasp re-bases the
coordinates on the new bar (models.md §3.3, paper 2 eqs. 37-38): ``q1+ = q1 + q2 - pi``,
``q2+ = -q2``, ``q'+ = 0``, and for the MACCEPA ``qm1+ = -qm1``, ``qm1'+ = -qm1'``. The speed limit
``max_grasp_speed`` is only stored: the env decides that a too-fast grasp fails.

Note on several bars: all ``grasp_j`` transitions leaving a mode are live at once (one mode for the
torque robot; modes alternate for the MACCEPA robot, so ``grasp_1`` and ``grasp_3`` both leave
``set_1``). The state does not say which bar is next; a caller that runs a ladder must track the
bar index itself (e.g. one model with ``bars=(d_j,)`` per swing, or by discarding events of the
wrong bar).

Disturbances (both): generalised forces ``w = [tau_1, tau_2]`` on ``q1, q2``, field ``[0; M^-1 w]``
(zero on the servo states).

Kernels (:class:`~vsa_envs.models.hybrid.ModelKernels`). The equations the simulators step are written once,
component first, and run by numpy (batched, :class:`~vsa_envs.models.hybrid.KernelModel`) and by numba (the
compiled env step, :mod:`vsa_envs.sim.compiled`): the vector fields :func:`torque_brachiator_f` and
:func:`maccepa_brachiator_f`, the disturbance field :func:`brachiation_disturbance`, the grasp guard
:func:`brachiation_guard` and its gradient :func:`brachiation_guard_gradient`, the jumps
:func:`torque_brachiator_jump` and :func:`maccepa_brachiator_jump`, and the MACCEPA's held-command jump
:func:`maccepa_brachiator_control_jump`. The rigid-arm terms (``M``, ``M^-1``, the bias forces, the
accelerations, the gripper state) and the MACCEPA spring are kernel helpers that the numpy methods
(:class:`TwoLinkArm`, the Jacobians, the energies, the spring outputs) call too. The constants vector ``c``
(:meth:`~vsa_envs.models.hybrid.HybridModel.kernel_constants`), with ``S`` arm sets (1 for the torque robot, 2
for the MACCEPA robot) and ``K`` grasps::

    c[0:5]                    [rule (0 "disc", 1 "closest"), capture_radius, approach_gain, S, K]
    c[5 + 9 s : 14 + 9 s]     arm set s (the arm of mode s): [a1, a2, a3, b1, b2, d1, d2, l1, l2]
                              (M11 = a1 + 2 a2 cos q2, M12 = a3 + a2 cos q2, M22 = a3;
                              g = [b1 sin q1 + b2 sin(q1 + q2), b2 sin(q1 + q2)]; D = diag(d1, d2))
    c[5 + 9 S + 3 k : +3]     grasp_{k+1}: [source mode, d_k, h_k] (its arm set and bar position)
    c[5 + 9 S + 3 K : +9]     MACCEPA only: [kappa, B C, B^2 + C^2, C - B, r_d,
                              alpha1^2, alpha2^2, 2 alpha1, 2 alpha2]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vsa_envs.models.constants import GRAVITY
from vsa_envs.models.hybrid import Array, KernelModel, ModelKernels, Transition, kernel_helper

__all__ = [
    "MACCEPABrachiator",
    "MACCEPABrachiatorParams",
    "TorqueBrachiator",
    "TorqueBrachiatorParams",
    "TwoLinkArm",
    "TwoLinkParams",
    "maccepa_arm_set_a",
    "maccepa_arm_set_a_flipped",
    "paper1_arm",
]


def _finite(v: float) -> bool:
    return isinstance(v, int | float | np.floating | np.integer) and math.isfinite(float(v))


# ================================================================================================
# the rigid arm
# ================================================================================================
@dataclass(frozen=True)
class TwoLinkParams:
    """Rigid two-link arm hanging from joint 1 (models.md §2.1-2.2). Defaults: paper 1's arm.

    Attributes:
        m1: mass of link 1 (kg), the link hanging from the bar, > 0.
        m2: mass of link 2 (kg), the link carrying the free gripper, > 0.
        l1: length of link 1 (m), > 0.
        l2: length of link 2 (m), > 0.
        lc1: joint 1 to link 1's COM (m), >= 0.
        lc2: joint 2 to link 2's COM (m), >= 0.
        I1: inertia of link 1 about its COM (kg m^2), >= 0.
        I2: inertia of link 2 about its COM (kg m^2), >= 0.
        d1: viscous friction of joint 1 (N m s/rad), >= 0.
        d2: viscous friction of joint 2 (N m s/rad), >= 0.
        gravity: g (m/s^2), >= 0.

    ``M(q)`` must be positive definite for every ``q``: ``I2 + m2 lc2^2 > 0`` and
    ``(I1 + m1 lc1^2)(I2 + m2 lc2^2) + m2 l1^2 I2 > 0`` are checked.
    """

    m1: float = 3.0
    m2: float = 1.0
    l1: float = 1.0
    l2: float = 1.0
    lc1: float = 1.0
    lc2: float = 1.0
    I1: float = 0.0
    I2: float = 0.0
    d1: float = 0.05
    d2: float = 0.05
    gravity: float = GRAVITY

    def __post_init__(self) -> None:
        for name in ("m1", "m2", "l1", "l2"):
            v = getattr(self, name)
            if not _finite(v) or v <= 0:
                raise ValueError(f"TwoLinkParams.{name} must be a positive finite number, got {v!r}")
        for name in ("lc1", "lc2", "I1", "I2", "d1", "d2", "gravity"):
            v = getattr(self, name)
            if not _finite(v) or v < 0:
                raise ValueError(f"TwoLinkParams.{name} must be a non-negative finite number, got {v!r}")
        a3 = self.I2 + self.m2 * self.lc2**2
        if not a3 > 0 or not (self.I1 + self.m1 * self.lc1**2) * a3 + self.m2 * self.l1**2 * self.I2 > 0:
            raise ValueError("TwoLinkParams: the mass matrix is singular (give the links inertia or COM offsets)")

    @property
    def reach(self) -> float:
        """``l1 + l2`` (m), the largest gripper distance from the handhold."""
        return self.l1 + self.l2


def paper1_arm(damping: float = 0.05) -> TwoLinkParams:
    """Paper 1's arm (models.md §2.3): point masses, **3 kg at the elbow, 1 kg at the gripper**.

    Paper 1 prints ``m1 = 1, m2 = 3``; only this placement (3 kg at the distal end of link 1, the
    link hanging from the bar, 1 kg at the gripper) reproduces its locomotion results (models.md
    §2.3: either paper 1 numbers its links from the free end or the values are swapped). ``l = lc =
    1 m``, ``I = 0``, ``d1 = d2 = 0.05`` N m s/rad, ``g = 9.80665``. ``M(0) = [[7, 2], [2, 1]]``.
    """
    return TwoLinkParams(m1=3.0, m2=1.0, l1=1.0, l2=1.0, lc1=1.0, lc2=1.0, I1=0.0, I2=0.0,
                         d1=damping, d2=damping, gravity=GRAVITY)  # fmt: skip


# C1 ("from David's maccepa_arm_hw.m"), models.md §3.2
_SET_A_LC2 = (0.16 * 0.067 + 0.07 * (0.175 + 0.095 - 0.1)) / 0.23  # 0.098348 m
_SET_A_I2_PARTS = 9.520502e-4  # link 2's two parts, parallel-axis (kg m^2)
_DAMPER_MOTOR_I = 14.0**2 * (41.8 + 0.4) * 1e-7  # reflected damper-motor inertia, 8.2712e-4 kg m^2
_SET_A_I1 = 2.184448e-3  # kg m^2


def maccepa_arm_set_a() -> TwoLinkParams:
    """Paper 2's robot, link set A before the first grasp (models.md §3.2 subsystem 1, from C1).

    ``m = (0.420, 0.230)`` kg, ``l = 0.25`` m, ``lc = (0.135, 0.098348)`` m,
    ``I = (2.184448e-3, 1.779170e-3)`` kg m^2 (``I2`` includes the reflected damper-motor inertia
    8.2712e-4, C1's placement on the current link 2), ``d = 0.01`` N m s/rad. Whether paper 2 used
    these values is *assumed* (models.md §3.5 item 1).
    """
    return TwoLinkParams(m1=0.420, m2=0.230, l1=0.25, l2=0.25, lc1=0.135, lc2=_SET_A_LC2,
                         I1=_SET_A_I1, I2=_SET_A_I2_PARTS + _DAMPER_MOTOR_I, d1=0.01, d2=0.01,
                         gravity=GRAVITY)  # fmt: skip


def maccepa_arm_set_a_flipped() -> TwoLinkParams:
    """Set A with the links flipped, used after each grasp (models.md §3.2 subsystem 2, C1's model 2).

    ``m = (0.230, 0.420)``, ``lc = (0.151652, 0.115)`` (from the new proximal joint: ``l - lc``),
    ``I = (9.520502e-4, 3.011568e-3)``: C1 moves the reflected damper-motor inertia to whichever link
    is currently link 2 (an approximation kept so the numbers match C1, models.md §3.2).
    """
    return TwoLinkParams(m1=0.230, m2=0.420, l1=0.25, l2=0.25, lc1=0.25 - _SET_A_LC2, lc2=0.25 - 0.135,
                         I1=_SET_A_I2_PARTS, I2=_SET_A_I1 + _DAMPER_MOTOR_I, d1=0.01, d2=0.01,
                         gravity=GRAVITY)  # fmt: skip


# ================================================================================================
# kernels: component first, parameters in c (module docstring)
# ================================================================================================
#: the header of ``c``: grasp rule (0 "disc", 1 "closest"), capture radius, approach gain, arm sets, grasps
_RULE, _RADIUS, _GAIN, _N_SETS, _N_GRASPS = range(5)
_HEAD = 5
#: an arm set's block: ``M``'s ``a1, a2, a3``, gravity's ``b1, b2``, damping ``d1, d2``, lengths ``l1, l2``
_A1, _A2, _A3, _B1, _B2, _D1, _D2, _L1, _L2 = range(9)
_ARM = 9
#: a grasp's block: the source mode (its arm set), the bar ``(d_j, h_j)``
_SOURCE, _BAR_X, _BAR_Y = range(3)
_GRASP = 3
#: the MACCEPA block: spring ``kappa, B C, B^2 + C^2, C - B, r_d``, servos ``alpha^2, 2 alpha`` (eq. 7)
_KAPPA, _BC, _B2C2, _L0, _RD, _ALPHA1_SQ, _ALPHA2_SQ, _TWO_ALPHA1, _TWO_ALPHA2 = range(9)
#: ``d|r - p|/dq = (r - p)^T J / max(|r - p|, _TINY)``: 0 at the bar (0 / 0 there), without a branch on the state
_TINY = 1e-300


@kernel_helper
def _arm_at(mode):
    """Offset in ``c`` of the arm set of ``mode``."""
    return _HEAD + _ARM * mode


@kernel_helper
def _grasp_at(k, c):
    """Offset in ``c`` of ``grasp_{k+1}``'s block."""
    return _HEAD + _ARM * int(c[_N_SETS]) + _GRASP * k


@kernel_helper
def _servo_at(c):
    """Offset in ``c`` of the MACCEPA block."""
    return _HEAD + _ARM * int(c[_N_SETS]) + _GRASP * int(c[_N_GRASPS])


@kernel_helper
def _arm_mass(c, a, c2):
    """``(M11, M12, M22)`` of the arm set at ``c[a:]`` from ``cos q2`` (models.md §2.2)."""
    m12 = c[a + _A3] + c[a + _A2] * c2
    return c[a + _A1] + 2.0 * c[a + _A2] * c2, m12, c[a + _A3]


@kernel_helper
def _arm_minv(c, a, c2):
    """``(i11, i12, i22)``, the entries of ``M(q)^-1``, from ``cos q2`` (the 2x2 inverse written out)."""
    m11, m12, m22 = _arm_mass(c, a, c2)
    inv_det = 1.0 / (m11 * m22 - m12 * m12)
    return m22 * inv_det, -m12 * inv_det, m11 * inv_det


@kernel_helper
def _arm_bias(c, a, s1, s2, s12, qd1, qd2, t1, t2):
    """``b = tau - C q' - g - D q'`` (paper 1 eq. 11, paper 2 eq. 6) from ``sin q1, sin q2, sin(q1 + q2)``;
    ``C q' = [-h (2 q1' q2' + q2'^2), h q1'^2]``, ``h = a2 sin q2`` (models.md §2.2)."""
    g12 = c[a + _B2] * s12
    h = c[a + _A2] * s2
    r1 = t1 + h * (2.0 * qd1 * qd2 + qd2 * qd2) - c[a + _B1] * s1 - g12 - c[a + _D1] * qd1
    r2 = t2 - h * qd1 * qd1 - g12 - c[a + _D2] * qd2
    return r1, r2


@kernel_helper
def _arm_accel(c, a, q1, q2, qd1, qd2, t1, t2):
    """``(q1'', q2'') = M^-1 (tau - C q' - g - D q')`` for joint torques ``(t1, t2)`` (paper 1 eq. 11, paper 2
    eq. 6)."""
    s1, c1, s2, c2 = np.sin(q1), np.cos(q1), np.sin(q2), np.cos(q2)
    r1, r2 = _arm_bias(c, a, s1, s2, s1 * c2 + c1 * s2, qd1, qd2, t1, t2)
    i11, i12, i22 = _arm_minv(c, a, c2)
    return i11 * r1 + i12 * r2, i12 * r1 + i22 * r2


@kernel_helper
def _arm_accel_jac(c, a, s1, c1, s2, c2, s12, c12, qd1, qd2, t1, t2, dt2):
    """Accelerations and their Jacobian: ``(q1'', q2'', d q1''/d[q1, q2, q1', q2'] (4 values), d q2''/d[...] (4
    values), i11, i12, i22)``; ``d q''/dz = M^-1 (db/dz - dM/dz q'')``, ``dM/dq2 q'' = [-h (2 q1'' + q2''), -h q1'']``;
    ``dt2``: ``d tau2 / d q2`` of a joint-2 torque that depends on ``q2`` (the MACCEPA's ``-K``; 0 otherwise)."""
    gc12 = c[a + _B2] * c12
    h, hc = c[a + _A2] * s2, c[a + _A2] * c2
    w = 2.0 * qd1 * qd2 + qd2 * qd2
    r1, r2 = _arm_bias(c, a, s1, s2, s12, qd1, qd2, t1, t2)  # the accelerations of f, the same helpers
    i11, i12, i22 = _arm_minv(c, a, c2)
    qdd1 = i11 * r1 + i12 * r2
    qdd2 = i12 * r1 + i22 * r2
    e1_q1 = -c[a + _B1] * c1 - gc12
    e2_q1 = -gc12
    e1_q2 = hc * w - gc12 + h * (2.0 * qdd1 + qdd2)
    e2_q2 = -hc * qd1 * qd1 - gc12 + h * qdd1 + dt2
    e1_v1 = 2.0 * h * qd2 - c[a + _D1]
    e2_v1 = -2.0 * h * qd1
    e1_v2 = 2.0 * h * (qd1 + qd2)
    e2_v2 = -c[a + _D2]
    return (qdd1, qdd2,
            i11 * e1_q1 + i12 * e2_q1, i11 * e1_q2 + i12 * e2_q2, i11 * e1_v1 + i12 * e2_v1, i11 * e1_v2 + i12 * e2_v2,
            i12 * e1_q1 + i22 * e2_q1, i12 * e1_q2 + i22 * e2_q2, i12 * e1_v1 + i22 * e2_v1, i12 * e1_v2 + i22 * e2_v2,
            i11, i12, i22)  # fmt: skip


@kernel_helper
def _arm_gripper_state(c, a, q1, q2, qd1, qd2):
    """``(r_x, r_y, r_x', r_y')`` of the free gripper: ``r = [l1 sin q1 + l2 sin(q1+q2), -l1 cos q1 - l2 cos(q1+q2)]``,
    ``r' = J(q) q'`` (models.md §2.2)."""
    q12 = q1 + q2
    s1, c1 = c[a + _L1] * np.sin(q1), c[a + _L1] * np.cos(q1)
    s12, c12 = c[a + _L2] * np.sin(q12), c[a + _L2] * np.cos(q12)
    w12 = qd1 + qd2
    return s1 + s12, -c1 - c12, c1 * qd1 + c12 * w12, s1 * qd1 + s12 * w12


@kernel_helper
def _maccepa_spring(c, s, q2, qm1, qm2):
    """``(sin a, cos a, gamma, F, tau)`` of the MACCEPA (models.md §3.1) from the block at ``c[s:]``."""
    a = qm1 - q2
    sa, ca = np.sin(a), np.cos(a)
    gam = np.sqrt(c[s + _B2C2] - 2.0 * c[s + _BC] * ca)
    F = c[s + _KAPPA] * (gam - c[s + _L0] + c[s + _RD] * qm2)  # eq. (36), l = gamma + r_d qm2
    tau = c[s + _BC] * sa / gam * F  # eq. (35)
    return sa, ca, gam, F, tau


@kernel_helper
def _rebase(x, out):
    """The rigid arm's part of the grasp: ``[q1 + q2 - pi, -q2, 0, 0]`` into ``out[0:4]`` (models.md §3.3, paper 2
    eqs. 37-38)."""
    out[0] = x[0] + x[1] - np.pi
    out[1] = -x[1]
    out[2] = 0.0
    out[3] = 0.0


def torque_brachiator_f(mode, x, u, c, out):
    """Paper 1 eq. (11): ``[q'; M^-1 ([0, tau] - C q' - g - D q')]``."""
    qdd1, qdd2 = _arm_accel(c, _arm_at(mode), x[0], x[1], x[2], x[3], 0.0, u[0])
    out[0] = x[2]
    out[1] = x[3]
    out[2] = qdd1
    out[3] = qdd2


def torque_brachiator_jacobians(mode, x, u, c, fx, fu):
    """Jacobians of paper 1 eq. (11): ``f_x = [[0, I], [d q''/dq, d q''/dq']]``, ``f_u = [0, 0, i12, i22]^T``."""
    q1, q2 = x[0], x[1]
    s1, c1, s2, c2 = np.sin(q1), np.cos(q1), np.sin(q2), np.cos(q2)
    r = _arm_accel_jac(c, _arm_at(mode), s1, c1, s2, c2, s1 * c2 + c1 * s2, c1 * c2 - s1 * s2, x[2], x[3], 0.0, u[0],
                       0.0)
    for i in range(4):
        for j in range(4):
            fx[i, j] = 0.0
        fu[i, 0] = 0.0
    fx[0, 2] = 1.0
    fx[1, 3] = 1.0
    for j in range(4):
        fx[2, j] = r[2 + j]
        fx[3, j] = r[6 + j]
    fu[2, 0] = r[11]
    fu[3, 0] = r[12]


def maccepa_brachiator_f(mode, x, u, c, out):
    """Paper 2 eq. (11): ``[q'; M_i^-1 ([0, tau] - C q' - g - D q'); qm'; alpha^2 (u - qm) - 2 alpha qm']``."""
    s = _servo_at(c)
    _, _, _, _, tau = _maccepa_spring(c, s, x[1], x[4], x[5])
    qdd1, qdd2 = _arm_accel(c, _arm_at(mode), x[0], x[1], x[2], x[3], 0.0, tau)  # eq. (34)
    out[0] = x[2]
    out[1] = x[3]
    out[2] = qdd1
    out[3] = qdd2
    out[4] = x[6]
    out[5] = x[7]
    out[6] = c[s + _ALPHA1_SQ] * (u[0] - x[4]) - c[s + _TWO_ALPHA1] * x[6]  # eq. (7)
    out[7] = c[s + _ALPHA2_SQ] * (u[1] - x[5]) - c[s + _TWO_ALPHA2] * x[7]


@kernel_helper
def _maccepa_stiffness(c, s, sa, ca, gam, qm2):
    """``K = kappa B C cos a (1 + beta/gamma) - kappa (B C sin a)^2 beta / gamma^3``, ``beta = r_d qm2 - (C - B)``
    (models.md §3.1, eq. 9), from the block at ``c[s:]`` and :func:`_maccepa_spring`'s ``sin a, cos a, gamma``."""
    beta = c[s + _RD] * qm2 - c[s + _L0]
    bcs = c[s + _BC] * sa
    return c[s + _KAPPA] * (c[s + _BC] * ca * (1.0 + beta / gam) - bcs * bcs * beta / (gam * gam * gam))


def maccepa_brachiator_jacobians(mode, x, u, c, fx, fu):
    """Jacobians of paper 2 eq. (11): the arm rows ``d q''/d[q, q']`` with the elbow torque's ``d tau/dq2 = -K``,
    ``d q''/dqm1 = M^-1 [0, K]``, ``d q''/dqm2 = M^-1 [0, dtau/dqm2]`` (``dtau/dqm2 = B C sin a / gamma kappa r_d``);
    the servo rows of eq. (7): ``qm'' = alpha^2 (u - qm) - 2 alpha qm'``."""
    s = _servo_at(c)
    sa, ca, gam, F, tau = _maccepa_spring(c, s, x[1], x[4], x[5])
    K = _maccepa_stiffness(c, s, sa, ca, gam, x[5])
    dtau_dqm2 = c[s + _BC] * sa / gam * (c[s + _KAPPA] * c[s + _RD])
    s1, c1, s2, c2 = np.sin(x[0]), np.cos(x[0]), np.sin(x[1]), np.cos(x[1])
    r = _arm_accel_jac(c, _arm_at(mode), s1, c1, s2, c2, s1 * c2 + c1 * s2, c1 * c2 - s1 * s2, x[2], x[3], 0.0, tau,
                       -K)
    for i in range(8):
        for j in range(8):
            fx[i, j] = 0.0
        fu[i, 0] = 0.0
        fu[i, 1] = 0.0
    fx[0, 2] = 1.0
    fx[1, 3] = 1.0
    for j in range(4):
        fx[2, j] = r[2 + j]
        fx[3, j] = r[6 + j]
    i12, i22 = r[11], r[12]
    fx[2, 4] = i12 * K  # dtau/dqm1 = K
    fx[3, 4] = i22 * K
    fx[2, 5] = i12 * dtau_dqm2
    fx[3, 5] = i22 * dtau_dqm2
    fx[4, 6] = 1.0
    fx[5, 7] = 1.0
    fx[6, 4] = -c[s + _ALPHA1_SQ]
    fx[7, 5] = -c[s + _ALPHA2_SQ]
    fx[6, 6] = -c[s + _TWO_ALPHA1]
    fx[7, 7] = -c[s + _TWO_ALPHA2]
    fu[6, 0] = c[s + _ALPHA1_SQ]
    fu[7, 1] = c[s + _ALPHA2_SQ]


def brachiation_disturbance(mode, x, w, c, out):
    """``[0, 0, M_i^-1 w, 0...]`` for the generalised forces ``w = [tau_1, tau_2]`` (N m) on ``q1, q2``."""
    i11, i12, i22 = _arm_minv(c, _arm_at(mode), np.cos(x[1]))
    for i in range(out.shape[0]):
        out[i] = 0.0
    out[2] = i11 * w[0] + i12 * w[1]
    out[3] = i12 * w[0] + i22 * w[1]


def brachiation_guard(k, x, c):
    """The grasp guard of ``grasp_{k+1}`` with the arm of its source mode and ``p = (d_k, h_k)``, by the rule
    ``c[0]`` (the params' ``grasp_rule``):

    * ``"disc"``: ``|r(q) - p| - capture_radius`` (m), falling through 0: the gripper enters the capture disc
      around the bar;
    * ``"closest"``: ``(r - p) . r' + k max(0, |r - p| - capture_radius)`` (m^2/s) rising through 0: inside the
      disc the gripper stops approaching the bar (its closest approach, where a planned arrival at rest
      grasps), outside it the term ``k (|r - p| - rho)`` (``k`` = ``approach_gain``, 1/s) keeps the guard
      positive, so a turning point far from the bar is no grasp. A swing whose closest approach stays outside
      the disc never grasps.
    """
    o = _grasp_at(k, c)
    rx, ry, vx, vy = _arm_gripper_state(c, _arm_at(int(c[o + _SOURCE])), x[0], x[1], x[2], x[3])
    ex, ey = rx - c[o + _BAR_X], ry - c[o + _BAR_Y]
    dist = np.hypot(ex, ey)
    if c[_RULE] == 0.0:
        return dist - c[_RADIUS]
    return ex * vx + ey * vy + c[_GAIN] * np.maximum(dist - c[_RADIUS], 0.0)


def brachiation_guard_gradient(k, x, c, out):
    """Analytic gradient of :func:`brachiation_guard` into ``out (n,)``: ``"disc"``: ``((r - p) / |r - p|)^T J(q)``
    on ``q`` (0 at ``r = p``); ``"closest"``: ``(r - p)^T dr'/dx + r'^T dr/dx + k [|r - p| > rho] d|r - p|/dx`` (the
    kink at the disc's edge takes the outside branch's one-sided derivative); 0 on the servo states."""
    o = _grasp_at(k, c)
    a = _arm_at(int(c[o + _SOURCE]))
    qd1 = x[2]
    q12 = x[0] + x[1]
    s1, c1 = c[a + _L1] * np.sin(x[0]), c[a + _L1] * np.cos(x[0])
    s12, c12 = c[a + _L2] * np.sin(q12), c[a + _L2] * np.cos(q12)
    w12 = qd1 + x[3]
    ex, ey = s1 + s12 - c[o + _BAR_X], -c1 - c12 - c[o + _BAR_Y]
    dist = np.hypot(ex, ey)
    inv = 1.0 / np.maximum(dist, _TINY)
    jx1, jy1 = c1 + c12, s1 + s12  # J(q) = dr/dq = [[jx1, c12], [jy1, s12]]
    dd1 = (ex * jx1 + ey * jy1) * inv  # d|r - p| / dq
    dd2 = (ex * c12 + ey * s12) * inv
    if c[_RULE] == 0.0:
        out[0] = dd1
        out[1] = dd2
        for i in range(2, out.shape[0]):
            out[i] = 0.0
        return
    vx, vy = c1 * qd1 + c12 * w12, s1 * qd1 + s12 * w12
    kout = c[_GAIN] * (dist > c[_RADIUS])
    # dr'/dq = [[-vy, -s12 w12], [vx, c12 w12]], dr'/dq' = J
    out[0] = ex * -vy + ey * vx + (vx * jx1 + vy * jy1) + kout * dd1
    out[1] = ex * (-s12 * w12) + ey * (c12 * w12) + (vx * c12 + vy * s12) + kout * dd2
    out[2] = ex * jx1 + ey * jy1
    out[3] = ex * c12 + ey * s12
    for i in range(4, out.shape[0]):
        out[i] = 0.0


def torque_brachiator_jump(k, x, c, out):
    """Re-base on the new bar: ``[q1 + q2 - pi, -q2, 0, 0]`` (models.md §3.3, paper 2 eqs. 37-38)."""
    _rebase(x, out)


def maccepa_brachiator_jump(k, x, c, out):
    """``x+ = Gamma x- + gamma`` (eqs. 37-38; models.md §3.3), the same map in both directions: the arm re-based,
    ``qm1+ = -qm1``, ``qm1'+ = -qm1'``, ``qm2`` and ``qm2'`` kept."""
    _rebase(x, out)
    out[4] = -x[4]
    out[5] = x[5]
    out[6] = -x[6]
    out[7] = x[7]


def maccepa_brachiator_control_jump(k, u, out):
    """``[-u1, u2]``: the grasp mirrors servo 1 (``qm1+ = -qm1``, eq. 38), so the equilibrium command held on after
    a grasp inside a control step is mirrored with it (the pretension ``u2`` is unchanged; the command box
    ``[-pi/2, pi/2]`` of ``u1`` is symmetric). Without this the servo would be driven to the mirror of its target
    for the rest of the step."""
    out[0] = -u[0]
    out[1] = u[1]


_KERNEL_SOURCE = (__file__,)
TORQUE_BRACHIATOR_KERNELS = ModelKernels(
    "torque_brachiator", torque_brachiator_f, brachiation_disturbance, brachiation_guard, brachiation_guard_gradient,
    torque_brachiator_jump, source=_KERNEL_SOURCE, jacobians=torque_brachiator_jacobians,
)  # fmt: skip
MACCEPA_BRACHIATOR_KERNELS = ModelKernels(
    "maccepa_brachiator", maccepa_brachiator_f, brachiation_disturbance, brachiation_guard, brachiation_guard_gradient,
    maccepa_brachiator_jump, maccepa_brachiator_control_jump, source=_KERNEL_SOURCE,
    jacobians=maccepa_brachiator_jacobians,
)  # fmt: skip


class TwoLinkArm:
    """The rigid-body terms of models.md §2.2 for one :class:`TwoLinkParams`, batched.

    ``q``, ``qd`` have shape ``(..., 2)``; matrices come back as ``(..., 2, 2)``. The derived
    constants are cached once at construction.
    """

    def __init__(self, params: TwoLinkParams | None = None) -> None:
        p = params if params is not None else TwoLinkParams()
        self.params = p
        # M11 = a1 + 2 a2 cos q2, M12 = a3 + a2 cos q2, M22 = a3 (§2.2)
        self._a1 = p.I1 + p.I2 + p.m1 * p.lc1**2 + p.m2 * (p.l1**2 + p.lc2**2)
        self._a2 = p.m2 * p.l1 * p.lc2
        self._a3 = p.I2 + p.m2 * p.lc2**2
        # g(q) = [b1 sin q1 + b2 sin(q1 + q2), b2 sin(q1 + q2)] (§2.2)
        self._b1 = (p.m1 * p.lc1 + p.m2 * p.l1) * p.gravity
        self._b2 = p.m2 * p.lc2 * p.gravity
        self._d1, self._d2 = float(p.d1), float(p.d2)
        self._l1, self._l2 = float(p.l1), float(p.l2)
        # the arm's block of the kernels' constants (module docstring); the methods below call the kernel helpers on it
        k = np.array([self._a1, self._a2, self._a3, self._b1, self._b2, self._d1, self._d2, self._l1, self._l2])
        k.flags.writeable = False
        self._k = k

    @property
    def constants(self) -> Array:
        """The arm's block of the kernels' constants ``[a1, a2, a3, b1, b2, d1, d2, l1, l2]`` (module docstring),
        read-only."""
        return self._k

    def __repr__(self) -> str:
        return f"TwoLinkArm({self.params!r})"

    # --- matrices --------------------------------------------------------------------------------
    def mass_matrix(self, q: Array) -> Array:
        """``M(q)`` (kg m^2), ``(..., 2) -> (..., 2, 2)`` (§2.2)."""
        q = np.asarray(q, dtype=np.float64)
        m11, m12, m22 = _arm_mass(self._k, 0, np.cos(q[..., 1]))
        out = np.empty(q.shape[:-1] + (2, 2))
        out[..., 0, 0] = m11
        out[..., 0, 1] = out[..., 1, 0] = m12
        out[..., 1, 1] = m22
        return out

    def inverse_mass_matrix(self, q: Array) -> Array:
        """``M(q)^-1``, ``(..., 2) -> (..., 2, 2)``."""
        q = np.asarray(q, dtype=np.float64)
        i11, i12, i22 = self._minv(np.cos(q[..., 1]))
        out = np.empty(q.shape[:-1] + (2, 2))
        out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = i11, i12, i12, i22
        return out

    def coriolis_matrix(self, q: Array, qd: Array) -> Array:
        """``C(q, q')`` with ``M' - 2C`` skew-symmetric: ``[[-h q2', -h (q1' + q2')], [h q1', 0]]`` (§2.2)."""
        q, qd = np.asarray(q, dtype=np.float64), np.asarray(qd, dtype=np.float64)
        h = self._a2 * np.sin(q[..., 1])
        out = np.zeros(np.broadcast_shapes(q.shape[:-1], qd.shape[:-1]) + (2, 2))
        out[..., 0, 0] = -h * qd[..., 1]
        out[..., 0, 1] = -h * (qd[..., 0] + qd[..., 1])
        out[..., 1, 0] = h * qd[..., 0]
        return out

    def coriolis(self, q: Array, qd: Array) -> Array:
        """``C(q, q') q' = [-h (2 q1' q2' + q2'^2), h q1'^2]``, ``h = m2 l1 lc2 sin q2`` (N m, §2.2)."""
        q, qd = np.asarray(q, dtype=np.float64), np.asarray(qd, dtype=np.float64)
        h = self._a2 * np.sin(q[..., 1])
        qd1, qd2 = qd[..., 0], qd[..., 1]
        out = np.empty(np.broadcast_shapes(q.shape[:-1], qd.shape[:-1]) + (2,))
        out[..., 0] = -h * (2.0 * qd1 * qd2 + qd2 * qd2)
        out[..., 1] = h * qd1 * qd1
        return out

    def gravity_vector(self, q: Array) -> Array:
        """``g(q)`` (N m), ``(..., 2) -> (..., 2)`` (§2.2)."""
        q = np.asarray(q, dtype=np.float64)
        s12 = self._b2 * np.sin(q[..., 0] + q[..., 1])
        out = np.empty(q.shape)
        out[..., 0] = self._b1 * np.sin(q[..., 0]) + s12
        out[..., 1] = s12
        return out

    def damping_matrix(self) -> Array:
        """``D = diag(d1, d2)`` (N m s/rad), shape (2, 2)."""
        return np.diag([self._d1, self._d2])

    # --- energy ----------------------------------------------------------------------------------
    def potential_energy(self, q: Array) -> Array:
        """``V = -(m1 lc1 + m2 l1) g cos q1 - m2 lc2 g cos(q1 + q2)`` (J, datum at joint 1; §2.2)."""
        q = np.asarray(q, dtype=np.float64)
        return -self._b1 * np.cos(q[..., 0]) - self._b2 * np.cos(q[..., 0] + q[..., 1])

    def kinetic_energy(self, q: Array, qd: Array) -> Array:
        """``q'^T M(q) q' / 2`` (J)."""
        q, qd = np.asarray(q, dtype=np.float64), np.asarray(qd, dtype=np.float64)
        return self._kinetic(np.cos(q[..., 1]), qd[..., 0], qd[..., 1])

    def energy(self, q: Array, qd: Array) -> Array:
        """``E = q'^T M q' / 2 + V`` (J); conserved with ``D = 0`` and no input (§2.2)."""
        return self.kinetic_energy(q, qd) + self.potential_energy(q)

    # --- dynamics --------------------------------------------------------------------------------
    def forward_dynamics(self, q: Array, qd: Array, tau: Array) -> Array:
        """``q'' = M^-1 (tau - C q' - g - D q')`` for generalised forces ``tau (..., 2)`` (§2.2)."""
        q, qd, tau = (np.asarray(a, dtype=np.float64) for a in (q, qd, tau))
        qdd1, qdd2 = _arm_accel(self._k, 0, q[..., 0], q[..., 1], qd[..., 0], qd[..., 1], tau[..., 0], tau[..., 1])
        out = np.empty(np.broadcast_shapes(q.shape[:-1], qd.shape[:-1], tau.shape[:-1]) + (2,))
        out[..., 0], out[..., 1] = qdd1, qdd2
        return out

    def forward_dynamics_jacobians(self, q: Array, qd: Array, tau: Array) -> tuple[Array, Array, Array, Array]:
        """``(q'', dq''/dq, dq''/dq', dq''/dtau = M^-1)``, shapes ``(..., 2)`` and ``(..., 2, 2)``."""
        q, qd, tau = (np.asarray(a, dtype=np.float64) for a in (q, qd, tau))
        batch = np.broadcast_shapes(q.shape[:-1], qd.shape[:-1], tau.shape[:-1])
        qdd1, qdd2, jac, (i11, i12, i22) = self._accel_jac(
            q, qd[..., 0], qd[..., 1], tau[..., 0], tau[..., 1]
        )
        qdd = np.empty(batch + (2,))
        qdd[..., 0], qdd[..., 1] = qdd1, qdd2
        dq = np.empty(batch + (2, 2))
        dqd = np.empty(batch + (2, 2))
        for r in range(2):
            for c in range(2):
                dq[..., r, c] = jac[r][c]
                dqd[..., r, c] = jac[r][2 + c]
        minv = np.empty(batch + (2, 2))
        minv[..., 0, 0], minv[..., 0, 1], minv[..., 1, 0], minv[..., 1, 1] = i11, i12, i12, i22
        return qdd, dq, dqd, minv

    # --- gripper kinematics ----------------------------------------------------------------------
    def gripper_position(self, q: Array) -> Array:
        """``r = [l1 sin q1 + l2 sin(q1+q2), -l1 cos q1 - l2 cos(q1+q2)]`` (m, from joint 1; §2.2)."""
        q = np.asarray(q, dtype=np.float64)
        q12 = q[..., 0] + q[..., 1]
        out = np.empty(q.shape)
        out[..., 0] = self._l1 * np.sin(q[..., 0]) + self._l2 * np.sin(q12)
        out[..., 1] = -self._l1 * np.cos(q[..., 0]) - self._l2 * np.cos(q12)
        return out

    def gripper_jacobian(self, q: Array) -> Array:
        """``J(q) = dr/dq`` (m/rad), ``(..., 2) -> (..., 2, 2)`` (§2.2)."""
        q = np.asarray(q, dtype=np.float64)
        q12 = q[..., 0] + q[..., 1]
        c12, s12 = self._l2 * np.cos(q12), self._l2 * np.sin(q12)
        out = np.empty(q.shape[:-1] + (2, 2))
        out[..., 0, 0] = self._l1 * np.cos(q[..., 0]) + c12
        out[..., 0, 1] = c12
        out[..., 1, 0] = self._l1 * np.sin(q[..., 0]) + s12
        out[..., 1, 1] = s12
        return out

    def gripper_velocity(self, q: Array, qd: Array) -> Array:
        """``r' = J(q) q'`` (m/s)."""
        return self.gripper_state(q, qd)[..., 2:]

    def gripper_state(self, q: Array, qd: Array) -> Array:
        """``y = [r, r']`` (m, m/s), ``(..., 2), (..., 2) -> (..., 4)``."""
        q, qd = np.asarray(q, dtype=np.float64), np.asarray(qd, dtype=np.float64)
        parts = self._gripper_state(q[..., 0], q[..., 1], qd[..., 0], qd[..., 1])
        out = np.empty(np.broadcast_shapes(q.shape[:-1], qd.shape[:-1]) + (4,))
        for i in range(4):
            out[..., i] = parts[i]
        return out

    def gripper_state_jacobian(self, q: Array, qd: Array) -> Array:
        """``d[r, r'] / d[q, q']`` = ``[[J, 0], [dJ/dq q', J]]``, ``(..., 4, 4)``."""
        q, qd = np.asarray(q, dtype=np.float64), np.asarray(qd, dtype=np.float64)
        out = np.zeros(np.broadcast_shapes(q.shape[:-1], qd.shape[:-1]) + (4, 4))
        self._gripper_jac_into(out, q[..., 0], q[..., 1], qd[..., 0], qd[..., 1])
        return out

    def inverse_kinematics(self, p: Array, elbow: int = 1) -> Array:
        """Joint angles ``q`` with ``r(q) = p``, ``(..., 2) -> (..., 2)``; ``elbow = +1`` gives ``q2 >= 0``.

        For the bar ``p = (d, 0)`` with ``elbow = +1`` this is the grasp posture of §2.3 / §3.4
        (``q* = (0.6435, 1.8546)`` for paper 1's 1.2 m). Points out of reach give NaN.
        """
        p = np.asarray(p, dtype=np.float64)
        l1, l2 = self._l1, self._l2
        d2 = p[..., 0] ** 2 + p[..., 1] ** 2
        with np.errstate(invalid="ignore"):
            q2 = float(np.sign(elbow) or 1.0) * np.arccos((d2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2))
        q1 = np.arctan2(p[..., 0], -p[..., 1]) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
        out = np.empty(p.shape)
        out[..., 0], out[..., 1] = q1, q2
        return out

    # --- on components (used by the models; arrays broadcast); the kernel helpers on the arm's constants ----------
    def _minv(self, c2: Array) -> tuple[Array, Array, Array]:
        return _arm_minv(self._k, 0, c2)

    def _kinetic(self, c2: Array, qd1: Array, qd2: Array) -> Array:
        m11, m12, m22 = _arm_mass(self._k, 0, c2)
        return 0.5 * (m11 * qd1 * qd1 + 2.0 * m12 * qd1 * qd2 + m22 * qd2 * qd2)

    @staticmethod
    def _trig(q):
        """``(s1, c1, s2, c2, sin(q1 + q2), cos(q1 + q2))`` from ``q (..., 2)`` with two ufunc calls."""
        s, c = np.sin(q), np.cos(q)
        s1, s2, c1, c2 = s[..., 0], s[..., 1], c[..., 0], c[..., 1]
        return s1, c1, s2, c2, s1 * c2 + c1 * s2, c1 * c2 - s1 * s2

    def _accel_jac(self, q, qd1, qd2, t1, t2, dt2=None):
        """Accelerations, ``d q'' / d[q1, q2, q1', q2']`` as nested lists, and ``M^-1`` entries.

        ``dt2``: optional ``(dtau2/dq2)`` added to the ``q2`` column (a joint-2 torque that depends on
        ``q2``, e.g. the MACCEPA's ``-K``).
        """
        s1, c1, s2, c2, s12, c12 = self._trig(q)
        r = _arm_accel_jac(self._k, 0, s1, c1, s2, c2, s12, c12, qd1, qd2, t1, t2, 0.0 if dt2 is None else dt2)
        return r[0], r[1], [list(r[2:6]), list(r[6:10])], r[10:13]

    def _gripper_state(self, q1, q2, qd1, qd2):
        return _arm_gripper_state(self._k, 0, q1, q2, qd1, qd2)

    def _gripper_jac_into(self, out, q1, q2, qd1, qd2, col=0, vcol=2):
        """Write ``d[r, r'] / d[q1, q2, q1', q2']`` into ``out[..., 0:4, cols]`` (q at ``col``, q' at ``vcol``)."""
        q12 = q1 + q2
        s1, c1 = self._l1 * np.sin(q1), self._l1 * np.cos(q1)
        s12, c12 = self._l2 * np.sin(q12), self._l2 * np.cos(q12)
        w12 = qd1 + qd2
        out[..., 0, col] = out[..., 2, vcol] = c1 + c12
        out[..., 0, col + 1] = out[..., 2, vcol + 1] = c12
        out[..., 1, col] = out[..., 3, vcol] = s1 + s12
        out[..., 1, col + 1] = out[..., 3, vcol + 1] = s12
        out[..., 2, col] = -s1 * qd1 - s12 * w12
        out[..., 2, col + 1] = -s12 * w12
        out[..., 3, col] = c1 * qd1 + c12 * w12
        out[..., 3, col + 1] = c12 * w12


# ================================================================================================
# shared hybrid-model plumbing of both robots
# ================================================================================================
def _check_grasp_rule(owner: str, rule: str, gain: float) -> None:
    if rule not in ("closest", "disc"):
        raise ValueError(f"{owner}.grasp_rule must be 'closest' or 'disc', got {rule!r}")
    if not _finite(gain) or gain <= 0:
        raise ValueError(f"{owner}.approach_gain must be a positive finite number (1/s), got {gain!r}")


def _check_bars(owner: str, bars, heights, capture_radius, max_grasp_speed) -> tuple[tuple, tuple]:
    bars = tuple(float(d) for d in bars)
    if not bars or not all(math.isfinite(d) and d > 0 for d in bars):
        raise ValueError(f"{owner}.bars must be a non-empty tuple of positive finite spacings (m), got {bars!r}")
    heights = (0.0,) * len(bars) if heights is None else tuple(float(h) for h in heights)
    if len(heights) != len(bars) or not all(math.isfinite(h) for h in heights):
        raise ValueError(f"{owner}.bar_heights must be {len(bars)} finite numbers (m), got {heights!r}")
    if not _finite(capture_radius) or capture_radius <= 0:
        raise ValueError(f"{owner}.capture_radius must be a positive finite number, got {capture_radius!r}")
    if not (isinstance(max_grasp_speed, int | float) and max_grasp_speed > 0):
        raise ValueError(f"{owner}.max_grasp_speed must be positive (inf allowed), got {max_grasp_speed!r}")
    return bars, heights


class _BrachiatorBase(KernelModel):
    """Grasp guards, gripper outputs and disturbances shared by the two robots.

    The simulation equations are the kernels (module docstring): :meth:`guard` is :func:`brachiation_guard` (the
    grasp rules ``"disc"`` and ``"closest"``), :meth:`guard_gradient` :func:`brachiation_guard_gradient`,
    :meth:`disturbance_field` :func:`brachiation_disturbance` (``[0, 0, M_i^-1 w, 0...]``), and each robot's
    :meth:`f`, :meth:`jump` (and :meth:`control_jump`) its own kernels.
    """

    disturbance_names = ("tau_1", "tau_2")
    _arms: tuple[TwoLinkArm, ...]
    _bar_xy: tuple[tuple[float, float], ...]
    _radius: float

    def _set_grasps(self, value: Any, modes: Any) -> None:
        """The ladder, the grasp rule and the transitions ``grasp_j`` (``modes(j) -> (source, target)``)."""
        heights = value.bar_heights if value.bar_heights is not None else (0.0,) * len(value.bars)
        self._bar_xy = tuple(zip(value.bars, heights, strict=True))
        self._radius = float(value.capture_radius)
        self._grasp_rule = value.grasp_rule
        self._approach_gain = float(value.approach_gain)
        direction = -1 if value.grasp_rule == "disc" else 1
        self.transitions = tuple(Transition(f"grasp_{j + 1}", *modes(j), direction) for j in range(len(value.bars)))

    def _servo_constants(self) -> list[float]:
        """The robot's block after the grasps in ``c`` (none for the torque robot)."""
        return []

    def kernel_constants(self) -> Array:
        """``c`` of the module docstring: header, the arm sets of the modes, the grasps, the robot's own block."""
        head = [float(self._grasp_rule == "closest"), self._radius, self._approach_gain, len(self._arms),
                len(self.transitions)]  # fmt: skip
        grasps = [[tr.source, px, py] for tr, (px, py) in zip(self.transitions, self._bar_xy, strict=True)]
        return np.concatenate([head, *(arm.constants for arm in self._arms), *grasps, self._servo_constants()])

    def arm(self, mode: int) -> TwoLinkArm:
        """The rigid arm of ``mode``."""
        return self._arms[self.check_mode(mode)]

    def bar_position(self, transition: int) -> Array:
        """Bar of ``grasp_{transition+1}`` relative to the handhold it is swung from, ``(d_j, h_j)`` (m)."""
        return np.array(self._bar_xy[transition])

    def gripper_xy(self, mode: int, q1: float, q2: float) -> tuple[float, float]:
        """The free gripper's position ``r`` (m) at one configuration, on floats (the single env's observation):
        the same kernel helper as :meth:`gripper`, without numpy arrays."""
        ks = self.__dict__.get("_arm_floats")
        if ks is None:
            ks = self._arm_floats = {}
        k = ks.get(mode)
        if k is None:
            k = ks[mode] = tuple(float(v) for v in self.arm(mode).constants)
        rx, ry, _, _ = _arm_gripper_state(k, 0, q1, q2, 0.0, 0.0)
        return float(rx), float(ry)

    def gripper(self, mode: int, x: Array) -> Array:
        """``y = [r, r']`` of the free gripper, origin at the current handhold (m, m/s): ``(..., 4)``."""
        x = np.asarray(x, dtype=np.float64)
        parts = self.arm(mode)._gripper_state(x[..., 0], x[..., 1], x[..., 2], x[..., 3])
        out = np.empty(x.shape[:-1] + (4,))
        for i in range(4):
            out[..., i] = parts[i]
        return out

    def gripper_jacobian(self, mode: int, x: Array) -> Array:
        """``dy/dx``, ``(..., 4, n)`` (zero on the servo states)."""
        x = np.asarray(x, dtype=np.float64)
        out = np.zeros(x.shape[:-1] + (4, x.shape[-1]))
        self.arm(mode)._gripper_jac_into(out, x[..., 0], x[..., 1], x[..., 2], x[..., 3])
        return out

    def gripper_speed(self, mode: int, x: Array) -> Array:
        """``|r'|`` (m/s), to compare with ``params.max_grasp_speed`` at a grasp: ``(...)``."""
        y = self.gripper(mode, x)
        return np.hypot(y[..., 2], y[..., 3])

    def mass_matrix(self, mode: int, x: Array) -> Array:
        """``M_i(q)`` of ``mode`` (kg m^2), ``(..., 2, 2)``."""
        return self.arm(mode).mass_matrix(np.asarray(x, dtype=np.float64)[..., :2])


# ================================================================================================
# paper 1: torque-driven elbow
# ================================================================================================
@dataclass(frozen=True)
class TorqueBrachiatorParams:
    """Paper 1's brachiating robot (models.md §2.3).

    Attributes:
        arm: the rigid arm (default :func:`paper1_arm`, 3 kg at the elbow, 1 kg at the gripper).
        bars: spacings ``d_j`` (m) of the bars, each measured from the handhold the swing starts
            at; ``grasp_j`` targets ``d_j``. Default ``(1.2,)`` (paper 1; also *assumed* for the
            swing-up, models.md §2.3).
        bar_heights: heights ``h_j`` (m) of each bar above the handhold it is swung from; ``None``
            means all 0 (bars at the same height).
        capture_radius: the gripper grasps inside this distance from the bar (m). *Assumed*
            (not in paper 1): 0.05 m.
        max_grasp_speed: gripper speed above which a grasp fails (m/s); only stored, the env
            decides. *Assumed* (not in paper 1): 1.0 m/s.
        grasp_rule: ``"disc"`` (default: the grasp on entering the capture disc) or ``"closest"`` (at the
            gripper's closest approach inside the disc, where a planned arrival at rest grasps; the envs' default);
            see :func:`brachiation_guard`. *Assumed*: the papers plan fixed-time arrivals and state no grasp rule.
        approach_gain: ``k`` of the ``"closest"`` guard (1/s), large enough that a turning point outside the
            disc is no grasp.
    """

    arm: TwoLinkParams = field(default_factory=paper1_arm)
    bars: tuple[float, ...] = (1.2,)
    bar_heights: tuple[float, ...] | None = None
    capture_radius: float = 0.05
    max_grasp_speed: float = 1.0
    grasp_rule: str = "disc"
    approach_gain: float = 100.0

    def __post_init__(self) -> None:
        if not isinstance(self.arm, TwoLinkParams):
            raise ValueError(f"TorqueBrachiatorParams.arm must be TwoLinkParams, got {type(self.arm).__name__}")
        bars, heights = _check_bars(
            "TorqueBrachiatorParams", self.bars, self.bar_heights, self.capture_radius, self.max_grasp_speed
        )
        _check_grasp_rule("TorqueBrachiatorParams", self.grasp_rule, self.approach_gain)
        object.__setattr__(self, "bars", bars)
        if self.bar_heights is not None:
            object.__setattr__(self, "bar_heights", heights)


class TorqueBrachiator(_BrachiatorBase):
    """Paper 1's two-link brachiator with a torque-driven elbow (Sec. III-B; models.md §2).

    State ``x = [q1, q2, q1', q2']`` (rad, rad/s), input ``u = [tau]`` (elbow torque, N m, no limits
    in paper 1). One mode; ``grasp_j`` (0 -> 0) fires when the gripper enters the capture disc of
    bar ``j`` and re-bases on it: ``x+ = [q1 + q2 - pi, -q2, 0, 0]`` (models.md §3.3 on the 4-state).
    The angle convention (from the downward vertical) is *assumed* for paper 1 (models.md §2.1).
    """

    state_names = ("q1", "q2", "q1dot", "q2dot")
    control_names = ("tau",)
    state_units, control_units = ("rad", "rad", "rad/s", "rad/s"), ("N m",)
    mode_names = ("hanging",)
    kernels = TORQUE_BRACHIATOR_KERNELS  # f: paper 1 eq. (11); jump: [q1 + q2 - pi, -q2, 0, 0]

    def __init__(self, params: TorqueBrachiatorParams | None = None) -> None:
        self.params = params if params is not None else TorqueBrachiatorParams()

    @property
    def params(self) -> TorqueBrachiatorParams:
        return self._params

    @params.setter
    def params(self, value: TorqueBrachiatorParams) -> None:
        self._params = value
        self._arm = TwoLinkArm(value.arm)
        self._arms = (self._arm,)
        self._set_grasps(value, lambda j: (0, 0))  # one mode: every grasp 0 -> 0
        self._set_constants()

    def jump_jacobian(self, transition: int, x: Array) -> Array:
        out = np.zeros(np.shape(x) + (4,))
        out[..., 0, 0] = out[..., 0, 1] = 1.0
        out[..., 1, 1] = -1.0
        return out

    def energy(self, mode: int, x: Array) -> Array:
        """``q'^T M q' / 2 + V`` (J, datum at the handhold); conserved with ``d = 0``, ``u = 0``."""
        x = np.asarray(x, dtype=np.float64)
        return self._arm.energy(x[..., :2], x[..., 2:4])


# ================================================================================================
# paper 2: MACCEPA elbow
# ================================================================================================
@dataclass(frozen=True)
class MACCEPABrachiatorParams:
    """Paper 2's brachiating robot with a MACCEPA elbow (models.md §3.1-3.2; C1's numbers).

    Attributes:
        arm_sets: the arm of mode ``set_1`` (before the first grasp) and of ``set_2`` (flipped, after
            an odd number of grasps): default set A and flipped set A (C1).
        kappa: spring constant (N/m), 771.
        B: lever length (m), 0.03.
        C: pin distance from the joint axis (m), 0.125; must exceed B.
        r_d: drum radius (m), 0.01. The spring's rest length is ``C - B`` (C1).
        alpha: servo bandwidths (1/s) of eq. (7); default (20, 20) *assumed*, (50, 50) the
            alternative (C1, "added by MT"), models.md §3.2.
        u_low, u_high: servo command limits (rad), from C1's sample data (models.md §3.2); stored
            for the env / planner (:meth:`MACCEPABrachiator.clip_control`), not applied in ``f``.
        bars: bar spacings ``d_j`` (m) of paper 2's task: swing-up to 0.45, then 0.40, 0.42, 0.44.
        bar_heights: bar heights above the previous handhold (m); ``None``: all 0 (*assumed*,
            models.md §3.4).
        capture_radius: grasp distance (m); *assumed* 0.02 m (not in paper 2).
        max_grasp_speed: gripper speed above which a grasp fails (m/s); only stored; *assumed*
            0.5 m/s (not in paper 2).
        grasp_rule: ``"disc"`` (default: the grasp on entering the capture disc) or ``"closest"`` (at the
            gripper's closest approach inside the disc, where a planned arrival at rest grasps; the envs' default);
            see :func:`brachiation_guard`. *Assumed*: the papers plan fixed-time arrivals and state no grasp rule.
        approach_gain: ``k`` of the ``"closest"`` guard (1/s), large enough that a turning point outside the
            disc is no grasp.
    """

    arm_sets: tuple[TwoLinkParams, TwoLinkParams] = field(
        default_factory=lambda: (maccepa_arm_set_a(), maccepa_arm_set_a_flipped())
    )
    kappa: float = 771.0
    B: float = 0.03
    C: float = 0.125
    r_d: float = 0.01
    alpha: tuple[float, float] = (20.0, 20.0)
    u_low: tuple[float, float] = (-math.pi / 2, 0.0)
    u_high: tuple[float, float] = (math.pi / 2, math.pi / 2)
    bars: tuple[float, ...] = (0.45, 0.40, 0.42, 0.44)
    bar_heights: tuple[float, ...] | None = None
    capture_radius: float = 0.02
    max_grasp_speed: float = 0.5
    grasp_rule: str = "disc"
    approach_gain: float = 100.0

    def __post_init__(self) -> None:
        name = "MACCEPABrachiatorParams"
        sets = tuple(self.arm_sets)
        if len(sets) != 2 or not all(isinstance(a, TwoLinkParams) for a in sets):
            raise ValueError(f"{name}.arm_sets must be two TwoLinkParams")
        object.__setattr__(self, "arm_sets", sets)
        for k in ("kappa", "B", "C", "r_d"):
            v = getattr(self, k)
            if not _finite(v) or v <= 0:
                raise ValueError(f"{name}.{k} must be a positive finite number, got {v!r}")
        if not self.C > self.B:
            raise ValueError(f"{name}: C must exceed B (rest length C - B > 0), got B={self.B}, C={self.C}")
        for k in ("alpha", "u_low", "u_high"):
            v = tuple(float(a) for a in getattr(self, k))
            if len(v) != 2 or not all(math.isfinite(a) for a in v):
                raise ValueError(f"{name}.{k} must be two finite numbers, got {getattr(self, k)!r}")
            object.__setattr__(self, k, v)
        if not all(a > 0 for a in self.alpha):
            raise ValueError(f"{name}.alpha must be positive, got {self.alpha!r}")
        if not all(lo < hi for lo, hi in zip(self.u_low, self.u_high, strict=True)):
            raise ValueError(f"{name}: u_low must be below u_high, got {self.u_low!r}, {self.u_high!r}")
        bars, heights = _check_bars(name, self.bars, self.bar_heights, self.capture_radius, self.max_grasp_speed)
        _check_grasp_rule(name, self.grasp_rule, self.approach_gain)
        object.__setattr__(self, "bars", bars)
        if self.bar_heights is not None:
            object.__setattr__(self, "bar_heights", heights)


class MACCEPABrachiator(_BrachiatorBase):
    """Paper 2's two-link brachiator with a MACCEPA elbow (eqs. 6-11, 34-38; models.md §3).

    State ``x = [q1, q2, q1', q2', qm1, qm2, qm1', qm2']`` (rad, rad/s), input ``u = [u1, u2]``
    (servo position commands, rad; limits in ``params.u_low/u_high``, not applied here). Modes
    ``set_1`` / ``set_2`` use ``params.arm_sets[0 / 1]``; ``grasp_j`` goes from ``(j-1) % 2`` to
    ``j % 2`` with ``x+ = Gamma x- + gamma`` (eqs. 37-38). The initial servo state, the bandwidth
    default and the bar heights are *assumed* (models.md §3.2, §3.4).

    MACCEPA (models.md §3.1): ``a = qm1 - q2``, ``gamma = sqrt(B^2 + C^2 - 2 B C cos a)``,
    ``F = kappa (gamma - (C - B) + r_d qm2)`` (eq. 36), ``tau = B C sin a / gamma F`` (eq. 35),
    ``K = -dtau/dq2`` (eq. 9), ``U = F^2 / (2 kappa)`` with ``tau = -dU/dq2``.
    """

    state_names = ("q1", "q2", "q1dot", "q2dot", "qm1", "qm2", "qm1dot", "qm2dot")
    control_names = ("u1", "u2")
    state_units, control_units = ("rad",) * 2 + ("rad/s",) * 2 + ("rad",) * 2 + ("rad/s",) * 2, ("rad", "rad")
    mode_names = ("set_1", "set_2")
    #: f: eq. (11); jump: eqs. (37)-(38); control_jump: ``[-u1, u2]`` (:func:`maccepa_brachiator_control_jump`)
    kernels = MACCEPA_BRACHIATOR_KERNELS

    def __init__(self, params: MACCEPABrachiatorParams | None = None) -> None:
        self.params = params if params is not None else MACCEPABrachiatorParams()

    @property
    def params(self) -> MACCEPABrachiatorParams:
        return self._params

    @params.setter
    def params(self, value: MACCEPABrachiatorParams) -> None:
        self._params = value
        self._arms = (TwoLinkArm(value.arm_sets[0]), TwoLinkArm(value.arm_sets[1]))
        self._set_grasps(value, lambda j: (j % 2, (j + 1) % 2))  # the link set flips at each grasp
        B, C = float(value.B), float(value.C)
        self._kappa = float(value.kappa)
        self._bc = B * C
        self._b2c2 = B * B + C * C
        self._l0 = C - B  # rest length (C1)
        self._rd = float(value.r_d)
        self._krd = self._kappa * self._rd
        a1, a2 = value.alpha
        self._alpha_sq = (a1 * a1, a2 * a2)
        self._two_alpha = (2.0 * a1, 2.0 * a2)
        self._u_low = np.array(value.u_low)
        self._u_high = np.array(value.u_high)
        # Gamma and gamma of eqs. (37)-(38)
        G = np.zeros((8, 8))
        G[0, 0] = G[0, 1] = 1.0
        G[1, 1] = -1.0
        G[4, 4] = G[6, 6] = -1.0
        G[5, 5] = G[7, 7] = 1.0
        self._Gamma = G
        self._gamma_offset = np.zeros(8)
        self._gamma_offset[0] = -np.pi
        self._set_constants()
        self._servo = _servo_at(self._c)  # the offset of the MACCEPA block in c

    def _servo_constants(self) -> list[float]:
        """``[kappa, B C, B^2 + C^2, C - B, r_d, alpha1^2, alpha2^2, 2 alpha1, 2 alpha2]`` (module docstring)."""
        return [self._kappa, self._bc, self._b2c2, self._l0, self._rd, *self._alpha_sq, *self._two_alpha]

    # --- MACCEPA ---------------------------------------------------------------------------------
    def _spring(self, q2, qm1, qm2):
        """``(sin a, cos a, gamma, F, tau)`` of §3.1 (eqs. 35-36; the kernel helper :func:`_maccepa_spring`)."""
        return _maccepa_spring(self._c, self._servo, q2, qm1, qm2)

    def _spring_stiffness(self, sa, ca, gam, qm2):
        """``K = kappa B C cos a (1 + beta/gamma) - kappa (B C sin a)^2 beta / gamma^3`` (§3.1, eq. 9)."""
        return _maccepa_stiffness(self._c, self._servo, sa, ca, gam, qm2)

    def spring_force(self, mode: int, x: Array) -> Array:
        """Spring tension ``F`` (N), ``(..., 8) -> (...)`` (eq. 36); ``F >= 0`` whenever ``qm2 >= 0``."""
        x = np.asarray(x, dtype=np.float64)
        return self._spring(x[..., 1], x[..., 4], x[..., 5])[3]

    def spring_force_gradient(self, mode: int, x: Array) -> Array:
        """``dF/dx`` (N per unit of state), ``(..., 8)``: nonzero on ``q2, qm1, qm2``."""
        x = np.asarray(x, dtype=np.float64)
        sa, _, gam, _, _ = self._spring(x[..., 1], x[..., 4], x[..., 5])
        dgam = self._kappa * self._bc * sa / gam  # kappa dgamma/da
        out = np.zeros(x.shape)
        out[..., 1] = -dgam
        out[..., 4] = dgam
        out[..., 5] = self._krd
        return out

    def spring_length(self, mode: int, x: Array) -> Array:
        """``l = gamma + r_d qm2`` (m); the rest length is ``C - B``."""
        x = np.asarray(x, dtype=np.float64)
        return self._spring(x[..., 1], x[..., 4], x[..., 5])[2] + self._rd * x[..., 5]

    def spring_potential(self, mode: int, x: Array) -> Array:
        """``U = F^2 / (2 kappa)`` (J)."""
        F = self.spring_force(mode, x)
        return F * F / (2.0 * self._kappa)

    def joint_torque(self, mode: int, x: Array) -> Array:
        """MACCEPA elbow torque ``tau`` (N m) of eq. (35), ``(..., 8) -> (...)``."""
        x = np.asarray(x, dtype=np.float64)
        return self._spring(x[..., 1], x[..., 4], x[..., 5])[4]

    def stiffness(self, mode: int, x: Array) -> Array:
        """Joint stiffness ``K = -dtau/dq2`` (N m/rad), eq. (9); ``kappa B C r_d qm2 / (C - B)`` at ``q2 = qm1``."""
        x = np.asarray(x, dtype=np.float64)
        sa, ca, gam, _, _ = self._spring(x[..., 1], x[..., 4], x[..., 5])
        return self._spring_stiffness(sa, ca, gam, x[..., 5])

    def clip_control(self, u: Array) -> Array:
        """``u`` clipped to ``[u_low, u_high]`` (rad)."""
        return np.clip(np.asarray(u, dtype=np.float64), self._u_low, self._u_high)

    # --- dynamics: f and jacobians are the kernels (maccepa_brachiator_f, maccepa_brachiator_jacobians) ---------
    def jump_jacobian(self, transition: int, x: Array) -> Array:
        """``Gamma`` of eqs. (37)-(38), ``(..., 8, 8)``."""
        return np.broadcast_to(self._Gamma, np.shape(x)[:-1] + (8, 8)).copy()

    @property
    def jump_matrix(self) -> tuple[Array, Array]:
        """``(Gamma (8, 8), gamma (8,))`` of eqs. (37)-(38) (copies)."""
        return self._Gamma.copy(), self._gamma_offset.copy()

    def energy(self, mode: int, x: Array) -> Array:
        """Rigid body + spring: ``q'^T M_i q' / 2 + V_i + F^2 / (2 kappa)`` (J).

        Conserved with the servos held still (``qm' = 0``, ``u = qm``) and ``D = 0``; the servos are
        position sources, so their own energy is not counted.
        """
        x = np.asarray(x, dtype=np.float64)
        return self._arms[self.check_mode(mode)].energy(x[..., :2], x[..., 2:4]) + self.spring_potential(mode, x)
