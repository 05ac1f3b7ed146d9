"""The generic hybrid-task env every robot of this package stands on.

A :class:`HybridTaskEnv` is built from three objects, as dm_control builds an environment from physics
and task:

* a **model** (:class:`~vsa_envs.models.HybridModel`): modes, vector fields, guards, jump maps;
* a **task** (:class:`~vsa_envs.tasks.PeriodicTrackingTask` or :class:`~vsa_envs.tasks.MultiPhaseTask`):
  the phases, the paper's cost (running cost, via-point costs at switches, terminal cost, ``w_T T``);
* the **simulator**: RK4 sub-steps with event location, so a switch happens at the instant its guard fires,
  inside the control step (:mod:`vsa_envs.envs.rows`: compiled where numba and the model's kernels are there,
  :attr:`HybridTaskEnv.compiled`; ``VSA_ENVS_NO_NUMBA=1`` turns the compiled path off for the process).

One implementation of the episode rules. The env's state is a batch of rows (:class:`~vsa_envs.envs.rows.Rows`)
and its rules are written once over that batch (:meth:`HybridTaskEnv._reset_rows`, :meth:`HybridTaskEnv._step_rows`):
the single env is the batch with one row, the native vector env (:class:`~vsa_envs.envs.vector.HybridTaskVectorEnv`)
the batch with ``num_envs`` rows, so the two give the same transitions. A robot's rules are hooks of the base, each
batched: :meth:`~HybridTaskEnv._robot_failures` (its failure predicate on the new states),
:meth:`~HybridTaskEnv._event_failure` (its verdict on an expected event), :meth:`~HybridTaskEnv._step_disturbance`
(scheduled forces) and :meth:`~HybridTaskEnv._robot_info`.

What the env adds to the physics is the Gymnasium contract: the action map (``u = clip(a, -1, 1) * control_scale``),
the observation (the state, the mode one-hot when the model has several modes, and the task's features), the
reward (minus the cost increment, so an episode's return is minus the planner's J), termination (the
task's last phase done, or a failure) and truncation (the time limit), events in ``info["events"]``,
disturbances, parameter overrides, rendering.

Events. With event-based switching every transition leaving the current mode is watched, in every phase, except
those the phase declares ``ignored`` (:class:`~vsa_envs.tasks.TaskPhase`; a ladder's grasps of the bars that are
not the next); one the phase does not expect (its own transition, or the task's ``final_transition`` in the last
phase) ends the episode as ``"unexpected_event"`` unless the phase ``allowed`` it. Several events in one control
step are handled in turn.

Starts. ``reset(options=...)`` takes a ``"state"``, model ``"params"`` and a start inside the task: its
``"phase"``, the clock ``"time"`` (a whole number of steps) and the ``"phase_time"`` already spent in the phase
(:meth:`HybridTaskEnv._parse_start`). From there the episode is the rest of the task's, under the same rules: an
episode started where another one passed (its state, phase and clock) is the rest of that episode, step for step.

Episode end (both switching modes):

* multi-phase task: a phase with a transition ends at its event (``switching="event"``, the model's
  guard) or at its scheduled instant ``T_{j+1}`` (``switching="time"``); the last phase ends
  ``duration`` after it started, at the first control step with ``t - t_start >= duration - dt / 2``, or at the
  event of the task's ``final_transition`` (e.g. the last grasp; the step's running cost is then charged up to
  the event only): ``terminated = True``, ``info["success"] = True``, and the final cost (terminal + ``w_T T``)
  is charged;
* failure (``terminated = True``, ``info["success"] = False``, the reason in ``info["failure"]``):
  ``"non_finite_state"`` / ``"state_out_of_range"`` (the step would leave ``|x| < state_bound``; the env keeps
  the last valid state), ``"zeno"`` (more events in one step than the simulator allows), ``"missed_switch"``
  (a phase lasted ``timeout_factor * duration`` without its event), ``"unexpected_event"`` (above; a periodic
  task has no phase sequence, its events are only reported), the robot's reason for rejecting an expected event
  (:meth:`HybridTaskEnv._event_failure`, e.g. a grasp too fast to hold), or the robot's own predicate on the
  state (:meth:`HybridTaskEnv._robot_failures`). Failing never pays: a failure charges the task's
  ``failure_cost`` where the task defines it (the missed via-points and the final cost at the state reached) and
  :meth:`HybridTaskEnv.failure_charge` (``info["cost_failure"]``): ``miss_cost`` per goal event not reached (at
  least one) plus ``failure_rate`` per second of the task's horizon left, each robot's values in its docstring;
* grace: a switch is on time up to ``timeout_factor`` times its phase's planned duration after the phase began
  (each robot states its own; a grasp at twice the swing time is not the task's swing), after that a miss;
* truncation: after ``max_episode_steps`` steps (see :class:`HybridTaskEnv`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from vsa_envs.costs import QuadraticRunningCost
from vsa_envs.envs.observation import ObservationLayout
from vsa_envs.envs.params import check_param_ranges, make_params, non_negative, positive
from vsa_envs.envs.rows import NonFiniteAction, PhysicsStep, RowPhysics, Rows, event_phase_starts, phase_table
from vsa_envs.models.hybrid import Array, HybridModel
from vsa_envs.sim import compiled as _compiled
from vsa_envs.sim.simulator import Event, HybridSimulator
from vsa_envs.tasks import MultiPhaseTask, PeriodicTrackingTask

__all__ = ["RESET_OPTIONS", "EpisodeStart", "HybridTaskEnv", "HybridTaskVectorEnv", "ObservationLayout", "StepRows",
           "make_params", "positive"]

#: the keys ``reset(options=...)`` accepts: the start state and the episode's model parameters, and a start inside the
#: task (:meth:`HybridTaskEnv._parse_start`): the phase, the clock and the time already spent in the phase
RESET_OPTIONS = ("state", "params", "phase", "time", "phase_time")
SWITCHING = ("event", "time")


@dataclass(slots=True)
class StepRows:
    """The outcome of one step of every row (:meth:`HybridTaskEnv._step_rows`), arrays ``(B,)``.

    Attributes:
        cost, cost_tracking, cost_control, cost_events, cost_failure: the step's cost and its parts (``info``
            keys; ``cost_failure`` is the failure charge, :meth:`HybridTaskEnv.failure_charge`, on failing rows).
        terminated, success: the episode ended, in success.
        failure: the reason of each failed row, else ``None`` (object).
        events: each row's events (object array of lists).
        time: the time at the end of the step (s).
        extra: the robot's ``info`` keys (:meth:`HybridTaskEnv._robot_info`): ``{key: (values (B,), mask (B,))}``.
        account: the step's accounting ``(9, B)`` whose rows ``cost``, ``cost_tracking``, ``cost_control``,
            ``cost_events``, ``cost_failure`` and ``time`` are (:data:`~vsa_envs.sim.compiled.N_ACCOUNT`).
    """

    cost: Array
    cost_tracking: Array
    cost_control: Array
    cost_events: Array
    cost_failure: Array
    terminated: np.ndarray
    success: np.ndarray
    failure: np.ndarray
    events: np.ndarray
    time: Array
    extra: dict[str, tuple[Array, Array]]
    account: Array


@dataclass(frozen=True)
class EpisodeStart:
    """Where episodes start inside their task (reset options ``"phase"``, ``"time"``, ``"phase_time"``;
    :meth:`HybridTaskEnv._parse_start`), one entry per row, arrays ``(R,)``.

    Attributes:
        phase: the task phase (int).
        step: the control step of the start (int; the clock is ``step * dt``).
        phase_time: the time already spent in the phase (s).
    """

    phase: np.ndarray
    step: np.ndarray
    phase_time: Array


# ---------------------------------------------------------------------------------------------- single env
class HybridTaskEnv(gym.Env[np.ndarray, np.ndarray]):
    """A Gymnasium env of a hybrid model and a task (see the module docstring for the episode rules).

    Subclasses (one per robot) build the model and the task and call ``super().__init__``; they may
    override :meth:`_make_model` (parameters -> model), the robot's rules (:meth:`_robot_failures`,
    :meth:`_event_failure`, :meth:`_step_disturbance`, :meth:`_robot_info`),
    :meth:`_draw` (rendering), the state features (:attr:`state_feature_names`, :meth:`_state_features`,
    :meth:`_state_feature_bounds`) and the task-feature hooks :meth:`_task_features`,
    :meth:`_task_feature_bounds` and :attr:`task_feature_names`.

    Args:
        model: the nominal model (its ``params`` is a frozen dataclass).
        task: what the episode scores; ``task.dt`` is the control step.
        control_scale: physical control per unit action, shape (m,): ``u = control_offset + clip(a, -1, 1) *
            control_scale``.
        control_offset: the physical control of action 0, shape (m,) (default 0): with it an action box maps
            onto any control box ``[offset - scale, offset + scale]``.
        substeps: RK4 sub-steps per control step.
        switching: ``"event"`` (the model's guards fire the switches, the truth) or ``"time"`` (the
            task's nominal schedule ``T_1..T_K``, what the planners optimise).
        render_mode: ``"rgb_array"``, ``"human"`` or ``None``.
        max_episode_steps: the env's own time limit; ``None``: the task's horizon for a periodic task
            (unless made by ``gym.make`` with the default horizon, where ``gym.make``'s ``TimeLimit``
            decides, so ``gym.make(id, max_episode_steps=M)`` works longer and shorter), and none for a
            multi-phase task (it terminates; ``gym.make`` adds the registered ``TimeLimit``).
        param_ranges: ``{field: (low, high)}``: draw those model parameters uniformly from
            ``np_random`` at every reset (domain randomisation); ``None``: off. JSON-safe.
        state_low, state_high: actuator limits on the state, shape (n,) (``-inf`` / ``inf`` where
            none): the env clamps the state into them after each step and rejects a start outside.
        state_bound: a state with ``|x| >= state_bound`` (Euclidean) ends the episode as a failure.
        state_obs_low, state_obs_high: observation bounds of the state components (the observation is
            clipped to them; the state is not).
        miss_cost: the failure charge per goal event not reached (once for a task without events); ``None``:
            the robot's :attr:`default_miss_cost` (:meth:`failure_charge`).
        failure_rate: the failure charge per second of the task's horizon left (``None``: the robot's
            :attr:`default_failure_rate`).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 100}
    #: the registered default time limit of the id this class serves (set by subclasses / registration)
    default_max_episode_steps: int | None = None
    #: the model-plant mismatches a robustness study applies (:class:`vsa_envs.wrappers.ParameterMismatch`):
    #: ``{family: parameter paths}``, each path a field of the params dataclass or a dotted path into a nested
    #: one (``"arm.m1"``; ``"*"`` runs over a tuple of parameter sets, ``"arm_sets.*.m1"``); a family's paths
    #: are scaled by one factor
    mismatch_parameters: Mapping[str, tuple[str, ...]] = {}
    #: the factors of a family other than the default +-10 / 20 % (e.g. a servo bandwidth of 20 -> 50 1/s)
    mismatch_factors: Mapping[str, tuple[float, ...]] = {}
    #: the failure charge per goal event not reached, and per second of the horizon left (:meth:`failure_charge`;
    #: each robot sets its own, above what its successes cost; 0 here: a plug-in robot chooses)
    default_miss_cost: float = 0.0
    default_failure_rate: float = 0.0
    #: the unit of the first coordinate's rate, which a push changes (:attr:`push_inertia`): ``"rad/s"`` for a
    #: joint, ``"m/s"`` for a position (the hopper's hip)
    push_units: str = "rad/s"

    def __init__(
        self,
        model: HybridModel,
        task: PeriodicTrackingTask | MultiPhaseTask,
        *,
        control_scale: Sequence[float],
        control_offset: Sequence[float] | None = None,
        substeps: int = 2,
        switching: str = "event",
        render_mode: str | None = None,
        max_episode_steps: int | None = None,
        param_ranges: Mapping[str, Sequence[float]] | None = None,
        state_low: Sequence[float] | None = None,
        state_high: Sequence[float] | None = None,
        state_bound: float = 1e6,
        state_obs_low: Sequence[float] | None = None,
        state_obs_high: Sequence[float] | None = None,
        miss_cost: float | None = None,
        failure_rate: float | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        if switching not in SWITCHING:
            raise ValueError(f"switching must be one of {SWITCHING}, got {switching!r}")
        if not isinstance(task, (PeriodicTrackingTask, MultiPhaseTask)):
            raise TypeError(f"task must be a PeriodicTrackingTask or a MultiPhaseTask, got {type(task).__name__}")
        if int(substeps) != substeps or substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
        self.render_mode = render_mode
        self.switching = switching
        n, m = model.state_dim, model.control_dim
        if task.state_dim != n:
            raise ValueError(f"the task is for a state of size {task.state_dim}, the model has {n}")
        self.task = task
        self.dt = float(task.dt)
        self._substeps = int(substeps)
        self._multiphase = isinstance(task, MultiPhaseTask)
        self._phases = task.phases
        self._phase_modes = np.array([ph.mode for ph in self._phases], dtype=np.int64)
        for j, ph in enumerate(self._phases):
            model.check_mode(ph.mode)
            if ph.running_cost.m != m or ph.running_cost.n != n:
                raise ValueError(f"phase {j}'s running cost is for (n, m) = ({ph.running_cost.n}, "
                                 f"{ph.running_cost.m}), the model has ({n}, {m})")
            if ph.transition is not None:
                tr = model.transitions[ph.transition]
                if tr.source != ph.mode or tr.target != self._phases[j + 1].mode:
                    raise ValueError(f"phase {j}: transition {tr.name!r} goes {tr.source} -> {tr.target}, "
                                     f"the task's phases go {ph.mode} -> {self._phases[j + 1].mode}")
            for k in (*ph.ignored, *ph.allowed):
                if not 0 <= k < len(model.transitions):
                    raise ValueError(f"phase {j}: transition {k} (ignored / allowed) is not one of the model's")
        # a model with switches, or a task with more than one phase, needs the phase bookkeeping
        self._hybrid = len(self._phases) > 1 or bool(model.transitions)
        self._nominal = model
        final = task.final_transition if self._multiphase else None
        self._table = phase_table(self._phases, model, final, self._multiphase)

        self.control_scale = np.array([positive(s, "control limit") for s in control_scale])
        if self.control_scale.shape != (m,):
            raise ValueError(f"control_scale must have {m} entries, got {len(self.control_scale)}")
        self.control_scale.flags.writeable = False
        self.control_offset = np.zeros(m) if control_offset is None else np.asarray(control_offset, dtype=np.float64)
        if self.control_offset.shape != (m,) or not np.isfinite(self.control_offset).all():
            raise ValueError(f"control_offset must be {m} finite numbers, got {control_offset!r}")
        self.control_offset.flags.writeable = False
        for ph in self._phases:  # the largest control cost must be finite, or rewards overflow
            with np.errstate(over="ignore", invalid="ignore"):
                big = np.abs(self.control_offset) + self.control_scale
                top = float(big @ ph.running_cost.R @ big)
            if not math.isfinite(top):
                raise ValueError(f"control_scale {self.control_scale} makes the control cost u^T R u overflow")

        self.state_low = np.full(n, -np.inf) if state_low is None else np.asarray(state_low, dtype=np.float64)
        self.state_high = np.full(n, np.inf) if state_high is None else np.asarray(state_high, dtype=np.float64)
        if self.state_low.shape != (n,) or self.state_high.shape != (n,) or np.any(self.state_low >= self.state_high):
            raise ValueError(f"state_low / state_high must be (n,) = ({n},) with low < high")
        self._state_bound_sq = positive(state_bound, "state_bound") ** 2
        self.miss_cost = non_negative(self.default_miss_cost if miss_cost is None else miss_cost, "miss_cost")
        self.failure_rate = non_negative(self.default_failure_rate if failure_rate is None else failure_rate,
                                          "failure_rate")
        self._param_ranges = check_param_ranges(model.params, param_ranges) if param_ranges else {}
        self._x0 = np.asarray(task.initial_state(), dtype=np.float64)
        self._check_state(self._x0, "the task's initial state")
        self._check_model(model)

        # episode length
        if max_episode_steps is not None:
            max_episode_steps = int(max_episode_steps)
            if max_episode_steps < 1:
                raise ValueError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
        self._max_steps_arg = max_episode_steps
        horizon = task.n_steps
        if horizon < 1:
            raise ValueError(f"the task's horizon is {task.horizon} s, shorter than one step of {self.dt} s")
        self.max_episode_steps = max_episode_steps if max_episode_steps is not None else horizon
        self._n_steps = horizon
        self._t_end = task.horizon  # the failure charge's horizon: the planned end of the task (s)
        # the time rules of each phase (s since it started): the last phase's duration ran (success, where time
        # ends it), a phase's timeout ran (a missed switch), and the earlier of the two
        P = len(self._phases)
        self._finish_after = np.array([ph.duration - 0.5 * self.dt if self._multiphase and self._ends_by_time(j)
                                       else np.inf
                                       for j, ph in enumerate(self._phases)])
        self._timeout_after = np.array([task.timeout_factor * ph.duration if self._multiphase else np.inf
                                        for ph in self._phases])
        self._late_after = np.minimum(self._finish_after, np.nextafter(self._timeout_after, np.inf))
        assert self._late_after.shape == (P,)
        self._final_cost_on = not self._multiphase and bool(np.any(task.P_T))
        self._own_limit: int | None = None  # resolved at the first reset (needs self.spec)

        # the switching schedule of switching="time": absolute instants T_1..T_K and their transitions
        self._schedule = tuple(
            (float(t), int(ph.transition)) for t, ph in zip(np.cumsum(task.durations if self._multiphase
                                                                       else [task.horizon])[:-1],
                                                            self._phases[:-1], strict=True)
        )

        # observation: [state part, state features, mode one-hot (several modes only), task features]
        if state_obs_low is None or state_obs_high is None:
            big = np.float32(np.finfo(np.float32).max)
            state_obs_low = np.full(n, -big) if state_obs_low is None else state_obs_low
            state_obs_high = np.full(n, big) if state_obs_high is None else state_obs_high
        self._n_modes_obs = model.n_modes if model.n_modes > 1 else 0
        self._n_extra = len(self.state_feature_names)
        if not self._multiphase:  # the reference tabulated over the episode: observation and cost share it
            self._tabulate_reference(self.max_episode_steps + 1)
        f_low, f_high = self._task_feature_bounds()
        e_low, e_high = self._state_feature_bounds()
        low = np.concatenate([state_obs_low, e_low, np.zeros(self._n_modes_obs), f_low]).astype(np.float32)
        high = np.concatenate([state_obs_high, e_high, np.ones(self._n_modes_obs), f_high]).astype(np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(m,), dtype=np.float32)
        self._obs_low, self._obs_high = low.astype(np.float64), high.astype(np.float64)
        mode_names = tuple(f"mode_{name}" for name in model.mode_names) if self._n_modes_obs else ()
        self.observation_names = (*model.state_names, *self.state_feature_names, *mode_names, *self.task_feature_names)
        self.observation_layout = self._make_layout(n)

        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.dt))}
        self._renderer: Any = None
        self._needs_reset = True
        self._physics: RowPhysics | None = None
        self._robot_rules = type(self)._robot_failures is not HybridTaskEnv._robot_failures
        self._disturbance_hook = type(self)._step_disturbance is not HybridTaskEnv._step_disturbance
        self._own_task_features = type(self)._task_features is not HybridTaskEnv._task_features
        # the cost's reference, tabulated by step index (a periodic task's quadratic cost with a reference)
        self._uses_reference = (not self._multiphase and isinstance(self._phases[0].running_cost, QuadraticRunningCost)
                                and self._phases[0].running_cost.reference is not None)
        # when a row's step needs the episode's rules beyond its accounting, s since its phase began: the time rules
        # (a multi-phase task), the final cost (a periodic task's last step, where it has one)
        self._attend_after = (self._late_after.copy() if self._multiphase else
                              np.array([self._n_steps * self.dt if self._final_cost_on else np.inf]))
        self._no_features = np.zeros((1, 0))
        self.compiled = self.compiled_available  # builds the physics
        self._rows = self._new_rows(1)

    # --- the physics ------------------------------------------------------------------------------------
    @property
    def compiled_available(self) -> bool:
        """Whether this env can step compiled: numba is importable (and ``VSA_ENVS_NO_NUMBA`` is not set) and the
        model's simulation methods are its kernels (:func:`~vsa_envs.models.hybrid.runs_kernels`)."""
        return HybridSimulator.compiles(self._nominal)

    @property
    def compiled(self) -> bool:
        """Whether the env's step runs compiled (default: where available); assign ``False`` to run the same step
        as Python on the model's methods (debugging, or a check of the kernels against the methods), ``True`` to
        switch back (``ValueError`` where unavailable)."""
        return self._physics is not None and self._physics.compiled

    @compiled.setter
    def compiled(self, value: bool) -> None:
        if value and not self.compiled_available:
            raise ValueError(f"no compiled step for {type(self).__name__}: numba is not importable, VSA_ENVS_NO_NUMBA "
                             f"is set, or {type(self._nominal).__name__} has no kernels")
        timed = self.switching == "time" and self._hybrid
        self._physics = RowPhysics(self._nominal, self._phases, self._table, self.dt, self._substeps,
                                   self.control_scale, self.control_offset, self.state_low, self.state_high,
                                   self._state_bound_sq, compiled=bool(value), attend_after=self._attend_after,
                                   schedule=self._grid_schedule() if timed else None)
        rows = self.__dict__.get("_rows")
        if rows is not None:
            rows.constants = self._physics.constants_of(rows.models)

    def _grid_schedule(self) -> Array:
        """The switches of ``switching="time"``, ``[T_j, transition]`` rows ``(P - 1, 2)``, each ``T_j`` within
        round-off of a step's end (``|T_j - (k + 1) dt| <= 1e-9 max(1, (k + 1) dt)``) put exactly there, as the
        step computes it (``k dt + dt``), so that it fires in that step."""
        dt = self.dt
        rows = []
        for T, tr in self._schedule:
            for k in (math.floor(T / dt) - 1, math.floor(T / dt), math.floor(T / dt) + 1):
                end = k * dt + dt
                if k >= 0 and abs(T - end) <= 1e-9 * max(1.0, abs(end)):
                    T = end
                    break
            rows.append((T, tr))
        return np.array(rows, dtype=np.float64).reshape(-1, 2)

    # --- the batch of episodes: the rules, once ---------------------------------------------------------
    def _new_rows(self, B: int) -> Rows:
        """``B`` episodes at the default start with the nominal model (before any reset)."""
        n, m = self._x0.size, self.control_scale.size
        models = [self._nominal] * B
        rows = Rows(
            x=np.tile(self._x0, (B, 1)), mode=np.full(B, self._phases[0].mode, dtype=np.int64),
            step=np.zeros(B, dtype=np.int64), phase=np.zeros(B, dtype=np.int64), phase_t0=np.zeros(B),
            x_start=np.tile(self._x0, (B, 1)), disturbance=np.zeros((B, self._nominal.disturbance_dim)),
            last_control=np.zeros((B, m)), done=np.zeros(B, dtype=bool), success=np.zeros(B, dtype=bool),
            models=models, constants=None,
        )  # fmt: skip
        rows.constants = self._physics.constants_of(models)
        assert rows.x.shape == (B, n)
        return rows

    def _reset_rows(self, rows: Rows, which: np.ndarray, x: Array, params: Sequence[Any],
                    start: EpisodeStart | None = None) -> None:
        """Start new episodes in the rows ``which`` (indices ``(R,)``) at the states ``x (R, n)`` with the parameter
        dataclasses ``params`` (length ``R``; ``None``: nominal), at the task's beginning or inside it (``start``,
        arrays ``(R,)``: :meth:`_parse_start`). A row's model is rebuilt when its parameters change; rows with equal
        parameters share one model."""
        changed = False
        for i, b in enumerate(which.tolist()):
            p = params[i]
            if p is None or p == self._nominal.params:
                model = self._nominal
            elif rows.models[b] is not self._nominal and rows.models[b].params == p:
                model = rows.models[b]
            else:
                model = next((mdl for mdl in rows.models if mdl.params == p), None) or self._model_of(p)
            if model is not rows.models[b]:
                rows.models[b] = model
                changed = True
        if changed or rows.constants is None:
            rows.constants = self._physics.constants_of(rows.models)
        rows.x[which] = x
        rows.x_start[which] = x
        if start is None:
            rows.mode[which] = self._phases[0].mode
            rows.step[which] = 0
            rows.phase[which] = 0
            rows.phase_t0[which] = 0.0
        else:
            rows.mode[which] = self._phase_modes[start.phase]
            rows.step[which] = start.step
            rows.phase[which] = start.phase
            rows.phase_t0[which] = start.step * self.dt - start.phase_time
        rows.disturbance[which] = 0.0
        rows.last_control[which] = 0.0
        rows.done[which] = False
        rows.success[which] = False

    def _check_actions(self, actions: Any, shape: tuple[int, ...]) -> Array:
        """``actions`` as float64 of exactly ``shape`` (``(m,)`` or ``(B, m)``), real, as ``(B, m)``; a ``ValueError``
        otherwise (the physics checks that they are finite: :class:`~vsa_envs.envs.rows.NonFiniteAction`)."""
        a = actions
        if not (type(a) is np.ndarray and a.dtype.kind == "f"):
            if np.iscomplexobj(a):
                raise ValueError(f"action must be real, got {actions!r}")
            try:
                a = np.asarray(a, dtype=np.float64)
            except (TypeError, ValueError) as e:
                raise ValueError(f"action must be an array of numbers, got {actions!r}") from e
        if a.shape != shape:
            raise ValueError(f"action must have shape {shape}, got {a.shape}")
        a = np.ascontiguousarray(a, dtype=np.float64)
        return a if a.ndim == 2 else a.reshape(1, -1)

    def _step_rows(self, rows: Rows, actions: Any) -> StepRows:
        """One control step of every row of ``rows`` (in place): the physics with the generic accounting (the cost
        terms, the clock), then, where a row needs them (events, a failed step, a time rule, a robot's rules), the
        task's phase bookkeeping, the robot's rules, success, failure and their costs. The rows' ``done`` flags are
        set (autoreset is the caller's)."""
        B, dt = rows.x.shape[0], self.dt
        A = self._check_actions(actions, self.action_space.shape if B == 1 and self._rows is rows
                                else (B, *self.action_space.shape))
        W = self._step_disturbance(rows, rows.step * dt) if self._disturbance_hook else rows.disturbance
        try:
            ph = self._physics.step(rows, A, W, self.cost_reference)
            if ph is None:  # a step beyond the tabulated reference (a longer episode): extend it
                self._x_ref_row(rows.step)
                ph = self._physics.step(rows, A, W, self.cost_reference)
        except NonFiniteAction:
            raise ValueError(f"action must be finite, got {actions!r}") from None
        F = ph.account
        success = np.zeros(B, dtype=bool)
        failed = ph.failed
        if ph.attention or self._robot_rules:
            failed = self._episode_rules(rows, ph, W, success)
        terminated = success | failed
        rows.x, rows.mode, rows.last_control = ph.x, ph.mode, ph.u
        rows.done, rows.success = terminated, success
        extra_info = self._robot_info(rows, ph.events, ph.n_events, success) if self._robot_info_keys else {}
        return StepRows(cost=F[_compiled.F_COST], cost_tracking=F[_compiled.F_COST_TRACKING],
                        cost_control=F[_compiled.F_COST_CONTROL], cost_events=F[_compiled.F_COST_EVENTS],
                        cost_failure=F[_compiled.F_COST_FAILURE], terminated=terminated, success=success,
                        failure=ph.failure, events=ph.events, time=F[_compiled.F_T1], extra=extra_info, account=F)

    def _episode_rules(self, rows: Rows, ph: PhysicsStep, W: Array, success: np.ndarray) -> np.ndarray:
        """The rules of a step beyond its accounting, on every row: the task's phase bookkeeping of the events, the
        robot's rules, the time rules (the last phase's duration, a phase's timeout), the final cost, the failures
        and their charges; into ``ph``'s accounting (the events' cost and the failure charge, added to the cost),
        ``ph.failure``, ``success`` and the rows' phases (in place). Returns where a row failed."""
        dt = self.dt
        F = ph.account
        failure, events, failed = ph.failure, ph.events, ph.failed
        k1 = rows.step  # (advanced by the physics)
        t, t1 = F[_compiled.F_T0], F[_compiled.F_T1]
        extra, charge = F[_compiled.F_COST_EVENTS], F[_compiled.F_COST_FAILURE]
        tracking, control = ph.tracking, ph.control
        phase, phase_t0 = rows.phase, rows.phase_t0  # updated in place below
        rescaled = False
        flagged = ph.attention > 0  # (else only the robot's rules: no events, no failed step, no time rule)
        if self._multiphase and flagged:
            for b in np.flatnonzero(ph.n_events) if ph.n_events.any() else ():
                if failure[b] is None:
                    phase[b], phase_t0[b], extra[b], failure[b], success[b] = self._phase_events(
                        int(phase[b]), float(phase_t0[b]), events[b], rows.models[b])
                    failed[b] = failure[b] is not None
                    if success[b]:  # the final event ends the movement inside the step: its running cost stops there
                        frac = min(max((phase_t0[b] - t[b]) / dt, 0.0), 1.0)
                        tracking[b], control[b] = tracking[b] * frac, control[b] * frac
                        rescaled = True
        if rescaled:
            _compiled.cost_parts_batch(F, dt)
        open_ = ~(failed | success)
        if self._robot_rules and open_.any():
            fell = self._robot_failures(rows, ph, W, open_, failure)
            if fell is not None and fell.any():
                failed = failed | fell
                open_ &= ~fell
                flagged = True
        if not flagged:
            return failed
        if self._multiphase:
            task = self.task
            elapsed = t1 - phase_t0
            late = open_ & (elapsed >= self._late_after[phase])  # the phase's duration ran, or its timeout
            if late.any():
                for b in np.flatnonzero(late):
                    j, e = int(phase[b]), float(elapsed[b])
                    if e >= self._finish_after[j]:  # the last phase's duration ran: success
                        success[b] = True
                        extra[b] += task.final_cost(ph.x[b], float(t1[b])) + task.phase_time_cost(j, e)
                    elif e > self._timeout_after[j]:
                        failure[b], failed[b] = "missed_switch", True
                open_ &= ~late
            if failed.any():
                for b in np.flatnonzero(failed):
                    j = int(phase[b])
                    extra[b] += task.failure_cost(ph.x[b], j, float(t1[b])) + task.phase_time_cost(j, float(elapsed[b]))
        elif self._final_cost_on:
            for b in np.flatnonzero(open_ & (k1 == self._n_steps)):
                extra[b] += self.task.final_cost(ph.x[b], float(t1[b]), rows.x_start[b])
        if failed.any():
            charge[failed] = self.failure_charge(phase[failed], t1[failed])
        cost = F[_compiled.F_COST]
        cost += extra
        cost += charge
        return failed

    def _phase_events(
        self, phase: int, t0: float, events: Sequence[Event], model: HybridModel
    ) -> tuple[int, float, float, str | None, bool]:
        """The task's bookkeeping of ``events`` from ``phase`` (started at ``t0``) of a row with ``model``: each
        expected switch ends its phase, charging its via-point cost ``psi_j(x(T_j^-))`` (paper 2 eq. 12) and its time
        cost; the task's ``final_transition`` in the last phase ends the episode with the final cost on the pre-event
        state; an event the phase ``allowed`` is reported only; any other event, or one :meth:`_event_failure`
        rejects, is a failure. Returns ``(phase, t0, cost, failure or None, success)``."""
        task, extra = self.task, 0.0
        last = len(self._phases) - 1
        for ev, start in zip(events, event_phase_starts(t0, list(events)), strict=True):
            ph = self._phases[phase]
            final = phase == last and ev.transition == task.final_transition and ev.transition is not None
            if ph.transition != ev.transition and not final:
                if ev.transition in ph.allowed:
                    continue
                return phase, t0, extra, "unexpected_event", False
            reason = self._event_failure(ev, start, model)
            if reason is not None:
                return phase, t0, extra, reason, False
            extra += task.phase_time_cost(phase, float(ev.time) - t0)
            if final:
                # the episode ends at the event: t0 returns its time (the running cost stops there)
                return phase, float(ev.time), extra + task.final_cost(ev.state_before, float(ev.time)), None, True
            if ph.via_cost is not None:
                extra += float(ph.via_cost.cost(ev.state_before))
            phase, t0 = phase + 1, float(ev.time)
        return phase, t0, extra, None, False

    def _observe_rows(self, rows: Rows) -> np.ndarray:
        """The observations of the rows, float32 ``(B, d)``."""
        return self._observe(rows.x, rows.mode, rows.step, rows.phase, rows.phase_t0)

    @property
    def cost_reference(self) -> Array | None:
        """The running cost's reference tabulated by step index ``(R, n)``, or ``None`` (no reference)."""
        return self._x_ref_table if self._uses_reference else None

    # --- hooks for robots -------------------------------------------------------------------------------
    def _make_model(self, params: Any) -> HybridModel:
        """The model of parameter dataclass ``params`` (default: the nominal model's class)."""
        return type(self._nominal)(params)

    def _model_of(self, params: Any) -> HybridModel:
        """:meth:`_make_model` checked: finite dynamics at the start, and a ``ValueError`` naming the changed fields
        where the model's derived quantities overflow on them."""
        try:
            model = self._make_model(params)
        except ArithmeticError as e:
            nominal = self._nominal.params
            changed = [f.name for f in dataclasses.fields(params)
                       if getattr(params, f.name) != getattr(nominal, f.name)]
            raise ValueError(f"params {changed} out of range for {type(self._nominal).__name__} ({e})") from e
        self._check_model(model)
        return model

    def _robot_failures(self, rows: Rows, step: PhysicsStep, w: Array, which: np.ndarray,
                        failure: np.ndarray) -> np.ndarray | None:
        """The robot's own failure predicate on the step's new states (a fall, a miss), batched: set ``failure[b]``
        (object ``(B,)``) to a reason for the rows ``which (B,)`` (bool: not failed nor succeeded so far) that fail,
        and return where it did (bool ``(B,)``, or ``None`` for none). ``step`` holds the controls applied, the new
        states and modes, the events; ``w (B, n_w)`` the generalised forces of the step; ``rows`` the rows with their
        phases already advanced past the step's events (their models in ``rows.models``)."""
        return None

    def _event_failure(self, event: Event, phase_start: float, model: HybridModel) -> str | None:
        """The robot's verdict on an expected event (e.g. a grasp too fast to hold): a reason, or ``None``.
        ``phase_start``: when the phase the event ends started (s); ``model``: the row's model."""
        return None

    def _step_disturbance(self, rows: Rows, t: Array) -> Array:
        """The generalised forces held over the step from times ``t (B,)``: ``(B, n_w)`` (default the rows'
        :attr:`disturbance`; a robot adds scheduled pushes)."""
        return rows.disturbance

    def failure_charge(self, phase: Any, t: Any) -> Array:
        """What a failure in task phase ``phase`` at time ``t`` (s; arrays ``(R,)`` or scalars) is charged on top of
        the step's cost and the task's ``failure_cost`` (the missed via-points at the state reached): ``miss_cost``
        per goal event not reached (at least one: a tracking task's failure misses the task) plus ``failure_rate``
        per second of the task's horizon left, ``miss_cost * max(n_goal - reached, 1) + failure_rate *
        max(T - t, 0)``. So a failure never pays: it costs more than the robot's successes (each robot's defaults
        are set above them, and above its zero-action episode), and failing earlier costs more."""
        n_goal = self.n_goal_events
        missed = np.maximum(n_goal - np.minimum(phase, n_goal), 1)
        return self.miss_cost * missed + self.failure_rate * np.maximum(self._t_end - np.asarray(t, dtype=float), 0.0)

    #: the keys :meth:`_robot_info` adds to ``info`` (none by default)
    _robot_info_keys: tuple[str, ...] = ()

    def _robot_info(self, rows: Rows, events: np.ndarray, n_events: np.ndarray,
                    success: np.ndarray) -> dict[str, tuple[Array, Array]]:
        """The robot's ``info`` keys after a step (``rows`` updated; ``events``, ``n_events``, ``success`` of the step,
        ``(B,)``): ``{key: (values (B,), mask (B,))}``."""
        return {}

    #: names of the robot's features of the state, after the raw state in the observation (e.g. ``sin q``)
    state_feature_names: tuple[str, ...] = ()

    def _state_feature_bounds(self) -> tuple[Array, Array]:
        """Bounds of the state features (:attr:`state_feature_names`)."""
        return np.zeros(0), np.zeros(0)

    def _state_features(self, x: Array, phase: Any) -> Array:
        """The robot's features ``(..., e)`` of states ``x (..., n)`` in task phases ``phase`` (int or ``(B,)``):
        e.g. angles as sin / cos, the gripper relative to the phase's target. None by default."""
        return np.zeros(x.shape[:-1] + (0,))

    @property
    def task_feature_names(self) -> tuple[str, ...]:
        """Names of the task features at the end of the observation."""
        if self._multiphase:
            return ("phase", "phase_time", "time")
        return ("sin_phase", "cos_phase", "y_ref", "ydot_ref")

    def _task_feature_bounds(self) -> tuple[Array, Array]:
        """Bounds of the task features."""
        if self._multiphase:
            t_max = self.task.timeout_factor * self.task.horizon + self.dt
            return np.zeros(3), np.array([max(1, self.task.n_phases - 1), t_max, t_max])
        return self.task.feature_bounds()

    def _task_features(self, step: Any, phase: Any, phase_time: Any) -> Array:
        """Task features ``(..., f)`` at step indices ``step`` (int or ``(B,)``), in phases ``phase`` (int or
        ``(B,)``), at times since the phase started ``phase_time`` (s, float or ``(B,)``): those of the observation
        (:func:`~vsa_envs.sim.compiled.task_features_rows`)."""
        shape = np.broadcast_shapes(np.shape(step), np.shape(phase), np.shape(phase_time))
        k, j, pt = (np.ascontiguousarray(np.broadcast_to(v, shape), dtype=d).reshape(-1)
                    for v, d in ((step, np.int64), (phase, np.int64), (phase_time, np.float64)))
        out = np.empty((k.size, len(self.task_feature_names)))
        ref = self._ref_table if not self._multiphase else self._no_features
        while _compiled.task_features_rows(k, j, pt, self.dt, self._multiphase, ref, out) < 0:
            self._tabulate_reference(2 * int(k.max()) + 2)  # past the end of the table (a longer episode)
            ref = self._ref_table
        return out.reshape(shape + (out.shape[1],))

    def _tabulate_reference(self, rows: int) -> None:
        """Tabulate the periodic reference at steps ``0 .. rows - 1``: the features ``[sin phi, cos phi, y, y']``
        (``_ref_table``) and the full reference state (``_x_ref_table``), both read by step index."""
        t_grid = np.arange(rows) * self.dt
        self._ref_table = np.ascontiguousarray(self.task.features(t_grid), dtype=np.float64)
        self._x_ref_table = np.ascontiguousarray(self.task.x_ref_full(t_grid), dtype=np.float64)

    def _x_ref_row(self, k: Any) -> Array:
        """The reference state at step(s) ``k`` (int or ``(B,)``) from the table (extended as needed)."""
        top = int(k.max()) if isinstance(k, np.ndarray) else int(k)
        if top >= len(self._x_ref_table):
            self._tabulate_reference(2 * top + 2)
        return self._x_ref_table[k]

    def _make_layout(self, n: int) -> ObservationLayout:
        k0 = n + self._n_extra
        k = k0 + self._n_modes_obs
        modes = tuple(range(k0, k)) if self._n_modes_obs else None
        if self._multiphase:
            return ObservationLayout(tuple(range(n)), modes, phase=k, phase_time=k + 1)
        return ObservationLayout(tuple(range(n)), modes, periodic_phase=(k, k + 1))

    def _draw(self, x: Array, mode: int, step: int, control: Array) -> np.ndarray | None:
        """Draw one frame (``render_mode`` ``"rgb_array"``: a uint8 (H, W, 3) array). Robots override."""
        raise NotImplementedError(f"{type(self).__name__} has no drawing")

    # --- checks ---------------------------------------------------------------------------------------
    def _check_state(self, x: Array, what: str) -> None:
        if not np.isfinite(x).all():
            raise ValueError(f"{what} must be finite, got {x!r}")
        with np.errstate(over="ignore"):
            sq = float(np.einsum("...i,...i->...", x, x).max())
        if not sq < self._state_bound_sq:
            raise ValueError(f"{what} is out of range: |x| must stay below {math.sqrt(self._state_bound_sq):g}")
        lo, hi = self.state_low, self.state_high
        if np.any(x < lo) or np.any(x > hi):
            bad = [self._nominal.state_names[i] for i in range(lo.size)
                   if np.any(x[..., i] < lo[i]) or np.any(x[..., i] > hi[i])]
            raise ValueError(f"{what}: {bad} outside the actuator limits [{lo}, {hi}]")

    def _check_model(self, model: HybridModel) -> None:
        """The model's vector field at the start, at zero and full control, must be finite."""
        x0 = self._x0
        for u in (self.control_offset, self.control_offset + self.control_scale):
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                finite = np.isfinite(model.f(self._phases[0].mode, x0, u)).all()
            if not finite:
                raise ValueError(f"the parameters {model.params!r} give non-finite dynamics at the initial state")

    # --- public attributes (row 0: the single env) --------------------------------------------------------
    @property
    def model(self) -> HybridModel:
        """The model of the current episode (a reset option ``"params"`` replaces it for that episode)."""
        return self._rows.models[0]

    @property
    def nominal_model(self) -> HybridModel:
        """The model built from the constructor's parameters (what ``reset`` returns to without ``"params"``)."""
        return self._nominal

    @property
    def simulator(self) -> HybridSimulator:
        """A simulator of the current episode's model (the env's step, one system at a time)."""
        return self._physics.simulator_of(self._rows.models[0])

    @property
    def state(self) -> Array:
        """The plant state, physical units, float64 (a copy)."""
        return self._rows.x[0].copy()

    @property
    def step_index(self) -> int:
        return int(self._rows.step[0])

    @property
    def t(self) -> float:
        """Time of the current state (s), ``step_index * dt``."""
        return self.step_index * self.dt

    @property
    def mode(self) -> int:
        return int(self._rows.mode[0])

    @property
    def phase(self) -> int:
        """Index of the task phase the episode is in."""
        return int(self._rows.phase[0])

    @property
    def phase_start_time(self) -> float:
        """Time (s) the current phase started: the event's instant, the scheduled ``T_j``, or a start's ``time -
        phase_time`` (reset options)."""
        return float(self._rows.phase_t0[0])

    @property
    def physics(self) -> RowPhysics:
        """The physics of a step (:class:`~vsa_envs.envs.rows.RowPhysics`: compiled or numpy), for benchmarks."""
        return self._physics

    @property
    def rows(self) -> Rows:
        """The episode's batched state (:class:`~vsa_envs.envs.rows.Rows`, one row); the env owns it."""
        return self._rows

    def reference_row(self, k: Any) -> Array:
        """The periodic task's reference state at step(s) ``k`` (int or ``(B,)``): ``(..., n)``."""
        return self._x_ref_row(k)

    @property
    def last_control(self) -> Array:
        """The physical control applied in the last step, ``(m,)`` (zeros after a reset; a copy)."""
        return self._rows.last_control[0].copy()

    @property
    def initial_state(self) -> Array:
        """The default starting state ``x0`` (a copy)."""
        return self._x0.copy()

    @property
    def n_goal_events(self) -> int:
        """Events the task must reach for success: its phase switches, plus the final event where one ends it
        (a ladder of ``K`` bars: ``K`` grasps); 0 for a single-phase task ended by time (tracking)."""
        if not self._multiphase:
            return 0
        return len(self._phases) - 1 + (self.task.final_transition is not None and self.switching == "event")

    def events_reached(self, success: bool) -> int:
        """Of :attr:`n_goal_events`, how many the episode has reached: all of them after a success, else the
        phases completed so far (a grasp that failed, e.g. too fast, does not count)."""
        return self.n_goal_events if success else min(self.phase, self.n_goal_events)

    @property
    def push_inertia(self) -> float:
        """The inertia (kg m^2) felt by a generalised force on the first coordinate at the start: a pulse of
        impulse ``P`` (N m s) on it changes that coordinate's rate by about ``P / push_inertia`` (what sizes a
        robustness study's pushes). Default: the params' ``inertia`` (a pendulum), else 1."""
        return float(getattr(self.nominal_model.params, "inertia", 1.0))

    def observe_state(self, x: Any) -> np.ndarray:
        """The observation the env would emit now if its plant state were ``x (n,)`` (same mode, step, phase and
        clock): what a sensor that measures ``x`` reports. :class:`vsa_envs.wrappers.ObservationNoise` uses it, so
        that the features derived from the state (``sin q``, the gripper relative to the bar) see the noise."""
        r = self._rows
        x = np.asarray(x, dtype=np.float64).reshape(r.x.shape)
        return self._observe(x, r.mode, r.step, r.phase, r.phase_t0)[0]

    @property
    def coordinate_indices(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """State indices ``(q, q')`` of the generalised coordinates and their rates: what a perturbed start
        moves (training starts of :mod:`baselines.train`, the comparison's seeded starts). Default: the task's
        ``tracked`` pair where it has one (a tracking task), else the first and the second half of the state
        (a mechanical state ``[q, q']``); robots with other states (actuator states) override it."""
        tracked = getattr(self.task, "tracked", None)
        if tracked is not None:
            return (int(tracked[0]),), (int(tracked[1]),)
        n = self._x0.shape[0] // 2
        return tuple(range(n)), tuple(range(n, 2 * n))

    @property
    def disturbance(self) -> Array:
        """An external generalised force in the model's coordinates, shape ``(model.disturbance_dim,)``
        (``model.disturbance_names``), held over the next step: it enters the dynamics only
        (``x' = f(x, u) + model.disturbance_field(mode, x, w)``), not the cost and not the actuator limits.
        Zeros after every reset; a wrapper sets it before ``step`` and clears it afterwards."""
        return self._rows.disturbance[0]

    @disturbance.setter
    def disturbance(self, value: Any) -> None:
        d = np.array(value, dtype=np.float64)
        shape = self._rows.disturbance.shape[1:]
        if d.shape != shape or not np.isfinite(d).all():
            raise ValueError(f"disturbance must be finite with shape {shape} "
                             f"({self._nominal.disturbance_names}), got {value!r}")
        self._rows.disturbance[0] = d

    def action_to_control(self, action: Any) -> Array:
        """The physical control the env applies for ``action (..., m)``:
        ``control_offset + clip(a, -1, 1) * control_scale``."""
        a = np.asarray(action, dtype=np.float64)
        return self.control_offset + np.minimum(np.maximum(a, -1.0), 1.0) * self.control_scale

    def control_to_action(self, control: Any) -> Array:
        """The action of the physical control ``control (..., m)``: ``(u - control_offset) / control_scale``
        (not clipped)."""
        return (np.asarray(control, dtype=np.float64) - self.control_offset) / self.control_scale

    # --- Gymnasium API (one row) --------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        state, params = self._parse_options(options, ((self._x0.size,),))
        start = self._parse_start(options, 1)
        p = self._episode_params(params, self.np_random)
        x = self._x0 if state is None else state
        self._reset_rows(self._rows, np.zeros(1, dtype=np.int64), x[None], [p], start)
        self._needs_reset = False
        if self._own_limit is None:
            self._own_limit = self._resolve_limit()
        if self.render_mode == "human":
            self.render()
        return self._observe_rows(self._rows)[0], {}

    def _resolve_limit(self) -> int:
        """The step count at which the env truncates by itself (0: never, a ``TimeLimit`` decides)."""
        if self._max_steps_arg is not None:
            return self._max_steps_arg
        if self._multiphase:
            return 0  # it terminates (success, or a failure such as a missed switch)
        made = self.spec is not None and self.default_max_episode_steps is not None
        if made and self.task.n_steps == self.default_max_episode_steps:
            return 0  # gym.make's TimeLimit (the registered default or the caller's max_episode_steps)
        return self.task.n_steps

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise gym.error.ResetNeeded("Cannot call env.step() before calling env.reset()")
        rows = self._rows
        if rows.done[0]:
            gym.logger.warn("step() called after the episode terminated; call reset() first")
        out = self._step_rows(rows, action)
        info = self._info_of(out, 0)
        if self.render_mode == "human":
            self.render()
        limit = self._own_limit
        truncated = limit is not None and 0 < limit <= int(rows.step[0])
        return self._observe_rows(rows)[0], -info["cost"], bool(out.terminated[0]), truncated, info

    def _info_of(self, out: StepRows, b: int) -> dict[str, Any]:
        """Row ``b``'s ``info`` of a step."""
        info: dict[str, Any] = {}
        terminated = out.terminated[b]
        if terminated:
            info["success"] = bool(out.success[b])
            if out.failure[b] is not None:
                info["failure"] = out.failure[b]
                info["cost_failure"] = float(out.cost_failure[b])
        F = out.account[:, b].tolist()  # (Python floats, as float() of each)
        info["cost"] = F[_compiled.F_COST]
        info["cost_tracking"] = F[_compiled.F_COST_TRACKING]
        info["cost_control"] = F[_compiled.F_COST_CONTROL]
        info["time"] = F[_compiled.F_T1]
        info["events"] = out.events[b]
        if self._hybrid:
            info["cost_events"] = F[_compiled.F_COST_EVENTS]
            info["mode"] = int(self._rows.mode[b])
            info["phase"] = int(self._rows.phase[b])
        for key, (values, mask) in out.extra.items():
            if mask[b]:
                v = values[b]
                info[key] = v.item() if isinstance(v, np.generic) else v
        return info

    def _ends_by_time(self, phase: int) -> bool:
        """Whether ``phase`` ends when its duration has run (the last phase, unless an event ends it)."""
        if phase != len(self._phases) - 1:
            return False
        return self.task.final_transition is None or self.switching == "time"

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render without a render_mode: make the env with render_mode='rgb_array' "
                "or 'human'."
            )
            return None
        r = self._rows
        return self._draw(r.x[0], int(r.mode[0]), int(r.step[0]), r.last_control[0])

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        # the renderer holds pygame surfaces and windows: it is made again on the next render()
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state

    # --- shared by the single and the vector env ----------------------------------------------------------
    def _observe(self, x: Array, mode: np.ndarray, step: np.ndarray, phase: np.ndarray, phase_t0: Array) -> np.ndarray:
        """Observations of states ``x (B, n)`` in modes ``mode`` at step indices ``step``, in task phases ``phase``
        that started at ``phase_t0`` (s), arrays ``(B,)``: float32 ``(B, d)``, clipped to the observation bounds
        (:func:`~vsa_envs.sim.compiled.observe_rows`; the robot's state features from :meth:`_state_features`)."""
        x = np.ascontiguousarray(x, dtype=np.float64)
        feats = self._no_features
        if self._n_extra:
            feats = np.ascontiguousarray(self._state_features(x, phase), dtype=np.float64)
        tfeats = self._no_features
        if self._own_task_features:
            tfeats = np.ascontiguousarray(self._task_features(step, phase, step * self.dt - phase_t0),
                                          dtype=np.float64).reshape(x.shape[0], -1)
        out = np.empty((x.shape[0], self._obs_low.shape[0]), dtype=np.float32)
        ref = self._ref_table if not self._multiphase else self._no_features
        while _compiled.observe_rows(x, mode, step, phase, phase_t0, self.dt, feats, tfeats, self._n_modes_obs,
                                     self._multiphase, ref, self._obs_low, self._obs_high, out) < 0:
            self._tabulate_reference(2 * int(step.max()) + 2)  # past the end of the table (a longer episode)
            ref = self._ref_table
        return out

    def _parse_options(
        self, options: Mapping[str, Any] | None, state_shapes: tuple[tuple[int, ...], ...]
    ) -> tuple[Array | None, dict[str, Any] | None]:
        """Check reset ``options`` (a state must have one of ``state_shapes``): ``(state or None, parameter
        overrides or None)``."""
        if not options:
            return None, None
        if not isinstance(options, Mapping):
            raise ValueError(f"options must be a dict, got {type(options).__name__}")
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; valid options are {list(RESET_OPTIONS)}")
        state, params = options.get("state"), options.get("params")
        if state is not None:
            try:
                state = np.array(state, dtype=np.float64)
            except (TypeError, ValueError) as e:
                raise ValueError(f"options['state'] must be an array of numbers, got {state!r}") from e
            if state.shape not in state_shapes:
                shapes = " or ".join(map(str, state_shapes))
                raise ValueError(f"options['state'] must have shape {shapes}, got {state.shape}")
            self._check_state(state, "options['state']")
        if params is not None:
            if not isinstance(params, Mapping):
                raise ValueError(f"options['params'] must be a dict of parameter values, got {params!r}")
            make_params(self._nominal.params, params, "options['params']")  # validates, or raises
            params = dict(params)
        return state, params

    def _parse_start(self, options: Mapping[str, Any] | None, B: int) -> EpisodeStart | None:
        """The start inside the task that reset ``options`` ask for, for ``B`` rows (each option a number or ``B``
        of them), or ``None`` (the task's beginning):

        * ``"phase"``: the task phase the episode starts in (a multi-phase task; its mode is the phase's mode, and
          ``"state"`` should be a state of that mode), default 0;
        * ``"time"``: the clock at the start (s), a whole number of control steps (within round-off), default the
          phase's planned start (the sum of the planned durations before it, to the nearest step);
        * ``"phase_time"``: the time already spent in that phase (s, ``0 <= phase_time <= time``), default 0: the
          phase's clock (its timeout, its duration) counts from ``time - phase_time``.

        The rest of the episode is then the rest of the task's: its costs, events, time rules and failure charge
        (per second of the horizon left) count from there; ``x_start`` (paper 1's periodicity term) is the given
        state. ``gym.make``'s ``TimeLimit`` counts its steps from the reset."""
        if not options or not any(k in options for k in ("phase", "time", "phase_time")):
            return None
        P, dt = len(self._phases), self.dt

        def numbers(key: str, default: Any) -> Array:
            value = options.get(key)
            if value is None:
                return np.broadcast_to(np.asarray(default, dtype=np.float64), (B,)).copy()
            try:
                a = np.array(value, dtype=np.float64)
            except (TypeError, ValueError) as e:
                raise ValueError(f"options[{key!r}] must be a number or {B} numbers, got {value!r}") from e
            if a.shape not in ((), (B,)) or not np.all(np.isfinite(a)):
                raise ValueError(f"options[{key!r}] must be a finite number or {B} of them, got {value!r}")
            return np.broadcast_to(a, (B,)).copy()

        phase_f = numbers("phase", 0.0)
        phase = phase_f.astype(np.int64)
        if np.any(phase != phase_f) or np.any(phase < 0) or np.any(phase >= P):
            raise ValueError(f"options['phase'] must be an integer in [0, {P}), got {options.get('phase')!r}")
        planned = np.concatenate([[0.0], np.cumsum([ph.duration for ph in self._phases])])
        t = numbers("time", np.rint(planned[phase] / dt) * dt)
        step = np.rint(t / dt).astype(np.int64)
        if np.any(step < 0) or np.any(np.abs(step * dt - t) > 1e-9 * np.maximum(1.0, np.abs(t))):
            raise ValueError(f"options['time'] must be a non-negative multiple of dt = {dt}, "
                             f"got {options.get('time')!r}")
        phase_time = numbers("phase_time", 0.0)
        if np.any(phase_time < 0) or np.any(phase_time > step * dt + 1e-12):
            raise ValueError(f"options['phase_time'] must be in [0, time], got {options.get('phase_time')!r}")
        return EpisodeStart(phase=phase, step=step, phase_time=phase_time)

    def _episode_params(self, overrides: Mapping[str, Any] | None, rng: np.random.Generator) -> Any:
        """The parameter dataclass of an episode, or ``None`` for the nominal one: the nominal parameters
        with the randomised fields drawn from ``rng`` (:attr:`param_ranges`, in their order) and the reset
        option's ``overrides`` on top."""
        if not self._param_ranges and not overrides:
            return None
        values = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in self._param_ranges.items()}
        values.update(overrides or {})
        return make_params(self._nominal.params, values)


from vsa_envs.envs.vector import HybridTaskVectorEnv  # noqa: E402 - the vector face, re-exported here
