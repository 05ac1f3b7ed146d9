"""The optimal-control agent: a hybrid-iLQR plan behind Stable-Baselines3's ``predict``.

:class:`OCAgent` plans once (or repeatedly) with the hybrid iLQR of :mod:`planners` on a *copy* of the
env's model and the env's task, and acts with the locally optimal feedback law of paper 1 eq. (10)
(paper 2 Algorithm 1, output)::

    u(x, t) = u_opt(t) + L(t) (x(t) - x_opt(t))

Modes:

* ``"open_loop"``: feedforward only, ``u = u_opt(t)``.
* ``"closed_loop"``: eq. (10) around the nominal plan.
* ``"receding_horizon"``: every ``replan_every`` steps, re-plan from the *measured* state over one task
  horizon tracking the reference from the current time (the problem's ``t0``), warm-started
  with the previous plan shifted by the elapsed steps; eq. (10) around the current plan in between.

The agent is a ``PolicyPredictor`` (``stable_baselines3.common.type_aliases``): ``predict(obs, state,
episode_start, deterministic) -> (action, state)`` with SB3's shapes, so
``stable_baselines3.common.evaluation.evaluate_policy`` runs it on a single env or a VecEnv. The
recurrent ``state`` is each env's step index, an int array ``(B,)``, reset to 0 where ``episode_start``
is true. With ``state=None`` the step index is read off the observation's phase ``(sin, cos)``.

The model is deep-copied at construction: a later change of the env's parameters (e.g. the
:class:`vsa_envs.wrappers.ParameterMismatch` wrapper) is a model *mismatch* the agent does not see.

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
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from planners.ilqr import solve
from planners.problem import tracking_problem
from planners.temporal import optimize_frequency
from vsa_envs.models.hybrid import Array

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

_FORMAT_VERSION = 1


@dataclass(frozen=True)
class Plan:
    """A locally optimal feedback law, paper 1 eq. (10), sampled at the control steps.

    Attributes:
        t: sample times from the plan's start (s), (N+1,).
        x: optimal trajectory ``x_opt``, (N+1, n).
        u: feedforward ``u_opt``, (N, m), physical units.
        L: feedback gains, (N, m, n).
        cost: planned cost J (running + terminal) on the agent's model.
        converged: whether the iLQR reported convergence.
    """

    t: Array
    x: Array
    u: Array
    L: Array
    cost: float
    converged: bool = True

    @property
    def n_steps(self) -> int:
        return int(self.u.shape[0])

    @classmethod
    def from_result(cls, result: Any) -> Plan:
        """From an ``ILQRResult`` (fields ``t, x, u, L, cost, converged``)."""
        return cls(
            t=np.asarray(result.t, dtype=np.float64),
            x=np.asarray(result.x, dtype=np.float64),
            u=np.asarray(result.u, dtype=np.float64),
            L=np.asarray(result.L, dtype=np.float64),
            cost=float(result.cost),
            converged=bool(getattr(result, "converged", True)),
        )

    def control(self, k: Array, x: Array, feedback: bool = True) -> Array:
        """Eq. (10) at step indices ``k`` (B,) for states ``x`` (B, n): ``(B, m)``."""
        k = np.clip(np.asarray(k, dtype=np.int64), 0, self.n_steps - 1)
        u = self.u[k]
        if feedback:
            u = u + np.einsum("bmn,bn->bm", self.L[k], x - self.x[k])
        return u

    def shifted(self, k: int) -> Array:
        """The feedforward shifted ``k`` steps left, wrapped periodically: warm start for a re-plan."""
        return np.roll(self.u, -int(k), axis=0)


class OCAgent:
    """Hybrid-iLQR agent with SB3's ``predict`` (see the module docstring).

    Build it with :meth:`from_env` (plans now) or :meth:`load` (a saved plan). Attributes of note:
    ``plan`` (the nominal :class:`Plan`), ``model`` (the agent's own copy), ``task``, ``mode``,
    ``replan_every``, ``omega`` (the reference frequency the plan tracks).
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
        # action = offset + gain * u (the env's control_to_action, which is affine)
        self.action_offset = np.asarray(action_offset, dtype=np.float64).reshape(self.m)
        self.action_gain = np.asarray(action_gain, dtype=np.float64).reshape(self.m)
        if mode == "receding_horizon":
            replan_every = 10 if replan_every is None else int(replan_every)
            if replan_every < 1:
                raise ValueError("replan_every must be >= 1")
        self.replan_every = replan_every
        self.solver_options = solver_options
        self.replan_options = replan_options if replan_options is not None else solver_options
        self.integrator = integrator
        self.phase0 = float(phase0)
        self.omega = float(task.reference.omega if omega is None else omega)
        self.stiffness_schedule = stiffness_schedule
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
    ) -> OCAgent:
        """Plan for ``env`` (a Gymnasium env of this package, wrapped or not).

        Args:
            env: the env; its ``unwrapped.model`` is deep-copied, ``unwrapped.task`` is used as is.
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
            x0: initial state of the plan (default: the task's ``initial_state``, ``x_ref(0)``).
            solver_options: passed to ``planners.solve`` for the nominal plan.
            replan_options: passed to ``planners.solve`` when re-planning (default: solver_options).
            integrator: discretisation of the planner's problem.
            u_init: initial control sequence (N, m) for the nominal plan (default: zeros).
        """
        base = env.unwrapped
        model = copy.deepcopy(base.model)
        task = base.task
        obs_dim = int(np.prod(env.observation_space.shape))
        offset, gain = _affine_action_map(base, model.control_dim)
        u_lo, u_hi = _control_box(offset, gain)
        if x0 is None:
            x0 = _nominal_initial_state(base)
        omega = None
        stiffness_schedule = None
        if optimize_frequency:
            task, plan, omega = _optimise_frequency(model, task, x0, temporal_options, integrator, u_lo, u_hi)
        elif optimize_stiffness:
            plan, stiffness_schedule = _optimise_stiffness(model, task, x0, solver_options, integrator, u_lo, u_hi)
        else:
            problem = tracking_problem(model, task, x0=x0, integrator=integrator, u_min=u_lo, u_max=u_hi)
            plan = Plan.from_result(solve(problem, u_init=u_init, options=solver_options))
        return cls(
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
        )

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
            observation: one observation ``(obs_dim,)`` or a batch ``(B, obs_dim)``.
            state: step index of each observation, int ``(B,)`` (as returned by the previous call);
                ``None``: read off the observation's phase.
            episode_start: bool ``(B,)``; where true the step index restarts at 0 (and a receding
                horizon agent drops its current plan for that env).
            deterministic: ignored (the law is deterministic).

        Returns:
            ``(action, next_state)``: action ``(m,)`` or ``(B, m)`` float32, next_state int ``(B,)``.
        """
        if isinstance(observation, tuple) and len(observation) == 2 and isinstance(observation[1], dict):
            raise ValueError(_TUPLE_ERROR)
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        if obs.shape[-1] != self.obs_dim or obs.ndim not in (1, 2):
            raise ValueError(
                f"expected an observation of shape ({self.obs_dim},) or (B, {self.obs_dim}), got {obs.shape}"
            )
        obs = obs.reshape(-1, self.obs_dim)
        batch = obs.shape[0]
        if state is None:
            steps = self._steps_from_phase(obs)
            restart = steps == 0
        else:
            steps = np.array(state, dtype=np.int64).reshape(-1)
            if steps.size == 1 and batch > 1:
                steps = np.full(batch, int(steps[0]), dtype=np.int64)
            if steps.shape != (batch,):
                raise ValueError(f"state must have shape ({batch},), got {np.shape(state)}")
            restart = np.zeros(batch, dtype=bool)
        if episode_start is not None:
            start = np.asarray(episode_start, dtype=bool).reshape(-1)
            start = np.broadcast_to(start, (batch,))
            steps = np.where(start, 0, steps)
            restart = restart | start
        x = obs[:, : self.n]
        u = self.control(x, steps, restart)
        action = np.clip(self.action_offset + self.action_gain * u, -1.0, 1.0).astype(np.float32)
        next_state = steps + 1
        return (action[0] if single else action), next_state

    def reset(self) -> None:
        """Forget the receding-horizon plans (every env restarts from the nominal plan)."""
        self._rh_plans.clear()

    # ------------------------------------------------------------------ control law
    def control(self, x: Array, steps: Array, restart: Array | None = None) -> Array:
        """Physical control ``(B, m)`` for states ``x`` (B, n) at step indices ``steps`` (B,)."""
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
        s, c = obs[:, self.n], obs[:, self.n + 1]
        phase = np.arctan2(s, c) - self.task.reference.phase0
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
            "converged": self.plan.converged,
        }
        arrays = {
            "t": self.plan.t,
            "x": self.plan.x,
            "u": self.plan.u,
            "L": self.plan.L,
            "cost": np.float64(self.plan.cost),
            "action_offset": self.action_offset,
            "action_gain": self.action_gain,
            "meta": np.array(json.dumps(meta)),
        }
        if self.stiffness_schedule is not None:
            arrays["stiffness_schedule"] = np.asarray(self.stiffness_schedule, dtype=np.float64)
        np.savez(path, **arrays)

    @classmethod
    def load(cls, path: str | os.PathLike, env: Any, mode: str | None = None, **overrides: Any) -> OCAgent:
        """Load a plan saved by :meth:`save` for ``env`` (whose model is deep-copied, for re-planning,
        and whose task the plan must match). ``mode`` and keyword ``overrides`` (``replan_every``,
        ``replan_options``, ...) replace the saved settings."""
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            plan = Plan(
                t=data["t"],
                x=data["x"],
                u=data["u"],
                L=data["L"],
                cost=float(data["cost"]),
                converged=bool(meta.get("converged", True)),
            )
            offset, gain = data["action_offset"], data["action_gain"]
            schedule = data["stiffness_schedule"] if "stiffness_schedule" in data.files else None
        base = env.unwrapped
        model = copy.deepcopy(base.model)
        if meta.get("model_class") != type(model).__name__:
            raise ValueError(f"plan is for a {meta.get('model_class')}, env has a {type(model).__name__}")
        if plan.x.shape[1] != model.state_dim or plan.u.shape[1] != model.control_dim:
            raise ValueError("plan shapes do not match the env's model")
        task = base.task
        if meta.get("omega") is not None and not np.isclose(meta["omega"], task.reference.omega):
            task = task.with_frequency(float(meta["omega"]))
        kwargs = dict(
            mode=mode or meta["mode"],
            replan_every=meta.get("replan_every"),
            integrator=meta.get("integrator", "rk4"),
            omega=meta.get("omega"),
        )
        kwargs.update(overrides)
        return cls(
            model,
            task,
            plan,
            obs_dim=int(meta["obs_dim"]),
            action_offset=offset,
            action_gain=gain,
            stiffness_schedule=schedule,
            **kwargs,
        )

    def __repr__(self) -> str:
        return (
            f"OCAgent(mode={self.mode!r}, N={self.plan.n_steps}, J={self.plan.cost:.6g}, "
            f"omega={self.omega:.6g}, replan_every={self.replan_every})"
        )


# ---------------------------------------------------------------------- helpers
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
    """The env's nominal initial state (on the reference at t = 0), if it tells."""
    for name in ("nominal_initial_state", "initial_state"):
        v = getattr(base, name, None)
        if v is None:
            continue
        v = v() if callable(v) else v
        return np.asarray(v, dtype=np.float64)
    return None


def _params_dict(model: Any) -> dict[str, float]:
    params = getattr(model, "params", None)
    if params is None or not hasattr(params, "__dataclass_fields__"):
        return {}
    out = {}
    for name in params.__dataclass_fields__:
        v = getattr(params, name)
        if isinstance(v, (int, float, np.floating, np.integer)):
            out[name] = float(v)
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
    return new_task, Plan.from_result(solve(problem)), float(res.omega)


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
    plan = Plan.from_result(solve(problem, options=options))
    return plan, plan.x[:, ik].copy()
