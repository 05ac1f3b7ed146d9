"""Stable-Baselines3 on the package's native vector envs: an SB3 ``VecEnv`` adapter and the training wrappers.

SB3's algorithms take an SB3 :class:`~stable_baselines3.common.vec_env.VecEnv`, not a Gymnasium vector env, so
``PPO("MlpPolicy", gym.make_vec(id, num_envs=16, vectorization_mode="vector_entry_point"))`` fails.
:class:`NativeVecEnv` presents a native vector env (:class:`vsa_envs.envs.base.HybridTaskVectorEnv`, which steps
all its sub-envs as one batch) as an SB3 ``VecEnv`` that behaves as SB3's ``DummyVecEnv`` over ``gym.make(id)``
does, on the same seeds and actions::

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor
    from baselines.vec_env import NativeVecEnv

    env = VecMonitor(NativeVecEnv.make("vsa_envs/PendulumVSA-v0", n_envs=16, seed=0))
    PPO("MlpPolicy", env).learn(10_000)

What it converts:

* **autoreset**: the native env resets a sub-env at the step *after* its episode ended (Gymnasium's
  ``NEXT_STEP`` mode); SB3 resets in the same step. The adapter restarts ended sub-envs at once (the same
  generator draws as the native env's own autoreset, one step earlier), returns their first observation of the
  next episode, and puts the last one in ``infos[i]["terminal_observation"]``;
* **flags**: ``dones = terminated | truncated``; ``infos[i]["TimeLimit.truncated"] = truncated and not
  terminated`` (SB3 bootstraps from the terminal observation then);
* **info**: the native env's dict of ``(num_envs,)`` arrays with ``"_key"`` masks becomes one dict per sub-env,
  with the keys ``info_keys`` names (default ``success`` and ``failure``, at episode ends; ``None``: every key,
  as ``DummyVecEnv`` gives them) where the mask is set;
* **seeding**: :meth:`seed` then :meth:`reset` seeds sub-env ``i`` with ``seed + i``, as ``DummyVecEnv`` seeds
  env ``i``; reset options (:meth:`set_options`) apply to the next :meth:`reset` only, as there.

Episode statistics: wrap the adapter in SB3's :class:`~stable_baselines3.common.vec_env.VecMonitor` (the
``Monitor`` of a single env cannot wrap a sub-env): it puts ``infos[i]["episode"]`` at episode ends, which SB3's
``ep_info_buffer`` (the logged ``rollout/ep_rew_mean``) reads.

The training wrappers of :mod:`baselines.train` as vector twins: :class:`PerturbedStart` (the start noise of
:class:`baselines.train.PerturbInitialState`, given to :class:`NativeVecEnv`), :class:`VecPotentialShaping`
(:class:`baselines.train.PotentialShaping`; :class:`VecGripperShaping` its gripper term alone) and
:class:`VecScaleReward` (:class:`baselines.train.ScaleReward`).
``python -m baselines.train --vec-env native`` trains on them, the same model as ``--vec-env dummy`` bit for bit
from the same seed: in ``DummyVecEnv`` those wrappers compute a reward in float64 and SB3 casts it to float32 once;
the twins sit above the adapter's float32 cast, so each computes from the float64 rewards of the layer below
(:func:`unrounded_rewards`) and casts only what it returns. :class:`VecEpisodeMonitor` is ``VecMonitor`` with
``Monitor``'s episode returns (the float64 sum, rounded to 6 decimals), for logs that match too.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from baselines.shaping import ShapingPotential
from baselines.starts import PerturbedStart  # noqa: F401 - re-exported (the native adapter's start noise)
from vsa_envs.envs.base import HybridTaskVectorEnv
from vsa_envs.envs.vector import batched_starts

__all__ = [
    "BATCHED_ATTRS",
    "DEFAULT_INFO_KEYS",
    "NativeVecEnv",
    "PerturbedStart",
    "StartSampler",
    "VecEpisodeMonitor",
    "VecGripperShaping",
    "VecPotentialShaping",
    "VecScaleReward",
    "unrounded_rewards",
]

#: ``(x0 (n,), rng) -> x (n,)``: a sub-env's initial state from the default one and the sub-env's generator
StartSampler = Callable[[np.ndarray, np.random.Generator], np.ndarray]

#: the ``info`` keys :class:`NativeVecEnv` copies into the per-sub-env dicts by default (they come at episode ends)
DEFAULT_INFO_KEYS: tuple[str, ...] = ("success", "failure")

#: attributes of the native vector env with one row per sub-env: :meth:`NativeVecEnv.get_attr` returns row ``i``
BATCHED_ATTRS: tuple[str, ...] = ("state", "step_index", "t", "mode", "phase", "disturbance")

#: methods that act on a whole env: the adapter's own methods, not :meth:`NativeVecEnv.env_method`'s
_WHOLE_ENV_METHODS = ("reset", "step", "close", "render", "seed")


class NativeVecEnv(VecEnv):
    """A native vector env of this package as an SB3 ``VecEnv`` (see the module docstring for the conventions).

    Args:
        venv: a :class:`~vsa_envs.envs.base.HybridTaskVectorEnv` (``gym.make_vec(id, num_envs=N,
            vectorization_mode="vector_entry_point", **kwargs)``), not wrapped: wrap the adapter in SB3
            ``VecEnvWrapper`` s instead. The adapter owns it (:meth:`close` closes it).
        initial_state: draws each episode's initial state ``(n,)`` from the default one and the sub-env's generator
            (e.g. :class:`PerturbedStart`); ``None``: the env's default start. A reset option ``"state"`` wins.
        info_keys: the native ``info`` keys to copy into each sub-env's dict (where their mask is set);
            ``None``: every key. ``"terminal_observation"`` and ``"TimeLimit.truncated"`` are always there.

    Attributes:
        venv: the native vector env.

    ``step`` returns ``obs (num_envs, d)`` float32, ``rewards (num_envs,)`` float32 (the float64 ones kept in
    :attr:`unrounded_rewards` for the wrappers above), ``dones (num_envs,)`` bool and ``num_envs`` info dicts. The
    adapter restarts ended sub-envs through the native env's own autoreset
    (:meth:`~vsa_envs.envs.vector.HybridTaskVectorEnv.restart`, the generator draws of a ``NEXT_STEP`` reset, one
    step earlier); its tests check it equal to ``DummyVecEnv`` step by step, bit for bit.
    """

    def __init__(
        self,
        venv: HybridTaskVectorEnv,
        *,
        initial_state: StartSampler | None = None,
        info_keys: Sequence[str] | None = DEFAULT_INFO_KEYS,
    ) -> None:
        if not isinstance(venv, HybridTaskVectorEnv):
            raise TypeError(
                f"venv must be a native vector env of vsa_envs (a HybridTaskVectorEnv, from gym.make_vec(id, "
                f"vectorization_mode='vector_entry_point')), got {type(venv).__name__}"
            )
        if venv.metadata.get("autoreset_mode") != AutoresetMode.NEXT_STEP:
            raise TypeError(f"{type(venv).__name__}'s autoreset mode is {venv.metadata.get('autoreset_mode')}, "
                            "the adapter converts NEXT_STEP only")  # fmt: skip
        if isinstance(info_keys, str):
            raise TypeError(f"info_keys must be a sequence of keys or None, got the string {info_keys!r}")
        self.venv = venv
        self._initial_state = initial_state
        self._info_keys = None if info_keys is None else tuple(info_keys)
        self._actions: np.ndarray | None = None
        #: the last step's rewards ``(num_envs,)`` in float64, before the float32 cast of the VecEnv API
        self.unrounded_rewards: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self.metadata = {**venv.metadata, **self.metadata}

    @classmethod
    def make(
        cls,
        env_id: str,
        n_envs: int = 1,
        seed: int | None = None,
        *,
        initial_state: StartSampler | None = None,
        info_keys: Sequence[str] | None = DEFAULT_INFO_KEYS,
        **env_kwargs: Any,
    ) -> NativeVecEnv:
        """``gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **env_kwargs)`` as an
        SB3 ``VecEnv``, seeded as SB3's ``make_vec_env(env_id, n_envs, seed)`` seeds its envs (sub-env ``i`` with
        ``seed + i`` at the first reset; ``seed=None``: a random one)."""
        import vsa_envs  # noqa: F401  (registers the envs)

        venv = gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **env_kwargs)
        env = cls(venv, initial_state=initial_state, info_keys=info_keys)
        env.seed(seed)
        return env

    @property
    def spec(self) -> gym.envs.registration.EnvSpec | None:
        """The native vector env's spec (what ``VecMonitor`` names in its log)."""
        return self.venv.spec

    # --- the VecEnv API -------------------------------------------------------------------------------
    def reset(self) -> VecEnvObs:
        """Reset every sub-env (with the seeds of :meth:`seed` and the options of :meth:`set_options`, once):
        the first observations ``(num_envs, d)``."""
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        options = self._merged_options()
        obs, _ = self.venv.reset(seed=seeds, options=options)
        if self._initial_state is not None and not (options and "state" in options):
            # as PerturbInitialState: a seeded reset, the draws, then a reset at the drawn states
            x0 = self.venv.initial_state
            drawn = [self._initial_state(x0, rng) for rng in self.venv.np_randoms]
            obs, _ = self.venv.reset(options={**(options or {}), **batched_starts(drawn)})
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Step every sub-env with the actions of :meth:`step_async` ``(num_envs, m)``; an ended sub-env restarts
        at once: ``(obs (num_envs, d), rewards (num_envs,), dones (num_envs,), infos)``."""
        venv = self.venv
        obs, reward, terminated, truncated, info = venv.step(self._actions)
        dones = terminated | truncated
        infos = self._split_info(info)
        if dones.any():
            idx = np.flatnonzero(dones)
            last = obs[idx]  # a copy
            obs[idx] = self._restart(dones, idx)
            for j, i in enumerate(idx.tolist()):
                infos[i]["terminal_observation"] = last[j]
        for d, flag in zip(infos, (truncated & ~terminated).tolist(), strict=True):
            d["TimeLimit.truncated"] = flag
        self.unrounded_rewards = reward
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One ``rgb_array`` frame per sub-env (the native env made with ``render_mode="rgb_array"``)."""
        if self.render_mode != "rgb_array":
            warnings.warn(f"The render mode is {self.render_mode}, but get_images needs 'rgb_array'.", stacklevel=2)
            return [None] * self.num_envs
        return list(self.venv.render())

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """An attribute per sub-env: row ``i`` of a batched attribute (:data:`BATCHED_ATTRS`), sub-env ``i``'s
        generator for ``"np_random"``, else the native vector env's attribute, or its single env's (shared by
        all sub-envs: ``observation_names``, ``coordinate_indices``, ...)."""
        idx = list(self._get_indices(indices))
        if attr_name == "np_random":
            return [self.venv.np_randoms[i] for i in idx]
        if attr_name in BATCHED_ATTRS:
            value = getattr(self.venv, attr_name)
            return [value[i] for i in idx]
        return [self._shared(attr_name)] * len(idx)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set ``disturbance`` rows (``value`` broadcast to ``(len(indices), n_w)``), or an attribute the sub-envs
        share on the native vector env (``indices`` must then be all of them)."""
        idx = list(self._get_indices(indices))
        if attr_name == "disturbance":
            d = self.venv.disturbance.copy()
            d[idx] = value
            self.venv.disturbance = d
            return
        if sorted(set(idx)) != list(range(self.num_envs)):
            raise ValueError(f"{attr_name!r} is one value for every sub-env of the native vector env: set it for all "
                             "of them (indices=None); 'disturbance' is the attribute set per sub-env")  # fmt: skip
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call a method of the native vector env once (e.g. ``control_to_action`` on a batch) and return its result
        for each index; the sub-envs have no methods of their own (``reset`` / ``step`` are the adapter's)."""
        idx = list(self._get_indices(indices))
        if method_name in _WHOLE_ENV_METHODS:
            raise AttributeError(f"env_method({method_name!r}): the sub-envs are rows of one native vector env; "
                                 f"call NativeVecEnv.{method_name}() instead")  # fmt: skip
        try:
            method = getattr(self.venv, method_name)
        except AttributeError:
            name = type(self.venv).__name__
            raise AttributeError(f"the native vector env {name} has no method {method_name!r}") from None
        result = method(*method_args, **method_kwargs)
        return [result] * len(idx)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """``False`` for every sub-env: rows of a native vector env have no Gymnasium wrappers (wrap the adapter in
        ``VecMonitor`` for episode statistics)."""
        return [False] * len(list(self._get_indices(indices)))

    # --- helpers --------------------------------------------------------------------------------------
    def _shared(self, name: str) -> Any:
        """The native vector env's attribute ``name``, else its template single env's."""
        if name == "render_mode":
            return self.venv.render_mode
        for owner in (self.venv, self.venv.template):
            try:
                return getattr(owner, name)
            except AttributeError:
                continue
        raise AttributeError(f"neither {type(self.venv).__name__} nor its single env has an attribute {name!r}")

    def _restart(self, done: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """Start the next episodes of the sub-envs ``done (num_envs,)`` (indices ``idx``) now: their first
        observations ``(len(idx), d)`` (the native env's :meth:`~vsa_envs.envs.vector.HybridTaskVectorEnv.restart`,
        its ``NEXT_STEP`` reset one step early)."""
        return self.venv.restart(done, self._initial_state)

    def _split_info(self, info: dict[str, Any]) -> list[dict[str, Any]]:
        """The native ``info`` (arrays ``(num_envs,)`` with ``"_key"`` masks) as one dict per sub-env."""
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if not info:
            return infos
        keys = [k for k in info if not k.startswith("_")] if self._info_keys is None else self._info_keys
        for key in keys:
            values = info.get(key)
            if values is None:
                continue
            mask = info.get("_" + key)
            rows = range(self.num_envs) if mask is None or mask.all() else np.flatnonzero(mask).tolist()
            values = values.tolist() if isinstance(values, np.ndarray) else values
            for i in rows:
                infos[i][key] = values[i]
        return infos

    def _merged_options(self) -> dict[str, Any] | None:
        """The per-sub-env reset options of :meth:`set_options` as the native env's one ``options``: a ``"state"``
        per sub-env stacked ``(num_envs, n)``, any other key the same for all."""
        if not any(self._options):
            return None
        merged: dict[str, Any] = {}
        for key in sorted(set().union(*self._options)):
            values = [o.get(key) for o in self._options]
            if key == "state":
                if any(v is None for v in values):
                    raise ValueError("options['state']: give one for every sub-env or none")
                merged[key] = np.stack([np.asarray(v, dtype=np.float64) for v in values])
            elif all(_equal(v, values[0]) for v in values[1:]):
                merged[key] = values[0]
            else:
                raise ValueError(f"options[{key!r}]: the native vector env takes one value for every sub-env, "
                                 "got different ones")  # fmt: skip
        return merged


def _equal(a: Any, b: Any) -> bool:
    try:
        return bool(a == b)
    except ValueError:  # arrays inside
        return a is b


def unrounded_rewards(venv: VecEnv, rewards: np.ndarray) -> np.ndarray:
    """The float64 rewards ``(num_envs,)`` whose float32 cast are ``rewards``, the output of ``venv.step_wait()``.

    ``DummyVecEnv`` casts a reward to float32 once, after the Gymnasium wrappers of each env (``Monitor``,
    :class:`baselines.train.GripperShaping`, :class:`baselines.train.ScaleReward`) computed it in float64. The
    vector twins of those wrappers sit above the adapter's float32 cast; each one computes from the float64 rewards
    that :class:`NativeVecEnv` (or a twin below) keeps in its ``unrounded_rewards`` attribute and casts only what
    it returns, so the float32 rewards are those of ``DummyVecEnv`` bit for bit (a second rounding, of a shaped
    reward near 100, moved it by one float32 ulp, 7.6e-6). The first ``venv`` down the wrapper chain with that
    attribute gives it, where its cast is ``rewards`` (a wrapper in between that changed the rewards fails that
    test): else ``rewards`` as float64.
    """
    env: Any = venv
    while True:
        r64 = env.__dict__.get("unrounded_rewards")
        if r64 is not None or not isinstance(env, VecEnvWrapper):
            break
        env = env.venv
    if r64 is not None and r64.shape == rewards.shape and np.array_equal(r64.astype(np.float32), rewards):
        return r64
    return np.asarray(rewards, dtype=np.float64)


class VecEpisodeMonitor(VecMonitor):
    """SB3's ``VecMonitor`` with the episode returns of SB3's ``Monitor`` (the float64 sum of the env's rewards,
    rounded to 6 decimals, a Python float; the length a Python int) instead of a float32 sum: ``infos[i]["episode"]``
    is then ``Monitor``'s in a ``DummyVecEnv`` but for the wall time ``"t"``."""

    def __init__(self, venv: VecEnv, filename: str | None = None, info_keywords: tuple[str, ...] = ()) -> None:
        super().__init__(venv, filename, info_keywords)
        self._returns = np.zeros(self.num_envs)
        self.unrounded_rewards: np.ndarray | None = None

    def reset(self) -> VecEnvObs:
        obs = super().reset()
        self._returns = np.zeros(self.num_envs)
        return obs

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        r64 = unrounded_rewards(self.venv, rewards)
        self._returns = self._returns + r64
        self.episode_lengths += 1
        infos = list(infos)
        for i in np.flatnonzero(dones).tolist():
            info = dict(infos[i])
            ep = {"r": round(float(self._returns[i]), 6), "l": int(self.episode_lengths[i]),
                  "t": round(time.time() - self.t_start, 6)}  # fmt: skip
            for key in self.info_keywords:
                ep[key] = info[key]
            info["episode"] = ep
            self.episode_count += 1
            self._returns[i] = 0.0
            self.episode_lengths[i] = 0
            if self.results_writer:
                self.results_writer.write_row(ep)
            infos[i] = info
        self.episode_returns = self._returns.astype(np.float32)
        self.unrounded_rewards = r64
        return obs, rewards, dones, infos


class VecScaleReward(VecEnvWrapper):
    """Multiply the rewards by a constant (training only; :class:`baselines.train.ScaleReward` of a ``VecEnv``)."""

    def __init__(self, venv: VecEnv, scale: float) -> None:
        super().__init__(venv)
        self.scale = float(scale)
        self.unrounded_rewards: np.ndarray | None = None

    def reset(self) -> VecEnvObs:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        scaled = self.scale * unrounded_rewards(self.venv, rewards)  # as ScaleReward: in float64, one cast
        self.unrounded_rewards = scaled
        return obs, scaled.astype(np.float32), dones, infos


class VecPotentialShaping(VecEnvWrapper):
    """:class:`baselines.train.PotentialShaping` of a ``VecEnv`` with SB3's same-step autoreset: ``r + gamma *
    Phi(s') - Phi(s)``, ``Phi`` a :class:`~baselines.shaping.ShapingPotential` of the observations; ``s'`` is the
    terminal observation at an episode's end, and ``Phi(s') = 0`` when it terminated (not when only the time limit
    cut it)."""

    def __init__(self, venv: VecEnv, potential: ShapingPotential, gamma: float) -> None:
        super().__init__(venv)
        self.potential, self.gamma = potential, float(gamma)
        self._phi = np.zeros(self.num_envs)
        self.unrounded_rewards: np.ndarray | None = None

    def _potential(self, obs: np.ndarray) -> np.ndarray:
        """``Phi (num_envs,)`` of observations ``(num_envs, d)``."""
        return self.potential(obs)

    def reset(self) -> VecEnvObs:
        obs = self.venv.reset()
        self._phi = self._potential(obs)
        return obs

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        rewards = unrounded_rewards(self.venv, rewards)  # as PotentialShaping: in float64, one cast
        if dones.any():
            last = np.array(obs)
            ended = np.flatnonzero(dones).tolist()
            for i in ended:
                last[i] = infos[i]["terminal_observation"]
            phi = self._potential(last)
            for i in ended:
                if not infos[i].get("TimeLimit.truncated", False):
                    phi[i] = 0.0
            shaped = rewards + self.gamma * phi - self._phi
            self._phi = self._potential(obs)
        else:
            phi = self._potential(obs)
            shaped = rewards + self.gamma * phi - self._phi
            self._phi = phi
        self.unrounded_rewards = shaped
        return obs, shaped.astype(np.float32), dones, infos


class VecGripperShaping(VecPotentialShaping):
    """:class:`VecPotentialShaping` toward the target bar alone (:class:`baselines.train.GripperShaping`):
    ``Phi = -weight * |gripper - bar|`` from the observation's ``gripper_dx, gripper_dy``."""

    def __init__(self, venv: VecEnv, weight: float, gamma: float) -> None:
        names = list(venv.get_attr("observation_names", [0])[0])
        super().__init__(venv, ShapingPotential(names, gripper_weight=weight), gamma)
        self.weight = float(weight)
