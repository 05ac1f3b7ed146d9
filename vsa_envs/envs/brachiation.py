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
:func:`vsa_envs.tasks.brachiation_task`, :func:`~vsa_envs.tasks.brachiation_swingup_task` and
:func:`~vsa_envs.tasks.maccepa_brachiation_task`; what is assumed (weights, capture radius, grasp speed limit,
torque limit, servo bandwidth) is said in each class docstring.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from vsa_envs.envs.base import HybridTaskEnv, HybridTaskVectorEnv, make_params, positive
from vsa_envs.models.brachiation import (
    MACCEPABrachiator,
    MACCEPABrachiatorParams,
    TorqueBrachiator,
    TorqueBrachiatorParams,
)
from vsa_envs.models.hybrid import Array
from vsa_envs.sim.simulator import Event
from vsa_envs.tasks import brachiation_swingup_task, brachiation_task, maccepa_brachiation_task

__all__ = [
    "BrachiationEnv",
    "BrachiationSwingUpEnv",
    "BrachiationVSAEnv",
    "BrachiationVSAVectorEnv",
    "BrachiationSwingUpVectorEnv",
    "BrachiationVectorEnv",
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


class _BrachiationBase(HybridTaskEnv):
    """What the brachiation envs share: the observation features, the grasp rule and the drawing.

    Observation: the state (raw, physical units), then ``sin q1, cos q1, sin q2, cos q2``, the free gripper
    relative to the target bar ``(r_x - d_j, r_y - h_j)`` (m), then (MACCEPA) the mode one-hot, then the phase
    number, the time since the phase (the swing) started and the time. A grasp faster than
    ``params.max_grasp_speed`` fails (``info["failure"] = "grasp_too_fast"``); a swing that lasts twice its planned
    duration without a grasp is a ``"missed_switch"``.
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
    success_criterion = "every bar grasped (all the task's grasps reached, each slow enough to hold), no failure"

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

    def _init_torque_robot(self, model, task, substeps, switching, render_mode, max_episode_steps, param_ranges):
        """The base's constructor for paper 1's torque-driven robot (``self.max_torque`` set)."""
        super().__init__(
            model, task, control_scale=(self.max_torque,), substeps=substeps, switching=switching,
            render_mode=render_mode, max_episode_steps=max_episode_steps, param_ranges=param_ranges,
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

    ## Episode End

    Terminated with success at the last grasp; with a failure when a grasp is faster than
    ``max_grasp_speed`` (1 m/s, **assumed**), when a swing lasts ``2 T`` without a grasp, or the state leaves
    its range. The capture radius (the grasp distance) is 5 cm (**assumed**). ``gym.make`` adds a
    ``TimeLimit`` (a safety cap).

    The grasp fires at the gripper's closest approach to the bar inside the capture disc (``grasp_rule =
    "closest"``, **assumed**: the papers plan a fixed-time arrival at rest and state no grasp rule; see
    :meth:`vsa_envs.models.brachiation.TorqueBrachiator.guard`); the gripper cost is charged on the state
    there. On the planned motion that is within a step of ``T``: the OC agent's closed loop scores J = 0.006864
    against the planned 0.006933 (the closest approach is nearer the bar than the planned state at ``T``), and
    0.02164 against 0.02067 for a ladder of three bars. ``grasp_rule="disc"`` (on entering the disc) grasps
    about 0.1 s early while the gripper still moves at ~0.9 m/s (J = 88.5).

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
    ) -> None:
        if int(n_bars) != n_bars or n_bars < 1:
            raise ValueError(f"n_bars must be a positive integer, got {n_bars!r}")
        self.max_torque = positive(max_torque, "max_torque")
        base = TorqueBrachiatorParams(bars=(positive(bar_spacing, "bar_spacing"),) * int(n_bars), grasp_rule="closest")
        model = TorqueBrachiator(make_params(base, params))
        T = positive(T, "T")
        task = brachiation_task(model, T=T, dt=_grid_dt([T], dt), P_T=np.diag(P_T), R=R)
        self._init_torque_robot(model, task, substeps, switching, render_mode, max_episode_steps, param_ranges)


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
    ) -> None:
        self.max_torque = positive(max_torque, "max_torque")
        base = TorqueBrachiatorParams(bars=(positive(bar_spacing, "bar_spacing"),), grasp_rule="closest")
        model = TorqueBrachiator(make_params(base, params))
        T = positive(T, "T")
        task = brachiation_swingup_task(model, T=T, w_T=w_T, dt=_grid_dt([T], dt), P_T=np.diag(P_T), R=R)
        self._init_torque_robot(model, task, substeps, switching, render_mode, max_episode_steps, param_ranges)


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
    within 1 mm, see :func:`~vsa_envs.tasks.maccepa_brachiation_task`). ``info["cost_tracking"]`` holds the
    spring term.

    ## Starting State

    Hanging at rest, servos at 0: ``x0 = 0`` (**assumed**; paper 2 says "suspended posture").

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
    ) -> None:
        base = MACCEPABrachiatorParams(alpha=tuple(float(a) for a in alpha), grasp_rule="closest")
        model = MACCEPABrachiator(make_params(base, params))
        task = maccepa_brachiation_task(model, times=times, dt=positive(dt, "dt"), Q=np.diag(Q), R1=R1, R2=R2, w_T=w_T)
        lo, hi = np.array(model.params.u_low), np.array(model.params.u_high)
        big = 100.0  # raw angles, not wrapped (see _TORQUE_OBS)
        super().__init__(
            model, task, control_scale=(hi - lo) / 2, control_offset=(hi + lo) / 2, substeps=substeps,
            switching=switching, render_mode=render_mode, max_episode_steps=max_episode_steps,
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
