"""The native vector face of the hybrid envs: ``num_envs`` rows of the same batch the single env steps.

:class:`HybridTaskVectorEnv` makes one single env of :attr:`~HybridTaskVectorEnv.env_class` (its ``template``: the
model, task, spaces, hooks) and a batch of ``num_envs`` rows of it (:class:`~vsa_envs.envs.rows.Rows`); its
``step`` is the template's :meth:`~vsa_envs.envs.base.HybridTaskEnv._step_rows` on that batch, so the rules are
the single env's own. What is added here is the vector API: autoreset, seeding and the ``info`` layout of
``gymnasium.vector.SyncVectorEnv``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from vsa_envs.envs.observation import info_array
from vsa_envs.models.hybrid import Array, HybridModel
from vsa_envs.sim.simulator import HybridSimulator

if TYPE_CHECKING:
    from vsa_envs.envs.base import HybridTaskEnv

__all__ = ["HybridTaskVectorEnv", "batched_starts"]


def _from_template(name: str) -> property:
    """A read-only attribute of the vector env that is its template single env's ``name``."""
    return property(lambda self: getattr(self.template, name), doc=f"The single env's ``{name}``.")


def batched_starts(drawn: Sequence[Any]) -> dict[str, Any]:
    """Reset options for ``R`` rows from one start per row, each a state ``(n,)`` or reset options with a
    ``"state"`` and a start inside the task (``"phase"``, ``"time"``, ``"phase_time"``): ``"state" (R, n)`` and,
    where any row starts inside the task, those three ``(R,)`` (0, the task's beginning, for the other rows)."""
    opts = [d if isinstance(d, Mapping) else {"state": d} for d in drawn]
    out: dict[str, Any] = {"state": np.stack([np.asarray(o["state"], dtype=np.float64) for o in opts])}
    if any(len(o) > 1 for o in opts):
        for key in ("phase", "time", "phase_time"):
            out[key] = np.array([o.get(key, 0) for o in opts], dtype=np.float64)
    return out


class HybridTaskVectorEnv(VectorEnv):
    """``num_envs`` copies of a :class:`~vsa_envs.envs.base.HybridTaskEnv` stepped as one batch.

    It behaves as ``SyncVectorEnv`` over single envs made with the same arguments does, on the same seeds, actions
    and options (the transitions are the single env's: the same rules on more rows):

    * autoreset ``NEXT_STEP``: the step after an episode ends resets that sub-env (its action is
      ignored, reward 0, ``terminated = truncated = False``, no ``info`` entries for it) to the default
      initial state with the constructor's parameters (reset options apply to ``reset`` only), with
      randomised parameters drawn from the sub-env's generator;
    * ``reset(seed=s)`` seeds sub-env ``i``'s generator ``np_randoms[i]`` with ``s + i``; a list of seeds
      (``None`` entries allowed) gives one per sub-env;
    * ``info`` holds the single env's keys batched as ``VectorEnv._add_info`` batches them (arrays of
      shape ``(num_envs,)`` with a ``"_key"`` mask; ``info["events"]`` an object array of lists).

    Reset options: ``"state"`` of shape ``(n,)`` or ``(num_envs, n)``, ``"params"`` for every sub-env, and a start
    inside the task (``"phase"``, ``"time"``, ``"phase_time"``, each a number or ``num_envs`` of them; the single
    env's, :meth:`~vsa_envs.envs.base.HybridTaskEnv._parse_start`).
    Attributes: ``template``, ``model`` (the first sub-env's), ``task``, ``dt``, ``control_scale``,
    ``action_to_control``, ``control_to_action``, ``initial_state``, ``observation_layout``,
    ``max_episode_steps`` as in the single env; ``state (B, n)``, ``step_index (B,)``, ``t (B,)``,
    ``mode (B,)``, ``phase (B,)`` (copies), ``models`` (each sub-env's) and ``disturbance (B, n_w)`` (assign
    ``(n_w,)`` or ``(B, n_w)``; zeros after reset).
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
        self._rows = tpl._new_rows(B)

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
        return self._rows.models[0]

    @property
    def models(self) -> tuple[HybridModel, ...]:
        """Each sub-env's model (its episode's parameters)."""
        return tuple(self._rows.models)

    @property
    def simulator(self) -> HybridSimulator:
        return self.template._physics.simulator_of(self._rows.models[0])

    @property
    def max_episode_steps(self) -> int:
        """Steps after which a sub-env truncates (0: never)."""
        return self._limit

    @property
    def state(self) -> Array:
        return self._rows.x.copy()

    @property
    def step_index(self) -> np.ndarray:
        return self._rows.step.copy()

    @property
    def t(self) -> Array:
        return self._rows.step * self.dt

    @property
    def mode(self) -> np.ndarray:
        return self._rows.mode.copy()

    @property
    def phase(self) -> np.ndarray:
        return self._rows.phase.copy()

    @property
    def disturbance(self) -> Array:
        return self._rows.disturbance

    @disturbance.setter
    def disturbance(self, value: Any) -> None:
        shape = self._rows.disturbance.shape
        try:
            d = np.array(np.broadcast_to(np.asarray(value, dtype=np.float64), shape))
        except ValueError as e:
            raise ValueError(f"disturbance must broadcast to {shape}") from e
        if not np.isfinite(d).all():
            raise ValueError("disturbance must be finite")
        self._rows.disturbance[...] = d

    @property
    def np_randoms(self) -> tuple[np.random.Generator, ...]:
        """One generator per sub-env, seeded ``seed + i`` by ``reset(seed=seed)`` (made on first use)."""
        if self._np_randoms is None:
            seeds = self._env_seeds or [None] * self.num_envs
            self._np_randoms = tuple(seeding.np_random(s)[0] for s in seeds)
        return self._np_randoms

    @property
    def compiled(self) -> bool:
        """Whether the batch steps with the compiled step (the template's; assign to switch, as on the single env)."""
        return self.template.compiled

    @compiled.setter
    def compiled(self, value: bool) -> None:
        self.template.compiled = value
        self._rows.constants = self.template._physics.constants_of(self._rows.models)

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
        start = tpl._parse_start(options, B)
        draws = [tpl._episode_params(params, self.np_randoms[b]) for b in range(B)] if (params or tpl._param_ranges) \
            else [None] * B
        x = np.array(np.broadcast_to(x0 if state is None else state, (B, x0.size)))
        tpl._reset_rows(self._rows, np.arange(B), x, draws, start)
        self._needs_reset = False
        return tpl._observe_rows(self._rows), {}

    def step(self, actions: Any) -> tuple[np.ndarray, Array, np.ndarray, np.ndarray, dict[str, Any]]:
        if self._needs_reset:
            raise gym.error.ResetNeeded("Cannot call step() before calling reset()")
        tpl, rows, B = self.template, self._rows, self.num_envs
        resetting = rows.done.copy()  # NEXT_STEP autoreset of the sub-envs whose episode ended at the last step
        out = tpl._step_rows(rows, actions)
        truncated = (rows.step >= self._limit) if self._limit else np.zeros(B, dtype=bool)
        terminated = out.terminated.copy()
        cost = out.cost.copy()
        if resetting.any():
            self.restart(resetting)
            cost[resetting] = 0.0
            terminated[resetting] = truncated[resetting] = False
        rows.done = terminated | truncated
        stepped = ~resetting
        info: dict[str, Any] = {}
        if stepped.any():
            some = bool(resetting.any())  # (else every row stepped: the step's own arrays, fresh each step, as is)

            def only_stepped(values: Array) -> Array:
                return np.where(stepped, values, 0) if some else values

            events = out.events
            if some:
                events = events.copy()
                events[resetting] = None
            info = {
                "cost": cost,
                "cost_tracking": only_stepped(out.cost_tracking),
                "cost_control": only_stepped(out.cost_control),
                "time": only_stepped(out.time),
                "events": events,
            }
            if tpl._hybrid:
                info.update({
                    "cost_events": only_stepped(out.cost_events),
                    "mode": np.where(stepped, rows.mode, 0) if some else rows.mode.copy(),
                    "phase": np.where(stepped, rows.phase, 0) if some else rows.phase.copy(),
                })  # fmt: skip
            for key in list(info):
                info["_" + key] = stepped.copy()
            for key, (values, mask) in out.extra.items():
                m = mask & stepped
                if m.any():
                    info[key], info["_" + key] = info_array(values, m), m
            ended = terminated & stepped
            if ended.any():
                info["success"], info["_success"] = out.success & ended, ended.copy()
                failed = ended & ~out.success
                if failed.any():
                    info["failure"], info["_failure"] = info_array(out.failure, failed), failed
                    info["cost_failure"], info["_cost_failure"] = np.where(failed, out.cost_failure, 0.0), failed
        return tpl._observe_rows(rows), -cost, terminated, truncated, info

    def restart(self, which: Array, initial_state: Callable[[Array, np.random.Generator], Any] | None = None
                ) -> np.ndarray:
        """Start the next episodes of the sub-envs ``which`` (bool ``(num_envs,)``) now, as the ``NEXT_STEP``
        autoreset does (parameters drawn from each sub-env's generator, zero disturbance; the default start, or
        ``initial_state(x0, rng)`` drawn from the sub-env's generator after its parameters: a state ``(n,)``, or
        reset options with a ``"state"`` and a start inside the task, ``"phase"``, ``"time"``, ``"phase_time"``):
        their first observations ``(R, d)``. The next step then steps them (an SB3 adapter resets a finished
        episode at once)."""
        tpl, rows = self.template, self._rows
        idx = np.flatnonzero(which)
        draws = [tpl._episode_params(None, self.np_randoms[b]) for b in idx]
        x = np.tile(tpl.initial_state, (idx.size, 1))
        start = None
        if initial_state is not None and idx.size:
            opts = batched_starts([initial_state(tpl.initial_state, self.np_randoms[b]) for b in idx])
            x = opts["state"]
            for i in range(idx.size):
                tpl._check_state(x[i], "the drawn initial state")
            start = tpl._parse_start(opts, idx.size)
        tpl._reset_rows(rows, idx, x, draws, start)
        return tpl._observe(rows.x[idx], rows.mode[idx], rows.step[idx], rows.phase[idx], rows.phase_t0[idx])

    def render(self) -> tuple[np.ndarray, ...] | None:
        if self.render_mode is None:
            gym.logger.warn("You are calling render without a render_mode: make the env with render_mode='rgb_array'.")
            return None
        tpl, r = self.template, self._rows
        return tuple(tpl._draw(r.x[b], int(r.mode[b]), int(r.step[b]), r.last_control[b]) for b in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        self.template.close()
