"""Periodic tracking with a single pendulum (paper 1, Sec. III-A) as Gymnasium environments.

=====================================  ==========================================================================
``vsa_envs/PendulumTrack-v0``          :class:`PendulumTrackEnv`: the torque-driven pendulum of eqs. (29)-(30)
                                       tracks ``y = 0.5 sin(t)`` (Sec. III-A-1)
``vsa_envs/PendulumVSA-v0``            :class:`PendulumVSAEnv`: the pendulum with a variable stiffness actuator,
                                       stiffness in the state (eq. 32), tracks ``y = 1.5 sin(2 pi t)``
                                       (Sec. III-A-2; the nonlinear spring of eq. 33 as an option)
=====================================  ==========================================================================

Both share :class:`PeriodicPendulumEnv`; :class:`PendulumTrackVectorEnv` and :class:`PendulumVSAVectorEnv`
are their native vector envs (``gym.make_vec(..., vectorization_mode="vector_entry_point")``).

The env owns the task, not the physics: the dynamics are :class:`~vsa_envs.models.Pendulum` /
:class:`~vsa_envs.models.VSAPendulum` stepped by :class:`~vsa_envs.sim.HybridSimulator`, and the reward is
minus the running cost of :class:`~vsa_envs.tasks.PeriodicTrackingTask`. A planner that builds its problem
from ``env.unwrapped.model`` and ``env.unwrapped.task`` optimises exactly what the env scores.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from vsa_envs.models.hybrid import Array, HybridModel
from vsa_envs.models.pendulum import Pendulum, PendulumParams, VSAPendulum
from vsa_envs.primitives import PeriodicPrimitive
from vsa_envs.sim.simulator import HybridSimulator
from vsa_envs.tasks import PeriodicTrackingTask

__all__ = [
    "PendulumTrackEnv",
    "PendulumTrackVectorEnv",
    "PendulumVSAEnv",
    "PendulumVSAVectorEnv",
    "PeriodicPendulumEnv",
    "PeriodicPendulumVectorEnv",
]

#: the keys ``reset(options=...)`` accepts
RESET_OPTIONS = ("state", "params")
_PARAM_NAMES = tuple(f.name for f in dataclasses.fields(PendulumParams))


# ---------------------------------------------------------------------------------------------- helpers
def _positive(value: float, name: str) -> float:
    v = float(value)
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


def _pendulum_params(params: PendulumParams | None, **fields: float | None) -> PendulumParams:
    """``params`` (default :class:`PendulumParams()`) with the fields that are not ``None`` replaced."""
    if params is None:
        params = PendulumParams()
    elif not isinstance(params, PendulumParams):
        raise TypeError(f"params must be a PendulumParams, got {type(params).__name__}")
    given = {k: float(v) for k, v in fields.items() if v is not None}
    return dataclasses.replace(params, **given) if given else params


def _reference_bounds(ref: PeriodicPrimitive) -> tuple[float, float]:
    """Exact bounds of ``|y|`` and ``|y'|`` of a Fourier primitive (eqs. 2-4)."""
    theta = np.abs(np.asarray(ref.theta))
    n = np.arange(1, ref.n_harmonics + 1)
    harmonics = theta[1 : ref.n_harmonics + 1] + theta[ref.n_harmonics + 1 :]
    y_max = abs(ref.offset) + abs(ref.amplitude) * float(theta.sum())
    ydot_max = abs(ref.amplitude) * ref.omega * float(n @ harmonics)
    return y_max, ydot_max


# ---------------------------------------------------------------------------------------------- single env
class PeriodicPendulumEnv(gym.Env[np.ndarray, np.ndarray]):
    """Shared base of the pendulum tracking envs: a pendulum model, a periodic reference, the paper's cost.

    Subclasses set :attr:`model_class` and call :meth:`__init__` with the task's pieces; they may add
    actuator limits on the state (:meth:`_apply_limits`), state components beyond ``(q, q')``
    (:meth:`_extra_state_bounds`, :attr:`_initial_extra`) and a stiffness to draw.

    **Attributes a planner or an agent uses** (on ``env.unwrapped``):

    =====================  =================================================================================
    ``model``              the :class:`~vsa_envs.models.HybridModel` of the current episode (a reset option
                           ``"params"`` replaces it for that episode)
    ``nominal_model``      the model of the constructor's parameters, whatever the current episode uses
    ``task``               the :class:`~vsa_envs.tasks.PeriodicTrackingTask` (reference, ``Q``, ``R``, ``dt``,
                           horizon); ``task.running_cost`` is the ``h`` of the reward
    ``simulator``          the :class:`~vsa_envs.sim.HybridSimulator` stepping ``model`` (RK4, ``substeps``)
    ``dt``                 control step (s)
    ``t``                  time of the current state (s), ``step_index * dt``
    ``step_index``         control steps taken in this episode
    ``state``              the plant state, physical units, float64 (a copy)
    ``mode``               the model's current mode (always 0 for the pendulums)
    ``control_scale``      physical control per unit action, shape (m,): ``u = clip(a, -1, 1) * control_scale``
    ``initial_state``      the default starting state ``x0`` (a copy)
    ``max_episode_steps``  the episode length ``N`` in steps
    ``observation_names``  the names of the observation's components
    ``disturbance``        an additive external generalised force, physical units, shape (m,), zeros by
                           default and after every reset. It is added to the clipped physical control *in the
                           dynamics only* (not in the cost, and not limited by the actuator), so a wrapper can
                           apply, e.g., a torque pulse beyond ``max_torque``: set it before ``step`` (assign an
                           array or modify it in place) and clear it afterwards.
    =====================  =================================================================================

    and the maps ``action_to_control(a)`` (clip to [-1, 1], scale) and ``control_to_action(u)`` (its
    affine inverse ``u / control_scale``, *not* clipped; ``step`` clips), both vectorised over ``(..., m)``
    and float64 (``step`` takes float64 actions as they are, without float32 rounding).

    **Reset options**: ``options={"state": x0}`` starts from ``x0`` (shape ``(n,)``, finite, within the
    actuator limits); ``options={"params": {"mass": 1.1, "damping": 0.02, ...}}`` rebuilds the model for
    this episode with ``dataclasses.replace`` of the constructor's :class:`~vsa_envs.models.PendulumParams`
    (domain randomisation; the next reset without ``"params"`` goes back to the constructor's). Any other
    key, unknown parameter name or invalid value raises ``ValueError``.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 100}

    #: the model class, set by subclasses
    model_class: type[HybridModel]
    #: initial values of the state components beyond ``(q, q')`` (``None``: zeros)
    _initial_extra: Sequence[float] | None = None

    def __init__(
        self,
        render_mode: str | None,
        *,
        reference: PeriodicPrimitive,
        params: PendulumParams,
        Q: Any,
        R: Any,
        n_periods: float,
        dt: float,
        substeps: int,
        control_scale: Sequence[float],
        max_episode_steps: int | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode

        model = self.model_class(params)
        n, m = model.state_dim, model.control_dim
        self.task = PeriodicTrackingTask(
            reference, Q=Q, R=R, state_dim=n, dt=float(dt), n_periods=float(n_periods),
            initial_extra=self._initial_extra,
        )  # fmt: skip
        if self.task.running_cost.m != m:
            raise ValueError(f"R must be a scalar, ({m},) or ({m}, {m}) for {m} inputs")
        self.dt = self.task.dt
        self._substeps = int(substeps)
        self._nominal = (model, HybridSimulator(model, self.dt, self._substeps))
        self._model, self._simulator = self._nominal
        self.max_episode_steps = self.task.n_steps if max_episode_steps is None else int(max_episode_steps)
        if self.max_episode_steps < 1:
            raise ValueError(f"an episode needs at least one step, got {self.max_episode_steps} (check dt, n_periods)")

        self.control_scale = np.array([_positive(s, "control limit") for s in control_scale])
        self.control_scale.flags.writeable = False
        if self.control_scale.shape != (m,):
            raise ValueError(f"control_scale must have {m} entries")
        self._x0 = self.task.initial_state()

        # observation [x, sin phi, cos phi, y, y'] and its bounds
        y_max, ydot_max = _reference_bounds(reference)
        q_max, qdot_max = max(2 * np.pi, 2 * y_max), max(4 * np.pi, 2 * ydot_max)
        extra_low, extra_high = self._extra_state_bounds()
        low = np.array([-q_max, -qdot_max, *extra_low, -1.0, -1.0, -y_max, -ydot_max], dtype=np.float32)
        high = np.array([q_max, qdot_max, *extra_high, 1.0, 1.0, y_max, ydot_max], dtype=np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(m,), dtype=np.float32)
        self.observation_names = (*model.state_names, "sin_phase", "cos_phase", "y_ref", "ydot_ref")
        self._obs_low, self._obs_high = low.astype(np.float64), high.astype(np.float64)
        # the reference, tabulated over the episode: the observation's part and the cost's x_ref
        t_grid = np.arange(self.max_episode_steps + 1) * self.dt
        self._ref_table = self._reference_features_at(t_grid)
        self._x_ref_table = self.task.x_ref_full(t_grid)

        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.dt))}
        self._renderer: Any = None
        self._start(self._x0.copy())

    def _start(self, x: Array) -> None:
        """Start an episode at state ``x``: time 0, mode 0, no disturbance."""
        self._x, self._step, self._mode = x, 0, 0
        self._disturbance = np.zeros(self.control_scale.size)
        self._last_control = np.zeros(self.control_scale.size)

    # --- the hooks of the two tasks -------------------------------------------------------------
    def _extra_state_bounds(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Observation bounds of the state components beyond ``(q, q')``."""
        return (), ()

    def _apply_limits(self, x: Array) -> None:
        """Enforce actuator limits on states ``x (..., n)``, in place, after each step."""

    def _check_state(self, x: Array) -> None:
        """Raise ``ValueError`` for initial states ``x (..., n)`` outside the actuator limits."""

    def _stiffness_fraction(self, x: Array) -> float | None:
        """The stiffness to draw, as a fraction of its range, or ``None``."""
        return None

    # --- public attributes ----------------------------------------------------------------------
    @property
    def model(self) -> HybridModel:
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
        return self._x.copy()

    @property
    def step_index(self) -> int:
        return self._step

    @property
    def t(self) -> float:
        return self._step * self.dt

    @property
    def mode(self) -> int:
        return self._mode

    @property
    def initial_state(self) -> Array:
        return self._x0.copy()

    @property
    def disturbance(self) -> Array:
        return self._disturbance

    @disturbance.setter
    def disturbance(self, value: Any) -> None:
        d = np.array(value, dtype=np.float64)
        if d.shape != self._disturbance.shape or not np.isfinite(d).all():
            raise ValueError(f"disturbance must be finite with shape {self._disturbance.shape}, got {value!r}")
        self._disturbance = d

    def action_to_control(self, action: Any) -> Array:
        """The physical control the env applies for ``action (..., m)``: ``clip(a, -1, 1) * control_scale``."""
        return _clip_unit(np.asarray(action, dtype=np.float64)) * self.control_scale

    def control_to_action(self, control: Any) -> Array:
        """The action of the physical control ``control (..., m)``: ``u / control_scale`` (not clipped)."""
        return np.asarray(control, dtype=np.float64) / self.control_scale

    # --- Gymnasium API --------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        state, params = self._parse_options(options, ((self._x0.size,),))
        self._load_params(params)
        self._start(self._x0.copy() if state is None else state)
        if self.render_mode == "human":
            self.render()
        return self._observe(self._x, 0), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = _as_action(action, self.action_space.shape)
        u = _clip_unit(a) * self.control_scale
        k, dt = self._step, self.dt
        # the cost of the step, left-point rule: h(x_k, u_k, t_k) dt (paper 1 eq. 8, paper 2 eq. 19)
        x_ref = self._x_ref_table[k] if k < len(self._x_ref_table) else None
        terms = self.task.running_cost.terms(self._x, u, k * dt, x_ref)
        tracking, control = float(terms["tracking"]), float(terms["control"])
        x, self._mode, events = self._simulator.step(self._x, self._mode, u + self._disturbance, k * dt)
        self._apply_limits(x)
        self._x, self._step, self._last_control = x, k + 1, u
        info = {
            "cost": (tracking + control) * dt,
            "cost_tracking": tracking * dt,
            "cost_control": control * dt,
            "time": (k + 1) * dt,
            "events": events,
        }
        if self.render_mode == "human":
            self.render()
        return self._observe(x, k + 1), -info["cost"], False, k + 1 >= self.max_episode_steps, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render without a render_mode: make the env with render_mode='rgb_array' "
                "or 'human'."
            )
            return None
        return self._draw(self._x, self._step, self._last_control)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # --- shared with the vector env: all batched over leading dimensions -------------------------
    def _observe(self, x: Array, step: int | np.ndarray) -> np.ndarray:
        """Observations of states ``x (..., n)`` at step indices ``step`` (an int or ``(...)``): float32
        ``(..., n + 4)``, clipped to the observation bounds."""
        n = x.shape[-1]
        obs = np.empty(x.shape[:-1] + self._obs_low.shape)
        obs[..., :n] = x
        obs[..., n:] = self._reference_features(step)
        np.maximum(obs, self._obs_low, out=obs)
        np.minimum(obs, self._obs_high, out=obs)
        return obs.astype(np.float32)

    def _reference_features(self, step: int | np.ndarray) -> Array:
        """``[sin phi, cos phi, y, y']`` at step indices ``step``: ``(..., 4)``, from the table in an episode."""
        try:
            return self._ref_table[step]
        except IndexError:  # past the end of the episode: evaluate the reference
            return self._reference_features_at(np.asarray(step) * self.dt)

    def _reference_features_at(self, t: Array) -> Array:
        phase = self.task.reference.phase(t)
        return np.concatenate([np.stack([np.sin(phase), np.cos(phase)], axis=-1), self.task.x_ref(t)], axis=-1)

    def _parse_options(
        self, options: Mapping[str, Any] | None, state_shapes: tuple[tuple[int, ...], ...]
    ) -> tuple[Array | None, dict[str, float] | None]:
        """Check reset ``options`` (a state must have one of ``state_shapes``): ``(state or None, params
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
            if state.shape not in state_shapes or not np.isfinite(state).all():
                shapes = " or ".join(map(str, state_shapes))
                raise ValueError(f"options['state'] must be finite with shape {shapes}, got {state!r}")
            self._check_state(state)
        if params is not None:
            if not isinstance(params, Mapping):
                raise ValueError(f"options['params'] must be a dict of parameter values, got {params!r}")
            unknown = sorted(set(params) - set(_PARAM_NAMES))
            if unknown:
                raise ValueError(f"unknown parameter(s) {unknown}; {type(self._nominal[0].params).__name__} "
                                 f"has {list(_PARAM_NAMES)}")
            try:
                params = {k: float(v) for k, v in params.items()}
            except (TypeError, ValueError) as e:
                raise ValueError(f"options['params'] values must be numbers, got {params!r}") from e
        return state, params

    def _load_params(self, overrides: Mapping[str, float] | None) -> None:
        """Use the constructor's model, or one with ``overrides`` of its parameters, for this episode."""
        if not overrides:
            self._model, self._simulator = self._nominal
            return
        nominal = self._nominal[0]
        model = self.model_class(dataclasses.replace(nominal.params, **overrides))  # validates the values
        self._model, self._simulator = model, HybridSimulator(model, self.dt, self._substeps)

    def _draw(self, x: Array, step: int, control: Array) -> np.ndarray | None:
        if self._renderer is None:
            from vsa_envs.envs.rendering import PendulumRenderer

            mode = "rgb_array" if self.render_mode is None else self.render_mode
            self._renderer = PendulumRenderer(mode, fps=self.metadata["render_fps"])
        return self._renderer.render(
            q=x[0],
            q_ref=self._reference_features(step)[2],
            control=control[0] / self.control_scale[0],
            stiffness=self._stiffness_fraction(x),
        )


class PendulumTrackEnv(PeriodicPendulumEnv):
    r"""Track a periodic reference with a torque-driven pendulum (paper 1, Sec. III-A-1).

    ## Description

    A point mass ``m`` on a massless rod of length ``l`` swings about a fixed pivot under gravity and
    viscous friction, driven by a joint torque ``tau`` (paper 1 eq. 29)::

        m l^2 q'' + d q' + m g l sin q = tau

    ``q`` is the angle from the downward vertical (rad, counter-clockwise positive), so ``q = 0`` is
    hanging at rest. The task is to follow the periodic reference ``y(t)`` of a Fourier movement
    primitive (paper 1 eqs. 2-4; by default ``y = 0.5 sin(t)``) with little torque. The defaults are
    paper 1's temporal-optimisation benchmark at its initial frequency ``omega = 1.0``, well below the
    pendulum's natural frequency ``sqrt(g / l) = 3.13 rad/s``. The paper reports ``J = 35.598`` for
    its ILQG controller there (0.001787 at the optimised ``omega = 3.083``); with the weights as the
    paper states them, the costs of this env are about ``2 pi`` times smaller (a PD law with
    inverse-dynamics feedforward already scores ``J = 5.7``, ``scripts/demo.py``), so compare ratios.

    The dynamics are :class:`vsa_envs.models.Pendulum`, integrated with RK4 (``substeps`` per control
    step, the control held constant). A planner can use ``env.unwrapped.model`` and
    ``env.unwrapped.task`` directly; see :class:`PeriodicPendulumEnv` for these and the other attributes
    (``simulator``, ``dt``, ``t``, ``step_index``, ``state``, ``mode``, ``control_scale``,
    ``action_to_control``, ``control_to_action``, ``disturbance``).

    ## Action Space

    ``Box(-1, 1, (1,), float32)``, the torque in units of ``max_torque``. Actions outside [-1, 1] are
    clipped; an action of the wrong shape or with NaN/inf raises ``ValueError``.

    | Num | Action                     | Min | Max | Physical                      |
    |-----|----------------------------|-----|-----|-------------------------------|
    | 0   | joint torque ``tau``       | -1  | 1   | ``a * max_torque`` (N m)      |

    ## Observation Space

    ``Box(float32, (6,))``: the plant state, then the phase and the reference at the same time ``t``.
    Observations are clipped to these bounds (the state itself is not). ``y_max`` and ``ydot_max`` are
    exact bounds of the reference, ``|y_off| + |r| sum|theta|`` and ``|r| omega sum_n n (|a_n| + |b_n|)``
    (0.5 and 0.5 by default).

    | Num | Observation                        | Min                        | Max                   |
    |-----|------------------------------------|----------------------------|-----------------------|
    | 0   | angle ``q`` (rad)                  | ``-max(2 pi, 2 y_max)``    | ``max(2 pi, 2 y_max)``|
    | 1   | angular velocity ``q'`` (rad/s)    | ``-max(4 pi, 2 ydot_max)`` | ``max(4 pi, 2 ydot_max)`` |
    | 2   | ``sin(phi)``, phase ``phi = omega t`` | -1                      | 1                     |
    | 3   | ``cos(phi)``                       | -1                         | 1                     |
    | 4   | reference ``y(t)`` (rad)           | ``-y_max``                 | ``y_max``             |
    | 5   | reference ``y'(t)`` (rad/s)        | ``-ydot_max``              | ``ydot_max``          |

    ## Rewards

    Minus the running cost of paper 1 eq. (8) over the step, left-point rule (paper 2 eq. 19)::

        r_k = -h(x_k, u_k, t_k) dt,   h = (x - x_ref)^T Q (x - x_ref) + u^T R u,   x_ref = [y, y']

    with ``u`` the clipped torque in N m, ``Q = diag(1000, 1000)``, ``R = 0.1``. The return of an episode
    is ``-J``, minus the paper's cost (eq. 7 with ``P_T = 0``). ``info`` holds the step's ``cost``
    (``h dt = -r_k``), its parts ``cost_tracking`` and ``cost_control``, the ``time`` of the new state and
    the hybrid ``events`` of the step (a list of :class:`vsa_envs.sim.Event`; none for a pendulum).

    ## Starting State

    On the reference: ``x_0 = [y(0), y'(0)]`` (``[0, 0.5]`` by default), deterministic. Reset options
    ``"state"`` and ``"params"`` give another initial state or other model parameters for the episode
    (see :class:`PeriodicPendulumEnv`).

    ## Episode End

    There is no failure state: ``terminated`` is always ``False``. The episode is truncated after
    ``N = round(n_periods * 2 pi / (omega dt))`` steps (628 by default), one period of the reference.
    The env keeps its own time limit: it is registered without a ``TimeLimit`` wrapper
    (``max_episode_steps=None``), and ``env.unwrapped.max_episode_steps`` is ``N``.

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> import vsa_envs
    >>> env = gym.make("vsa_envs/PendulumTrack-v0", omega=3.083, render_mode="rgb_array")
    >>> obs, info = env.reset(seed=0, options={"params": {"damping": 0.02}})

    ```

    * ``omega`` (1.0 rad/s), ``amplitude`` (0.5 rad), ``offset`` (0 rad), ``harmonics`` (Fourier coefficients
      ``theta = [a_0, a_1..a_N, b_1..b_N]``, default ``(0, 0, 1)``, a sine): the reference
      ``y = amplitude * psi(omega t)^T theta + offset`` (paper 1 eq. 2).
    * ``n_periods`` (1.0): episode length in periods of the reference.
    * ``dt`` (0.01 s): control step; ``substeps`` (2): RK4 steps per control step.
    * ``max_torque`` (10 N m): the torque of action 1.
    * ``Q`` (``(1000, 1000)``, a diagonal or a 2x2 matrix), ``R`` (0.1): the cost weights.
    * ``params`` (a :class:`vsa_envs.models.PendulumParams`, default ``m = l = 1``, ``d = 0.01``,
      ``g = 9.80665``) or the single fields ``mass``, ``length``, ``damping``, which override ``params``.
    * ``max_episode_steps``: truncate after this many steps instead of ``N`` (``gym.make`` takes this
      argument itself, as a ``TimeLimit`` wrapper; ``gym.make_vec`` passes it here).
    * ``render_mode``: ``"rgb_array"`` or ``"human"``, at ``1 / dt`` frames per second.

    ## Version History

    * v0: Initial version.
    """

    model_class = Pendulum

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        omega: float = 1.0,
        amplitude: float = 0.5,
        offset: float = 0.0,
        harmonics: Sequence[float] = (0.0, 0.0, 1.0),
        n_periods: float = 1.0,
        dt: float = 0.01,
        substeps: int = 2,
        max_torque: float = 10.0,
        Q: Any = (1000.0, 1000.0),
        R: Any = 0.1,
        params: PendulumParams | None = None,
        damping: float | None = None,
        mass: float | None = None,
        length: float | None = None,
        max_episode_steps: int | None = None,
    ) -> None:
        self.max_torque = _positive(max_torque, "max_torque")
        super().__init__(
            render_mode,
            reference=PeriodicPrimitive(tuple(harmonics), omega=omega, amplitude=amplitude, offset=offset),
            params=_pendulum_params(params, damping=damping, mass=mass, length=length),
            Q=Q,
            R=R,
            n_periods=n_periods,
            dt=dt,
            substeps=substeps,
            control_scale=(self.max_torque,),
            max_episode_steps=max_episode_steps,
        )


class PendulumVSAEnv(PeriodicPendulumEnv):
    r"""Track a periodic reference with a pendulum driven by a variable stiffness actuator (paper 1, Sec. III-A-2).

    ## Description

    The pendulum of :class:`PendulumTrackEnv` driven by a variable stiffness actuator ``tau = -k q + u``
    (paper 1 eqs. 22, 31). The stiffness ``k`` is part of the state and its rate is a control, so the
    agent can change the spring during the movement (eq. 32)::

        m l^2 q'' + d q' + m g l sin q + k q + kbar q^3 = u,     k' = u_2

    The reference is ``y = 1.5 sin(2 pi t)`` by default: fast for the pendulum alone, but in resonance
    with it at ``k = omega^2 - g = 29.7`` N m/rad (for ``m = l = 1``), where little torque ``u`` is
    needed. The paper starts from ``k = 20`` and reports ``J = 0.8130`` for the optimised stiffness
    profile against ``J = 83.348`` at constant ``k = 20`` (the latter is 5-6 times what this env's cost
    gives with the stated weights: PD with inverse-dynamics feedforward at ``k = 20`` scores
    ``J = 17``, ``scripts/demo.py``). ``cubic_stiffness`` adds the nonlinear spring
    ``kbar q^3`` of eq. (33) (Sec. III-A-3), where no single stiffness is resonant.

    The dynamics are :class:`vsa_envs.models.VSAPendulum`, integrated with RK4 (``substeps`` per control
    step). The stiffness range ``stiffness_range`` is an actuator limit enforced by the env: after each
    step ``k`` is clamped into the range. The model itself has no such limit (it stays smooth for the
    planners), so a planner should keep ``k`` inside the range itself. See :class:`PeriodicPendulumEnv`
    for ``model``, ``task``, ``simulator``, ``dt``, ``t``, ``step_index``, ``state``, ``mode``,
    ``control_scale``, ``action_to_control``, ``control_to_action`` and ``disturbance``.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``, in units of the limits. Actions outside [-1, 1] are clipped; an
    action of the wrong shape or with NaN/inf raises ``ValueError``.

    | Num | Action                          | Min | Max | Physical                                      |
    |-----|---------------------------------|-----|-----|-----------------------------------------------|
    | 0   | motor torque ``u``              | -1  | 1   | ``a_0 * max_torque`` (N m)                    |
    | 1   | stiffness rate ``k'``           | -1  | 1   | ``a_1 * max_stiffness_rate`` (N m/(rad s))    |

    ## Observation Space

    ``Box(float32, (7,))``, clipped to these bounds (the state itself is not), with ``y_max``,
    ``ydot_max`` the exact bounds of the reference (1.5 rad and ``3 pi`` rad/s by default, so the
    velocity bound is ``6 pi``).

    | Num | Observation                     | Min                        | Max                       |
    |-----|---------------------------------|----------------------------|---------------------------|
    | 0   | angle ``q`` (rad)               | ``-max(2 pi, 2 y_max)``    | ``max(2 pi, 2 y_max)``    |
    | 1   | angular velocity ``q'`` (rad/s) | ``-max(4 pi, 2 ydot_max)`` | ``max(4 pi, 2 ydot_max)`` |
    | 2   | stiffness ``k`` (N m/rad)       | ``stiffness_range[0]``     | ``stiffness_range[1]``    |
    | 3   | ``sin(phi)``, ``phi = omega t`` | -1                         | 1                         |
    | 4   | ``cos(phi)``                    | -1                         | 1                         |
    | 5   | reference ``y(t)`` (rad)        | ``-y_max``                 | ``y_max``                 |
    | 6   | reference ``y'(t)`` (rad/s)     | ``-ydot_max``              | ``ydot_max``              |

    ## Rewards

    Minus the running cost over the step, left-point rule (paper 1 eq. 8, paper 2 eq. 19)::

        r_k = -h(x_k, u_k, t_k) dt,   h = ([q, q'] - x_ref)^T Q ([q, q'] - x_ref) + u^T R u

    with ``u = [u, k']`` the clipped physical control, ``Q = diag(1000, 1000)`` on the tracking error
    only, ``R = diag(0.1, 1e-4)``. The return is ``-J`` (eq. 7, ``P_T = 0``). ``info`` holds ``cost``,
    ``cost_tracking``, ``cost_control``, ``time`` and ``events`` as in :class:`PendulumTrackEnv`.

    ## Starting State

    On the reference with the initial stiffness: ``x_0 = [y(0), y'(0), k0] = [0, 3 pi, 20]`` by default,
    deterministic. Reset options ``"state"`` (with ``k`` inside ``stiffness_range``) and ``"params"``
    as in :class:`PeriodicPendulumEnv`.

    ## Episode End

    ``terminated`` is always ``False`` (no failure state). Truncated after
    ``N = round(n_periods * 2 pi / (omega dt))`` steps, 100 by default (one period, 1 s). The env keeps
    its own time limit (registered with ``max_episode_steps=None``).

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> import vsa_envs
    >>> env = gym.make("vsa_envs/PendulumVSA-v0", k0=29.7, cubic_stiffness=10.0)
    >>> envs = gym.make_vec("vsa_envs/PendulumVSA-v0", num_envs=64, vectorization_mode="vector_entry_point")

    ```

    * ``omega`` (``2 pi`` rad/s), ``amplitude`` (1.5 rad), ``offset`` (0), ``harmonics`` (``(0, 0, 1)``), ``n_periods``
      (1.0), ``dt`` (0.01 s), ``substeps`` (2), ``Q`` (``(1000, 1000)``), ``params``, ``mass``, ``length``,
      ``damping``, ``max_episode_steps``, ``render_mode``: as in :class:`PendulumTrackEnv`.
    * ``R`` (``(0.1, 1e-4)``, a diagonal or a 2x2 matrix): the control weight.
    * ``max_torque`` (40 N m) and ``max_stiffness_rate`` (100 N m/(rad s)): the controls of action 1.
    * ``stiffness_range`` (``(0, 100)`` N m/rad): the actuator's stiffness limits.
    * ``k0`` (20 N m/rad): the initial stiffness.
    * ``cubic_stiffness`` (``kbar``, N m/rad^3; default 0, or ``params.cubic_stiffness``): the nonlinear
      spring of eq. (33).

    ## Version History

    * v0: Initial version.
    """

    model_class = VSAPendulum

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        omega: float = 2 * np.pi,
        amplitude: float = 1.5,
        offset: float = 0.0,
        harmonics: Sequence[float] = (0.0, 0.0, 1.0),
        n_periods: float = 1.0,
        dt: float = 0.01,
        substeps: int = 2,
        max_torque: float = 40.0,
        max_stiffness_rate: float = 100.0,
        stiffness_range: tuple[float, float] = (0.0, 100.0),
        k0: float = 20.0,
        cubic_stiffness: float | None = None,
        Q: Any = (1000.0, 1000.0),
        R: Any = (0.1, 1e-4),
        params: PendulumParams | None = None,
        damping: float | None = None,
        mass: float | None = None,
        length: float | None = None,
        max_episode_steps: int | None = None,
    ) -> None:
        self.max_torque = _positive(max_torque, "max_torque")
        self.max_stiffness_rate = _positive(max_stiffness_rate, "max_stiffness_rate")
        lo, hi = (float(v) for v in stiffness_range)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"stiffness_range must be finite (low, high) with low < high, got {stiffness_range!r}")
        self.stiffness_range = (lo, hi)
        self.k0 = float(k0)
        if not lo <= self.k0 <= hi:
            raise ValueError(f"k0 = {k0} is outside stiffness_range {self.stiffness_range}")
        self._initial_extra = (0.0, 0.0, self.k0)
        super().__init__(
            render_mode,
            reference=PeriodicPrimitive(tuple(harmonics), omega=omega, amplitude=amplitude, offset=offset),
            params=_pendulum_params(params, damping=damping, mass=mass, length=length, cubic_stiffness=cubic_stiffness),
            Q=Q,
            R=R,
            n_periods=n_periods,
            dt=dt,
            substeps=substeps,
            control_scale=(self.max_torque, self.max_stiffness_rate),
            max_episode_steps=max_episode_steps,
        )

    def _extra_state_bounds(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return (self.stiffness_range[0],), (self.stiffness_range[1],)

    def _apply_limits(self, x: Array) -> None:
        k = x[..., 2]  # a view, also for x of shape (3,)
        np.maximum(k, self.stiffness_range[0], out=k)
        np.minimum(k, self.stiffness_range[1], out=k)

    def _check_state(self, x: Array) -> None:
        lo, hi = self.stiffness_range
        if np.any(x[..., 2] < lo) or np.any(x[..., 2] > hi):
            raise ValueError(f"the initial stiffness must lie in stiffness_range {self.stiffness_range}")

    def _stiffness_fraction(self, x: Array) -> float:
        lo, hi = self.stiffness_range
        return (float(x[2]) - lo) / (hi - lo)


# ---------------------------------------------------------------------------------------------- vector env
def _from_template(name: str) -> property:
    """A read-only attribute of the vector env that is its template single env's ``name``."""
    return property(lambda self: getattr(self.template, name), doc=f"The single env's ``{name}``.")


class PeriodicPendulumVectorEnv(VectorEnv):
    """``num_envs`` copies of a :class:`PeriodicPendulumEnv` stepped as one batch.

    The vector env makes one single env of :attr:`env_class` from the same keyword arguments, its
    ``template``, and uses its spaces, model, task, observation and action maps on ``(num_envs, ...)``
    arrays: :meth:`HybridSimulator.step_batch` for the dynamics and ``task.running_cost`` on ``(B, n)``
    states for the rewards. Observations, rewards and ``info`` are those of the single env, batched
    (``info`` values are arrays of shape ``(num_envs,)``, with the usual ``"_key"`` masks, and
    ``info["events"]`` a list of ``num_envs`` lists).

    Autoreset is ``NEXT_STEP``: the step after an episode ends resets that sub-env (its action is
    ignored, reward 0, ``terminated = truncated = False``, masks ``False``) to the default initial state.
    ``reset(seed=s)`` seeds ``np_random`` with ``s`` and sub-env ``i``'s generator ``np_randoms[i]`` with
    ``s + i`` (as :class:`gymnasium.vector.SyncVectorEnv` seeds its envs); a list of seeds gives one per
    sub-env. The reset options are the single env's: ``"state"`` of shape ``(n,)`` or ``(num_envs, n)``,
    and ``"params"``, which sets the model of all sub-envs until the next ``reset()`` (autoresets keep it).

    Attributes: ``template``, ``model``, ``task``, ``simulator``, ``dt``, ``control_scale``,
    ``action_to_control``, ``control_to_action``, ``initial_state``, ``max_episode_steps`` as in the
    single env; ``state (B, n)``, ``step_index (B,)``, ``t (B,)``, ``mode (B,)`` (copies) and
    ``disturbance (B, m)`` (assign ``(m,)`` or ``(B, m)``; zeros after reset).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100, "autoreset_mode": AutoresetMode.NEXT_STEP}

    #: the single env class, set by subclasses
    env_class: type[PeriodicPendulumEnv]

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **kwargs: Any) -> None:
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"the vector env renders 'rgb_array' frames only, got render_mode={render_mode!r}")
        self.template = self.env_class(render_mode=render_mode, **kwargs)
        self.num_envs = B = int(num_envs)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self.template.metadata["render_fps"]}
        self.single_observation_space = self.template.observation_space
        self.single_action_space = self.template.action_space
        self.observation_space = batch_space(self.single_observation_space, B)
        self.action_space = batch_space(self.single_action_space, B)
        self._env_seeds: list[int] | None = None
        self._np_randoms: tuple[np.random.Generator, ...] | None = None
        self._start(np.tile(self.template.initial_state, (B, 1)))

    def _start(self, x: Array) -> None:
        """Start every sub-env's episode at the states ``x (B, n)``: time 0, mode 0, no disturbance."""
        B, m = self.num_envs, self.template.control_scale.size
        self._x = x
        self._modes = np.zeros(B, dtype=np.int64)
        self._steps = np.zeros(B, dtype=np.int64)
        self._prev_done = np.zeros(B, dtype=bool)
        self._disturbance = np.zeros((B, m))
        self._last_control = np.zeros((B, m))

    # --- attributes -----------------------------------------------------------------------------
    model = _from_template("model")
    task = _from_template("task")
    simulator = _from_template("simulator")
    dt = _from_template("dt")
    control_scale = _from_template("control_scale")
    max_episode_steps = _from_template("max_episode_steps")
    initial_state = _from_template("initial_state")
    action_to_control = _from_template("action_to_control")
    control_to_action = _from_template("control_to_action")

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
        self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict]:
        B, tpl = self.num_envs, self.template
        if seed is not None:
            seeds = [int(seed) + i for i in range(B)] if np.ndim(seed) == 0 else [int(s) for s in seed]
            if len(seeds) != B:
                raise ValueError(f"need one seed per sub-env ({B}), got {len(seeds)}")
            self._np_random, self._np_random_seed = seeding.np_random(seeds[0])
            self._env_seeds, self._np_randoms = seeds, None
        x0 = tpl.initial_state
        state, params = tpl._parse_options(options, ((x0.size,), (B, x0.size)))
        tpl._load_params(params)
        self._start(np.array(np.broadcast_to(x0 if state is None else state, (B, x0.size))))
        return tpl._observe(self._x, 0), {}

    def step(self, actions: Any) -> tuple[np.ndarray, Array, np.ndarray, np.ndarray, dict[str, Any]]:
        tpl, dt = self.template, self.dt
        a = _as_action(actions, self.action_space.shape)
        u = _clip_unit(a) * tpl.control_scale
        steps = self._steps
        k = int(steps[0])
        if not (steps == k).all():  # sub-envs are in lockstep unless reset apart: then t per env
            k = steps
        x_ref = tpl._x_ref_table[k] if np.max(k) < len(tpl._x_ref_table) else None
        terms = tpl.task.running_cost.terms(self._x, u, k * dt, x_ref)
        tracking, control = terms["tracking"], terms["control"]
        x, modes, events = tpl.simulator.step_batch(self._x, self._modes, u + self._disturbance, k * dt)
        tpl._apply_limits(x)
        steps = steps + 1
        k = k + 1
        cost = (tracking + control) * dt
        cost_tracking, cost_control = tracking * dt, control * dt
        done = self._prev_done  # NEXT_STEP autoreset of the envs whose episode ended at the last step
        if done.any():
            x[done], modes[done], steps[done], u[done] = tpl.initial_state, 0, 0, 0.0
            cost[done] = cost_tracking[done] = cost_control[done] = 0.0
            for b in np.flatnonzero(done):
                events[b] = []
            k = 0 if done.all() else steps
        self._x, self._modes, self._steps, self._last_control = x, modes, steps, u
        truncated = steps >= tpl.max_episode_steps
        self._prev_done = truncated.copy()  # the caller may change the array it gets
        stepped = ~done
        info = {
            "cost": cost,
            "cost_tracking": cost_tracking,
            "cost_control": cost_control,
            "time": steps * dt,
            "events": events,
        }
        for key in list(info):
            info["_" + key] = stepped.copy()
        return tpl._observe(x, k), -cost, np.zeros(self.num_envs, dtype=bool), truncated, info

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            gym.logger.warn("You are calling render without a render_mode: make the env with render_mode='rgb_array'.")
            return None
        return tuple(
            self.template._draw(self._x[b], int(self._steps[b]), self._last_control[b]) for b in range(self.num_envs)
        )

    def close_extras(self, **kwargs: Any) -> None:
        self.template.close()


class PendulumTrackVectorEnv(PeriodicPendulumVectorEnv):
    """Native vector env of :class:`PendulumTrackEnv` (``vsa_envs/PendulumTrack-v0``); same keyword
    arguments plus ``num_envs``. See :class:`PeriodicPendulumVectorEnv`."""

    env_class = PendulumTrackEnv


class PendulumVSAVectorEnv(PeriodicPendulumVectorEnv):
    """Native vector env of :class:`PendulumVSAEnv` (``vsa_envs/PendulumVSA-v0``); same keyword
    arguments plus ``num_envs``. See :class:`PeriodicPendulumVectorEnv`."""

    env_class = PendulumVSAEnv
