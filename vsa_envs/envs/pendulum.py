"""Periodic tracking with a single pendulum (paper 1, Sec. III-A) as Gymnasium environments.

=====================================  ==========================================================================
``vsa_envs/PendulumTrack-v0``          :class:`PendulumTrackEnv`: the torque-driven pendulum of eqs. (29)-(30)
                                       tracks ``y = 0.5 sin(t)`` (Sec. III-A-1)
``vsa_envs/PendulumVSA-v0``            :class:`PendulumVSAEnv`: the pendulum with a variable stiffness actuator,
                                       stiffness in the state (eq. 32), tracks ``y = 1.5 sin(2 pi t)``
                                       (Sec. III-A-2; the nonlinear spring of eq. 33 as an option)
=====================================  ==========================================================================

Both stand on the generic :class:`~vsa_envs.envs.base.HybridTaskEnv` (stepping, events, reward, episode
end, options, vector twin); this file holds only what is the pendulum's: the reference and its
observation bounds, the actuator limits, and the drawing. :class:`PendulumTrackVectorEnv` and
:class:`PendulumVSAVectorEnv` are their native vector envs
(``gym.make_vec(..., vectorization_mode="vector_entry_point")``).

The dynamics are :class:`~vsa_envs.models.Pendulum` / :class:`~vsa_envs.models.VSAPendulum`, the reward is
minus the running cost of :class:`~vsa_envs.tasks.PeriodicTrackingTask`. A planner that builds its problem
from ``env.unwrapped.model`` and ``env.unwrapped.task`` optimises exactly what the env scores.

The robot is in two places: its models, :mod:`vsa_envs.models.pendulum`, and this file, which holds everything else
of it: the envs, their vector twins, :class:`PendulumRenderer`, and paper 1's pendulum tasks that the reproductions
and tests plan without an env (:func:`pendulum_temporal_task`, :func:`pendulum_stiffness_tasks`, the cubic spring
:data:`PAPER1_KBAR`). The generic task classes are in :mod:`vsa_envs.tasks`, the Fourier primitive (shared with the
planners) in :mod:`vsa_envs.primitives`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from vsa_envs.envs.base import HybridTaskEnv, HybridTaskVectorEnv, make_params, positive
from vsa_envs.models.hybrid import Array
from vsa_envs.models.pendulum import Pendulum, PendulumParams, VSAPendulum
from vsa_envs.primitives import PeriodicPrimitive
from vsa_envs.tasks import PeriodicTrackingTask

__all__ = [
    "PAPER1_KBAR",
    "PendulumRenderer",
    "PendulumTrackEnv",
    "PendulumTrackVectorEnv",
    "PendulumVSAEnv",
    "PendulumVSAVectorEnv",
    "PeriodicPendulumEnv",
    "pendulum_stiffness_tasks",
    "pendulum_temporal_task",
]

_positive = positive


def _pendulum_params(params: PendulumParams | dict | None, **fields: float | None) -> PendulumParams:
    """``params`` (a :class:`PendulumParams`, a dict of its fields, or ``None`` for the defaults) with the
    fields that are not ``None`` replaced."""
    p = make_params(PendulumParams(), params)
    given = {k: float(v) for k, v in fields.items() if v is not None}
    return make_params(p, given) if given else p


# ---------------------------------------------------------------------------------------------- paper 1's tasks
#: cubic spring ``kbar`` of paper 1 eq. (33) (N m/rad^3), not given in the paper. Chosen so that the spring
#: matters at the task's amplitude without making the problem degenerate: at q = 1.5 rad, kbar q^2 = 22.5 N m/rad
#: is of the order of omega^2 = 39.5 and of g = 9.8, so the stiffness the plant needs,
#: omega^2 - g sin(q)/q - kbar q^2, swings between about 11 and 30 N m/rad over a period (strongly time-varying,
#: but positive, so a VSA can realise it); with kbar = 20 it would have to turn negative.
PAPER1_KBAR = 10.0

_PAPER1_Q = ((1000.0, 0.0), (0.0, 1000.0))


def pendulum_temporal_task(n_steps: int) -> PeriodicTrackingTask:
    """Paper 1 Sec. III-A-1 at omega = 1: ``y = 0.5 sin(t)``, ``Q = diag(1000, 1000)``, ``R = 0.1``, ``P_T = 0``,
    one period in ``n_steps`` steps (the count is kept when omega changes, eq. 19)."""
    ref = PeriodicPrimitive.sine(0.5, 1.0)
    return PeriodicTrackingTask(
        ref, Q=np.array(_PAPER1_Q), R=np.array([[0.1]]), state_dim=2, dt=2 * np.pi / n_steps, P_T=np.zeros(2)
    )


def pendulum_stiffness_tasks(dt: float = 0.01) -> tuple[PeriodicTrackingTask, PeriodicTrackingTask]:
    """Paper 1 Sec. III-A-2/3: ``y = 1.5 sin(2 pi t)``, one period; the augmented task (R on ``[u, k']``,
    for the VSA pendulum's state ``[q, q', k]``) and the plain one (R on ``u``, a fixed spring)."""
    ref = PeriodicPrimitive.sine(1.5, 2 * np.pi)
    aug = PeriodicTrackingTask(ref, Q=np.array(_PAPER1_Q), R=np.diag([0.1, 1e-4]), state_dim=3, dt=dt)
    plain = PeriodicTrackingTask(ref, Q=np.array(_PAPER1_Q), R=np.array([[0.1]]), state_dim=2, dt=dt)
    return aug, plain


# ---------------------------------------------------------------------------------------------- single env
class PeriodicPendulumEnv(HybridTaskEnv):
    """What both pendulum envs share: a pendulum model tracking a periodic reference with the paper's cost.

    Observation ``[state, sin phi, cos phi, y, y']``; the angle and velocity bounds follow the reference
    (``max(2 pi, 2 y_max)``, ``max(4 pi, 2 ydot_max)``); rendering draws the pendulum, the reference as a
    ghost, the control and (VSA) the stiffness. Everything else is :class:`~vsa_envs.envs.base.HybridTaskEnv`:
    see it for the attributes a planner or an agent uses (``model``, ``nominal_model``, ``task``,
    ``simulator``, ``dt``, ``t``, ``step_index``, ``state``, ``mode``, ``control_scale``, ``initial_state``,
    ``max_episode_steps``, ``observation_names``, ``observation_layout``, ``disturbance``, the maps
    ``action_to_control`` and ``control_to_action``) and the reset options (``"state"``, ``"params"``).
    """

    #: one period of the default reference: the registered TimeLimit (set per subclass)
    default_max_episode_steps: int | None = None
    mismatch_parameters = {"mass": ("mass",), "length": ("length",), "damping": ("damping",)}
    #: success of an episode (``baselines.compare.episode_success``): the RMS of ``q - y`` over the episode's
    #: steps below this bound (rad), without a failure. Measured at the nominal start (seed 0, 3 starts): the OC
    #: closed loop 0.002-0.009 rad (PendulumTrack-v0) and 0.000-0.025 rad (PendulumVSA-v0); zero action 0.37 and
    #: 0.71 rad (the references' amplitudes are 0.5 and 1.5 rad)
    success_rms_bound: float = 0.05
    success_criterion = (
        "RMS tracking error of the joint angle, sqrt(mean_k (q_k - y(t_k))^2) over the episode's steps, below "
        "0.05 rad, without a failure"
    )

    def __init__(
        self,
        render_mode: str | None,
        *,
        model: Pendulum | VSAPendulum,
        reference: PeriodicPrimitive,
        Q: Any,
        R: Any,
        n_periods: float,
        dt: float,
        substeps: int,
        control_scale: Sequence[float],
        initial_extra: Sequence[float] | None = None,
        stiffness_range: tuple[float, float] | None = None,
        max_episode_steps: int | None = None,
        miss_cost: float | None = None,
        failure_rate: float | None = None,
        param_ranges: dict | None = None,
    ) -> None:
        n = model.state_dim
        task = PeriodicTrackingTask(
            reference, Q=Q, R=R, state_dim=n, dt=float(dt), n_periods=float(n_periods), initial_extra=initial_extra
        )
        if task.running_cost.m != model.control_dim:
            raise ValueError(f"R must be a scalar, ({model.control_dim},) or square for {model.control_dim} inputs")
        _, (_, _, y_max, ydot_max) = task.feature_bounds()
        q_max, qdot_max = max(2 * np.pi, 2 * y_max), max(4 * np.pi, 2 * ydot_max)
        obs_low, obs_high = [-q_max, -qdot_max], [q_max, qdot_max]
        state_low = state_high = None
        if stiffness_range is not None:  # the VSA's stiffness k, state component 2
            obs_low.append(stiffness_range[0])
            obs_high.append(stiffness_range[1])
            state_low, state_high = [-np.inf, -np.inf, stiffness_range[0]], [np.inf, np.inf, stiffness_range[1]]
        super().__init__(
            model,
            task,
            control_scale=control_scale,
            substeps=substeps,
            render_mode=render_mode,
            max_episode_steps=max_episode_steps, miss_cost=miss_cost, failure_rate=failure_rate,
            param_ranges=param_ranges,
            state_low=state_low,
            state_high=state_high,
            state_obs_low=obs_low,
            state_obs_high=obs_high,
        )

    def _stiffness_fraction(self, x: Array) -> float | None:
        """The stiffness to draw, as a fraction of its range, or ``None``."""
        return None

    def _draw(self, x: Array, mode: int, step: int, control: Array) -> np.ndarray | None:
        if self._renderer is None:
            render_mode = "rgb_array" if self.render_mode is None else self.render_mode
            self._renderer = PendulumRenderer(render_mode, fps=self.metadata["render_fps"])
        return self._renderer.render(
            q=x[0],
            q_ref=self._task_features(step, 0, 0.0)[2],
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
    ``"state"`` and ``"params"`` give another initial state or other model parameters for the episode, ``"time"``
    a start along the reference at that time (see :class:`PeriodicPendulumEnv`).

    ## Episode End

    The episode is truncated after ``N = round(n_periods * 2 pi / (omega dt))`` steps (628 by default), one
    period of the reference: the id is registered with ``max_episode_steps = 628`` (``gym.make``'s ``TimeLimit``;
    ``env.unwrapped.max_episode_steps`` is ``N``; an env made directly, or with another horizon, truncates by
    itself). It terminates only on a failure (``info["failure"]``): a state beyond ``state_bound``
    (``"state_out_of_range"``) or not finite. A failure is charged ``miss_cost`` (1e4) plus ``failure_rate``
    (1e3 per second) of the horizon left (``info["cost_failure"]``), so it costs more than tracking with zero
    torque (J about 2,300) or with random torques (4,000-8,600) and failing earlier costs more.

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

    default_max_episode_steps = 628
    default_miss_cost = 1e4
    default_failure_rate = 1e3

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
        params: PendulumParams | dict | None = None,
        damping: float | None = None,
        mass: float | None = None,
        length: float | None = None,
        max_episode_steps: int | None = None,
        miss_cost: float | None = None,
        failure_rate: float | None = None,
        param_ranges: dict | None = None,
    ) -> None:
        self.max_torque = _positive(max_torque, "max_torque")
        super().__init__(
            render_mode,
            model=Pendulum(_pendulum_params(params, damping=damping, mass=mass, length=length)),
            reference=PeriodicPrimitive(tuple(harmonics), omega=omega, amplitude=amplitude, offset=offset),
            Q=Q,
            R=R,
            n_periods=n_periods,
            dt=dt,
            substeps=substeps,
            control_scale=(self.max_torque,),
            max_episode_steps=max_episode_steps, miss_cost=miss_cost, failure_rate=failure_rate,
            param_ranges=param_ranges,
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
    deterministic. Reset options ``"state"`` (with ``k`` inside ``stiffness_range``), ``"params"`` and ``"time"``
    as in :class:`PeriodicPendulumEnv`.

    ## Episode End

    Truncated after ``N = round(n_periods * 2 pi / (omega dt))`` steps, 100 by default (one period, 1 s; the id is
    registered with ``max_episode_steps = 100``, as :class:`PendulumTrackEnv`). It terminates only on a failure
    (``info["failure"]``: a state beyond ``state_bound``, or not finite), charged ``miss_cost`` (1e5) plus
    ``failure_rate`` (1e5 per second) of the horizon left (``info["cost_failure"]``): more than zero action (J about
    22,000) or random actions (20,000-32,000), and more the earlier it fails.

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
    * ``max_torque`` (40 N m) and ``max_stiffness_rate`` (100 N m/(rad s)): the physical controls at action
      ``+1`` of action components 0 and 1.
    * ``stiffness_range`` (``(0, 100)`` N m/rad): the actuator's stiffness limits.
    * ``k0`` (20 N m/rad): the initial stiffness.
    * ``cubic_stiffness`` (``kbar``, N m/rad^3; default 0, or ``params.cubic_stiffness``): the nonlinear
      spring of eq. (33).

    ## Version History

    * v0: Initial version.
    """

    default_max_episode_steps = 100
    default_miss_cost = 1e5
    default_failure_rate = 1e5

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
        params: PendulumParams | dict | None = None,
        damping: float | None = None,
        mass: float | None = None,
        length: float | None = None,
        max_episode_steps: int | None = None,
        miss_cost: float | None = None,
        failure_rate: float | None = None,
        param_ranges: dict | None = None,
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
        super().__init__(
            render_mode,
            model=VSAPendulum(
                _pendulum_params(params, damping=damping, mass=mass, length=length, cubic_stiffness=cubic_stiffness)
            ),
            reference=PeriodicPrimitive(tuple(harmonics), omega=omega, amplitude=amplitude, offset=offset),
            Q=Q,
            R=R,
            n_periods=n_periods,
            dt=dt,
            substeps=substeps,
            control_scale=(self.max_torque, self.max_stiffness_rate),
            initial_extra=(0.0, 0.0, self.k0),
            stiffness_range=self.stiffness_range,
            max_episode_steps=max_episode_steps, miss_cost=miss_cost, failure_rate=failure_rate,
            param_ranges=param_ranges,
        )

    def _stiffness_fraction(self, x: Array) -> float:
        lo, hi = self.stiffness_range
        return (float(x[2]) - lo) / (hi - lo)


# ---------------------------------------------------------------------------------------------- vector envs
class PendulumTrackVectorEnv(HybridTaskVectorEnv):
    """Native vector env of :class:`PendulumTrackEnv` (``vsa_envs/PendulumTrack-v0``); same keyword
    arguments plus ``num_envs``. See :class:`~vsa_envs.envs.base.HybridTaskVectorEnv`."""

    env_class = PendulumTrackEnv


class PendulumVSAVectorEnv(HybridTaskVectorEnv):
    """Native vector env of :class:`PendulumVSAEnv` (``vsa_envs/PendulumVSA-v0``); same keyword
    arguments plus ``num_envs``. See :class:`~vsa_envs.envs.base.HybridTaskVectorEnv`."""

    env_class = PendulumVSAEnv


# ---------------------------------------------------------------------------------------------- drawing
class PendulumRenderer:
    """Draws a pendulum hanging from the centre of a square canvas.

    Angles are measured from the downward vertical, counter-clockwise positive (the papers' ``q``).
    The frame shows the rod at ``q``, a grey ghost rod at the reference angle, a horizontal bar at the
    bottom for the normalised control (right = positive), and, when a stiffness is given, a spiral
    spring around the pivot (thicker and more orange when stiffer) with a gauge on the right.

    Args:
        render_mode: ``"rgb_array"`` (``render`` returns a ``uint8 (H, W, 3)`` array) or ``"human"``
            (``render`` shows the frame in a window, paced at ``fps``, and returns ``None``).
        fps: frames per second of a ``"human"`` window.
        size: side of the square frame (pixels).
    """

    def __init__(self, render_mode: str, fps: float, size: int = 500) -> None:
        from vsa_envs.envs.rendering import Canvas  # pygame is imported here, when a renderer is made

        self.canvas = Canvas(render_mode, fps, size, caption="vsa_envs pendulum")

    def close(self) -> None:
        """Close the window, if one is open."""
        self.canvas.close()

    def render(
        self, q: float, q_ref: float, control: float = 0.0, stiffness: float | None = None
    ) -> np.ndarray | None:
        """Draw one frame.

        Args:
            q: pendulum angle (rad).
            q_ref: reference angle (rad), drawn as a ghost.
            control: first control component in action units, [-1, 1].
            stiffness: stiffness as a fraction of its range, [0, 1]; ``None`` draws no spring.
        """
        return self.canvas.show(self._draw(float(q), float(q_ref), float(control), stiffness))

    # ------------------------------------------------------------------------------------------
    def _draw(self, q: float, q_ref: float, control: float, stiffness: float | None) -> Any:
        from vsa_envs.envs.rendering import GHOST, PIVOT, ROD, SOFT, STIFF, WHITE, control_bar

        pg, s = self.canvas.pg, self.canvas.size
        surf = pg.Surface((s, s))
        surf.fill(WHITE)
        c = (s // 2, s // 2)
        rod = 0.34 * s

        def tip(angle: float) -> tuple[int, int]:
            return round(c[0] + rod * math.sin(angle)), round(c[1] + rod * math.cos(angle))

        # the reference, a ghost
        pg.draw.line(surf, GHOST, c, tip(q_ref), max(2, s // 60))
        pg.draw.circle(surf, GHOST, tip(q_ref), s // 22, max(2, s // 120))
        # the spring of a variable stiffness actuator
        if stiffness is not None:
            frac = min(max(float(stiffness), 0.0), 1.0)
            colour = tuple(round(a + (b - a) * frac) for a, b in zip(SOFT, STIFF, strict=True))
            turns, r_max = 3.0, 0.09 * s
            pts = [
                (c[0] + r * math.cos(a), c[1] + r * math.sin(a))
                for a, r in ((2 * math.pi * turns * i / 90, r_max * (0.15 + 0.85 * i / 90)) for i in range(91))
            ]
            pg.draw.lines(surf, colour, False, pts, 1 + round(5 * frac))
            gauge = pg.Rect(round(0.92 * s), round(0.1 * s), round(0.03 * s), round(0.6 * s))
            filled = gauge.copy()
            filled.height = round(gauge.height * frac)
            filled.bottom = gauge.bottom
            pg.draw.rect(surf, colour, filled)
            pg.draw.rect(surf, PIVOT, gauge, 1)
        # the pendulum
        pg.draw.line(surf, ROD, c, tip(q), max(3, s // 40))
        pg.draw.circle(surf, ROD, tip(q), s // 22)
        pg.draw.circle(surf, PIVOT, c, max(3, s // 70))
        # the control, a bar from the centre of the bottom edge
        control_bar(pg, surf, control)
        pg.draw.line(surf, PIVOT, (c[0], round(0.92 * s)), (c[0], round(0.97 * s)), 1)
        return surf
