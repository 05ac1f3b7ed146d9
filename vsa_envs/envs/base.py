"""The generic hybrid-task env every robot of this package stands on, and its native vector twin.

A :class:`HybridTaskEnv` is built from three objects, as dm_control builds an environment from physics
and task:

* a **model** (:class:`~vsa_envs.models.HybridModel`): modes, vector fields, guards, jump maps;
* a **task** (:class:`~vsa_envs.tasks.PeriodicTrackingTask` or :class:`~vsa_envs.tasks.MultiPhaseTask`):
  the phases, the paper's cost (running cost, via-point costs at switches, terminal cost, ``w_T T``);
* the **simulator** (:class:`~vsa_envs.sim.HybridSimulator`): RK4 sub-steps with event location, so a
  switch happens at the instant its guard fires, inside the control step.

Compiled steps. For a model with kernels (:class:`~vsa_envs.models.hybrid.ModelKernels`) the env steps with
:class:`~vsa_envs.sim.compiled.CompiledStepper` where numba is installed: the action map, the quadratic running
cost, the event-located RK4 step, the state limits and the state bound in one compiled call per control step,
the same algorithm on the same equations as the numpy simulator (its twin, which the tests compare it with).
:attr:`HybridTaskEnv.compiled` says which path runs and switches between them; ``VSA_ENVS_NO_NUMBA=1`` turns the
compiled path off for the process. Time-based switching (``switching="time"``) always runs the numpy simulator.

What the env adds is the Gymnasium contract: the action map (``u = clip(a, -1, 1) * control_scale``), the
observation (the state, the mode one-hot when the model has several modes, and the task's features), the
reward (minus the cost increment, so an episode's return is minus the planner's J), termination (the
task's last phase done, or a failure) and truncation (the time limit), events in ``info["events"]``,
disturbances, parameter overrides, rendering.

A robot's env file subclasses :class:`HybridTaskEnv` with its model, task and drawing; the base
does the rest. :class:`HybridTaskVectorEnv` steps ``num_envs`` copies as one batch and behaves as
``gymnasium.vector.SyncVectorEnv`` over the single env does (autoreset, seeding, ``info`` layout).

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
  (a phase lasted ``timeout_factor * duration`` without its event), ``"unexpected_event"`` (a transition the
  task's phase sequence does not expect; a periodic task has no phase sequence, its events are only
  reported), the robot's reason for rejecting an expected event (:meth:`HybridTaskEnv._event_failure`, e.g.
  a grasp too fast to hold), or the robot's own predicate on the state (:meth:`HybridTaskEnv._failure`).
  A failure charges ``task.failure_cost`` where the task defines it (the missed via-points and the final
  cost at the state reached), so failing never pays;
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
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from vsa_envs.costs import QuadraticRunningCost
from vsa_envs.models.hybrid import Array, HybridModel, runs_kernels
from vsa_envs.sim import compiled as _compiled
from vsa_envs.sim.simulator import Event, HybridSimulator, ZenoError
from vsa_envs.tasks import MultiPhaseTask, PeriodicTrackingTask

__all__ = ["RESET_OPTIONS", "HybridTaskEnv", "HybridTaskVectorEnv", "ObservationLayout"]

#: the keys ``reset(options=...)`` accepts
RESET_OPTIONS = ("state", "params")
SWITCHING = ("event", "time")


# ---------------------------------------------------------------------------------------------- helpers
def positive(value: float, name: str) -> float:
    """``value`` as a positive finite float, else a ``ValueError`` naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}") from e
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def _as_action(action: Any, shape: tuple[int, ...]) -> Array:
    """``action`` as float64 of exactly ``shape``, finite; a clear ValueError otherwise."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"action must be finite, got {action!r}")
    return a


def _clip_unit(a: Array) -> Array:
    """``clip(a, -1, 1)`` (``np.clip`` costs several times more on small arrays)."""
    return np.minimum(np.maximum(a, -1.0), 1.0)


def _json_value(v: Any) -> Any:
    """A parameter value from JSON (numbers, lists) as the dataclass stores it (floats, tuples)."""
    if isinstance(v, (list, tuple, np.ndarray)):
        return tuple(_json_value(e) for e in v)
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        return int(v) if isinstance(v, np.integer) else v
    return float(v)


def make_params(default: Any, params: Any, name: str = "params") -> Any:
    """``params`` (a dataclass instance of ``type(default)``, a ``{field: value}`` dict, or ``None``) as a
    parameter dataclass; a dict replaces those fields of ``default`` (a nested parameter dataclass takes a
    nested dict, a tuple of them a list of dicts or ``None``s). Errors name the valid fields."""
    if params is None:
        return default
    if isinstance(params, type(default)):
        return params
    if not isinstance(params, Mapping):
        raise TypeError(f"{name} must be a {type(default).__name__} or a dict of its fields, got {params!r}")
    names = [f.name for f in dataclasses.fields(default)]
    unknown = sorted(set(params) - set(names))
    if unknown:
        raise ValueError(f"unknown parameter(s) {unknown}; {type(default).__name__} has {names}")
    values = {}
    for k, v in params.items():
        current = getattr(default, k)
        if dataclasses.is_dataclass(current) and isinstance(v, Mapping):  # a nested parameter dataclass
            values[k] = make_params(current, v, f"{name}[{k!r}]")
        elif (isinstance(current, tuple) and current and all(dataclasses.is_dataclass(c) for c in current)
              and isinstance(v, (list, tuple)) and len(v) == len(current)):  # fmt: skip
            pairs = zip(current, v, strict=True)
            values[k] = tuple(c if e is None else make_params(c, e, f"{name}[{k!r}]") for c, e in pairs)
        else:
            try:
                values[k] = _json_value(v)
            except (TypeError, ValueError) as e:
                raise ValueError(f"{name}[{k!r}] must be a number or a list of numbers, got {v!r}") from e
    return dataclasses.replace(default, **values)  # the dataclass validates the values


def _info_array(values: Sequence[Any], mask: Array) -> Array:
    """Batch one ``info`` key as ``SyncVectorEnv`` does (``VectorEnv._add_info``)."""
    first = next(v for v, m in zip(values, mask, strict=True) if m)
    if type(first) in (int, float, bool) or isinstance(first, np.number):
        out = np.zeros(len(values), dtype=type(first))
    else:
        out = np.full(len(values), None, dtype=object)
    for i, (v, m) in enumerate(zip(values, mask, strict=True)):
        if m:
            out[i] = v
    return out


@dataclass(frozen=True)
class ObservationLayout:
    """Where an agent finds what it needs in an observation vector (indices into the last axis).

    Attributes:
        state: index of each state component, length ``n`` (the state appears raw, physical units).
        mode: indices of the mode one-hot, or ``None`` for a one-mode model (mode 0).
        phase: index of the task phase's number (0, 1, ...; a float feature), or ``None``.
        phase_time: index of the time since the current phase started (s), or ``None``.
        periodic_phase: ``(i_sin, i_cos)`` of a periodic reference's phase, or ``None``.
    """

    state: tuple[int, ...]
    mode: tuple[int, ...] | None = None
    phase: int | None = None
    phase_time: int | None = None
    periodic_phase: tuple[int, int] | None = None

    def state_of(self, obs: Array) -> Array:
        """The state ``(..., n)`` of observations ``(..., d)``."""
        return np.asarray(obs, dtype=np.float64)[..., list(self.state)]

    def mode_of(self, obs: Array) -> np.ndarray:
        """The mode index ``(...)`` of observations ``(..., d)``."""
        obs = np.asarray(obs)
        if self.mode is None:
            return np.zeros(obs.shape[:-1], dtype=np.int64)
        return np.argmax(obs[..., list(self.mode)], axis=-1).astype(np.int64)


# ---------------------------------------------------------------------------------------------- single env
class HybridTaskEnv(gym.Env[np.ndarray, np.ndarray]):
    """A Gymnasium env of a hybrid model and a task (see the module docstring for the episode rules).

    Subclasses (one per robot) build the model and the task and call ``super().__init__``; they may
    override :meth:`_make_model` (parameters -> model), :meth:`_failure` (the robot's failure
    predicate), :meth:`_draw` (rendering), and the task-feature hooks :meth:`_task_features`,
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
        # a model with switches, or a task with more than one phase, needs the phase bookkeeping
        self._hybrid = len(self._phases) > 1 or bool(model.transitions)
        self._nominal = (model, HybridSimulator(model, self.dt, self._substeps))
        self._model, self._simulator = self._nominal
        self._stepper: _compiled.CompiledStepper | None = None  # set by the `compiled` property below

        self.control_scale = np.array([positive(s, "control limit") for s in control_scale])
        if self.control_scale.shape != (m,):
            raise ValueError(f"control_scale must have {m} entries, got {len(self.control_scale)}")
        self.control_scale.flags.writeable = False
        self.control_offset = np.zeros(m) if control_offset is None else np.asarray(control_offset, dtype=np.float64)
        if self.control_offset.shape != (m,) or not np.isfinite(self.control_offset).all():
            raise ValueError(f"control_offset must be {m} finite numbers, got {control_offset!r}")
        self.control_offset.flags.writeable = False
        self._offset = self.control_offset if self.control_offset.any() else None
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
        self._limited = np.flatnonzero(np.isfinite(self.state_low) | np.isfinite(self.state_high))
        self._limits = [(int(i), float(self.state_low[i]), float(self.state_high[i])) for i in self._limited]
        self._state_bound_sq = positive(state_bound, "state_bound") ** 2
        self._param_ranges = self._check_param_ranges(param_ranges)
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
        self._final_cost_on = not self._multiphase and bool(np.any(task.P_T))
        self._own_limit: int | None = None  # resolved at the first reset (needs self.spec)

        # the switching schedule of switching="time": absolute instants T_1..T_K and their transitions
        self._schedule = tuple(
            (float(t), int(ph.transition)) for t, ph in zip(np.cumsum(task.durations if self._multiphase
                                                                       else [task.horizon])[:-1],
                                                            self._phases[:-1], strict=True)
        )

        # event-based switching of a multi-phase task arms the guards of its phases in order (then the final
        # transition): phase j watches its own transition only
        ahead = [ph.transition for ph in self._phases[:-1]]
        if self._multiphase and task.final_transition is not None:
            ahead.append(task.final_transition)
        self._armed = tuple(tuple(ahead[j:]) for j in range(len(self._phases)))
        # the batched simulator watches every guard of a mode: the same as arming when each phase's mode has
        # exactly the transitions the task expects next leaving it
        self._needs_arming = self._multiphase and any(
            set(model.transitions_from(ph.mode)) != set(self._armed[j][:1]) for j, ph in enumerate(self._phases)
        )

        # observation: [state part, mode one-hot (several modes only), task features]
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
        # the observation is [state, periodic reference features]: no state features, no mode one-hot
        self._plain_obs = not self._multiphase and not self._n_extra and not self._n_modes_obs
        mode_names = tuple(f"mode_{name}" for name in model.mode_names) if self._n_modes_obs else ()
        self.observation_names = (*model.state_names, *self.state_feature_names, *mode_names, *self.task_feature_names)
        self.observation_layout = self._make_layout(n)

        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.dt))}
        self._renderer: Any = None
        self._needs_reset = True
        self._start(self._x0.copy())
        self.compiled = self.compiled_available

    # --- compiled step --------------------------------------------------------------------------
    @property
    def compiled_available(self) -> bool:
        """Whether this env can step with the compiled step: numba is importable (and ``VSA_ENVS_NO_NUMBA`` is
        not set) and the model's simulation methods are its kernels (:func:`~vsa_envs.models.hybrid.runs_kernels`)."""
        return _compiled.compiled_available() and runs_kernels(self._nominal[0])

    @property
    def compiled(self) -> bool:
        """Whether the env steps with the compiled step (default: where available); assign ``False`` for the
        numpy simulator (the twin), ``True`` to switch back (``ValueError`` where unavailable)."""
        return self._stepper is not None

    @compiled.setter
    def compiled(self, value: bool) -> None:
        if not value:
            self._stepper = None
            return
        if not self.compiled_available:
            raise ValueError(f"no compiled step for {type(self).__name__}: numba is not importable, VSA_ENVS_NO_NUMBA "
                             f"is set, or {type(self._nominal[0]).__name__} has no kernels")
        model = self._model
        st = _compiled.CompiledStepper(model, self.dt, self._substeps)
        n, m = model.state_dim, model.control_dim
        self._ck_act = np.stack([self.control_scale, self.control_offset])
        self._ck_lim = np.stack([self.state_low, self.state_high])
        st.fcfg[3] = self._state_bound_sq
        self._ck_armed = tuple(np.array([*arm, -1], dtype=np.int64) for arm in self._armed)
        zeros_q, zeros_r = np.zeros((n, n)), np.zeros((m, m))
        # per phase: (Q, R, quadratic?) of its running cost; other costs are evaluated by numpy
        self._ck_costs = tuple(
            (ph.running_cost.Q, ph.running_cost.R, True) if isinstance(ph.running_cost, QuadraticRunningCost)
            else (zeros_q, zeros_r, False)
            for ph in self._phases
        )  # fmt: skip
        self._ck_no_ref = np.zeros(n)
        self._stepper = st

    def _compiled_physics(
        self, action: Any, k: int, t: float, phase: Any
    ) -> tuple[Array, float, float, Array, int, list[Event], str | None]:
        """The compiled step's part of :meth:`step`: ``(u, tracking, control, x, mode, events, failure)``."""
        st = self._stepper
        a = action if type(action) is np.ndarray and action.dtype == np.float64 else np.asarray(action, np.float64)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {a.shape}")
        icfg, fcfg = st.icfg, st.fcfg
        icfg[0] = self._mode
        fcfg[0] = t
        j = self._phase
        Q, R, quadratic = self._ck_costs[j]
        if quadratic and phase.running_cost.reference is not None:
            icfg[-1] = 1
            if self._multiphase:
                x_ref = np.asarray(phase.running_cost.reference(t), dtype=np.float64)
            else:
                if k >= len(self._x_ref_table):
                    self._tabulate_reference(2 * k + 2)
                x_ref = self._x_ref_table[k]
        else:
            icfg[-1] = 0
            x_ref = self._ck_no_ref
        if self._multiphase:
            icfg[4], armed = 1, self._ck_armed[j]
        else:
            icfg[4], armed = 0, st.no_armed
        x_out = np.empty(st.n)
        u = np.empty(st.m)
        mode, n_ev, status, tracking, control = st.fns.env_step(
            self._x, a, self._disturbance if self._disturbance.size else st.no_w, self._model.constants, Q, R, x_ref,
            self._ck_act, self._ck_lim, fcfg, icfg, armed, st.ws, x_out, u, st.ev,
        )  # fmt: skip
        if status == _compiled.BAD_ACTION:
            raise ValueError(f"action must be finite, got {action!r}")
        if not quadratic:
            terms = phase.running_cost.terms(self._x, u, t)
            tracking, control = float(terms["tracking"]), float(terms["control"])
        events = _compiled.events_of(st.ev[:n_ev], self._model.transitions) if n_ev else []
        if status == _compiled.OK:
            return u, tracking, control, x_out, int(mode), events, None
        return u, tracking, control, self._x, self._mode, events, _compiled.FAILURES[status]

    # --- episode state --------------------------------------------------------------------------
    def _start(self, x: Array) -> None:
        """Start an episode at state ``x``: time 0, the first phase's mode, no disturbance."""
        self._x, self._step, self._mode = x, 0, self._phases[0].mode
        self._x_start = x.copy()
        self._phase, self._phase_t0 = 0, 0.0
        self._disturbance = np.zeros(self._model.disturbance_dim)
        self._last_control = np.zeros(self.control_scale.size)
        self._done = False

    # --- hooks for robots -----------------------------------------------------------------------
    def _make_model(self, params: Any) -> HybridModel:
        """The model of parameter dataclass ``params`` (default: the nominal model's class)."""
        return type(self._nominal[0])(params)

    def _failure(self, x: Array, mode: int, phase: int, t: float) -> str | None:
        """The robot's own failure predicate on the new state (a fall, a miss): a reason, or ``None``. In
        :meth:`step`, ``self._step_control`` holds the control applied in the step and ``self.disturbance`` the
        generalised force."""
        return None

    def _event_failure(self, event: Event) -> str | None:
        """The robot's predicate on an expected event (e.g. a grasp too fast to hold): a reason, or ``None``."""
        return None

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
        y_max, ydot_max = _reference_bounds(self.task.reference)
        return np.array([-1.0, -1.0, -y_max, -ydot_max]), np.array([1.0, 1.0, y_max, ydot_max])

    def _task_features(self, step: Any, phase: Any, phase_time: Any) -> Array:
        """Task features ``(..., f)`` at step indices ``step`` (int or ``(B,)``), in phases ``phase`` (int or
        ``(B,)``), at times since the phase started ``phase_time`` (s, float or ``(B,)``)."""
        if self._multiphase:
            if not isinstance(step, np.ndarray) and not isinstance(phase, np.ndarray) \
                    and not isinstance(phase_time, np.ndarray):  # one env
                return np.array([float(phase), float(phase_time), step * self.dt])
            return np.stack(np.broadcast_arrays(np.asarray(phase, dtype=np.float64),
                                                np.asarray(phase_time, dtype=np.float64),
                                                np.asarray(step) * self.dt), axis=-1)
        try:
            return self._ref_table[step]
        except IndexError:  # past the end of the table (an episode longer than the env's limit): extend it
            self._tabulate_reference(2 * int(np.max(step)) + 2)
            return self._ref_table[step]

    def _tabulate_reference(self, rows: int) -> None:
        """Tabulate the periodic reference at steps ``0 .. rows - 1``: the features ``[sin phi, cos phi, y, y']``
        (``_ref_table``) and the full reference state (``_x_ref_table``), both read by step index."""
        t_grid = np.arange(rows) * self.dt
        self._ref_table = self._periodic_features_at(t_grid)
        self._x_ref_table = self.task.x_ref_full(t_grid)

    def _x_ref_row(self, k: Any) -> Array:
        """The reference state at step(s) ``k`` (int or ``(B,)``) from the table (extended as needed)."""
        if np.max(k) >= len(self._x_ref_table):
            self._tabulate_reference(2 * int(np.max(k)) + 2)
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

    # --- checks ---------------------------------------------------------------------------------
    def _check_state(self, x: Array, what: str) -> None:
        if not np.isfinite(x).all():
            raise ValueError(f"{what} must be finite, got {x!r}")
        if not float(np.einsum("...i,...i->...", x, x).max()) < self._state_bound_sq:
            raise ValueError(f"{what} is out of range: |x| must stay below {math.sqrt(self._state_bound_sq):g}")
        lo, hi = self.state_low, self.state_high
        if np.any(x < lo) or np.any(x > hi):
            bad = [self._nominal[0].state_names[i] for i in range(lo.size)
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

    def _check_param_ranges(self, ranges: Mapping[str, Sequence[float]] | None) -> dict[str, tuple[float, float]]:
        if not ranges:
            return {}
        params = self._nominal[0].params
        names = [f.name for f in dataclasses.fields(params)]
        out = {}
        for k, v in ranges.items():
            if k not in names:
                raise ValueError(f"param_ranges: unknown parameter {k!r}; {type(params).__name__} has {names}")
            lo, hi = (float(e) for e in v)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"param_ranges[{k!r}] must be finite (low, high) with low <= high, got {v!r}")
            out[k] = (lo, hi)
        make_params(params, {k: lo for k, (lo, _) in out.items()})  # the dataclass accepts the bounds
        make_params(params, {k: hi for k, (_, hi) in out.items()})
        return out

    # --- public attributes ----------------------------------------------------------------------
    @property
    def model(self) -> HybridModel:
        """The model of the current episode (a reset option ``"params"`` replaces it for that episode)."""
        return self._model

    @property
    def nominal_model(self) -> HybridModel:
        """The model built from the constructor's parameters (what ``reset`` returns to without ``"params"``)."""
        return self._nominal[0]

    @property
    def simulator(self) -> HybridSimulator:
        return self._simulator

    @property
    def state(self) -> Array:
        """The plant state, physical units, float64 (a copy)."""
        return self._x.copy()

    @property
    def step_index(self) -> int:
        return self._step

    @property
    def t(self) -> float:
        """Time of the current state (s), ``step_index * dt``."""
        return self._step * self.dt

    @property
    def mode(self) -> int:
        return self._mode

    @property
    def phase(self) -> int:
        """Index of the task phase the episode is in."""
        return self._phase

    @property
    def phase_start_time(self) -> float:
        """Time (s) the current phase started: the event's instant, or the scheduled ``T_j``."""
        return self._phase_t0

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
        return self.n_goal_events if success else min(self._phase, self.n_goal_events)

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
        x = np.asarray(x, dtype=np.float64).reshape(self._x.shape)
        return self._observe(x, self._mode, self._step, self._phase, self._step * self.dt - self._phase_t0)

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
        return self._disturbance

    @disturbance.setter
    def disturbance(self, value: Any) -> None:
        d = np.array(value, dtype=np.float64)
        if d.shape != self._disturbance.shape or not np.isfinite(d).all():
            raise ValueError(f"disturbance must be finite with shape {self._disturbance.shape} "
                             f"({self._model.disturbance_names}), got {value!r}")
        self._disturbance = d

    def action_to_control(self, action: Any) -> Array:
        """The physical control the env applies for ``action (..., m)``:
        ``control_offset + clip(a, -1, 1) * control_scale``."""
        return self.control_offset + _clip_unit(np.asarray(action, dtype=np.float64)) * self.control_scale

    def control_to_action(self, control: Any) -> Array:
        """The action of the physical control ``control (..., m)``: ``(u - control_offset) / control_scale``
        (not clipped)."""
        return (np.asarray(control, dtype=np.float64) - self.control_offset) / self.control_scale

    # --- Gymnasium API --------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        state, params = self._parse_options(options, ((self._x0.size,),))
        self._load_model(self._episode_params(params, self.np_random))
        self._start(self._x0.copy() if state is None else state)
        self._needs_reset = False
        if self._own_limit is None:
            self._own_limit = self._resolve_limit()
        if self.render_mode == "human":
            self.render()
        return self._observe(self._x, self._mode, 0, 0, 0.0), {}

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
        if self._done:
            gym.logger.warn("step() called after the episode terminated; call reset() first")
        k, dt = self._step, self.dt
        t = k * dt
        phase = self._phases[self._phase]
        if self._stepper is not None and not (self.switching == "time" and self._hybrid):
            u, tracking, control, x, mode, events, failure = self._compiled_physics(action, k, t, phase)
        else:
            a = _as_action(action, self.action_space.shape)
            w = self._disturbance if self._disturbance.any() else None
            u, tracking, control, x, mode, events, failure = self._numpy_physics(a, k, t, phase, w)
        k1 = k + 1
        t1 = k1 * dt
        extra = 0.0  # via-point, final and failure costs charged in this step
        info: dict[str, Any] = {}
        terminated = False
        success = False
        if self._multiphase and events and failure is None:
            extra, failure, success = self._advance_phases(events)
            if success:  # the final event ends the movement inside the step: its running cost stops there
                frac = min(max((self._phase_t0 - t) / dt, 0.0), 1.0)
                tracking, control = tracking * frac, control * frac
        if failure is None and not success:
            self._step_control = u  # what _failure may read: the control applied in this step
            failure = self._failure(x, mode, self._phase, t1)
        if failure is None and not success and self._multiphase:
            elapsed = t1 - self._phase_t0
            ph = self._phases[self._phase]
            if self._ends_by_time(self._phase) and elapsed >= ph.duration - 0.5 * dt:
                success = True
                extra += self.task.final_cost(x, t1) + self.task.phase_time_cost(self._phase, elapsed)
            elif elapsed > self.task.timeout_factor * ph.duration:
                failure = "missed_switch"
        elif failure is None and not self._multiphase and k1 == self._n_steps and self._final_cost_on:
            extra += self.task.final_cost(x, t1, self._x_start)
        if success:
            terminated = True
            info["success"] = True
        if failure is not None:
            terminated = True
            if self._multiphase:
                extra += self.task.failure_cost(x, self._phase, t1)
                extra += self.task.phase_time_cost(self._phase, t1 - self._phase_t0)
            info["success"] = False
            info["failure"] = failure
        self._x, self._step, self._mode, self._last_control = x, k1, mode, u
        self._done = terminated
        cost = (tracking + control) * dt + extra
        info.update({
            "cost": cost,
            "cost_tracking": tracking * dt,
            "cost_control": control * dt,
            "time": t1,
            "events": events,
        })  # fmt: skip
        if self._hybrid:
            info.update({"cost_events": extra, "mode": int(mode), "phase": int(self._phase)})
        if self.render_mode == "human":
            self.render()
        truncated = self._own_limit is not None and 0 < self._own_limit <= k1
        return self._observe(x, mode, k1, self._phase, t1 - self._phase_t0), -cost, terminated, truncated, info

    def _numpy_physics(
        self, a: Array, k: int, t: float, phase: Any, w: Array | None
    ) -> tuple[Array, float, float, Array, int, list[Event], str | None]:
        """The numpy simulator's part of :meth:`step`: ``(u, tracking, control, x, mode, events, failure)``."""
        u = _clip_unit(a) * self.control_scale
        if self._offset is not None:
            u += self._offset
        # the cost of the step, left-point rule: h(x_k, u_k, t_k) dt (paper 1 eq. 8, paper 2 eq. 19)
        x_ref = None if self._multiphase else self._x_ref_row(k)
        terms = phase.running_cost.terms(self._x, u, t, x_ref)
        tracking, control = float(terms["tracking"]), float(terms["control"])
        failure = None
        try:
            if self.switching == "time" and self._hybrid:
                x, mode, events = self._simulator.step(self._x, self._mode, u, t, w=w,
                                                       schedule=self._schedule_from(self._phase, t))
            elif self._multiphase:
                x, mode, events = self._simulator.step(self._x, self._mode, u, t, w=w, armed=self._armed[self._phase])
            else:
                x, mode, events = self._simulator.step(self._x, self._mode, u, t, w=w)
        except ZenoError as e:
            x, mode, events, failure = self._x, self._mode, list(e.events), "zeno"
        if self._limited.size:
            self._apply_limits(x)
        if failure is None and not float(x @ x) < self._state_bound_sq:
            failure = "state_out_of_range" if np.isfinite(x).all() else "non_finite_state"
            x, mode = self._x, self._mode  # keep the last valid state
        return u, tracking, control, x, mode, events, failure

    def _advance_phases(self, events: Sequence[Event]) -> tuple[float, str | None, bool]:
        """Phase bookkeeping of the step's events: ``(cost, failure reason or None, success)``."""
        phase, t0, extra, failure, success = self._phase_events(self._phase, self._phase_t0, events)
        self._phase, self._phase_t0 = phase, t0
        return extra, failure, success

    def _phase_events(
        self, phase: int, t0: float, events: Sequence[Event]
    ) -> tuple[int, float, float, str | None, bool]:
        """The task's bookkeeping of ``events`` from ``phase`` (started at ``t0``): each expected switch ends its
        phase, charging its via-point cost ``psi_j(x(T_j^-))`` (paper 2 eq. 12) and its time cost; the task's
        ``final_transition`` in the last phase ends the episode with the final cost on the pre-event state; any
        other event, or one :meth:`_event_failure` rejects, is a failure. Returns
        ``(phase, t0, cost, failure or None, success)``."""
        task, extra = self.task, 0.0
        last = len(self._phases) - 1
        for ev in events:
            ph = self._phases[phase]
            final = phase == last and ev.transition == task.final_transition and ev.transition is not None
            if ph.transition != ev.transition and not final:
                return phase, t0, extra, "unexpected_event", False
            reason = self._event_failure(ev)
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

    def _schedule_from(self, phase: int, t: float) -> list[tuple[float, int]]:
        """The switches of ``switching="time"`` still ahead in ``phase`` at the step from ``t``; a switch within
        round-off of the step's end (``T_j`` vs ``(k + 1) dt``) is put exactly there, so it fires in this step."""
        end = t + self.dt
        tol = 1e-9 * max(1.0, abs(end))
        return [(end if abs(T - end) <= tol else T, tr) for T, tr in self._schedule[phase:]]

    def _ends_by_time(self, phase: int) -> bool:
        """Whether ``phase`` ends when its duration has run (the last phase, unless an event ends it)."""
        if phase != len(self._phases) - 1:
            return False
        return self.task.final_transition is None or self.switching == "time"

    def _apply_limits(self, x: Array) -> None:
        """Clamp the limited state components of ``x (..., n)`` into ``[state_low, state_high]``, in place."""
        if x.ndim == 1:  # one state: python float compares, several times cheaper than ufuncs on a (n,) array
            for i, lo, hi in self._limits:
                v = x[i]
                if v < lo:
                    x[i] = lo
                elif v > hi:
                    x[i] = hi
            return
        for i in self._limited:
            xi = x[..., i]  # a view, also for x of shape (n,)
            np.maximum(xi, self.state_low[i], out=xi)
            np.minimum(xi, self.state_high[i], out=xi)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render without a render_mode: make the env with render_mode='rgb_array' "
                "or 'human'."
            )
            return None
        return self._draw(self._x, self._mode, self._step, self._last_control)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        # the renderer holds pygame surfaces and windows: it is made again on the next render()
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state

    # --- shared with the vector env: batched over leading dimensions -----------------------------
    def _observe(self, x: Array, mode: Any, step: Any, phase: Any, phase_time: Any) -> np.ndarray:
        """Observations of states ``x (..., n)`` in modes ``mode`` at step indices ``step``, in task phases
        ``phase`` with times since the phase started ``phase_time``: float32 ``(..., d)``, clipped to the
        observation bounds."""
        if self._plain_obs and x.ndim == 1 and step < len(self._ref_table):  # one state, the periodic reference
            obs = np.concatenate((x, self._ref_table[step]))
            np.maximum(obs, self._obs_low, out=obs)
            np.minimum(obs, self._obs_high, out=obs)
            return obs.astype(np.float32)
        if x.ndim == 1:  # one state: [x, state features, mode one-hot, task features] in one concatenate
            parts = [x]
            if self._n_extra:
                parts.append(self._state_features(x, phase))
            if self._n_modes_obs:
                onehot = np.zeros(self._n_modes_obs)
                onehot[int(mode)] = 1.0
                parts.append(onehot)
            parts.append(self._task_features(step, phase, phase_time))
            obs = np.concatenate(parts)
            np.maximum(obs, self._obs_low, out=obs)
            np.minimum(obs, self._obs_high, out=obs)
            return obs.astype(np.float32)
        n = x.shape[-1]
        obs = np.empty(x.shape[:-1] + self._obs_low.shape)
        obs[..., :n] = x
        k = n
        if self._n_extra:
            obs[..., n : n + self._n_extra] = self._state_features(x, phase)
            k += self._n_extra
        if self._n_modes_obs:
            onehot = obs[..., k : k + self._n_modes_obs]
            onehot[...] = 0.0
            if np.ndim(mode) == 0:
                onehot[..., int(mode)] = 1.0
            else:
                onehot[np.arange(len(mode)), mode] = 1.0
            k += self._n_modes_obs
        obs[..., k:] = self._task_features(step, phase, phase_time)
        np.maximum(obs, self._obs_low, out=obs)
        np.minimum(obs, self._obs_high, out=obs)
        return obs.astype(np.float32)

    def _periodic_features_at(self, t: Array) -> Array:
        """``[sin phi, cos phi, y, y']`` of the periodic reference at times ``t``: ``(..., 4)``."""
        phase = self.task.reference.phase(t)
        return np.concatenate([np.stack([np.sin(phase), np.cos(phase)], axis=-1), self.task.x_ref(t)], axis=-1)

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
            make_params(self._nominal[0].params, params, "options['params']")  # validates, or raises
            params = dict(params)
        return state, params

    def _episode_params(self, overrides: Mapping[str, Any] | None, rng: np.random.Generator) -> Any:
        """The parameter dataclass of an episode, or ``None`` for the nominal one: the nominal parameters
        with the randomised fields drawn from ``rng`` (:attr:`param_ranges`, in their order) and the reset
        option's ``overrides`` on top."""
        if not self._param_ranges and not overrides:
            return None
        values = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in self._param_ranges.items()}
        values.update(overrides or {})
        return make_params(self._nominal[0].params, values)

    def _load_model(self, params: Any) -> None:
        """Use the constructor's model, or the model of ``params``, for this episode."""
        if params is None or params == self._nominal[0].params:
            self._model, self._simulator = self._nominal
        else:
            model = self._make_model(params)
            self._check_model(model)
            self._model, self._simulator = model, HybridSimulator(model, self.dt, self._substeps)
        if self._stepper is not None and self._stepper.model.transitions != self._model.transitions:
            self.compiled = True  # the compiled step of the new model's transitions


def _reference_bounds(ref: Any) -> tuple[float, float]:
    """Exact bounds of ``|y|`` and ``|y'|`` of a Fourier primitive (paper 1 eqs. 2-4)."""
    theta = np.abs(np.asarray(ref.theta))
    n = np.arange(1, ref.n_harmonics + 1)
    harmonics = theta[1 : ref.n_harmonics + 1] + theta[ref.n_harmonics + 1 :]
    y_max = abs(ref.offset) + abs(ref.amplitude) * float(theta.sum())
    ydot_max = abs(ref.amplitude) * ref.omega * float(n @ harmonics)
    return y_max, ydot_max


# ---------------------------------------------------------------------------------------------- vector env
def _from_template(name: str) -> property:
    """A read-only attribute of the vector env that is its template single env's ``name``."""
    return property(lambda self: getattr(self.template, name), doc=f"The single env's ``{name}``.")


class HybridTaskVectorEnv(VectorEnv):
    """``num_envs`` copies of a :class:`HybridTaskEnv` stepped as one batch.

    The vector env makes one single env of :attr:`env_class` from the same keyword arguments, its
    ``template``, and uses its model, task, spaces and maps on ``(num_envs, ...)`` arrays:
    :meth:`HybridSimulator.step_batch` for the dynamics (one call per distinct model in the batch) and
    the running cost on ``(B, n)`` states for the rewards. It behaves as ``SyncVectorEnv`` over single
    envs made with the same arguments does, on the same seeds, actions and options:

    * autoreset ``NEXT_STEP``: the step after an episode ends resets that sub-env (its action is
      ignored, reward 0, ``terminated = truncated = False``, no ``info`` entries for it) to the default
      initial state with the constructor's parameters (reset options apply to ``reset`` only), with
      randomised parameters drawn from the sub-env's generator;
    * ``reset(seed=s)`` seeds sub-env ``i``'s generator ``np_randoms[i]`` with ``s + i``; a list of seeds
      (``None`` entries allowed) gives one per sub-env;
    * ``info`` holds the single env's keys batched as ``VectorEnv._add_info`` batches them (arrays of
      shape ``(num_envs,)`` with a ``"_key"`` mask; ``info["events"]`` an object array of lists).

    Reset options: ``"state"`` of shape ``(n,)`` or ``(num_envs, n)``, ``"params"`` for every sub-env.
    Attributes: ``template``, ``model`` (the template's), ``task``, ``dt``, ``control_scale``,
    ``action_to_control``, ``control_to_action``, ``initial_state``, ``observation_layout``,
    ``max_episode_steps`` as in the single env; ``state (B, n)``, ``step_index (B,)``, ``t (B,)``,
    ``mode (B,)``, ``phase (B,)`` (copies) and ``disturbance (B, n_w)`` (assign ``(n_w,)`` or ``(B, n_w)``;
    zeros after reset).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100, "autoreset_mode": AutoresetMode.NEXT_STEP}

    #: the single env class, set by subclasses
    env_class: type[HybridTaskEnv]

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **kwargs: Any) -> None:
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"the vector env renders 'rgb_array' frames only, got render_mode={render_mode!r}")
        max_steps = kwargs.pop("max_episode_steps", None)
        self.template = tpl = self.env_class(render_mode=render_mode, **kwargs)
        # make_vec fills max_episode_steps with the registered default; a task whose horizon is not the
        # default (other kwargs) keeps its own horizon, as the single env does
        if max_steps is not None and max_steps == tpl.default_max_episode_steps and not tpl._multiphase:
            max_steps = tpl.task.n_steps
        self._limit = int(max_steps) if max_steps is not None else (0 if tpl._multiphase else tpl.task.n_steps)
        self.num_envs = B = int(num_envs)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": tpl.metadata["render_fps"]}
        self.single_observation_space = tpl.observation_space
        self.single_action_space = tpl.action_space
        self.observation_space = batch_space(self.single_observation_space, B)
        self.action_space = batch_space(self.single_action_space, B)
        self._env_seeds: list[int | None] | None = None
        self._np_randoms: tuple[np.random.Generator, ...] | None = None
        self._needs_reset = True
        self._models: list[tuple[HybridModel, HybridSimulator]] = [tpl._nominal]
        self._model_id = np.zeros(B, dtype=np.int64)
        self._start(np.tile(tpl.initial_state, (B, 1)), np.ones(B, dtype=bool))

    def _start(self, x: Array, which: Array) -> None:
        """Start the episodes of the sub-envs ``which (B,)`` at the states ``x (B, n)``."""
        B, tpl = self.num_envs, self.template
        if which.all():
            self._x = x
            self._x_start = x.copy()  # each sub-env's start (the periodicity cost, eq. 9, compares with it)
            self._modes = np.full(B, tpl._phases[0].mode, dtype=np.int64)
            self._steps = np.zeros(B, dtype=np.int64)
            self._phase = np.zeros(B, dtype=np.int64)
            self._phase_t0 = np.zeros(B)
            self._prev_done = np.zeros(B, dtype=bool)
            self._disturbance = np.zeros((B, tpl.model.disturbance_dim))
            self._last_control = np.zeros((B, tpl.control_scale.size))
            return
        self._x[which] = x[which]
        self._x_start[which] = x[which]
        self._modes[which] = tpl._phases[0].mode
        self._steps[which] = 0
        self._phase[which] = 0
        self._phase_t0[which] = 0.0
        self._last_control[which] = 0.0

    # --- attributes -----------------------------------------------------------------------------
    task = _from_template("task")
    dt = _from_template("dt")
    control_scale = _from_template("control_scale")
    initial_state = _from_template("initial_state")
    action_to_control = _from_template("action_to_control")
    control_to_action = _from_template("control_to_action")
    observation_layout = _from_template("observation_layout")
    nominal_model = _from_template("nominal_model")
    switching = _from_template("switching")

    @property
    def model(self) -> HybridModel:
        """The model of the sub-envs (the first one's, if they differ)."""
        return self._models[int(self._model_id[0])][0]

    @property
    def simulator(self) -> HybridSimulator:
        return self._models[int(self._model_id[0])][1]

    @property
    def max_episode_steps(self) -> int:
        """Steps after which a sub-env truncates (0: never)."""
        return self._limit

    @property
    def state(self) -> Array:
        return self._x.copy()

    @property
    def step_index(self) -> np.ndarray:
        return self._steps.copy()

    @property
    def t(self) -> Array:
        return self._steps * self.dt

    @property
    def mode(self) -> np.ndarray:
        return self._modes.copy()

    @property
    def phase(self) -> np.ndarray:
        return self._phase.copy()

    @property
    def disturbance(self) -> Array:
        return self._disturbance

    @disturbance.setter
    def disturbance(self, value: Any) -> None:
        try:
            d = np.array(np.broadcast_to(np.asarray(value, dtype=np.float64), self._disturbance.shape))
        except ValueError as e:
            raise ValueError(f"disturbance must broadcast to {self._disturbance.shape}") from e
        if not np.isfinite(d).all():
            raise ValueError("disturbance must be finite")
        self._disturbance = d

    @property
    def np_randoms(self) -> tuple[np.random.Generator, ...]:
        """One generator per sub-env, seeded ``seed + i`` by ``reset(seed=seed)`` (made on first use)."""
        if self._np_randoms is None:
            seeds = self._env_seeds or [None] * self.num_envs
            self._np_randoms = tuple(seeding.np_random(s)[0] for s in seeds)
        return self._np_randoms

    # --- Gymnasium vector API -------------------------------------------------------------------
    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict]:
        B, tpl = self.num_envs, self.template
        if seed is not None:
            seeds = [int(seed) + i for i in range(B)] if np.ndim(seed) == 0 else [
                None if s is None else int(s) for s in seed
            ]
            if len(seeds) != B:
                raise ValueError(f"need one seed per sub-env ({B}), got {len(seeds)}")
            self._np_random, self._np_random_seed = seeding.np_random(seeds[0])
            self._env_seeds, self._np_randoms = seeds, None
        x0 = tpl.initial_state
        state, params = tpl._parse_options(options, ((x0.size,), (B, x0.size)))
        self._models = [tpl._nominal]
        self._phase_sims: dict[tuple[int, int], HybridSimulator] = {}  # keyed by model id: ids restart here
        self._model_id = np.zeros(B, dtype=np.int64)
        if params or tpl._param_ranges:
            for b in range(B):
                self._set_model(b, tpl._episode_params(params, self.np_randoms[b]))
        self._start(np.array(np.broadcast_to(x0 if state is None else state, (B, x0.size))), np.ones(B, dtype=bool))
        self._needs_reset = False
        return tpl._observe(self._x, self._modes, 0, self._phase, self._phase_t0), {}

    def _set_model(self, b: int, params: Any) -> None:
        """Sub-env ``b`` runs the model of ``params`` (``None``: nominal); models are shared by equal params."""
        tpl = self.template
        if params is None:
            params = tpl._nominal[0].params
        for i, (model, _) in enumerate(self._models):
            if model.params == params:
                self._model_id[b] = i
                return
        model = tpl._make_model(params)
        tpl._check_model(model)
        self._models.append((model, HybridSimulator(model, tpl.dt, tpl._substeps)))
        self._model_id[b] = len(self._models) - 1

    def step(self, actions: Any) -> tuple[np.ndarray, Array, np.ndarray, np.ndarray, dict[str, Any]]:
        if self._needs_reset:
            raise gym.error.ResetNeeded("Cannot call step() before calling reset()")
        tpl, dt, B = self.template, self.dt, self.num_envs
        steps = self._steps
        k = int(steps[0])
        if not (steps == k).all():  # sub-envs are in lockstep unless reset apart: then t per env
            k = steps
        t = k * dt
        if self._use_compiled():
            u, tracking, control, x, modes, events, failure = self._compiled_physics(actions, k, t)
        else:
            a = _as_action(actions, self.action_space.shape)
            u = _clip_unit(a) * tpl.control_scale
            if tpl._offset is not None:
                u += tpl._offset
            tracking, control = self._running_terms(u, k, t)
            x, modes, events, failure = self._simulate(u, t)
            if tpl._limited.size:
                tpl._apply_limits(x)
            bad = ~(np.einsum("bi,bi->b", x, x) < tpl._state_bound_sq)
            bad &= failure == None  # noqa: E711 (elementwise on an object array)
            if bad.any():
                for b in np.flatnonzero(bad):
                    failure[b] = "state_out_of_range" if np.isfinite(x[b]).all() else "non_finite_state"
                x[bad], modes[bad] = self._x[bad], self._modes[bad]
        self._check_physics(u, x, modes, events, failure)
        steps = steps + 1
        t1 = steps * dt
        extra = np.zeros(B)
        success = np.zeros(B, dtype=bool)
        if tpl._multiphase:
            for b in range(B):
                if events[b] and failure[b] is None:
                    self._phase[b], self._phase_t0[b], extra[b], failure[b], success[b] = tpl._phase_events(
                        int(self._phase[b]), float(self._phase_t0[b]), events[b]
                    )
                    if success[b]:  # the final event: the running cost stops at it (as the single env)
                        tb = float(np.broadcast_to(t, (B,))[b])
                        frac = min(max((self._phase_t0[b] - tb) / dt, 0.0), 1.0)
                        tracking[b], control[b] = tracking[b] * frac, control[b] * frac
        if type(tpl)._failure is not HybridTaskEnv._failure:
            for b in range(B):
                if failure[b] is None and not success[b]:
                    failure[b] = tpl._failure(x[b], int(modes[b]), int(self._phase[b]), float(t1[b]))
        ok = (failure == None) & ~success  # noqa: E711
        if tpl._multiphase:
            phases, task = tpl._phases, tpl.task
            durations = np.array([ph.duration for ph in phases])
            last = len(phases) - 1
            elapsed = t1 - self._phase_t0
            dur = durations[self._phase]
            by_time = (self._phase == last) & tpl._ends_by_time(last)
            finished = ok & by_time & (elapsed >= dur - 0.5 * dt)
            missed = ok & ~finished & (elapsed > task.timeout_factor * dur)
            for b in np.flatnonzero(finished):
                extra[b] += task.final_cost(x[b], float(t1[b])) + task.phase_time_cost(last, float(elapsed[b]))
            for b in np.flatnonzero(missed):
                failure[b] = "missed_switch"
            success = success | finished
            for b in np.flatnonzero(failure != None):  # noqa: E711
                j = int(self._phase[b])
                extra[b] += task.failure_cost(x[b], j, float(t1[b])) + task.phase_time_cost(j, float(elapsed[b]))
        elif tpl.task.P_T.any():
            for b in np.flatnonzero(ok & (steps == tpl.task.n_steps)):
                extra[b] += tpl.task.final_cost(x[b], float(t1[b]), self._x_start[b])
        terminated = success | (failure != None)  # noqa: E711
        cost = (tracking + control) * dt + extra
        cost_tracking, cost_control = tracking * dt, control * dt
        done = self._prev_done  # NEXT_STEP autoreset of the envs whose episode ended at the last step
        self._x, self._modes, self._steps, self._last_control = x, modes, steps, u
        truncated = (steps >= self._limit) if self._limit else np.zeros(B, dtype=bool)
        if done.any():
            self._autoreset(done)
            cost[done] = cost_tracking[done] = cost_control[done] = extra[done] = 0.0
            terminated[done] = truncated[done] = False
            for b in np.flatnonzero(done):
                events[b] = None
        self._prev_done = terminated | truncated
        stepped = ~done
        info = {
            "cost": cost,
            "cost_tracking": cost_tracking,
            "cost_control": cost_control,
            "time": np.where(done, 0.0, t1),
            "events": events,
        }
        if tpl._hybrid:
            info.update({
                "cost_events": extra,
                "mode": np.where(done, 0, self._modes),
                "phase": np.where(done, 0, self._phase),
            })  # fmt: skip
        for key in list(info):
            info["_" + key] = stepped.copy()
        if not stepped.any():  # every sub-env reset: no info entries at all, as SyncVectorEnv
            info = {}
        ended = terminated & stepped
        if ended.any():
            info["success"], info["_success"] = success & ended, ended.copy()
            if (ended & ~success).any():
                mask = ended & ~success
                info["failure"], info["_failure"] = _info_array(list(failure), mask), mask
        k_obs = self._steps if not (self._steps == self._steps[0]).all() else int(self._steps[0])
        obs = tpl._observe(self._x, self._modes, k_obs, self._phase, self._steps * dt - self._phase_t0)
        return obs, -cost, terminated, truncated, info

    def _check_physics(self, u: Array, x: Array, modes: np.ndarray, events: np.ndarray, failure: np.ndarray) -> None:
        """A robot's rules on the step's physics (both paths), before the task's bookkeeping: may set ``failure[b]``
        (object array, ``None`` where the sub-env has not failed) in place. ``u (B, m)``: the controls applied;
        ``x (B, n)``, ``modes (B,)``: the new states (limits applied); ``events (B,)``: lists of events."""

    # --- compiled step --------------------------------------------------------------------------
    @property
    def compiled(self) -> bool:
        """Whether the batch steps with the compiled step (the template's :attr:`HybridTaskEnv.compiled`; assign
        to switch, as on the single env)."""
        return self.template.compiled

    @compiled.setter
    def compiled(self, value: bool) -> None:
        self.template.compiled = value
        self.__dict__.pop("_ck", None)

    def _use_compiled(self) -> bool:
        tpl = self.template
        st = tpl._stepper
        if st is None or (tpl._multiphase and tpl.switching == "time"):
            return False
        ck = self.__dict__.get("_ck")
        if ck is None or ck[0] is not st or ck[1] != len(self._models):
            if any(model.transitions != st.model.transitions for model, _ in self._models):
                return False
            C = np.stack([model.constants for model, _ in self._models])
            C.flags.writeable = False  # rows typed as the single env's constants: one compiled env_step for both
            n, m, P = st.n, st.m, len(tpl._phases)
            Qs = np.ascontiguousarray(np.stack([q for q, _, _ in tpl._ck_costs]))
            Rs = np.ascontiguousarray(np.stack([r for _, r, _ in tpl._ck_costs]))
            L = max(len(a) for a in tpl._ck_armed)
            armed = np.full((P, L), -1, dtype=np.int64)
            for j, arm in enumerate(tpl._ck_armed):
                armed[j, : len(arm)] = arm
            icfg = st.icfg.copy()
            icfg[4] = tpl._multiphase
            ev = np.empty((self.num_envs, st.max_events + 1, 2 + 2 * n))
            ck = (st, len(self._models), C, Qs, Rs, armed, icfg, np.empty((16, max(n, m, 2))), ev)
            self._ck = ck
        return True

    def _compiled_physics(self, actions: Any, k: Any, t: Any) -> tuple:
        """The compiled batch step: ``(u, tracking, control, x, modes, events, failure)``, as the numpy path."""
        tpl, B = self.template, self.num_envs
        st, _, C, Qs, Rs, armed, icfg, ws, ev = self._ck
        A = np.ascontiguousarray(actions, dtype=np.float64)
        if A.shape != self.action_space.shape:
            raise ValueError(f"action must have shape {self.action_space.shape}, got {A.shape}")
        n, m = st.n, st.m
        quadratic = [q for _, _, q in tpl._ck_costs]
        phase = self._phase if tpl._multiphase else np.zeros(B, dtype=np.int64)
        ref = tpl._phases[0].running_cost.reference if quadratic[0] else None
        if not tpl._multiphase and ref is not None:
            icfg[-1] = 1
            X_ref = np.ascontiguousarray(np.broadcast_to(tpl._x_ref_row(k), (B, n)))
        else:
            icfg[-1] = 0
            X_ref = np.zeros((B, n))
        W = self._disturbance if self._disturbance.shape[1] else np.zeros((B, 1))
        T = np.ascontiguousarray(np.broadcast_to(np.asarray(t, dtype=np.float64), (B,)))
        X_out, U_out = np.empty((B, n)), np.empty((B, m))
        out_i, out_f = np.empty((B, 3), dtype=np.int64), np.empty((B, 2))
        X = self._x if self._x.flags.c_contiguous else np.ascontiguousarray(self._x)
        st.fns.step_batch(X, A, W, C, self._model_id, Qs, Rs, phase, X_ref, tpl._ck_act, tpl._ck_lim, st.fcfg,
                          T, icfg, self._modes, armed, ws, X_out, U_out, ev, out_i, out_f)
        status = out_i[:, 2]
        if (status == _compiled.BAD_ACTION).any():
            raise ValueError(f"actions must be finite, got {actions!r}")
        tracking, control = out_f[:, 0].copy(), out_f[:, 1].copy()
        if not all(quadratic):  # costs the kernels do not evaluate: numpy, per phase
            for j in np.unique(phase):
                if not quadratic[int(j)]:
                    idx = np.flatnonzero(phase == j)
                    terms = tpl._phases[int(j)].running_cost.terms(self._x[idx], U_out[idx], T[idx])
                    tracking[idx], control[idx] = terms["tracking"], terms["control"]
        modes = out_i[:, 0].copy()
        events = np.empty(B, dtype=object)
        failure = np.full(B, None, dtype=object)
        events[:] = [[] for _ in range(B)]
        trs = tpl._nominal[0].transitions
        n_ev = out_i[:, 1]
        for b in np.flatnonzero(n_ev):
            events[b] = _compiled.events_of(ev[b, : n_ev[b]], trs)
        for b in np.flatnonzero(status != _compiled.OK):
            failure[b] = _compiled.FAILURES[int(status[b])]
            X_out[b], modes[b] = self._x[b], self._modes[b]
        return U_out, tracking, control, X_out, modes, events, failure

    def _running_terms(self, u: Array, k: Any, t: Any) -> tuple[Array, Array]:
        tpl = self.template
        phases = tpl._phases
        if not tpl._multiphase:
            x_ref = tpl._x_ref_row(k)
            terms = phases[0].running_cost.terms(self._x, u, t, x_ref)
            return terms["tracking"], terms["control"]
        tracking, control = np.empty(self.num_envs), np.empty(self.num_envs)
        costs = {id(ph.running_cost): ph.running_cost for ph in phases}
        if len(costs) == 1:
            terms = phases[0].running_cost.terms(self._x, u, t)
            return terms["tracking"], terms["control"]
        for j in np.unique(self._phase):
            idx = np.flatnonzero(self._phase == j)
            terms = phases[int(j)].running_cost.terms(self._x[idx], u[idx], np.broadcast_to(t, (self.num_envs,))[idx])
            tracking[idx], control[idx] = terms["tracking"], terms["control"]
        return tracking, control

    def _simulate(self, u: Array, t: Any) -> tuple[Array, np.ndarray, np.ndarray, np.ndarray]:
        """One step of every sub-env: ``(x (B, n), modes (B,), events (B,) object, failure (B,) object)``."""
        tpl, B = self.template, self.num_envs
        t = np.broadcast_to(np.asarray(t, dtype=np.float64), (B,))
        w_all = self._disturbance if self._disturbance.any() else None
        events = np.empty(B, dtype=object)
        failure = np.full(B, None, dtype=object)
        if tpl._multiphase and tpl.switching == "time":
            # one sub-env at a time: its own schedule
            x, modes = np.empty_like(self._x), self._modes.copy()
            for b in range(B):
                sim = self._models[int(self._model_id[b])][1]
                w = None if w_all is None else w_all[b]
                j, tb = int(self._phase[b]), float(t[b])
                try:
                    x[b], modes[b], events[b] = sim.step(self._x[b], int(self._modes[b]), u[b], tb, w=w,
                                                         schedule=tpl._schedule_from(j, tb))
                except ZenoError as e:
                    x[b], events[b], failure[b] = self._x[b], list(e.events), "zeno"
            return x, modes, events, failure
        # one batched call per (model, armed transition): a task whose modes have other transitions leaving them
        # than the one its phase expects steps each phase's sub-envs with a simulator watching that one only
        key = self._model_id * (len(tpl._phases) + 1) + (self._phase if tpl._needs_arming else 0)
        groups = [np.arange(B)] if (key == key[0]).all() else [np.flatnonzero(key == k) for k in np.unique(key)]
        x, modes = np.empty_like(self._x), np.empty_like(self._modes)
        for idx in groups:
            sim = self._models[int(self._model_id[idx[0]])][1]
            if tpl._needs_arming:
                sim = self._phase_simulator(int(self._model_id[idx[0]]), int(self._phase[idx[0]]))
            whole = idx.size == B
            xi, mi, ui, ti = (self._x, self._modes, u, t) if whole else (self._x[idx], self._modes[idx], u[idx], t[idx])
            wi = None if w_all is None else (w_all if whole else w_all[idx])
            try:
                xn, mn, ev = sim.step_batch(xi, mi, ui, ti, w=wi)
                for j, e in zip(idx, ev, strict=True):
                    events[j] = e
            except ZenoError:  # find the Zeno sub-envs one by one
                xn, mn = np.empty_like(xi), mi.copy()
                for jj, j in enumerate(idx):
                    try:
                        xn[jj], mn[jj], events[j] = sim.step(xi[jj], int(mi[jj]), ui[jj], float(ti[jj]),
                                                             w=None if wi is None else wi[jj])
                    except ZenoError as e:
                        xn[jj], events[j], failure[j] = xi[jj], list(e.events), "zeno"
            x[idx], modes[idx] = xn, mn
        return x, modes, events, failure

    def _phase_simulator(self, model_id: int, phase: int) -> HybridSimulator:
        """The simulator of model ``model_id`` that watches only the transition ``phase`` expects next (so at
        most that one event per step in the batch; the single env follows its armed sequence further)."""
        cache = self.__dict__.setdefault("_phase_sims", {})  # reset() empties it
        sim = cache.get((model_id, phase))
        if sim is None:
            tpl = self.template
            model = self._models[model_id][0]
            sim = HybridSimulator(model, tpl.dt, tpl._substeps, watch=tpl._armed[phase][:1])
            cache[(model_id, phase)] = sim
        return sim

    def _autoreset(self, done: Array) -> None:
        tpl = self.template
        x = np.empty_like(self._x)
        x[done] = tpl.initial_state
        for b in np.flatnonzero(done):
            self._set_model(b, tpl._episode_params(None, self.np_randoms[b]))
            self._disturbance[b] = 0.0
        self._start(x, done)

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            gym.logger.warn("You are calling render without a render_mode: make the env with render_mode='rgb_array'.")
            return None
        tpl = self.template
        return tuple(
            tpl._draw(self._x[b], int(self._modes[b]), int(self._steps[b]), self._last_control[b])
            for b in range(self.num_envs)
        )

    def close_extras(self, **kwargs: Any) -> None:
        self.template.close()
