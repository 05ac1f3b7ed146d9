"""Brachiation: two-link arms swinging from bar to bar (paper 1 Sec. III-B, paper 2 Sec. IV-B).

=====================================  ==========================================================================
``vsa_envs/Brachiation-v0``            :class:`BrachiationEnv`: paper 1's torque-driven brachiator swings from
                                       one bar to the next, 1.2 m on (locomotion); a ladder of K bars as an option
``vsa_envs/BrachiationSwingUp-v0``     :class:`BrachiationSwingUpEnv`: from rest hanging from one bar, swing up to
                                       the next, with the time cost ``w_T T``
``vsa_envs/BrachiationVSA-v0``         :class:`BrachiationVSAEnv`: paper 2's robot with a MACCEPA elbow and servo
                                       dynamics: swing up to a bar 0.45 m away, then on to bars 0.40, 0.42 and
                                       0.44 m further (four grasps)
=====================================  ==========================================================================

All three stand on :class:`~vsa_envs.envs.base.HybridTaskEnv`: a grasp is an *event* (the free gripper enters
the capture disc of the next bar, located inside the control step), and the grasp re-bases the coordinates on
the new bar (the jump map of :mod:`vsa_envs.models.brachiation`, paper 2 eqs. 37-38). The tasks are
:func:`brachiation_task`, :func:`brachiation_swingup_task` and :func:`maccepa_brachiation_task`; what is assumed
(weights, capture radius, grasp speed limit, torque limit, servo bandwidth) is said in each class docstring.

The robots are in two places: their models, :mod:`vsa_envs.models.brachiation`, and this file, which holds everything
else of them: the task builders above with their constants (``PAPER1_*``, ``PAPER2_BAR_DISTANCES``,
``PAPER2_BRACHIATION_Q``) and helpers (:func:`gripper_cost`, :func:`hanging_between_bars`), the envs, their vector
twins and :class:`BrachiationRenderer`. The generic task classes are in :mod:`vsa_envs.tasks`. A planner reads the
task from ``env.unwrapped.task``; the reproductions and tests that plan without an env import the builders from here.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from vsa_envs.costs import QuadraticRunningCost, SpringForceRunningCost, TaskSpaceStateCost
from vsa_envs.envs.base import HybridTaskEnv, HybridTaskVectorEnv, make_params, positive
from vsa_envs.models.brachiation import (
    MACCEPABrachiator,
    MACCEPABrachiatorParams,
    TorqueBrachiator,
    TorqueBrachiatorParams,
)
from vsa_envs.models.hybrid import Array
from vsa_envs.sim.simulator import Event
from vsa_envs.tasks import MultiPhaseTask, TaskPhase, check_against_model

__all__ = [
    "PAPER1_BAR_DISTANCE",
    "PAPER1_BRACHIATION_P_T",
    "PAPER2_BAR_DISTANCES",
    "PAPER2_BRACHIATION_Q",
    "BrachiationEnv",
    "BrachiationRenderer",
    "BrachiationSwingUpEnv",
    "BrachiationVSAEnv",
    "BrachiationVSAVectorEnv",
    "BrachiationSwingUpVectorEnv",
    "BrachiationVectorEnv",
    "brachiation_swingup_task",
    "brachiation_task",
    "gripper_cost",
    "hanging_between_bars",
    "maccepa_brachiation_task",
]


#: observation bounds of the torque-driven robot's state (rad, rad/s): wide, since the raw angles (which the OC
#: agent reads) are not wrapped and an elbow may turn several times (sin / cos follow in the observation)
_TORQUE_OBS = np.array([100.0, 100.0, 50.0, 50.0])


def _grid_dt(durations: Sequence[float], dt: float | None, target: float = 0.01) -> float:
    """``dt`` as given, or the step nearest ``target`` that divides the first phase's duration (so a one-phase
    plan of the task and the env share one grid)."""
    if dt is not None:
        return positive(dt, "dt")
    d = float(durations[0])
    return d / max(1, round(d / target))


# ---------------------------------------------------------------------------------------------- the tasks
#: paper 1's bar spacing (m), models.md §2.3 (S1)
PAPER1_BAR_DISTANCE = 1.2
#: paper 1's gripper weight ``P_T`` on ``[r, r']`` (not in the paper; models.md §2.3's checked choice, A)
PAPER1_BRACHIATION_P_T = (1e3, 1e3, 1e2, 1e2)
#: paper 2's bar distances ``d_1..d_4`` (m): swing-up, then three locomotion swings (models.md §3.4, S2)
PAPER2_BAR_DISTANCES = (0.45, 0.40, 0.42, 0.44)
#: paper 2's via-point and terminal weights ``Q_Tj = Q_Tf`` on ``[r, r']`` (not in the paper; models.md §3.4, A)
PAPER2_BRACHIATION_Q = (1e4, 1e4, 1e2, 1e2)


def _grasps(model: Any, n: int | None) -> tuple[int, ...]:
    """Indices of ``grasp_1..grasp_n`` in ``model.transitions`` (``n = None``: every ``grasp_j`` in order)."""
    names = {tr.name for tr in model.transitions}
    if n is None:
        n = 0
        while f"grasp_{n + 1}" in names:
            n += 1
    if int(n) != n or n < 1:
        raise ValueError(f"need at least one bar, got n_bars = {n!r}")
    missing = [f"grasp_{j}" for j in range(1, int(n) + 1) if f"grasp_{j}" not in names]
    if missing:
        raise ValueError(f"{type(model).__name__} has no transitions {missing} (it has {sorted(names)})")
    return tuple(model.transition_index(f"grasp_{j}") for j in range(1, int(n) + 1))


def _bar_targets(model: Any, grasps: Sequence[int], distances: Any, default: Sequence[float]) -> Array:
    """Bar positions ``(d_j, h_j)`` (m) of the grasps, shape (K, 2): the model's own ``bar_position`` where it
    has one (``distances``, if given, must agree with it), else ``distances`` (default ``default``) at h = 0."""
    K = len(grasps)
    given = None
    if distances is not None:
        given = np.asarray(distances, dtype=np.float64).reshape(-1)
        if given.shape != (K,) or not np.all(np.isfinite(given)) or np.any(given <= 0):
            raise ValueError(f"distances must be {K} positive numbers (m), got {distances!r}")
    if hasattr(model, "bar_position"):
        bars = np.array([np.asarray(model.bar_position(k), dtype=np.float64).reshape(2) for k in grasps])
        if given is not None and not np.allclose(bars[:, 0], given, rtol=0, atol=1e-12):
            raise ValueError(f"distances {tuple(given)} differ from the model's bars {tuple(bars[:, 0])}")
        return bars
    d = np.asarray(default, dtype=np.float64).reshape(-1) if given is None else given
    if d.size == 1:
        d = np.repeat(d, K)
    if d.shape != (K,):
        raise ValueError(f"need {K} bar distances, got {d.shape}")
    return np.stack([d, np.zeros(K)], axis=-1)


def gripper_cost(model: Any, mode: int, bar: Any, W: Any) -> TaskSpaceStateCost:
    """The gripper cost ``(y(x) - y*)^T W (y(x) - y*)`` on ``y = [r, r'] = model.gripper(mode, x)`` with the
    target ``y* = [d, h, 0, 0]``: the free gripper on the bar ``bar = (d, h)`` (or ``d`` alone, ``h = 0``), at
    rest (paper 1's terminal cost, paper 2 eq. 39's ``Q_Tj`` terms). ``W``: (4, 4), a diagonal or a scalar."""
    b = np.asarray(bar, dtype=np.float64).reshape(-1)
    b = np.r_[b, 0.0] if b.size == 1 else b
    if b.shape != (2,):
        raise ValueError(f"bar must be d or (d, h), got {bar!r}")
    return TaskSpaceStateCost(
        functools.partial(model.gripper, int(mode)),
        functools.partial(model.gripper_jacobian, int(mode)),
        W,
        np.r_[b, 0.0, 0.0],
    )


def hanging_between_bars(model: Any, distance: float, mode: int = 0, n_iter: int = 50) -> Array:
    """The state at rest with the robot hanging from the current bar (origin) and its free gripper on the
    previous bar at ``(-distance, 0)``: ``x = [q1, q2, 0, ...]``, shape (n,), elbow ``q2 < 0`` (models.md §2.3:
    ``q0 = (-arcsin(d / 2l), -(pi - 2 arcsin(d / 2l)))`` for equal links, ``(-0.6435, -1.8546)`` at d = 1.2 m,
    l = 1 m). Solved by Newton's method on ``model.gripper``'s position (any link lengths), from the
    equal-link posture with ``l1 + l2 = |r|`` hanging straight down."""
    n = model.state_dim
    x = np.zeros(n)
    reach = -float(model.gripper(mode, x)[1])
    s = float(distance) / reach
    if not 0 < s < 1:
        raise ValueError(f"the previous bar at {distance} m is out of reach ({reach} m)")
    target = np.array([-float(distance), 0.0])
    x[0], x[1] = -np.arcsin(s), -(np.pi - 2.0 * np.arcsin(s))
    for _ in range(n_iter):
        res = model.gripper(mode, x)[:2] - target
        if np.abs(res).max() < 1e-14:
            break
        jac = model.gripper_jacobian(mode, x)[:2, :2]
        x[:2] -= np.linalg.solve(jac, res)
    if not np.abs(model.gripper(mode, x)[:2] - target).max() < 1e-10 or not x[1] < 0:
        raise ValueError(f"no hanging posture with the free gripper at {tuple(target)} (reach {reach} m)")
    return x


#: a grasp is on time up to this factor times its swing's planned duration after the swing began; a swing that lasts
#: longer is a miss (a two-swing grasp at twice the swing time is not the task's swing)
GRASP_GRACE = 1.25


def _swing_task(model: Any, durations: Sequence[float], modes: Sequence[int], grasps: Sequence[int],
                bars: Array, running: Sequence[Any], W: Any, x0: Array, dt: float, **kw: Any) -> MultiPhaseTask:
    """One phase per swing ``j`` (mode ``modes[j]``, running cost ``running[j]``): the gripper cost on bar ``j``
    is the via-point cost charged at the grasp ``T_j^-`` (transition ``grasps[j]``), and for the last swing the
    terminal cost at ``T_f``; the last grasp is the task's ``final_transition``."""
    K = len(durations)
    trs = model.transitions
    # the grasps of the other bars leaving the swing's mode are not watched: their guards test other bars
    others = [tuple(k for k in range(len(trs)) if k != grasps[j] and trs[k].source == modes[j]) for j in range(K)]
    phases = tuple(
        TaskPhase(modes[j], durations[j], running[j],
                  via_cost=gripper_cost(model, modes[j], bars[j], W) if j < K - 1 else None,
                  transition=grasps[j] if j < K - 1 else None, ignored=others[j])
        for j in range(K)
    )
    terminal = gripper_cost(model, modes[-1], bars[-1], W)
    kw.setdefault("timeout_factor", GRASP_GRACE)
    task = MultiPhaseTask(phases, x0, dt, terminal_cost=terminal, final_transition=grasps[-1], **kw)
    return check_against_model(model, task)


def brachiation_task(
    model: Any,
    T: float = 1.421,
    dt: float = 0.01,
    P_T: Any = PAPER1_BRACHIATION_P_T,
    R: float = 0.1,
    n_bars: int | None = None,
    x0: Array | None = None,
    distances: Any = None,
) -> MultiPhaseTask:
    """Paper 1 Sec. III-B, locomotion (models.md §2.3): swing to the next bar in ``T`` seconds,
    ``J = (y(T) - y*)^T P_T (y(T) - y*) + int_0^T R u^2 dt`` with ``y = [r, r']`` the free gripper
    (``model.gripper(0, x)``) and ``y* = [d, 0, 0, 0]``.

    One phase per bar, all in mode 0: phase ``j`` runs ``T`` s with the running cost ``R u^2``
    (:class:`~vsa_envs.costs.QuadraticRunningCost` with ``Q = 0``) and ends at ``grasp_{j+1}``, with the gripper
    cost on bar ``j+1`` as its via-point cost. The last swing's grasp ends the task: its phase has no
    ``transition`` (nothing follows), the gripper cost is the task's ``terminal_cost`` (charged at ``T_f``, as in
    the paper's fixed-``T`` problem and as :func:`planners.individual.phase_problem` expects), and the grasp is
    the task's ``final_transition`` (an event-based env ends the episode there). A one-bar task (the paper's) is
    thus ``phases = (TaskPhase(0, T, R u^2),)``, ``terminal_cost = gripper cost``, ``final_transition = grasp_1``.

    Weights: ``T = 1.421`` s is paper 1's optimum (S1); ``R = 0.1`` and ``P_T = diag(1e3, 1e3, 1e2, 1e2)`` are
    **not in the paper**: models.md §2.3's values (A, checked to reproduce S1's J(T) to a few per cent).

    Args:
        model: a brachiator with ``gripper(mode, x) (..., 4)``, ``gripper_jacobian(mode, x) (..., 4, n)`` and
            transitions ``grasp_1..grasp_K`` (e.g. :class:`vsa_envs.models.brachiation.TorqueBrachiator`).
        T: duration of each swing (s).
        dt: control step (s).
        P_T: gripper weight (4, 4), a diagonal or a scalar.
        R: torque weight (1/(N m)^2 s).
        n_bars: swings (grasps) in the task; ``None``: one per ``grasp_j`` of the model.
        x0: start; default at rest hanging from the bar at the origin with the free gripper on the previous bar,
            the first spacing ``d_1`` behind (models.md §2.3: ``(-0.6435, -1.8546, 0, 0)`` at 1.2 m), computed by
            :func:`hanging_between_bars` from the model's gripper.
        distances: bar spacings (m); default: the model's ``bar_position`` (one definition of the ladder; if
            given, they must agree with it), or 1.2 m (S1) for a model without bar positions.
    """
    grasps = _grasps(model, n_bars)
    K = len(grasps)
    bars = _bar_targets(model, grasps, distances, (PAPER1_BAR_DISTANCE,))
    x0 = hanging_between_bars(model, float(bars[0, 0])) if x0 is None else np.asarray(x0, dtype=np.float64)
    n = model.state_dim
    running = QuadraticRunningCost(np.zeros((n, n)), R)  # R u^2 (paper 1 eq. 8 with Q = 0)
    return _swing_task(model, [T] * K, [0] * K, grasps, bars, [running] * K, P_T, x0, dt)


def brachiation_swingup_task(
    model: Any,
    T: float = 4.437,
    w_T: float = 10.0,
    dt: float = 0.01,
    P_T: Any = PAPER1_BRACHIATION_P_T,
    R: float = 0.1,
    x0: Array | None = None,
    distance: float | None = None,
) -> MultiPhaseTask:
    """Paper 1 Sec. III-B, swing-up (models.md §2.3): from rest hanging from one bar (``q = 0``), reach the next
    bar, ``J = (y(T) - y*)^T P_T (y(T) - y*) + int_0^T R u^2 dt + w_T T``.

    One phase in mode 0 of ``T`` s (the one-bar form of :func:`brachiation_task`: terminal gripper cost,
    ``final_transition = grasp_1``), the time cost ``w_T T`` as the task's ``time_weight`` (charged on ``T_f = T``).

    Weights: ``w_T = 10`` and ``T = 4.437`` s (the optimum) are paper 1's (S1); ``R = 0.1`` and
    ``P_T = diag(1e3, 1e3, 1e2, 1e2)`` are models.md's (A, not in the paper); the bar at 1.2 m (as in locomotion) is
    **assumed** (models.md: S1 does not state it); default ``distance``: the model's first bar, else 1.2 m.
    """
    grasps = _grasps(model, 1)
    bars = _bar_targets(model, grasps, None if distance is None else (distance,), (PAPER1_BAR_DISTANCE,))
    x0 = np.zeros(model.state_dim) if x0 is None else np.asarray(x0, dtype=np.float64)
    n = model.state_dim
    running = QuadraticRunningCost(np.zeros((n, n)), R)  # R u^2
    return _swing_task(model, [T], [0], grasps, bars, [running], P_T, x0, dt, time_weight=float(w_T))


def maccepa_brachiation_task(
    model: Any,
    times: Any = (2.073, 2.852, 3.463, 4.230),
    dt: float = 0.01,
    Q: Any = PAPER2_BRACHIATION_Q,
    R1: Any = 1e-4,
    R2: float = 1e-3,
    w_T: float = 10.0,
    x0: Array | None = None,
    distances: Any = None,
) -> MultiPhaseTask:
    """Paper 2 Sec. IV-B, eq. (39) (models.md §3.4): the MACCEPA brachiator swings up to a bar ``d_1 = 0.45`` m
    away, then swings on to bars 0.40, 0.42 and 0.44 m further::

        J = (y(T_f) - y_f*)^T Q_Tf (y(T_f) - y_f*) + sum_{j=1}^{3} (y(T_j^-) - y_j*)^T Q_Tj (y(T_j^-) - y_j*)
            + int_0^{T_f} (u^T R1 u + R2 F^2) dt + w_T T_1

    Phases ``j = 0..K-1`` (``K = len(times)``, 4 by default) in modes 0, 1, 0, 1 (``set_1`` / ``set_2``, the
    link set flips at each grasp), ending at ``grasp_1..grasp_{K-1}``; running cost
    :class:`~vsa_envs.costs.SpringForceRunningCost` on ``model.spring_force(mode, x)``; via-point costs
    :func:`gripper_cost` on ``y = model.gripper(mode, x)`` with ``y_j* = (d_j, 0, 0, 0)`` at each grasp, and the
    terminal cost on the last bar at ``T_f`` (the last grasp, ``grasp_K``, is ``final_transition``).

    The time cost is ``w_T T_1``, the swing-up's duration only (paper 2 eq. 39), not ``w_T T_f``: it is the task's
    ``phase_time_weights = (w_T, 0, ..., 0)`` (``time_weight = 0``); the env charges
    :meth:`MultiPhaseTask.phase_time_cost` when phase 0 ends, a planner passes ``task.time_weights``.

    Weights: ``times`` are paper 2's optimised ``T_1, T_2, T_3, T_f`` (S2); the distances are S2's (bars at one
    height: A); ``Q_Tj = Q_Tf = diag(1e4, 1e4, 1e2, 1e2)``, ``R1 = 1e-4 I``, ``R2 = 1e-3`` and ``w_T = 10`` are
    **not in the paper**: models.md §3.4's assumptions (``w_T = 10`` is paper 1's swing-up value); the start
    ``x0 = 0`` (hanging at rest, servos at 0) is assumed too (A). The gripper weights are Bryson's rule for a
    1 cm miss and a 0.1 m/s arrival (each costs 1): kept (assumed), because a *converged* swing-up reaches the
    bar with them (0.1 cm off, 0.006 m/s, effort 1.4 at ``T_1 = 2`` s, dt 0.05 s): a 1 cm miss costs about
    as much as the whole swing-up's effort, far more than it saves. A plan that ends centimetres off the bar
    is an iLQR stopped by its iteration limit (the swing-up needs ~250 iterations), not this optimum.

    Args:
        model: a MACCEPA brachiator with ``gripper``, ``gripper_jacobian``, ``spring_force(mode, x) (...)``,
            ``spring_force_gradient(mode, x) (..., n)`` and transitions ``grasp_j`` from mode ``(j-1) % 2`` to
            ``j % 2`` (e.g. :class:`vsa_envs.models.brachiation.MACCEPABrachiator`).
        times: ``(T_1, ..., T_f)`` (s), increasing.
        dt: control step (s).
        Q: gripper weight (4, 4), a diagonal or a scalar, at every grasp.
        R1: servo command weight, (m, m) or a scalar (times ``I_m``).
        R2: spring force weight (1/N^2).
        w_T: weight of the swing-up time ``T_1``.
        x0: start, shape (n,); default 0.
        distances: the bars ``d_j`` (m); default: the model's ``bar_position`` (if given, they must agree with it),
            or :data:`PAPER2_BAR_DISTANCES` for a model without bar positions.
    """
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    d = np.diff(np.r_[0.0, t])
    if t.size < 1 or np.any(d <= 0) or not np.all(np.isfinite(d)):
        raise ValueError(f"times must be finite and increasing from 0, got {times!r}")
    K = t.size
    grasps = _grasps(model, K)
    bars = _bar_targets(model, grasps, distances, PAPER2_BAR_DISTANCES[:K])
    m, n = model.control_dim, model.state_dim
    r1 = np.asarray(R1, dtype=np.float64)
    r1 = r1 * np.eye(m) if r1.ndim == 0 else r1
    modes = [j % 2 for j in range(K)]
    running = {
        i: SpringForceRunningCost(r1, R2, functools.partial(model.spring_force, i),
                                  functools.partial(model.spring_force_gradient, i), n=n)  # eq. (39)
        for i in set(modes)
    }
    x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=np.float64)
    w = (float(w_T),) + (0.0,) * (K - 1)  # w_T T_1 (eq. 39)
    return _swing_task(model, d, modes, grasps, bars, [running[i] for i in modes], Q, x0, dt, phase_time_weights=w)


# ---------------------------------------------------------------------------------------------- the envs
class _BrachiationBase(HybridTaskEnv):
    """What the brachiation envs share: the observation features, the grasp rule and the drawing.

    Observation: the state (raw, physical units), then ``sin q1, cos q1, sin q2, cos q2``, the free gripper
    relative to the target bar ``(r_x - d_j, r_y - h_j)`` (m), then (MACCEPA) the mode one-hot, then the phase
    number, the time since the phase (the swing) started and the time. A grasp faster than
    ``params.max_grasp_speed`` fails (``info["failure"] = "grasp_too_fast"``); a swing that lasts
    :data:`GRASP_GRACE` (1.25) times its planned duration without a grasp is a ``"missed_switch"``. A failure
    charges ``miss_cost`` (1e4) per bar not grasped and ``failure_rate`` (1e4 per second) of the task's planned time
    left (``info["cost_failure"]``, :meth:`~vsa_envs.envs.base.HybridTaskEnv.failure_charge`) on top of the gripper
    cost at the state reached: more than the zero-action miss (J about 12,000-65,000) or any success seen.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 100}
    state_feature_names = ("sin_q1", "cos_q1", "sin_q2", "cos_q2", "gripper_dx", "gripper_dy")
    mismatch_parameters = {
        "mass": ("arm.m1", "arm.m2"),
        "length": ("arm.l1", "arm.l2", "arm.lc1", "arm.lc2"),  # the geometry; the inertias about the COMs stay
        "damping": ("arm.d1", "arm.d2"),
    }
    # +-20 % on the links moves the gripper's reach by 0.4 m against bars 1.2 m apart: no agent grasps
    mismatch_factors = {"length": (0.9, 0.95, 0.98, 1.02, 1.05, 1.1)}
    #: success of an episode (``baselines.compare.episode_success``)
    success_criterion = ("every bar grasped (all the task's grasps reached, each slow enough to hold, each within "
                         "1.25 times its swing's planned duration), no failure")
    default_miss_cost = 1e4  # per bar not grasped
    default_failure_rate = 1e4  # per second of the task's swing time left

    @property
    def push_inertia(self) -> float:
        """``M_11`` (kg m^2) at the start: the shoulder's inertia with the elbow held."""
        return float(self.nominal_model.mass_matrix(self._phases[0].mode, self._x0)[0, 0])

    def _state_feature_bounds(self) -> tuple[Array, Array]:
        reach = 2.0 * self.nominal_model.arm(0).params.reach + max(self.nominal_model.params.bars)
        return np.array([-1.0, -1.0, -1.0, -1.0, -reach, -reach]), np.array([1.0, 1.0, 1.0, 1.0, reach, reach])

    def _state_features(self, x: Array, phase: Any) -> Array:
        model = self.nominal_model
        tables = self.__dict__.get("_feature_tables")
        if tables is None:  # each phase's mode and the bar it swings to, once
            tables = self._feature_tables = (
                np.array([ph.mode for ph in self._phases]),
                np.array([model.bar_position(self._grasp_of(j)) for j in range(len(self._phases))]),
            )
        if x.ndim == 1 or (x.ndim == 2 and x.shape[0] == 1):  # one row: the same numbers on floats
            j = int(np.reshape(phase, -1)[0])
            q1, q2 = float(x.flat[0]), float(x.flat[1])
            rx, ry = model.gripper_xy(int(tables[0][j]), q1, q2)
            bar = tables[1][j]
            out = np.array([math.sin(q1), math.cos(q1), math.sin(q2), math.cos(q2), rx - bar[0], ry - bar[1]])
            return out if x.ndim == 1 else out[None]
        q1, q2 = x[..., 0], x[..., 1]
        out = np.empty(x.shape[:-1] + (6,))
        out[..., 0], out[..., 1], out[..., 2], out[..., 3] = np.sin(q1), np.cos(q1), np.sin(q2), np.cos(q2)
        phases = np.asarray(phase, dtype=np.int64)
        modes = tables[0][phases]
        bars = tables[1][phases]
        if np.ndim(modes) == 0:
            r = model.gripper(int(modes), x)[..., :2]
        else:  # a batch: one gripper call per mode
            r = np.empty(x.shape[:-1] + (2,))
            for m in np.unique(modes):
                idx = modes == m
                r[idx] = model.gripper(int(m), x[idx])[..., :2]
        out[..., 4:6] = r - bars
        return out

    def _grasp_of(self, phase: int) -> int:
        """The grasp transition that ends ``phase``."""
        tr = self._phases[phase].transition
        return self.task.final_transition if tr is None else tr

    def _event_failure(self, event: Event, phase_start: float, model: Any) -> str | None:
        speed = float(model.gripper_speed(event.mode_before, event.state_before))
        return "grasp_too_fast" if speed > model.params.max_grasp_speed else None

    def _handhold(self, phase: int) -> float:
        """World x of the current handhold (m): the bars passed so far."""
        bars = self.nominal_model.params.bars
        return float(sum(bars[:phase]))

    def _init_torque_robot(self, model, task, substeps, switching, render_mode, max_episode_steps, param_ranges,
                           miss_cost, failure_rate):
        """The base's constructor for paper 1's torque-driven robot (``self.max_torque`` set)."""
        super().__init__(
            model, task, control_scale=(self.max_torque,), substeps=substeps, switching=switching,
            render_mode=render_mode, max_episode_steps=max_episode_steps, param_ranges=param_ranges,
            miss_cost=miss_cost, failure_rate=failure_rate,
            state_obs_low=-_TORQUE_OBS, state_obs_high=_TORQUE_OBS,
        )  # fmt: skip

    def _draw(self, x: Array, mode: int, step: int, control: Array) -> np.ndarray | None:
        if self._renderer is None:
            render_mode = "rgb_array" if self.render_mode is None else self.render_mode
            self._renderer = BrachiationRenderer(render_mode, fps=self.metadata["render_fps"])
        model = self.model
        arm = model.arm(mode).params
        bars = np.concatenate([[-model.params.bars[0]], np.cumsum(np.r_[0.0, model.params.bars])])
        spring = None
        if isinstance(model, MACCEPABrachiator):
            f_max = model.params.kappa * (2 * model.params.B + model.params.r_d * model.params.u_high[1])
            spring = min(1.0, float(model.spring_force(mode, x)) / f_max)
        return self._renderer.render(
            origin=self._handhold(self.phase),
            q=(float(x[0]), float(x[1])),
            lengths=(arm.l1, arm.l2),
            bars=bars,
            control=float(np.clip(self.control_to_action(control)[0], -1, 1)),
            spring=spring,
        )


# ---------------------------------------------------------------------------------------------- paper 1
class BrachiationEnv(_BrachiationBase):
    r"""Swing from one bar to the next with paper 1's torque-driven two-link brachiator (Sec. III-B).

    ## Description

    Two links hang from the bar the robot holds; the elbow has a torque motor, the shoulder (the gripper on the
    bar) is passive (paper 1 eq. 29's two-link form, models.md §2.2). The robot starts at rest holding two bars
    1.2 m apart and swings its free gripper to the next bar, 1.2 m ahead, in ``T`` (1.421 s, paper 1's optimum).
    The grasp is the event that ends a swing; with ``n_bars > 1`` the grasp re-bases the coordinates on the new
    bar and the robot swings on along a ladder. The masses follow models.md §2.3: 3 kg at the elbow, 1 kg at the
    gripper (the placement that reproduces the paper's figures).

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the elbow torque ``tau = a * max_torque`` (N m; 20 by default, **assumed**:
    paper 1 states no limit). Clipped; wrong shape or NaN raise.

    ## Observation Space

    ``Box(float32, (13,))``: ``[q1, q2, q1', q2']`` (rad, rad/s; ``q1`` from the downward vertical, ``q2``
    relative), ``sin q1, cos q1, sin q2, cos q2``, the gripper relative to the target bar ``(dx, dy)`` (m), the
    phase number (the bars grasped so far), the time since the swing started and the time (s).

    ## Rewards

    Minus paper 1's cost as it accrues: ``-R tau^2 dt`` per step (``R = 0.1``), and at the final grasp
    ``-(y - y*)^T P_T (y - y*)`` on the gripper ``y = [r, r']`` with ``y* = [d, 0, 0, 0]``
    (``P_T = diag(1e3, 1e3, 1e2, 1e2)``); earlier grasps of a ladder charge the same cost as via-points.
    ``P_T`` and ``R`` are **not in the paper** (models.md §2.3's values). The return of a successful episode is
    ``-J``.

    ## Starting State

    At rest, holding the bar at the origin with the other gripper on the previous bar:
    ``q0 = (-0.6435, -1.8546)``, ``q0' = 0``.
    Reset options ``"state"``, ``"params"`` and a start inside the task, ``"phase"``, ``"time"``, ``"phase_time"``
    (:data:`vsa_envs.envs.base.RESET_OPTIONS`: the rest of an episode that passed there, step for step).

    ## Episode End

    Terminated with success at the last grasp; with a failure when a grasp is faster than
    ``max_grasp_speed`` (1 m/s, **assumed**), when a swing lasts ``2 T`` without a grasp, or the state leaves
    its range. The capture radius (the grasp distance) is 5 cm (**assumed**). ``gym.make`` adds a
    ``TimeLimit`` (a safety cap).

    The grasp fires at the gripper's closest approach to the bar inside the capture disc (``grasp_rule =
    "closest"``, **assumed**: the papers plan a fixed-time arrival at rest and state no grasp rule; see
    :meth:`vsa_envs.models.brachiation.TorqueBrachiator.guard`); the gripper cost is charged on the state
    there. On the planned motion that is within a step of ``T``; the gripper decelerates there, so its speed at
    the grasp is not its speed at ``T``: the task-optimal plan (J 0.006933) grasps at J 0.006863, and the OC agent
    plans with the grasp weighted 3 times (:class:`planners.recipes.ArrivalRecipe`: J 0.007021, its closed loop
    0.0070206); a ladder of three bars scores 0.02205 against its plan's 0.02097. ``grasp_rule="disc"`` (on
    entering the disc) grasps about 0.1 s early while the gripper still moves at ~0.9 m/s (J = 88.5).

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> import vsa_envs
    >>> env = gym.make("vsa_envs/Brachiation-v0", n_bars=3, T=1.421)

    ```

    * ``T`` (1.421 s): the duration of each swing (the task's schedule; the planner's horizon).
    * ``n_bars`` (1): bars to grasp in a row, ``bar_spacing`` (1.2 m) apart.
    * ``dt`` (``None``: the step nearest 10 ms that divides ``T``), ``substeps`` (2).
    * ``max_torque`` (20 N m), ``R`` (0.1), ``P_T`` (``(1e3, 1e3, 1e2, 1e2)``).
    * ``switching`` (``"event"``; ``"time"``: swings end at the schedule).
    * ``params``: a :class:`vsa_envs.models.brachiation.TorqueBrachiatorParams` or a nested dict of its fields
      (``{"arm": {"m1": 3.3}, "capture_radius": 0.03}``); ``param_ranges``, ``max_episode_steps``,
      ``render_mode`` as in :class:`vsa_envs.envs.base.HybridTaskEnv`.

    ## Version History

    * v0: Initial version.
    """

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        T: float = 1.421,
        n_bars: int = 1,
        bar_spacing: float = 1.2,
        dt: float | None = None,
        substeps: int = 2,
        max_torque: float = 20.0,
        R: float = 0.1,
        P_T: Sequence[float] = (1e3, 1e3, 1e2, 1e2),
        switching: str = "event",
        params: TorqueBrachiatorParams | dict | None = None,
        param_ranges: dict | None = None,
        max_episode_steps: int | None = None,
        miss_cost: float | None = None,
        failure_rate: float | None = None,
    ) -> None:
        if int(n_bars) != n_bars or n_bars < 1:
            raise ValueError(f"n_bars must be a positive integer, got {n_bars!r}")
        self.max_torque = positive(max_torque, "max_torque")
        base = TorqueBrachiatorParams(bars=(positive(bar_spacing, "bar_spacing"),) * int(n_bars), grasp_rule="closest")
        model = TorqueBrachiator(make_params(base, params))
        T = positive(T, "T")
        task = brachiation_task(model, T=T, dt=_grid_dt([T], dt), P_T=np.diag(P_T), R=R)
        self._init_torque_robot(model, task, substeps, switching, render_mode, max_episode_steps, param_ranges,
                                miss_cost, failure_rate)


class BrachiationSwingUpEnv(_BrachiationBase):
    r"""Swing up from rest to the next bar with paper 1's torque-driven brachiator (Sec. III-B, swing-up).

    ## Description

    The robot of :class:`BrachiationEnv` hangs at rest from one bar (``q = 0``) and must pump energy with its
    elbow to reach the next bar, 1.2 m away (**assumed**: paper 1 does not state the distance for the swing-up),
    and the cost adds the time ``w_T T`` (``w_T = 10``, paper 1), so the planner trades time against torque
    (paper 1's optimum: ``T* = 4.437`` s, the default schedule).

    ## Action Space

    As :class:`BrachiationEnv` (``max_torque`` 20 N m, **assumed**).

    ## Observation Space

    As :class:`BrachiationEnv`, ``Box(float32, (13,))``.

    ## Rewards

    ``-R tau^2 dt`` per step; at the grasp ``-(y - y*)^T P_T (y - y*) - w_T T`` with ``T`` the time of the grasp
    (``R``, ``P_T`` as in :class:`BrachiationEnv`, not in the paper).

    ## Starting State

    At rest hanging straight down, ``x0 = 0``.
    Reset options ``"state"``, ``"params"`` and a start inside the task, ``"phase"``, ``"time"``, ``"phase_time"``
    (:data:`vsa_envs.envs.base.RESET_OPTIONS`: the rest of an episode that passed there, step for step).

    ## Episode End

    As :class:`BrachiationEnv`: success at the grasp; failure on a too fast grasp (1 m/s), no grasp within
    ``2 T``, or the state out of range.

    ## Arguments

    ``T`` (4.437 s), ``w_T`` (10), ``bar_spacing`` (1.2 m), ``dt`` (``None``: nearest 10 ms dividing ``T``),
    ``substeps``, ``max_torque``, ``R``, ``P_T``, ``switching``, ``params``, ``param_ranges``,
    ``max_episode_steps``, ``render_mode`` as in :class:`BrachiationEnv`.

    ## Version History

    * v0: Initial version.
    """

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        T: float = 4.437,
        w_T: float = 10.0,
        bar_spacing: float = 1.2,
        dt: float | None = None,
        substeps: int = 2,
        max_torque: float = 20.0,
        R: float = 0.1,
        P_T: Sequence[float] = (1e3, 1e3, 1e2, 1e2),
        switching: str = "event",
        params: TorqueBrachiatorParams | dict | None = None,
        param_ranges: dict | None = None,
        max_episode_steps: int | None = None,
        miss_cost: float | None = None,
        failure_rate: float | None = None,
    ) -> None:
        self.max_torque = positive(max_torque, "max_torque")
        base = TorqueBrachiatorParams(bars=(positive(bar_spacing, "bar_spacing"),), grasp_rule="closest")
        model = TorqueBrachiator(make_params(base, params))
        T = positive(T, "T")
        task = brachiation_swingup_task(model, T=T, w_T=w_T, dt=_grid_dt([T], dt), P_T=np.diag(P_T), R=R)
        self._init_torque_robot(model, task, substeps, switching, render_mode, max_episode_steps, param_ranges,
                                miss_cost, failure_rate)


# ---------------------------------------------------------------------------------------------- paper 2
class BrachiationVSAEnv(_BrachiationBase):
    r"""Swing up and brachiate along four bars with paper 2's MACCEPA brachiator (Sec. IV-B, eq. 39).

    ## Description

    A two-link arm whose elbow is a MACCEPA variable stiffness actuator (paper 2 eqs. 6-11, 34-36): one servo
    sets the spring's equilibrium, the other its pretension; the servos follow their position commands with
    critically damped second-order dynamics of bandwidth ``alpha`` (eq. 7). From rest hanging from one bar
    the robot swings up to a bar 0.45 m away, then on to bars 0.40, 0.42 and 0.44 m further: four grasps. The
    robot is asymmetric, so the model's link set flips at each grasp (modes ``set_1`` / ``set_2``). Parameters
    are models.md §3.2's (C1's robot); ``alpha = 20`` 1/s is **assumed** (50 is the alternative).

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: the servo commands mapped onto their limits, ``u1 in [-pi/2, pi/2]`` (spring
    equilibrium) and ``u2 in [0, pi/2]`` (pretension) rad (limits from C1's data, models.md §3.2): ``u =
    control_offset + a * control_scale``.

    ## Observation Space

    ``Box(float32, (19,))``: ``[q1, q2, q1', q2', qm1, qm2, qm1', qm2']``, ``sin/cos q1, q2``, the gripper
    relative to the target bar ``(dx, dy)`` (m), the mode one-hot (2), the phase number, the time since the
    swing started and the time (s).

    ## Rewards

    Minus paper 2's eq. (39) as it accrues: ``-(u^T R1 u + R2 F^2) dt`` per step (``F`` the spring tension), at
    each grasp ``-(y - y_j*)^T Q (y - y_j*)`` on the gripper, at the first grasp also ``-w_T T_1``, and the
    final grasp's cost at the end. ``Q = diag(1e4, 1e4, 1e2, 1e2)``, ``R1 = 1e-4 I``, ``R2 = 1e-3``, ``w_T = 10``
    are **not in the paper** (models.md §3.4's assumptions; kept: a converged swing-up with them reaches the bar
    within 1 mm, see :func:`maccepa_brachiation_task`). ``info["cost_tracking"]`` holds the
    spring term.

    ## Starting State

    Hanging at rest, servos at 0: ``x0 = 0`` (**assumed**; paper 2 says "suspended posture").
    Reset options ``"state"``, ``"params"`` and a start inside the task, ``"phase"``, ``"time"``, ``"phase_time"``
    (:data:`vsa_envs.envs.base.RESET_OPTIONS`: the rest of an episode that passed there, step for step).

    ## Episode End

    Success at the fourth grasp; failure on a grasp faster than ``max_grasp_speed`` (0.5 m/s, **assumed**;
    capture radius 2 cm, **assumed**, kept: a plan that reaches the bar at rest grasps well inside it), a swing
    lasting twice its scheduled duration without a grasp, or the state out of range. The grasp is the event at
    the gripper's closest approach inside the disc (``grasp_rule="closest"``); ``switching="time"`` switches at
    the schedule instead.

    ## Arguments

    * ``times`` (``(2.073, 2.852, 3.463, 4.230)`` s, paper 2's optimised switching times): the schedule.
    * ``alpha`` (``(20, 20)`` 1/s): servo bandwidth.
    * ``dt`` (0.01 s), ``substeps`` (2), ``switching`` (``"event"``), ``Q``, ``R1``, ``R2``, ``w_T``.
    * ``params``: a :class:`vsa_envs.models.brachiation.MACCEPABrachiatorParams` or a nested dict; ``param_ranges``,
      ``max_episode_steps``, ``render_mode`` as in :class:`vsa_envs.envs.base.HybridTaskEnv`.

    ## Version History

    * v0: Initial version.
    """

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        times: Sequence[float] = (2.073, 2.852, 3.463, 4.230),
        alpha: Sequence[float] = (20.0, 20.0),
        dt: float = 0.01,
        substeps: int = 2,
        Q: Sequence[float] = (1e4, 1e4, 1e2, 1e2),
        R1: float = 1e-4,
        R2: float = 1e-3,
        w_T: float = 10.0,
        switching: str = "event",
        params: MACCEPABrachiatorParams | dict | None = None,
        param_ranges: dict | None = None,
        max_episode_steps: int | None = None,
        miss_cost: float | None = None,
        failure_rate: float | None = None,
    ) -> None:
        base = MACCEPABrachiatorParams(alpha=tuple(float(a) for a in alpha), grasp_rule="closest")
        model = MACCEPABrachiator(make_params(base, params))
        task = maccepa_brachiation_task(model, times=times, dt=positive(dt, "dt"), Q=np.diag(Q), R1=R1, R2=R2, w_T=w_T)
        lo, hi = np.array(model.params.u_low), np.array(model.params.u_high)
        big = 100.0  # raw angles, not wrapped (see _TORQUE_OBS)
        super().__init__(
            model, task, control_scale=(hi - lo) / 2, control_offset=(hi + lo) / 2, substeps=substeps,
            switching=switching, render_mode=render_mode, max_episode_steps=max_episode_steps,
            miss_cost=miss_cost, failure_rate=failure_rate,
            param_ranges=param_ranges,
            state_obs_low=(-big, -big, -50.0, -50.0, -big, -big, -50.0, -50.0),
            state_obs_high=(big, big, 50.0, 50.0, big, big, 50.0, 50.0),
        )  # fmt: skip


    mismatch_parameters = {
        "mass": ("arm_sets.*.m1", "arm_sets.*.m2"),
        "length": ("arm_sets.*.l1", "arm_sets.*.l2", "arm_sets.*.lc1", "arm_sets.*.lc2"),
        "damping": ("arm_sets.*.d1", "arm_sets.*.d2"),
        "servo_bandwidth": ("alpha",),
    }
    # the plant's servos at 10-50 1/s, the model's at 20 (x2.5: models.md §3.2's alternative bandwidth, 50 1/s)
    mismatch_factors = {"length": (0.9, 0.95, 0.98, 1.02, 1.05, 1.1), "servo_bandwidth": (0.5, 0.75, 1.5, 2.0, 2.5)}
    #: ``vsa-compare --quick``'s factors where they are not the extremes of ``mismatch_factors``
    mismatch_factors_quick = {"servo_bandwidth": (2.5,)}

    @property
    def coordinate_indices(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """``(q1, q2)`` and ``(q1', q2')``: the joints, not the servo states."""
        return (0, 1), (2, 3)


class BrachiationVectorEnv(HybridTaskVectorEnv):
    """Native vector env of :class:`BrachiationEnv`; see :class:`~vsa_envs.envs.base.HybridTaskVectorEnv`."""

    env_class = BrachiationEnv


class BrachiationSwingUpVectorEnv(HybridTaskVectorEnv):
    """Native vector env of :class:`BrachiationSwingUpEnv`."""

    env_class = BrachiationSwingUpEnv


class BrachiationVSAVectorEnv(HybridTaskVectorEnv):
    """Native vector env of :class:`BrachiationVSAEnv`."""

    env_class = BrachiationVSAEnv


# ---------------------------------------------------------------------------------------------- drawing
class BrachiationRenderer:
    """Draws a two-link brachiator under a row of bars: the bars (circles on a ceiling line), link 1 from the
    handhold, link 2 to the free gripper, the elbow spring (MACCEPA: thicker and more orange with more tension),
    and the elbow command as a bar at the bottom. World units (m) are scaled to fit the bars."""

    def __init__(self, render_mode: str, fps: float, size: int = 500) -> None:
        from vsa_envs.envs.rendering import Canvas  # pygame is imported here, when a renderer is made

        self.canvas = Canvas(render_mode, fps, size, caption="vsa_envs brachiation")

    def close(self) -> None:
        """Close the window, if one is open."""
        self.canvas.close()

    def render(
        self,
        origin: float,
        q: tuple[float, float],
        lengths: tuple[float, float],
        bars: Any,
        control: float = 0.0,
        spring: float | None = None,
    ) -> np.ndarray | None:
        """Draw one frame: handhold at world x ``origin`` (m, height 0), angles ``q`` (rad, from the downward
        vertical, the second relative), link ``lengths`` (m), bar positions ``bars`` (m), the first command in
        [-1, 1], the spring tension as a fraction of its maximum (``None``: no spring)."""
        from vsa_envs.envs.rendering import CONTROL, GHOST, PIVOT, ROD, SOFT, STIFF, WHITE, control_bar

        pg, s = self.canvas.pg, self.canvas.size
        surf = pg.Surface((s, s))
        surf.fill(WHITE)
        bars = np.asarray(bars, dtype=float)
        reach = lengths[0] + lengths[1]
        lo, hi = min(bars.min(), origin - reach) - 0.1 * reach, max(bars.max(), origin + reach) + 0.1 * reach
        scale = 0.9 * s / (hi - lo)
        top = round(0.15 * s)

        def px(x: float, y: float) -> tuple[int, int]:
            return round(0.05 * s + (x - lo) * scale), round(top - y * scale)

        pg.draw.line(surf, GHOST, px(lo, 0.0), px(hi, 0.0), 1)
        for b in bars:
            pg.draw.circle(surf, PIVOT, px(float(b), 0.0), max(3, s // 80))
        elbow = (origin + lengths[0] * math.sin(q[0]), -lengths[0] * math.cos(q[0]))
        tip = (elbow[0] + lengths[1] * math.sin(q[0] + q[1]), elbow[1] - lengths[1] * math.cos(q[0] + q[1]))
        width = max(3, s // 60)
        pg.draw.line(surf, ROD, px(origin, 0.0), px(*elbow), width)
        pg.draw.line(surf, CONTROL, px(*elbow), px(*tip), width)
        if spring is not None:
            frac = min(max(float(spring), 0.0), 1.0)
            colour = tuple(round(a + (b - a) * frac) for a, b in zip(SOFT, STIFF, strict=True))
            pg.draw.circle(surf, colour, px(*elbow), max(4, s // 40), 1 + round(5 * frac))
        for p in (px(origin, 0.0), px(*elbow), px(*tip)):
            pg.draw.circle(surf, PIVOT, p, max(3, s // 90))
        control_bar(pg, surf, control)
        return self.canvas.show(surf)
