"""The optimal-control agent: a hybrid-iLQR plan behind Stable-Baselines3's ``predict``.

:class:`OCAgent` plans once (or repeatedly) with the hybrid iLQR of :mod:`planners` on a *copy* of the
env's model and the env's task (:func:`planners.task_problem`), and acts with the locally optimal
feedback law of paper 1 eq. (10) (paper 2 eq. 21, Algorithm 1 output)::

    u(x, t) = u_opt(t) + L(t) (x(t) - x_opt(t))

Modes:

* ``"open_loop"``: feedforward only, ``u = u_opt(t)``.
* ``"closed_loop"``: eq. (10) around the nominal plan.
* ``"receding_horizon"`` (periodic tasks): every ``replan_every`` steps, re-plan from the *measured* state
  over one task horizon tracking the reference from the current time (the problem's ``t0``),
  warm-started with the previous plan shifted by the elapsed steps; eq. (10) around the current plan.

**Across events** (multi-phase tasks, paper 2 Sec. III): the plan is indexed by *phase* and by the time
since the phase started, both read off the observation (the mode one-hot and the ``phase_time`` feature
of the env's :class:`~vsa_envs.envs.base.ObservationLayout`). When the env reports a switch, the next
phase of the plan starts at the detected event, wherever the planned switching instant was; a phase
that runs past its planned end holds its last feedforward and gain until its event. Paper 2 relies on
the feedback law to absorb this timing mismatch between the time-based plan and the event-based plant.

**Hop after hop** (a task that repeats a cycle, ``MultiPhaseTask.cycle``, e.g. the hopper's flight and
stance): the agent plans one cycle, ``task.first_cycle()``, and runs it cycle after cycle: env phase ``j``
runs plan phase ``j % cycle`` at the phase time the env reports, so the plan restarts at every detected
event (a touchdown re-indexes stance, a lift-off flight), and a phase that lasts longer than planned
holds its last control and gain, as above (paper 2 Sec. IV-C-3; restarting the phase clock at each event
is models.md §4.5's implementation choice).

The agent is a ``PolicyPredictor`` (``stable_baselines3.common.type_aliases``): ``predict(obs, state,
episode_start, deterministic) -> (action, state)`` with SB3's shapes, so
``stable_baselines3.common.evaluation.evaluate_policy`` runs it on a single env or a VecEnv. The
recurrent ``state`` is an int array ``(B,)``: each env's step index for a periodic task (with
``state=None`` read off the observation's phase ``(sin, cos)``), the current phase index of the task for a
multi-phase task (the env's phase, not reduced modulo a cycle); it restarts at 0 where ``episode_start`` is
true.

The agent refuses what it cannot honour, with a clear error: wrappers that change the observations or
actions it reads (``RescaleAction``, ``NormalizeObservation``, ...; make the agent for the unwrapped
env), NaN observations, and state limits of the env its plan cannot keep (the plan keeps them with a
penalty, :mod:`planners.constraints`). The model is deep-copied at construction: a later change of the
env's parameters (e.g. :class:`vsa_envs.wrappers.ParameterMismatch`) is a model *mismatch* it does not see.

Example::

    env = gym.make("vsa_envs/PendulumTrack-v0")
    agent = OCAgent.from_env(env, mode="closed_loop")
    mean_return, std_return = evaluate_policy(agent, env, n_eval_episodes=5)
    agent.save("plan.npz"); agent = OCAgent.load("plan.npz", env)
"""

from __future__ import annotations

import copy
import json
import os
from dataclasses import dataclass, field, replace
from typing import Any

import gymnasium as gym
import numpy as np

from planners import recipes
from planners._kernels import feedback as _feedback
from planners.constraints import plan_within_limits
from planners.core import trajectory_cost
from planners.ilqr import solve
from planners.problem import planned_task, task_problem, tracking_problem
from planners.temporal import optimize_frequency
from vsa_envs.envs.base import ObservationLayout
from vsa_envs.models.hybrid import Array
from vsa_envs.tasks import MultiPhaseTask, PeriodicTrackingTask

__all__ = ["MODES", "OCAgent", "Plan"]

#: the agent's control modes
MODES = ("open_loop", "closed_loop", "receding_horizon")

#: SB3's message for a Gym ``(obs, info)`` tuple passed to ``predict``
#: (``stable_baselines3/common/policies.py``, ``BasePolicy.predict``)
_TUPLE_ERROR = (
    "You have passed a tuple to the predict() function instead of a Numpy array or a Dict. "
    "You are probably mixing Gym API with SB3 VecEnv API: `obs, info = env.reset()` (Gym) "
    "vs `obs = vec_env.reset()` (SB3 VecEnv). "
    "See related issue https://github.com/DLR-RM/stable-baselines3/issues/1694 "
    "and documentation for more information: https://stable-baselines3.readthedocs.io/en/master/guide/vec_envs.html#vecenv-api-vs-gym-api"
)

_FORMAT_VERSION = 2

#: wrappers that leave the observation and action an agent reads as they are (or perturb them on
#: purpose: the noise wrappers of vsa_envs.wrappers); any other Observation/ActionWrapper is refused
_SAFE_WRAPPERS = frozenset({
    "TimeLimit", "OrderEnforcing", "PassiveEnvChecker", "RecordEpisodeStatistics", "RecordVideo",
    "HumanRendering", "RenderCollection", "ClipAction", "ImpulsePush", "ParameterMismatch", "ActionNoise",
    "ObservationNoise", "Monitor",
})  # fmt: skip


@dataclass(frozen=True)
class Plan:
    """A locally optimal feedback law, paper 1 eq. (10), sampled at the control steps.

    Attributes:
        t: sample times from the plan's start (s), (N+1,).
        x: optimal trajectory ``x_opt``, (N+1, n); post-jump at a phase start.
        u: feedforward ``u_opt``, (N, m), physical units.
        L: feedback gains, (N, m, n).
        cost: planned cost J (running + via-point + terminal, + the task's time cost for a plan of
            :meth:`OCAgent.from_env`) on the agent's model: what the env charges for the planned movement.
        converged: whether the iLQR reported convergence.
        status: the solver's status (``"converged"``, ``"stationary"``, ``"max_iter"``, ...; ``""`` unknown), and
            message: which test stopped the solve.
        phase_starts: node index where each phase starts, plus N at the end, (P+1,); ``(0, N)`` for one phase.
        phase_modes: the model mode of each phase, (P,).
    """

    t: Array
    x: Array
    u: Array
    L: Array
    cost: float
    converged: bool = True
    phase_starts: Array | None = field(default=None)
    phase_modes: Array | None = field(default=None)
    status: str = ""
    message: str = ""

    def __post_init__(self) -> None:
        if self.phase_starts is None:
            object.__setattr__(self, "phase_starts", np.array([0, self.n_steps], dtype=np.int64))
        if self.phase_modes is None:
            object.__setattr__(self, "phase_modes", np.zeros(len(self.phase_starts) - 1, dtype=np.int64))

    @property
    def n_steps(self) -> int:
        return int(self.u.shape[0])

    @property
    def n_phases(self) -> int:
        return len(self.phase_modes)

    @classmethod
    def from_result(cls, result: Any, problem: Any = None, cost: float | None = None) -> Plan:
        """From an ``ILQRResult`` (fields ``t, x, u, L, cost, converged``) of ``problem`` (for its phases);
        ``cost`` replaces ``result.cost`` (e.g. without a constraint penalty)."""
        starts = modes = None
        if problem is not None:
            starts = np.asarray(problem.phase_starts, dtype=np.int64)
            modes = np.array([ph.mode for ph in problem.phases], dtype=np.int64)
        return cls(
            t=np.asarray(result.t, dtype=np.float64),
            x=np.asarray(result.x, dtype=np.float64),
            u=np.asarray(result.u, dtype=np.float64),
            L=np.asarray(result.L, dtype=np.float64),
            cost=float(result.cost if cost is None else cost),
            converged=bool(getattr(result, "converged", True)),
            phase_starts=starts,
            phase_modes=modes,
            status=str(getattr(result, "status", "")),
            message=str(getattr(result, "message", "")),
        )

    def control(self, k: Array, x: Array, feedback: bool = True) -> Array:
        """Eq. (10) at step indices ``k`` (B,) for states ``x`` (B, n): ``(B, m)``."""
        k = np.clip(np.asarray(k, dtype=np.int64), 0, self.n_steps - 1)
        if not feedback:
            return self.u[k]
        return _feedback(x, self.x[k], self.u[k], self.L[k])  # the one feedback law, unclipped here

    def index(self, phase: Array, phase_time: Array, dt: float) -> Array:
        """Step index of the plan ``(B,)`` for envs in ``phase`` (B,) at ``phase_time`` (B,) s into it:
        the phase's start node plus the nearest step, held at the phase's last step once it is over."""
        phase = np.asarray(phase, dtype=np.int64)
        start, end = self.phase_starts[phase], self.phase_starts[phase + 1]
        return np.minimum(np.maximum(start + self.steps_into(phase_time, dt), start), end - 1)

    @staticmethod
    def steps_into(phase_time: Array, dt: float) -> Array:
        """The nearest whole number of steps ``(B,)`` in ``phase_time`` (B,) s (not held at the phase's end)."""
        return np.rint(np.asarray(phase_time, dtype=np.float64) / dt).astype(np.int64)

    def shifted(self, k: int) -> Array:
        """The feedforward shifted ``k`` steps left, wrapped periodically: warm start for a re-plan."""
        return np.roll(self.u, -int(k), axis=0)


def _base_env(env: Any) -> Any:
    """The env of this package behind ``env`` (a wrapped env, or a native vector env's template),
    checking that no wrapper on the way changes the observations or actions the agent reads."""
    e = env
    while True:
        name = type(e).__name__
        inner = getattr(e, "env", None)
        if inner is None or inner is e:
            break
        changes = isinstance(e, (gym.ObservationWrapper, gym.ActionWrapper))
        vector_changes = isinstance(e, (gym.vector.VectorObservationWrapper, gym.vector.VectorActionWrapper))
        try:
            spaces_differ = e.observation_space != inner.observation_space or e.action_space != inner.action_space
        except AttributeError:
            spaces_differ = False
        if name not in _SAFE_WRAPPERS and (changes or vector_changes or spaces_differ):
            raise ValueError(
                f"OCAgent cannot act through the wrapper {name}: it changes the observations or actions the "
                "agent reads (the agent's law is in the env's own units). Build the agent for the unwrapped "
                "env, or apply the wrapper's transformation around predict() yourself."
            )
        e = inner
    base = getattr(e, "unwrapped", e)
    if hasattr(base, "template"):  # a native vector env of this package
        base = base.template
    for attr in ("model", "task"):
        if not hasattr(base, attr):
            raise TypeError(f"OCAgent needs an env of vsa_envs (with unwrapped.{attr}); got {type(base).__name__}")
    return base


def _default_layout(n: int, task: Any) -> ObservationLayout:
    if isinstance(task, MultiPhaseTask):
        raise ValueError("an agent for a multi-phase task needs the env's observation_layout")
    return ObservationLayout(tuple(range(n)), periodic_phase=(n, n + 1))


def _task_summary(task: Any) -> dict[str, Any]:
    """What ``load`` compares between a saved plan's task and an env's task."""
    if isinstance(task, PeriodicTrackingTask):
        ref = task.reference
        return {"kind": "periodic", "dt": task.dt, "n_steps": task.n_steps, "omega": ref.omega,
                "amplitude": ref.amplitude, "offset": ref.offset, "theta": list(ref.theta)}
    return {"kind": "multiphase", "dt": task.dt, "durations": task.durations.tolist(),
            "modes": [ph.mode for ph in task.phases]}


class OCAgent:
    """Hybrid-iLQR agent with SB3's ``predict`` (see the module docstring).

    Build it with :meth:`from_env` (plans now) or :meth:`load` (a saved plan). Attributes of note:
    ``plan`` (the nominal :class:`Plan`), ``model`` (the agent's own copy), ``task``, ``mode``,
    ``replan_every``, ``omega`` (the reference frequency the plan tracks, periodic tasks),
    ``layout`` (where it reads the observation), ``limit_weight`` (the state-limit penalty the plan
    needed; 0: none), ``cycle`` (phases per cycle when the plan is one cycle of a repeating task, run
    cycle after cycle; else ``None``).
    """

    def __init__(
        self,
        model: Any,
        task: Any,
        plan: Plan,
        *,
        obs_dim: int,
        action_offset: Array,
        action_gain: Array,
        mode: str = "closed_loop",
        replan_every: int | None = None,
        solver_options: Any = None,
        replan_options: Any = None,
        integrator: str = "rk4",
        phase0: float = 0.0,
        omega: float | None = None,
        stiffness_schedule: Array | None = None,
        layout: ObservationLayout | None = None,
        limit_weight: float = 0.0,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        self.model = model
        self.task = task
        self.plan = plan
        self.mode = mode
        self.n = int(plan.x.shape[1])
        self.m = int(plan.u.shape[1])
        self.obs_dim = int(obs_dim)
        self.dt = float(task.dt)
        self.multiphase = isinstance(task, MultiPhaseTask)
        self.layout = layout if layout is not None else _default_layout(self.n, task)
        if len(self.layout.state) != self.n:
            raise ValueError(f"layout.state names {len(self.layout.state)} components, the plan has {self.n}")
        if self.multiphase and (self.layout.phase_time is None or (model.n_modes > 1 and self.layout.mode is None)):
            raise ValueError("a multi-phase agent needs the mode and phase_time in the observation layout")
        self.cycle = _plan_cycle(task, plan) if self.multiphase else None
        # action = offset + gain * u (the env's control_to_action, which is affine)
        self.action_offset = np.asarray(action_offset, dtype=np.float64).reshape(self.m)
        self.action_gain = np.asarray(action_gain, dtype=np.float64).reshape(self.m)
        if mode == "receding_horizon":
            if self.multiphase:
                raise ValueError("receding_horizon re-plans periodic tasks only; use closed_loop on a multi-phase "
                                 "task (its feedback law follows the switches)")
            replan_every = 10 if replan_every is None else int(replan_every)
            if replan_every < 1:
                raise ValueError("replan_every must be >= 1")
        self.replan_every = replan_every
        self.solver_options = solver_options
        self.replan_options = replan_options if replan_options is not None else solver_options
        self.integrator = integrator
        self.phase0 = float(phase0)
        self.omega = None if self.multiphase else float(task.reference.omega if omega is None else omega)
        self.stiffness_schedule = stiffness_schedule
        self.limit_weight = float(limit_weight)
        # receding horizon: the current plan of each env of a batch and the step it started at
        self._rh_plans: dict[int, tuple[Plan, int]] = {}
        self.n_replans = 0

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_env(
        cls,
        env: Any,
        mode: str = "closed_loop",
        replan_every: int | None = None,
        optimize_frequency: bool = False,
        optimize_stiffness: bool = False,
        x0: Array | None = None,
        solver_options: Any = None,
        replan_options: Any = None,
        integrator: str = "rk4",
        u_init: Array | None = None,
        temporal_options: Any = None,
        recipe: Any = "auto",
        shipped: bool = True,
    ) -> OCAgent:
        """Plan for ``env``: an env of this package, wrapped or not, or its native vector env.

        By default the env's task is planned by its recipe (:func:`planners.recipes.recipe_for`: e.g. the MACCEPA
        brachiator's pumping start and ``dt`` continuation, the hopper's time-optimised cycle), and where the
        package ships the converged plan of that recipe for this model, task and code
        (``planners/plans/``, :mod:`planners.recipes`) it is loaded instead of planned (``agent.plan_source``:
        ``"shipped"``, ``"recipe"`` or ``"solve"``). Giving ``u_init``, ``solver_options``, another integrator or an
        optimisation flag plans as asked instead: one solve, no recipe.

        Args:
            env: the env; its ``unwrapped.model`` is deep-copied, ``unwrapped.task`` is used as is, its
                ``state_low`` / ``state_high`` limits are kept by the plan (a penalty where they bind).
            mode: one of :data:`MODES`.
            replan_every: receding horizon period K in steps (default 10).
            optimize_frequency: run the temporal optimisation of the reference frequency (paper 1
                Sec. II-C, Algorithm 1 steps 5-10, :func:`planners.temporal.optimize_frequency`) and
                plan at the optimal ``omega`` (``agent.omega``, ``agent.task``). The env scores its own
                reference: evaluate such an agent on an env made with ``omega=agent.omega`` (same ``dt``).
            optimize_stiffness: plan the time-varying stiffness by state augmentation (paper 1
                Sec. II-D, Algorithm 1 output ``k(t)``, kept in ``agent.stiffness_schedule``); only for
                a model with ``k`` in its state (the VSA pendulum, whose default plan is already this).
            temporal_options: ``planners.temporal.TemporalOptions`` for ``optimize_frequency``.
            x0: initial state of the plan (default: the task's ``initial_state``).
            solver_options: passed to ``planners.solve`` for the nominal plan.
            replan_options: passed to ``planners.solve`` when re-planning (default: solver_options).
            integrator: discretisation of the planner's problem.
            u_init: initial control sequence (N, m) for the nominal plan (default: zeros); for a task that
                repeats a cycle (``task.cycle``), the plan is of one cycle (``task.first_cycle()``), so N is
                one cycle's steps.
            recipe: ``"auto"`` (the env's recipe unless one of the arguments above asks for a plain solve),
                ``None`` (one solve from ``u_init`` or zeros, the planner alone) or a recipe object of
                :mod:`planners.recipes`.
            shipped: load the shipped plan where its key matches (the env's recipe only); ``False``: plan.

        Raises:
            ValueError: a wrapper changes the observations or actions; the plan cannot keep the env's
                state limits; a switch of the plan is not reachable (see :func:`planners.task_problem`).
        """
        base = _base_env(env)
        model = copy.deepcopy(base.model)
        task = base.task
        space = getattr(env, "single_observation_space", None) or env.observation_space
        obs_dim = int(np.prod(space.shape))
        layout = getattr(base, "observation_layout", None)
        offset, gain = _affine_action_map(base, model.control_dim)
        u_lo, u_hi = _control_box(offset, gain)
        if x0 is None:
            x0 = _nominal_initial_state(base)
        omega = None
        stiffness_schedule = None
        weight = 0.0
        if isinstance(recipe, str):
            if recipe != "auto":
                raise ValueError(f"recipe must be 'auto', None or a recipe object, got {recipe!r}")
            custom = (u_init is not None or solver_options is not None or optimize_frequency or optimize_stiffness
                      or integrator != "rk4")  # fmt: skip
            recipe = None if custom else recipes.recipe_for(base)
        elif recipe is not None and (optimize_frequency or optimize_stiffness or u_init is not None):
            raise ValueError("a recipe makes its own initial controls and schedule: give no u_init nor optimize_*")
        source = "solve"
        key = None
        if recipe is not None:
            key = recipes.plan_key(base, recipe, x0, integrator)
            if shipped and recipe == recipes.recipe_for(base):
                agent = _load_shipped(env, key, mode=mode, replan_every=replan_every, solver_options=solver_options,
                                      replan_options=replan_options)  # fmt: skip
                if agent is not None:
                    return agent
            plan, weight = recipe.plan(base, model, task, x0, u_lo, u_hi, integrator)
            source = "recipe"
        elif optimize_frequency:
            if not isinstance(task, PeriodicTrackingTask):
                raise ValueError("optimize_frequency is for periodic tasks (paper 1); see planners.optimize_times")
            task, plan, omega = _optimise_frequency(model, task, x0, temporal_options, integrator, u_lo, u_hi)
        elif optimize_stiffness:
            plan, stiffness_schedule = _optimise_stiffness(model, task, x0, solver_options, integrator, u_lo, u_hi)
        else:
            # a repeating task (a gait): plan one cycle, run it cycle after cycle (plan phase = env phase % cycle)
            planned = planned_task(task)
            problem = task_problem(model, planned, x0=x0, integrator=integrator, u_min=u_lo, u_max=u_hi)
            plan, weight = _plan(problem, base, u_init, solver_options)
        agent = cls(
            model,
            task,
            plan,
            obs_dim=obs_dim,
            action_offset=offset,
            action_gain=gain,
            mode=mode,
            replan_every=replan_every,
            solver_options=solver_options,
            replan_options=replan_options,
            integrator=integrator,
            omega=omega,
            stiffness_schedule=stiffness_schedule,
            layout=layout,
            limit_weight=weight,
        )
        agent.plan_source = source
        agent.plan_key = key
        return agent

    # ------------------------------------------------------------------ SB3 interface
    def predict(
        self,
        observation: Array,
        state: Any = None,
        episode_start: Array | None = None,
        deterministic: bool = True,
    ) -> tuple[Array, Array]:
        """SB3's ``predict``: actions in the env's normalised action space, clipped to [-1, 1].

        Args:
            observation: one observation ``(obs_dim,)`` or a batch ``(B, obs_dim)``, finite.
            state: int ``(B,)`` as returned by the previous call (the step index of a periodic task, the
                phase of a multi-phase task); ``None``: read off the observation.
            episode_start: bool ``(B,)``; where true the state restarts at 0 (and a receding
                horizon agent drops its current plan for that env).
            deterministic: ignored (the law is deterministic).

        Returns:
            ``(action, next_state)``: action ``(m,)`` or ``(B, m)`` float32, next_state int ``(B,)``.

        Raises:
            ValueError: a tuple ``(obs, info)``, a wrong shape, or a non-finite observation.
        """
        if isinstance(observation, tuple) and len(observation) == 2 and isinstance(observation[1], dict):
            raise ValueError(_TUPLE_ERROR)
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        if obs.ndim not in (1, 2) or obs.shape[-1] != self.obs_dim:
            raise ValueError(
                f"observation must have shape ({self.obs_dim},) or (B, {self.obs_dim}), got {obs.shape}"
            )
        if not np.isfinite(obs).all():
            raise ValueError("observation must be finite (got NaN or inf): the feedback law would act on it")
        obs = obs.reshape(-1, self.obs_dim)
        batch = obs.shape[0]
        given = None
        if state is not None:
            given = np.array(state, dtype=np.int64).reshape(-1)
            if given.size == 1 and batch > 1:
                given = np.full(batch, int(given[0]), dtype=np.int64)
            if given.shape != (batch,):
                raise ValueError(f"state must have shape ({batch},), got {np.shape(state)}")
        start = np.zeros(batch, dtype=bool)
        if episode_start is not None:
            start = np.broadcast_to(np.asarray(episode_start, dtype=bool).reshape(-1), (batch,))
        x = self.layout.state_of(obs)
        if self.multiphase:
            phase = self._phase_of(obs, None if given is None else np.where(start, 0, given))
            u = self._multiphase_control(x, phase, obs[:, self.layout.phase_time])
            next_state = phase
        else:
            if given is None:
                steps = self._steps_from_phase(obs)
                restart = steps == 0
            else:
                steps, restart = given, np.zeros(batch, dtype=bool)
            steps = np.where(start, 0, steps)
            u = self.control(x, steps, restart | start)
            next_state = steps + 1
        action = np.clip(self.action_offset + self.action_gain * u, -1.0, 1.0).astype(np.float32)
        return (action[0] if single else action), next_state

    def with_mode(self, mode: str, replan_every: int | None = None, replan_options: Any = None) -> OCAgent:
        """The same plan run in another ``mode`` (a new agent; the plan, the model and the task are shared, not
        copied): e.g. the open loop and the receding horizon of one closed-loop plan, as a comparison runs them."""
        return type(self)(
            self.model, self.task, self.plan, obs_dim=self.obs_dim, action_offset=self.action_offset,
            action_gain=self.action_gain, mode=mode, replan_every=replan_every, solver_options=self.solver_options,
            replan_options=replan_options if replan_options is not None else self.replan_options,
            integrator=self.integrator, phase0=self.phase0, omega=self.omega,
            stiffness_schedule=self.stiffness_schedule, layout=self.layout, limit_weight=self.limit_weight,
        )  # fmt: skip

    def reset(self) -> None:
        """Forget the receding-horizon plans (every env restarts from the nominal plan)."""
        self._rh_plans.clear()

    # ------------------------------------------------------------------ control law
    def _phase_of(self, obs: Array, tracked: Array | None) -> Array:
        """The phase of each observation (of the plan; of the task when the plan is one cycle of it, see
        :attr:`cycle`): the env's phase feature where the layout has one, else the first phase at or after
        ``tracked`` (0 if ``None``) whose mode is the observed mode."""
        n_phases = self.plan.n_phases if self.cycle is None else self.task.n_phases
        if self.layout.phase is not None:  # the env says which phase it is in
            phase = np.rint(obs[:, self.layout.phase]).astype(np.int64)
            return np.clip(phase, 0, n_phases - 1)
        modes = self.layout.mode_of(obs)
        start = np.zeros(len(obs), dtype=np.int64) if tracked is None else np.clip(tracked, 0, n_phases - 1)
        out = np.empty(len(obs), dtype=np.int64)
        pm = self.plan.phase_modes if self.cycle is None else np.array([ph.mode for ph in self.task.phases])
        for b in range(len(obs)):
            hits = np.flatnonzero(pm[start[b]:] == modes[b])
            if hits.size == 0:
                raise ValueError(f"the env is in mode {modes[b]}, which no phase of the plan from phase {start[b]} "
                                 f"has (plan modes {pm.tolist()})")
            out[b] = start[b] + hits[0]
        return out

    def _multiphase_control(self, x: Array, phase: Array, phase_time: Array) -> Array:
        """Physical control ``(B, m)`` of a multi-phase plan for states ``x (B, n)`` in the task's ``phase (B,)``,
        ``phase_time (B,)`` s into it: eq. (10) at the plan's node of that time in the phase.

        Across a switch (issue 19 item 3): at the control step that starts at a phase's planned end (the step index
        one past the phase's last node) the switch is due inside this step; the env has not seen it yet (it fires
        on the guard, a little after the planned instant), but the command is held through it. The law of the next
        phase is applied there, at its first node and at the state the jump will give (``model.jump``), sent as
        the command that the switch re-bases into it (``model.control_jump`` is its own inverse on every model
        here: the identity or the MACCEPA servo's mirror; :meth:`_control_jump_is_involution` checks it, else the
        old phase's last node is held as before). A switch microseconds late then costs microseconds of the old
        command, not a control step of it; LinearSwitching-v0's closed loop went from +0.42 % to -0.02 % of the
        plan's J. A switch later than that step, or one the plan does not continue after (the task's last
        phase, and the end of a plan of one cycle: the hopper's lift-off, where the next cycle's flight command
        held through the last instants of stance pulls the foot off the ground, a ``negative_normal_force``
        failure after one hop), holds the phase's last node."""
        plan = self.plan
        plan_phase = phase if self.cycle is None else np.mod(phase, self.cycle)
        feedback = self.mode == "closed_loop"
        u = plan.control(plan.index(plan_phase, phase_time, self.dt), x, feedback=feedback)
        length = plan.phase_starts[plan_phase + 1] - plan.phase_starts[plan_phase]
        due = np.flatnonzero(plan.steps_into(phase_time, self.dt) == length)  # the step at the phase's planned end
        for b in due:
            j = int(phase[b])
            tr = self.task.phases[j].transition
            if tr is None or j + 1 >= self.task.n_phases or not self._control_jump_is_involution(tr):
                continue
            nxt = int(plan_phase[b]) + 1
            if nxt >= plan.n_phases:  # the end of a plan of one cycle: not across the wrap (see above)
                continue
            xp = np.asarray(self.model.jump(tr, x[b]), dtype=np.float64)
            if not np.all(np.isfinite(xp)):
                continue
            un = plan.control(np.array([plan.phase_starts[nxt]]), xp[None], feedback=feedback)[0]
            u[b] = np.asarray(self.model.control_jump(tr, un), dtype=np.float64)
        return u

    def _control_jump_is_involution(self, transition: int) -> bool:
        """Whether the model's ``control_jump`` of ``transition`` is its own inverse (remembered per transition):
        checked on the command box's corners and centre."""
        memo = self.__dict__.setdefault("_involution", {})
        if transition not in memo:
            lo, hi = _control_box(self.action_offset, self.action_gain)
            pts = np.stack([lo, hi, 0.5 * (lo + hi), np.where(np.arange(self.m) % 2 == 0, lo, hi)])
            pts = np.where(np.isfinite(pts), pts, 1.0)
            back = np.stack([self.model.control_jump(transition, self.model.control_jump(transition, p)) for p in pts])
            memo[transition] = bool(np.allclose(back, pts, rtol=0.0, atol=1e-12))
        return memo[transition]

    def control(self, x: Array, steps: Array, restart: Array | None = None) -> Array:
        """Physical control ``(B, m)`` for states ``x`` (B, n) at step indices ``steps`` (B,) of a periodic plan."""
        x = np.asarray(x, dtype=np.float64).reshape(-1, self.n)
        steps = np.asarray(steps, dtype=np.int64).reshape(-1)
        if self.mode != "receding_horizon":
            k = self._plan_index(steps)
            return self.plan.control(k, x, feedback=self.mode == "closed_loop")
        restart = np.zeros(len(steps), dtype=bool) if restart is None else np.asarray(restart, dtype=bool)
        u = np.empty((len(steps), self.m))
        for b in range(len(steps)):
            s = int(steps[b])
            fresh = restart[b] or b not in self._rh_plans or s < self._rh_plans[b][1]
            if fresh:
                self._rh_plans[b] = (self.plan, 0)
            plan, start = self._rh_plans[b]
            if fresh or s - start >= self.replan_every:
                # re-plan from the measured state, warm-started with the shifted previous plan
                plan = self.replan(x[b], s, warm_start=plan.shifted(s - start))
                self._rh_plans[b] = (plan, s)
                start = s
            u[b] = plan.control(np.array([s - start]), x[b : b + 1], feedback=True)[0]
        return u

    def replan(self, x: Array, step: int, warm_start: Array | None = None) -> Plan:
        """Plan one task horizon from the measured state ``x`` (n,) at step ``step``, tracking the
        reference from time ``t0 = step * dt`` (the problem's ``t0``: the running cost is evaluated at
        the absolute times ``t0 + k dt``)."""
        lo, hi = _control_box(self.action_offset, self.action_gain)
        problem = tracking_problem(
            self.model, self.task, x0=np.asarray(x, dtype=np.float64), integrator=self.integrator, u_min=lo, u_max=hi
        )
        problem = replace(problem, t0=float(step * self.dt))
        result = solve(problem, u_init=warm_start, options=self.replan_options)
        self.n_replans += 1
        return Plan.from_result(result)

    def _plan_index(self, steps: Array) -> Array:
        """Plan index of each step: beyond the horizon the (periodic) plan is repeated."""
        return np.mod(steps, self.plan.n_steps)

    def _steps_from_phase(self, obs: Array) -> Array:
        """Step index from the observation's ``(sin phi, cos phi)``, in the first period."""
        i_sin, i_cos = self.layout.periodic_phase
        phase = np.arctan2(obs[:, i_sin], obs[:, i_cos]) - self.task.reference.phase0
        t = np.mod(phase, 2 * np.pi) / self.task.reference.omega
        steps = np.rint(t / self.dt).astype(np.int64)
        per_period = max(1, int(round(self.task.reference.period / self.dt)))
        return np.mod(steps, per_period)

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | os.PathLike) -> None:
        """Write the plan and the agent's settings to a plain ``.npz`` (no pickles)."""
        meta = {
            "format_version": _FORMAT_VERSION,
            "mode": self.mode,
            "replan_every": self.replan_every,
            "integrator": self.integrator,
            "omega": self.omega,
            "dt": self.dt,
            "obs_dim": self.obs_dim,
            "model_class": type(self.model).__name__,
            "model_params": _params_dict(self.model),
            "task": _task_summary(self.task),
            "converged": self.plan.converged,
            "status": self.plan.status,
            "message": self.plan.message,
            "limit_weight": self.limit_weight,
            "layout": dataclass_dict(self.layout),
            # what the plan was computed for and by (planners.recipes): the task planned (one cycle of a repeating
            # task), the code, and the recipe's key where a recipe made it
            "plan_task": _task_summary(self._planned_task()),
            "task_digest": recipes.task_digest(self._planned_task()),
            "code_fingerprint": recipes.code_fingerprint(self.model),
            "plan_key": getattr(self, "plan_key", None),
        }
        arrays = {
            "t": self.plan.t,
            "x": self.plan.x,
            "u": self.plan.u,
            "L": self.plan.L,
            "cost": np.float64(self.plan.cost),
            "phase_starts": self.plan.phase_starts,
            "phase_modes": self.plan.phase_modes,
            "action_offset": self.action_offset,
            "action_gain": self.action_gain,
            "meta": np.array(json.dumps(meta)),
        }
        if self.stiffness_schedule is not None:
            arrays["stiffness_schedule"] = np.asarray(self.stiffness_schedule, dtype=np.float64)
        np.savez(path, **arrays)

    def _planned_task(self) -> Any:
        """The task the plan is of: one cycle of a repeating task run cycle after cycle, else the task."""
        return self.task.first_cycle() if self.cycle is not None else self.task

    @classmethod
    def load(cls, path: str | os.PathLike, env: Any, mode: str | None = None, check_code: bool = True,
             **overrides: Any) -> OCAgent:  # fmt: skip
        """Load a plan saved by :meth:`save` for ``env``, whose model (class and parameters), task (kind,
        ``dt``, horizon, reference or phases; of a multi-phase task its costs and initial state too; the first cycle
        for a plan of one cycle of a repeating task) and observation size must be the plan's: a mismatch raises
        ``ValueError`` naming it. With ``check_code`` a plan whose code fingerprint
        (:func:`planners.recipes.code_fingerprint`) is not this code's is refused too (``ValueError``, "stale"):
        the planner or the model changed since it was computed. The env's model is deep-copied (for
        re-planning). ``mode`` and keyword ``overrides`` (``replan_every``, ``replan_options``, ...) replace the
        saved settings. A plan at an optimised frequency is for an env made with ``omega=agent.omega``."""
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            starts = data["phase_starts"] if "phase_starts" in data.files else None
            modes = data["phase_modes"] if "phase_modes" in data.files else None
            plan = Plan(
                t=data["t"], x=data["x"], u=data["u"], L=data["L"], cost=float(data["cost"]),
                converged=bool(meta.get("converged", True)), phase_starts=starts, phase_modes=modes,
                status=str(meta.get("status", "")), message=str(meta.get("message", "")),
            )  # fmt: skip
            offset, gain = data["action_offset"], data["action_gain"]
            schedule = data["stiffness_schedule"] if "stiffness_schedule" in data.files else None
        base = _base_env(env)
        model = copy.deepcopy(base.model)
        if meta.get("model_class") != type(model).__name__:
            raise ValueError(f"plan is for a {meta.get('model_class')}, the env has a {type(model).__name__}")
        saved, ours = meta.get("model_params", {}), _params_dict(model)
        diff = sorted(k for k in set(saved) | set(ours) if not _same(saved.get(k), ours.get(k)))
        if diff:
            raise ValueError(f"plan's model parameters differ from the env's in {diff}: "
                             f"{ {k: saved.get(k) for k in diff} } vs { {k: ours.get(k) for k in diff} }")
        if plan.x.shape[1] != model.state_dim or plan.u.shape[1] != model.control_dim:
            raise ValueError("plan shapes do not match the env's model")
        task = base.task
        one_cycle = isinstance(task, MultiPhaseTask) and task.cycle is not None and plan.n_phases == task.cycle \
            and task.n_phases != task.cycle  # fmt: skip
        planned = task.first_cycle() if one_cycle else task
        if "plan_task" in meta:
            _check_task(meta["plan_task"], _task_summary(planned))
        elif "task" in meta:
            _check_task(meta["task"], _task_summary(task))
        elif not np.isclose(meta.get("dt", task.dt), task.dt):
            raise ValueError(f"plan's dt {meta.get('dt')} differs from the env's {task.dt}")
        if isinstance(task, MultiPhaseTask) and meta.get("task_digest") not in (None, recipes.task_digest(planned)):
            raise ValueError("the plan's task differs from the env's in its costs, weights or initial state "
                             "(planners.recipes.task_digest)")
        if check_code and meta.get("code_fingerprint") not in (None, recipes.code_fingerprint(model)):
            raise ValueError(f"stale plan: computed by other code (fingerprint {meta['code_fingerprint']}, this code's "
                             f"{recipes.code_fingerprint(model)}); re-plan (python -m planners.recipes --rebuild for "
                             "the shipped plans) or load with check_code=False")  # fmt: skip
        space = getattr(env, "single_observation_space", None) or env.observation_space
        if int(meta["obs_dim"]) != int(np.prod(space.shape)):
            raise ValueError(f"plan is for observations of size {meta['obs_dim']}, the env's are {space.shape}")
        kwargs = dict(
            mode=mode or meta["mode"],
            replan_every=meta.get("replan_every"),
            integrator=meta.get("integrator", "rk4"),
            omega=meta.get("omega"),
            limit_weight=meta.get("limit_weight", 0.0),
            layout=getattr(base, "observation_layout", None),
        )
        kwargs.update(overrides)
        agent = cls(
            model, task, plan, obs_dim=int(meta["obs_dim"]), action_offset=offset, action_gain=gain,
            stiffness_schedule=schedule, **kwargs,
        )  # fmt: skip
        agent.plan_source = "loaded"
        agent.plan_key = meta.get("plan_key")
        return agent

    def __repr__(self) -> str:
        omega = "" if self.omega is None else f", omega={self.omega:.6g}"
        cycle = "" if self.cycle is None else f", cycle={self.cycle}"
        return (
            f"OCAgent(mode={self.mode!r}, N={self.plan.n_steps}, phases={self.plan.n_phases}{cycle}, "
            f"J={self.plan.cost:.6g}{omega}, replan_every={self.replan_every})"
        )


def dataclass_dict(obj: Any) -> dict[str, Any]:
    import dataclasses

    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}


def _same(a: Any, b: Any) -> bool:
    if a is None or b is None or np.shape(a) != np.shape(b):
        return a is None and b is None
    return bool(np.allclose(a, b))


def _check_task(saved: dict[str, Any], ours: dict[str, Any]) -> None:
    keys = sorted(set(saved) | set(ours), key=lambda k: (k not in ("kind", "omega"), k))  # say omega first
    for key in keys:
        a, b = saved.get(key), ours.get(key)
        same = a == b if isinstance(a, str) or a is None or b is None else np.allclose(a, b)
        if not same:
            hint = " (a frequency-optimised plan needs an env made with omega=agent.omega)" if key == "omega" else ""
            raise ValueError(f"the plan's task differs from the env's in {key}: {a} vs {b}{hint}")


def _load_shipped(env: Any, key: dict[str, Any], mode: str, **overrides: Any) -> OCAgent | None:
    """The shipped plan of ``env``'s recipe (:func:`planners.recipes.shipped_plan_path`) as an agent, where its key
    is ``key`` and :meth:`OCAgent.load` accepts it for ``env``; else ``None`` (plan it)."""
    path = recipes.shipped_plan_path(env)
    if path is None or not path.is_file():
        return None
    with np.load(path, allow_pickle=False) as data:
        meta = json.loads(str(data["meta"]))
    if meta.get("plan_key") != key:
        return None
    try:
        agent = OCAgent.load(path, env, mode=mode, **overrides)
    except ValueError:
        return None
    agent.plan_source = "shipped"
    agent.plan_key = key
    return agent


def _plan(problem: Any, base: Any, u_init: Array | None, options: Any, scored: Any = None) -> tuple[Plan, float]:
    """Solve ``problem`` keeping the env's state limits (``state_low`` / ``state_high``) with a penalty
    where they bind; the plan's cost is the task's J without the penalty, with the task's time cost at the plan's
    phase durations (paper 2 eq. 39's ``w_T T``: the iLQR at fixed times leaves the constant out, the env charges
    it when each phase ends), so that it is what the env charges for the planned movement. ``scored``: the
    problem whose J the plan reports when ``problem`` adds planner-side terms to it (a recipe's shaping; the same
    phases and steps); default ``problem``."""
    lo = getattr(base, "state_low", None)
    hi = getattr(base, "state_high", None)

    def run(p: Any, warm: Any = None) -> Any:
        return solve(p, u_init=u_init if warm is None else warm.u, options=options)

    if lo is None or hi is None or not (np.isfinite(lo).any() or np.isfinite(hi).any()):
        result, weight = run(problem), 0.0
    else:
        result, weight = plan_within_limits(run, problem, lo, hi)
    if weight or scored is not None:
        cost = float(trajectory_cost(problem if scored is None else scored, result.x, result.x_minus, result.u)[0])
    else:
        cost = float(result.cost)
    task = base.task
    if isinstance(task, MultiPhaseTask):  # a plan of one cycle: that cycle's phases (task.first_cycle())
        cost += float(task.time_weights[: problem.n_phases] @ np.asarray(problem.durations, dtype=np.float64))
    return Plan.from_result(result, problem, cost), weight


# ---------------------------------------------------------------------- helpers
def _plan_cycle(task: MultiPhaseTask, plan: Plan) -> int | None:
    """Phases per cycle when ``plan`` is one cycle of ``task``, a task repeating a cycle (``task.cycle``) of
    more phases than the plan has; ``None`` when the plan covers the task's phases one for one."""
    c = task.cycle
    if c is None or plan.n_phases == task.n_phases:
        return None
    modes = [ph.mode for ph in task.phases[:c]]
    if plan.n_phases != c or list(plan.phase_modes) != modes:
        raise ValueError(f"the plan's {plan.n_phases} phases (modes {list(plan.phase_modes)}) are neither the task's "
                         f"{task.n_phases} nor one cycle of it ({c} phases, modes {modes})")
    return int(c)


def _affine_action_map(base: Any, m: int) -> tuple[Array, Array]:
    """``(offset, gain)`` with ``action = offset + gain * u`` from the env's ``control_to_action``
    (or ``control_scale``: ``action = u / scale``)."""
    if hasattr(base, "control_to_action"):
        zero = np.asarray(base.control_to_action(np.zeros(m)), dtype=np.float64).reshape(m)
        one = np.asarray(base.control_to_action(np.ones(m)), dtype=np.float64).reshape(m)
        return zero, one - zero
    scale = np.broadcast_to(np.asarray(base.control_scale, dtype=np.float64), (m,))
    return np.zeros(m), 1.0 / scale


def _control_box(offset: Array, gain: Array) -> tuple[Array, Array]:
    """The physical controls of the actions -1 and +1: the plan's control box."""
    a, b = (-1.0 - offset) / gain, (1.0 - offset) / gain
    return np.minimum(a, b), np.maximum(a, b)


def _nominal_initial_state(base: Any) -> Array | None:
    """The env's nominal initial state (:attr:`vsa_envs.envs.HybridTaskEnv.initial_state`, on the reference
    at t = 0), or None for an env without one."""
    v = getattr(base, "initial_state", None)
    return None if v is None else np.asarray(v, dtype=np.float64)


def _params_dict(model: Any) -> dict[str, float]:
    params = getattr(model, "params", None)
    if params is None or not hasattr(params, "__dataclass_fields__"):
        return {}
    out: dict[str, Any] = {}
    for name in params.__dataclass_fields__:
        v = getattr(params, name)
        if isinstance(v, (int, float, np.floating, np.integer)):
            out[name] = float(v)
        elif isinstance(v, (tuple, list)) and all(isinstance(e, (int, float, np.number)) for e in v):
            out[name] = [float(e) for e in v]
    return out


def _optimise_frequency(model, task, x0, options, integrator, u_lo, u_hi):
    """Paper 1 Algorithm 1, temporal part (:func:`planners.temporal.optimize_frequency`): the task at
    the optimal ``omega``, its plan, and ``omega``."""
    extra = None if x0 is None else np.asarray(x0, dtype=np.float64)
    res = optimize_frequency(
        model, task, x0_extra=extra, options=options, integrator=integrator, u_min=u_lo, u_max=u_hi
    )
    # the optimiser keeps N and scales dt (eq. 19); re-plan at the env's dt, so that the plan fits an
    # env made with omega = res.omega and its default step
    new_task = task.with_frequency(float(res.omega), keep_steps=False)
    problem = tracking_problem(model, new_task, new_task.initial_state(extra), integrator, u_lo, u_hi)
    return new_task, Plan.from_result(solve(problem), problem), float(res.omega)


def _optimise_stiffness(model, task, x0, options, integrator, u_lo, u_hi):
    """Paper 1 Sec. II-D by state augmentation (:func:`planners.stiffness.solve_stiffness`): for a model
    with the stiffness ``k`` in its state, the plan of ``[u, k']`` from ``k(0)`` of ``x0``; returns the
    plan and the stiffness profile ``k(t)`` (N+1,)."""
    if "k" not in getattr(model, "state_names", ()):
        raise ValueError(
            f"optimize_stiffness needs the stiffness in the model's state (VSAPendulum); {type(model).__name__} "
            "has a fixed spring, a design parameter an agent cannot change"
        )

    ik = model.state_names.index("k")
    x0 = task.initial_state() if x0 is None else np.asarray(x0, dtype=np.float64)
    problem = tracking_problem(model, task, x0=x0, integrator=integrator, u_min=u_lo, u_max=u_hi)
    plan = Plan.from_result(solve(problem, options=options), problem)
    return plan, plan.x[:, ik].copy()
