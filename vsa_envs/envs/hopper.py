"""Paper 2's one-legged hopper with a variable-stiffness hip and leg (Sec. IV-C) as an event-based env.

=====================================  ==========================================================================
``vsa_envs/HopperVSA-v0``              :class:`HopperVSAEnv`: a planar one-legged hopper whose hip and leg are
                                       variable stiffness actuators hops ``n_hops`` (100) times, flight and
                                       stance in turn, touchdown and lift-off located inside the control step
=====================================  ==========================================================================

The model is :class:`vsa_envs.models.hopper.VSAHopper` (``models.md`` §4), the task
:func:`hopper_task` (paper 2 eqs. 44-45, repeated hop after hop), the start the lift-off state of
the passive gait :func:`hopper_gait`. :class:`HopperVSAVectorEnv` is the native vector env.

The robot is in two places: its model, :mod:`vsa_envs.models.hopper` (with the passive gait search,
:func:`~vsa_envs.models.hopper.passive_gait`), and this file, which holds everything else of it: the task builder
:func:`hopper_task` with its weights (``PAPER2_HOPPER_*``) and the cached gait :func:`hopper_gait`, the pushes, the
env, its vector twin and :class:`HopperRenderer`. The generic task classes are in :mod:`vsa_envs.tasks`. A planner
reads the task from ``env.unwrapped.task``; the reproductions and tests that plan without an env import
:func:`hopper_task` from here.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from vsa_envs.costs import QuadraticRunningCost, QuadraticStateCost, TaskSpaceStateCost
from vsa_envs.envs.base import HybridTaskEnv, HybridTaskVectorEnv, make_params, positive
from vsa_envs.envs.rows import PhysicsStep, Rows
from vsa_envs.models.hopper import FLIGHT, STANCE, HopperParams, PassiveGait, VSAHopper
from vsa_envs.models.hybrid import Array
from vsa_envs.sim.simulator import Event
from vsa_envs.tasks import MultiPhaseTask, TaskPhase, check_against_model

__all__ = [
    "PAPER2_HOPPER_Q_T1",
    "PAPER2_HOPPER_Q_TF",
    "PAPER2_HOPPER_R",
    "PAPER2_HOPPER_TIMES",
    "PAPER2_PUSHES",
    "HopperRenderer",
    "HopperVSAEnv",
    "HopperVSAVectorEnv",
    "hopper_gait",
    "hopper_task",
]

#: paper 2 Sec. IV-C-3b's pushes as ``(start (s), F_push (N), duration (s))``: +150 N at 1 s, -250 N at 2 s, 0.05 s
#: each (models.md §4.6; horizontal at the hip, assumed)
PAPER2_PUSHES = ((1.0, 150.0, 0.05), (2.0, -250.0, 0.05))

#: observation bounds of the raw state ``[x, y, theta, phi, r, x', y', theta', phi', r']``: wide (the OC agent
#: reads the raw state; ``x`` advances ~1 m a hop, the angles are not wrapped)
_STATE_OBS = np.array([1e4, 100.0, 100.0, 100.0, 100.0, 1e3, 1e3, 1e3, 1e3, 1e3])


def _pushes(schedule: Any) -> tuple[tuple[float, float, float], ...]:
    """``schedule`` as a tuple of ``(start, force, duration)`` floats (duration > 0, all finite)."""
    out = []
    for item in schedule or ():
        try:
            t0, f, d = (float(v) for v in item)
        except (TypeError, ValueError) as e:
            raise ValueError(f"push_schedule entries must be (start, force, duration), got {item!r}") from e
        if not (math.isfinite(t0) and math.isfinite(f)):
            raise ValueError(f"push_schedule entries must be finite, got {item!r}")
        out.append((t0, f, positive(d, "push duration")))
    return tuple(out)


# ---------------------------------------------------------------------------------------------- the task
#: paper 2 Sec. IV-C's optimised flight time ``T_1`` and cycle ``T_f`` (s)
PAPER2_HOPPER_TIMES = (0.410, 0.487)
#: ``Q_Tf`` on ``[x, y, theta, phi, r, x', y', theta', phi', r']`` (A, models.md §4.7): ``x`` advances a stride
#: and ``r, r'`` are reset at lift-off, so they get no weight
PAPER2_HOPPER_Q_TF = (0.0, 100.0, 100.0, 100.0, 0.0, 10.0, 10.0, 10.0, 10.0, 0.0)
#: ``(Q_T1,1, Q_T1,2)``: foot height and ``mu^2`` at touchdown (A, models.md §4.7)
PAPER2_HOPPER_Q_T1 = (1e4, 10.0)
#: ``R`` on ``[u1, u2, u3, u4]`` (A, models.md §4.7: "small weights on u3, u4")
PAPER2_HOPPER_R = (1e-2, 1e-5, 1e-4, 1e-10)


@functools.lru_cache(maxsize=8)
def hopper_gait(params: Any) -> Any:
    """The passive gait of ``params`` (:func:`vsa_envs.models.hopper.passive_gait`, variant B, polished),
    cached per parameter set (a pure function of the frozen params; ~3 s to compute)."""
    from vsa_envs.models.hopper import passive_gait

    return passive_gait(params, multipliers=False)


def hopper_task(
    model: Any,
    n_hops: int = 1,
    times: Any = PAPER2_HOPPER_TIMES,
    dt: float = 0.001,
    Q_T1: Any = PAPER2_HOPPER_Q_T1,
    Q_Tf: Any = PAPER2_HOPPER_Q_TF,
    R: Any = PAPER2_HOPPER_R,
    x0: Array | None = None,
) -> MultiPhaseTask:
    """Paper 2 Sec. IV-C, eqs. (44)-(45): ``n_hops`` hopping cycles from the lift-off state ``x0``::

        J = (x(T_f) - x0)^T Q_Tf (x(T_f) - x0) + Psi(x(T_1^-)) + int_0^{T_f} u^T R u dt       (44)
        Psi(x) = Q_T1,1 y_foot(x)^2 + Q_T1,2 mu(x)^2                                           (45)

    One cycle is a flight phase (mode 0, ``T_1``, ending at ``touchdown`` with ``Psi`` as its via-point cost)
    and a stance phase (mode 1, ``T_f - T_1``, ending at ``liftoff``). With ``n_hops > 1`` the cycle repeats
    (the multi-hop run of Sec. IV-C-3): each lift-off but the last charges the periodicity term as a via-point
    cost, the last lift-off (``final_transition``) the same term as the terminal cost; ``cycle = 2``, so a planner
    optimises :meth:`MultiPhaseTask.first_cycle` (paper 2's problem, the same as ``n_hops = 1``) and an agent
    runs it hop after hop.

    Weights and start: ``times`` are paper 2's optimised ``T_1 = 0.410``, ``T_f = 0.487`` s; ``Q_T1``, ``Q_Tf``
    and ``R`` are **not in the paper** (models.md §4.7's assumptions: :data:`PAPER2_HOPPER_Q_T1`,
    :data:`PAPER2_HOPPER_Q_TF`, :data:`PAPER2_HOPPER_R`); ``x0`` defaults to the lift-off state of the passive
    gait at ``x0' = 2`` m/s, ``theta0 = -6 deg`` (paper 2; models.md §4.8, :func:`hopper_gait`). ``x`` gets no
    periodicity weight, so every hop has the same target.

    Args:
        model: a hopper with ``touchdown_outputs``, ``touchdown_outputs_jacobian`` and transitions
            ``touchdown`` (0 -> 1), ``liftoff`` (1 -> 0) (:class:`vsa_envs.models.hopper.VSAHopper`).
        n_hops: cycles, >= 1.
        times: ``(T_1, T_f)`` (s) of one cycle, increasing.
        dt: control / cost step (s).
        Q_T1: ``(Q_T1,1, Q_T1,2)``.
        Q_Tf: periodicity weight, (10,) diagonal or (10, 10).
        R: control weight, (4,) diagonal or (4, 4).
        x0: lift-off start, shape (10,), in flight form (``r = r0``, ``r' = 0``).
    """
    if int(n_hops) != n_hops or n_hops < 1:
        raise ValueError(f"n_hops must be a positive integer, got {n_hops!r}")
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    if t.shape != (2,) or not (0 < t[0] < t[1]) or not np.all(np.isfinite(t)):
        raise ValueError(f"times must be (T_1, T_f) with 0 < T_1 < T_f, got {times!r}")
    n = model.state_dim
    td, lo = model.transition_index("touchdown"), model.transition_index("liftoff")
    x0 = np.asarray(hopper_gait(model.params).x0 if x0 is None else x0, dtype=np.float64)
    r = np.asarray(R, dtype=np.float64)
    running = QuadraticRunningCost(np.zeros((n, n)), np.diag(r) if r.ndim == 1 else r)  # u^T R u (eq. 44)
    touchdown = TaskSpaceStateCost(model.touchdown_outputs, model.touchdown_outputs_jacobian,
                                   np.diag(np.asarray(Q_T1, dtype=np.float64)), np.zeros(2))  # Psi (eq. 45)
    q = np.asarray(Q_Tf, dtype=np.float64)
    periodic = QuadraticStateCost(np.diag(q) if q.ndim == 1 else q, x0)  # (x(T_f) - x0)^T Q_Tf (...) (eq. 44)
    flight, stance = float(t[0]), float(t[1] - t[0])
    phases: list[TaskPhase] = []
    for k in range(int(n_hops)):
        last = k == n_hops - 1
        phases.append(TaskPhase(0, flight, running, via_cost=touchdown, transition=td))
        phases.append(TaskPhase(1, stance, running, via_cost=None if last else periodic,
                                transition=None if last else lo))  # fmt: skip
    task = MultiPhaseTask(tuple(phases), x0, dt, terminal_cost=periodic, final_transition=lo, cycle=2)
    return check_against_model(model, task)


# ---------------------------------------------------------------------------------------------- the env
class HopperVSAEnv(HybridTaskEnv):
    r"""Hop ``n_hops`` times with paper 2's VSA one-legged hopper (Sec. IV-C, eqs. 40-46).

    ## Description

    A planar hopper: a body (mass ``M``, inertia ``J`` about the hip, its COM at the hip) and a leg (mass ``m``,
    inertia ``I``) joined at the hip; the leg is a prismatic spring of rest length ``r0``. Both joints are
    variable stiffness actuators without motor dynamics (paper 2 eqs. 41-42): the hip torque is
    ``u1 - u3 (phi - theta)``, the leg force ``u2 - u4 (r - r0)``. The robot alternates **flight** (mode 0, the leg
    locked at ``r0``) and **stance** (mode 1, the foot pinned to the ground, no slip). **Touchdown** fires when the
    foot height ``y - r0 cos(theta)`` falls through 0 (the rigid impact map, models.md §4.4: ``mu+ = 0``, energy
    ``mu-^2 / (2 sigma)`` lost), **lift-off** when ``r - r0`` rises through 0 (models.md §4.5); both are located
    inside the control step by the simulator (event-based switching, default). Each hop is a flight phase and a
    stance phase of :func:`hopper_task`; the episode succeeds at the ``n_hops``-th lift-off.
    Parameters, limits and thresholds are :class:`vsa_envs.models.hopper.HopperParams` (models.md §4.7, all
    **assumed**: the Ahmadi-Buehler table was not retrieved), chosen so that an exact passive gait exists at paper
    2's lift-off condition (``x' = 2`` m/s, ``theta = -6 deg``, flight 0.410 s, stance 0.080 s; models.md §4.8).

    With the passive command ``[0, 0, k_hip, k_leg]`` (:attr:`passive_action`) from the default start the env
    runs the passive gait (measured): over the first 10 hops the event times agree with
    :func:`vsa_envs.models.hopper.passive_gait`'s stride to 5e-10 s and ``mu`` at touchdown is ~1e-9 m/s; the gait
    is unstable (return-map multiplier 1.19), so the error grows, to 3 ms and ``mu = -0.023`` m/s at the 100th
    touchdown, but all 100 default hops complete (return -3.327, 49 040 steps). ``hops = phase // 2`` lift-offs
    are done in phase ``phase`` (flight of hop ``phase // 2 + 1`` for an even phase, its stance for an odd one).

    ## Action Space

    ``Box(-1, 1, (4,), float32)`` mapped linearly onto the command box ``[u_low, u_high]`` of the constructor's
    params (``u = control_offset + a * control_scale``; ``-1 -> u_low``, ``+1 -> u_high``): the hip torque ``u1 in
    [-10, 10]`` N m, the leg force ``u2 in [-200, 200]`` N, the hip stiffness ``u3 in [0, 50]`` N m/rad and the leg
    stiffness ``u4 in [1e4, 4e4]`` N/m (models.md §4.7, **assumed**). A stiffness command can never be negative.
    Clipped; wrong shape or NaN raise. :meth:`control_to_action` maps a physical command back.

    ## Observation Space

    ``Box(float32, (21,))``, clipped to its bounds:

    | Num   | Observation                                                                   |
    |-------|-------------------------------------------------------------------------------|
    | 0-9   | the raw state ``[x, y, theta, phi, r, x', y', theta', phi', r']`` (m, rad, m/s, rad/s) |
    | 10-13 | ``sin theta, cos theta, sin phi, cos phi`` (leg and body angles from the downward vertical) |
    | 14    | foot height ``y - r cos theta`` (m; 0 in stance)                              |
    | 15    | ``mu = x' cos theta + y' sin theta + r0 theta'`` (m/s, eq. 46: touchdown loses ``mu^2 / 2 sigma``) |
    | 16-17 | mode one-hot ``[flight, stance]``                                             |
    | 18    | phase number (``// 2``: the hops completed)                                   |
    | 19    | time since the phase started (s)                                              |
    | 20    | time (s)                                                                      |

    ``observation_layout`` tells the OC agent where the state, the mode and the phase time are.

    ## Rewards

    Minus paper 2's eq. (44) as it accrues, hop after hop: ``-u^T R u dt`` per step, at each touchdown
    ``-Psi(x(T_1^-)) = -(Q_T1,1 y_foot^2 + Q_T1,2 mu^2)`` (eq. 45), at each lift-off but the last the
    periodicity cost ``-(x - x0)^T Q_Tf (x - x0)`` on the pre-lift-off state, and the same as the terminal cost at
    the last lift-off. ``Q_T1 = (1e4, 10)``, ``Q_Tf = diag(0, 100, 100, 100, 0, 10, 10, 10, 10, 0)``, ``R =
    diag(1e-2, 1e-5, 1e-4, 1e-10)`` are **not in the paper** (models.md §4.7). The passive gait costs about 0.033 a
    hop (the stiffness commands' ``R`` terms only). A failure charges the task's ``failure_cost`` (the missed
    touchdown or periodicity cost and the terminal cost, at the state reached) plus ``miss_cost`` (5 per touchdown
    or lift-off not reached, 10 a hop, **assumed**) and ``failure_rate`` (1e4 per second of the planned ``n_hops``
    hops' time left; ``info["cost_failure"]``): near the end of a stance the state is close to ``x0`` and the task's
    failure cost alone is ~0, so without them a fall (e.g. pulling the leg off the ground) would pay. 10 a hop is
    300 times the passive gait's hop and ten times the largest running cost of a hop at the command limits (0.88);
    the rate makes an earlier fall cost more (4,900 a hop not done), above the zero-action fall (J about 1.8e5).

    ## Starting State

    The lift-off state of the polished passive gait (:func:`hopper_gait`, models.md §4.8):
    ``x0 = [0, 0.745891, -0.104720, 0.020948, 0.75, 2, 2.010363, -2.371871, 0.474356, 0]`` for the defaults, in
    flight, foot on the ground. :attr:`gait` holds that gait. Reset options ``"state"``, ``"params"`` and a start
    inside the task, ``"phase"``, ``"time"``, ``"phase_time"`` (:data:`vsa_envs.envs.base.RESET_OPTIONS`: the rest of
    an episode that passed there, step for step; a stance start takes a stance state).

    ## Episode End

    Terminated with success at the ``n_hops``-th lift-off (``switching="time"``: when the last stance's scheduled
    duration has run). Terminated with a failure (``info["failure"]``) on:

    * ``"hip_too_low"``: the hip height ``y`` at or below ``min_hip_height`` (0.375 m, ``r0 / 2``, **assumed**);
    * ``"leg_angle_out_of_range"``: ``|theta| >= max_leg_angle`` (60 deg, **assumed**);
    * ``"body_angle_out_of_range"``: ``|phi| >= max_body_angle`` (90 deg, **assumed**, an env argument);
    * ``"negative_normal_force"``: at the end of a control step spent wholly in stance the ground's normal force
      (:meth:`VSAHopper.ground_reaction` with the step's command and push) is below ``-normal_force_tol`` (1 N,
      **assumed**: at touchdown and lift-off the spring is unloaded and the normal force is ~0, it dips by mN);
    * ``"degenerate_touchdown"``: a touchdown with ``r'+ >= 0`` after the impact (the hip does not move towards
      the foot; models.md §4.8b);
    * ``"short_phase"``: a flight or stance phase shorter than ``min_phase`` (1 ms, models.md §4.8b);
    * the base's ``"missed_switch"`` (no touchdown within twice the scheduled flight, 0.82 s, or no lift-off
      within twice the scheduled stance, 0.154 s), ``"state_out_of_range"``, ``"non_finite_state"``, ``"zeno"``.

    ``gym.make`` adds a ``TimeLimit`` of 50 000 steps (50 s at the default ``dt``; 100 passive hops take 49.04 s).

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> import vsa_envs
    >>> from vsa_envs.envs.hopper import PAPER2_PUSHES
    >>> env = gym.make("vsa_envs/HopperVSA-v0", n_hops=10, push_schedule=PAPER2_PUSHES)

    ```

    * ``n_hops`` (100): hops to complete.
    * ``times`` (``(0.410, 0.487)`` s, paper 2's optimised ``T_1, T_f``): the schedule of one hop (the planner's
      grid, ``switching="time"``, and the base's ``missed_switch`` timeouts).
    * ``dt`` (0.001 s): the control step, the planner's grid (paper 2's stance lasts only 0.077 s, 77 steps);
      ``substeps`` (2): RK4 sub-steps per control step.
    * ``switching`` (``"event"``; ``"time"``: touchdown and lift-off at the schedule, as the planner plans).
    * ``Q_T1``, ``Q_Tf``, ``R``: the cost weights above; ``miss_cost`` (5) and ``failure_rate`` (1e4): the
      failure charge per touchdown or lift-off not reached and per second left (above).
    * ``push_schedule`` (``()``): horizontal pushes at the hip, ``((start, F_push, duration), ...)`` (s, N, s);
      :data:`PAPER2_PUSHES` is paper 2's. A pulse goes through the base's ``disturbance``; a control step that
      overlaps a pulse in part holds the force times the overlap fraction (so the impulse ``F * duration`` is
      exact; on the default grid paper 2's pulses start and end on step edges and are exact). Added to any
      ``disturbance`` a wrapper sets.
    * ``max_body_angle`` (pi/2 rad), ``normal_force_tol`` (1 N): failure thresholds above.
    * ``params``: a :class:`vsa_envs.models.hopper.HopperParams` or a dict of its fields (the start is then the
      passive gait of those params, ~3 s to compute once); ``param_ranges``, ``max_episode_steps``,
      ``render_mode`` as in :class:`vsa_envs.envs.base.HybridTaskEnv`.

    ## Info

    The base's keys (``cost``, ``cost_tracking`` (0 here), ``cost_control``, ``cost_events``, ``time``,
    ``events``, ``mode``, ``phase``, ``success`` / ``failure`` at the end), plus ``hops`` (lift-offs completed,
    every step) and ``mu`` (``mu`` of the state just before the step's touchdown, m/s; only in steps with a
    touchdown event).

    ## Version History

    * v0: Initial version.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 100}
    state_feature_names = ("sin_theta", "cos_theta", "sin_phi", "cos_phi", "foot_height", "mu")
    default_max_episode_steps = 50_000
    default_miss_cost = 5.0  # per touchdown or lift-off not reached: 10 a hop
    default_failure_rate = 1e4  # per second of the n_hops hops' planned time left
    mismatch_parameters = {
        "mass": ("M", "m"),
        "inertia": ("J", "I"),
        "length": ("r0",),
    }
    # +-10 / 20 % on r0 (7.5 / 15 cm) starts the leg 7.5 cm off its rest length at the first touchdown (x0 keeps
    # the nominal r): smaller factors
    mismatch_factors = {"length": (0.95, 0.98, 0.99, 1.01, 1.02, 1.05)}
    #: success of an episode (``baselines.compare.episode_success``)
    success_criterion = "all n_hops hops done (every touchdown and lift-off reached), no fall or other failure"
    push_units = "m/s"  # a push changes the hip's forward speed x'
    paper_push_schedule = PAPER2_PUSHES  # the comparison's "paper's push schedule" condition (paper 2 Fig. 7)

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        n_hops: int = 100,
        times: Sequence[float] = PAPER2_HOPPER_TIMES,
        dt: float = 0.001,
        substeps: int = 2,
        Q_T1: Sequence[float] = PAPER2_HOPPER_Q_T1,
        Q_Tf: Sequence[float] = PAPER2_HOPPER_Q_TF,
        R: Sequence[float] = PAPER2_HOPPER_R,
        push_schedule: Sequence[Sequence[float]] = (),
        max_body_angle: float = math.pi / 2,
        normal_force_tol: float = 1.0,
        switching: str = "event",
        params: HopperParams | dict | None = None,
        param_ranges: dict | None = None,
        max_episode_steps: int | None = None,
        miss_cost: float | None = None,
        failure_rate: float | None = None,
    ) -> None:
        if int(n_hops) != n_hops or n_hops < 1:
            raise ValueError(f"n_hops must be a positive integer, got {n_hops!r}")
        self.n_hops = int(n_hops)
        self.push_schedule = _pushes(push_schedule)
        self.max_body_angle = positive(max_body_angle, "max_body_angle")
        self.normal_force_tol = float(normal_force_tol)
        if not (math.isfinite(self.normal_force_tol) and self.normal_force_tol >= 0):
            raise ValueError(f"normal_force_tol must be a non-negative finite number, got {normal_force_tol!r}")
        model = VSAHopper(make_params(HopperParams(), params))
        self.gait: PassiveGait = hopper_gait(model.params)
        task = hopper_task(model, n_hops=self.n_hops, times=times, dt=positive(dt, "dt"), Q_T1=Q_T1, Q_Tf=Q_Tf,
                           R=R, x0=self.gait.x0)  # fmt: skip
        lo, hi = np.array(model.params.u_low), np.array(model.params.u_high)
        super().__init__(
            model, task, control_scale=(hi - lo) / 2, control_offset=(hi + lo) / 2, substeps=substeps,
            switching=switching, render_mode=render_mode, max_episode_steps=max_episode_steps,
            miss_cost=miss_cost, failure_rate=failure_rate,
            param_ranges=param_ranges, state_obs_low=-_STATE_OBS, state_obs_high=_STATE_OBS,
        )  # fmt: skip

    # --- public attributes ----------------------------------------------------------------------
    @property
    def passive_control(self) -> Array:
        """The passive command ``[0, 0, k_hip, k_leg]`` of :attr:`gait` (N m, N, N m/rad, N/m)."""
        return np.array([0.0, 0.0, self.gait.k_hip, self.gait.k_leg])

    @property
    def passive_action(self) -> np.ndarray:
        """The action of :attr:`passive_control`, float64 (float32 would round ``k_hip`` by ~3e-7 N m/rad)."""
        return self.control_to_action(self.passive_control)

    @property
    def hops(self) -> int:
        """Lift-offs completed so far (``phase // 2``, ``n_hops`` after a success)."""
        return self.n_hops if bool(self._rows.success[0]) else self.phase // 2

    @property
    def push_inertia(self) -> float:
        """The total mass ``M + m`` (kg): a horizontal push of impulse ``P`` (N s) at the hip changes ``x'`` by
        ``P / (M + m)`` in flight (exactly, for ``d = 0``)."""
        return float(self.nominal_model.params.M_total)

    @property
    def coordinate_indices(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """``(x, y, theta, phi)`` and their rates: the flight coordinates ``q1`` (the start is a flight state; its
        ``r = r0``, ``r' = 0`` are held by the flight dynamics, so a perturbed start leaves them alone)."""
        return (0, 1, 2, 3), (5, 6, 7, 8)

    # --- observation ----------------------------------------------------------------------------
    def _state_feature_bounds(self) -> tuple[Array, Array]:
        b, v = 200.0, 1e4  # |y| + |r|, |x'| + |y'| + r0 |theta'| within the state's bounds
        return np.array([-1.0, -1.0, -1.0, -1.0, -b, -v]), np.array([1.0, 1.0, 1.0, 1.0, b, v])

    def _state_features(self, x: Array, phase: Any) -> Array:
        if x.ndim == 1 or (x.ndim == 2 and x.shape[0] == 1):  # one row: the same numbers on floats
            v = x.reshape(-1)
            th, ph, c0 = float(v[2]), float(v[3]), self.nominal_model.params.r0
            s, c = math.sin(th), math.cos(th)
            out = np.array([s, c, math.sin(ph), math.cos(ph), v[1] - v[4] * c, v[5] * c + v[6] * s + c0 * v[7]])
            return out if x.ndim == 1 else out[None]
        th, ph = x[..., 2], x[..., 3]
        out = np.empty(x.shape[:-1] + (6,))
        s, c = np.sin(th), np.cos(th)
        out[..., 0], out[..., 1], out[..., 2], out[..., 3] = s, c, np.sin(ph), np.cos(ph)
        out[..., 4] = x[..., 1] - x[..., 4] * c
        out[..., 5] = x[..., 5] * c + x[..., 6] * s + self.nominal_model.params.r0 * x[..., 7]
        return out

    # --- the robot's rules (batched: hooks of the base) ---------------------------------------
    def _falls(self, x: Array) -> tuple[np.ndarray, np.ndarray]:
        """The falls of states ``x (B, 10)``: ``(fell (B,) bool, reason)``, the reason of each fallen row (object
        ``(B,)``, ``None`` elsewhere; the constructor's thresholds: a reset option ``"params"`` changes the plant, not
        the rules)."""
        p = self.nominal_model.params
        hip, leg = x[:, 1] > p.min_hip_height, np.abs(x[:, 2]) < p.max_leg_angle
        body = np.abs(x[:, 3]) < self.max_body_angle
        fell = ~(hip & leg & body)
        reason = np.empty(x.shape[0], dtype=object)  # None everywhere
        for b in np.flatnonzero(fell) if fell.any() else ():  # the first rule that fails names the fall
            reason[b] = ("hip_too_low" if not hip[b] else "leg_angle_out_of_range" if not leg[b]
                         else "body_angle_out_of_range")
        return fell, reason

    def _robot_failures(self, rows: Rows, step: PhysicsStep, w: Array, which: np.ndarray,
                        failure: np.ndarray) -> np.ndarray:
        """A fall (:meth:`_falls`), else, after a step spent wholly in stance (no event), the ground having to pull
        on the foot (normal force below ``-normal_force_tol``, with the row's model, control and push)."""
        fell, reason = self._falls(step.x)
        fell &= which
        if fell.any():
            failure[fell] = reason[fell]
        stance = which & ~fell & (step.mode == STANCE) & (step.n_events == 0)
        if stance.any():
            pushed = (w != 0.0).any(axis=1) if w.shape[1] else np.zeros(rows.size, dtype=bool)
            groups: dict[tuple[int, bool], list[int]] = {}
            for b in np.flatnonzero(stance):
                groups.setdefault((id(rows.models[b]), bool(pushed[b])), []).append(int(b))
            for (_, has_w), members in groups.items():
                idx = np.array(members)
                model = rows.models[members[0]]
                fz = model.ground_reaction(step.x[idx], step.u[idx], w[idx] if has_w else None)[..., 1]
                pulls = fz < -self.normal_force_tol
                if pulls.any():
                    failure[idx[pulls]] = "negative_normal_force"
                    fell[idx[pulls]] = True
        return fell

    def _event_failure(self, event: Event, phase_start: float, model: Any) -> str | None:
        if float(event.time) - phase_start < self.nominal_model.params.min_phase:
            return "short_phase"
        if event.mode_before == FLIGHT and not event.state_after[9] < 0.0:
            return "degenerate_touchdown"
        return None

    def _step_disturbance(self, rows: Rows, t: Array) -> Array:
        """The rows' disturbance plus the scheduled push (:meth:`push_at`) on the hip's ``x``."""
        if not self.push_schedule:
            return rows.disturbance
        push = self.push_at(t)
        return rows.disturbance + push[:, None] if push.any() else rows.disturbance

    _robot_info_keys = ("hops", "mu")

    def _robot_info(self, rows: Rows, events: np.ndarray, n_events: np.ndarray,
                    success: np.ndarray) -> dict[str, tuple[Array, Array]]:
        """``hops`` (lift-offs completed, ``n_hops`` after a success) on every row, ``mu`` (paper 2 eq. 45's foot
        placement at the step's last touchdown) where one happened."""
        B = rows.size
        hops = rows.phase // 2
        if success.any():
            hops[success] = self.n_hops
        mu, mask = np.empty(B, dtype=object), np.zeros(B, dtype=bool)
        for b in np.flatnonzero(n_events) if n_events.any() else ():
            td = [e for e in events[b] if e.mode_before == FLIGHT]
            if td:
                mu[b], mask[b] = float(rows.models[b].mu(td[-1].state_before)), True
        return {"hops": (hops, np.ones(B, dtype=bool)), "mu": (mu, mask)}

    # --- pushes ---------------------------------------------------------------------------------
    def push_at(self, t: Any) -> Array:
        """The scheduled push ``F_push`` (N) held over the control step(s) from ``t`` (s, float or array):
        each pulse's force times its overlap with ``[t, t + dt)`` over ``dt``."""
        t = np.asarray(t, dtype=np.float64)
        out = np.zeros(t.shape)
        dt = self.dt
        for t0, f, d in self.push_schedule:
            overlap = np.minimum(t + dt, t0 + d) - np.maximum(t, t0)
            out = out + f * np.maximum(overlap, 0.0) / dt
        return out

    # --- drawing --------------------------------------------------------------------------------
    def _draw(self, x: Array, mode: int, step: int, control: Array) -> np.ndarray | None:
        if self._renderer is None:
            render_mode = "rgb_array" if self.render_mode is None else self.render_mode
            self._renderer = HopperRenderer(render_mode, fps=self.metadata["render_fps"])
        p = self.model.params
        lo, hi = np.asarray(p.u_low), np.asarray(p.u_high)
        frac = (np.asarray(control, dtype=np.float64) - lo) / (hi - lo)
        r = float(x[4]) if mode == STANCE else p.r0
        return self._renderer.render(
            hip=(float(x[0]), float(x[1])), theta=float(x[2]), phi=float(x[3]), r=r, r0=p.r0,
            stance=mode == STANCE, hip_stiffness=float(frac[2]), leg_stiffness=float(frac[3]),
            control=float(np.clip(self.control_to_action(control)[0], -1, 1)),
        )  # fmt: skip


class HopperVSAVectorEnv(HybridTaskVectorEnv):
    """Native vector env of :class:`HopperVSAEnv`; see :class:`~vsa_envs.envs.vector.HybridTaskVectorEnv` (the same
    rules, pushes, miss cost and ``info`` keys as the single env: its rows)."""

    env_class = HopperVSAEnv


# ---------------------------------------------------------------------------------------------- drawing
class HopperRenderer:
    """Draws the one-legged hopper side on, the camera following the hip forward: the ground (with a tick every
    0.5 m, so the travel shows), the leg from the hip to the foot (its spring as a zigzag, compressed in stance,
    more orange when stiffer), the body as a bar through the hip at its angle, the foot (filled on the ground), two
    gauges on the right for the hip and leg stiffness commands as fractions of their ranges, and the hip torque
    command as a bar at the bottom."""

    def __init__(self, render_mode: str, fps: float, size: int = 500) -> None:
        from vsa_envs.envs.rendering import Canvas  # pygame is imported here, when a renderer is made

        self.canvas = Canvas(render_mode, fps, size, caption="vsa_envs hopper")

    def close(self) -> None:
        """Close the window, if one is open."""
        self.canvas.close()

    def render(
        self,
        hip: tuple[float, float],
        theta: float,
        phi: float,
        r: float,
        r0: float,
        stance: bool,
        hip_stiffness: float = 0.0,
        leg_stiffness: float = 0.0,
        control: float = 0.0,
    ) -> np.ndarray | None:
        """Draw one frame: the hip ``(x, y)`` (m), the leg and body angles from the downward vertical (rad, CCW
        positive), the leg length ``r`` and rest length ``r0`` (m), whether the foot is on the ground, the
        stiffness commands as fractions of their ranges, the hip torque command in [-1, 1]."""
        from vsa_envs.envs.rendering import CONTROL, GHOST, PIVOT, ROD, SOFT, STIFF, WHITE, control_bar

        pg, s = self.canvas.pg, self.canvas.size
        surf = pg.Surface((s, s))
        surf.fill(WHITE)
        span = 2.2 * r0  # metres across the frame
        scale = s / span
        cx = float(hip[0])  # the camera follows the hip
        ground = round(0.8 * s)

        def px(x: float, y: float) -> tuple[int, int]:
            return round(0.5 * s + (x - cx) * scale), round(ground - y * scale)

        pg.draw.line(surf, PIVOT, (0, ground), (s, ground), 2)
        first = math.floor((cx - span) / 0.5)
        for i in range(first, first + int(4 * span) + 3):  # ticks every 0.5 m
            tx = px(0.5 * i, 0.0)[0]
            if 0 <= tx < s:
                pg.draw.line(surf, GHOST, (tx, ground), (tx, ground + s // 40), 1)
        hx, hy = float(hip[0]), float(hip[1])
        sn, cs = math.sin(theta), math.cos(theta)
        foot = (hx + r * sn, hy - r * cs)
        # the leg: a rigid upper part, then the spring (a zigzag) to the foot
        upper = 0.35 * r0
        knee = (hx + upper * sn, hy - upper * cs)
        frac_l = min(max(float(leg_stiffness), 0.0), 1.0)
        colour = tuple(round(a + (b - a) * frac_l) for a, b in zip(SOFT, STIFF, strict=True))
        pg.draw.line(surf, ROD, px(hx, hy), px(*knee), max(3, s // 70))
        n, amp = 10, 0.04 * r0
        pts = []
        for i in range(n + 1):
            f = i / n
            off = 0.0 if i in (0, n) else (amp if i % 2 else -amp)
            pts.append(px(knee[0] + (foot[0] - knee[0]) * f + off * cs, knee[1] + (foot[1] - knee[1]) * f + off * sn))
        pg.draw.lines(surf, colour, False, pts, 1 + round(3 * frac_l))
        pg.draw.circle(surf, PIVOT, px(*foot), max(3, s // 80), 0 if stance else 1)
        # the body: a bar through the hip, perpendicular to its down-axis
        half = 0.3 * r0
        a = (hx - half * math.cos(phi), hy - half * math.sin(phi))
        b = (hx + half * math.cos(phi), hy + half * math.sin(phi))
        pg.draw.line(surf, CONTROL, px(*a), px(*b), max(5, s // 40))
        frac_h = min(max(float(hip_stiffness), 0.0), 1.0)
        hip_colour = tuple(round(a_ + (b_ - a_) * frac_h) for a_, b_ in zip(SOFT, STIFF, strict=True))
        pg.draw.circle(surf, hip_colour, px(hx, hy), max(4, s // 45), 1 + round(4 * frac_h))
        pg.draw.circle(surf, PIVOT, px(hx, hy), max(3, s // 90))
        # the stiffness gauges (hip, leg)
        for k, (frac, col) in enumerate(((frac_h, hip_colour), (frac_l, colour))):
            gauge = pg.Rect(round((0.88 + 0.05 * k) * s), round(0.08 * s), round(0.03 * s), round(0.4 * s))
            filled = gauge.copy()
            filled.height = round(gauge.height * frac)
            filled.bottom = gauge.bottom
            pg.draw.rect(surf, col, filled)
            pg.draw.rect(surf, PIVOT, gauge, 1)
        control_bar(pg, surf, control)
        return self.canvas.show(surf)
