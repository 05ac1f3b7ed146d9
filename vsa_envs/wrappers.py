"""Perturbation wrappers for robustness tests (paper 2 Sec. IV-C-3b: pushes during the movement).

Plain :class:`gymnasium.Wrapper` subclasses, usable around any env of this package (and the ones
that only touch actions / observations around any Box env):

=====================  ===================================================================================
wrapper                what it does
=====================  ===================================================================================
:class:`ImpulsePush`   a generalised-force pulse ``torque`` on ``[time, time + duration)`` through
                       ``env.unwrapped.disturbance`` (a generalised force, in the dynamics only)
:class:`ParameterMismatch`  multiplies the env's nominal model parameters at each reset (reset option
                       ``"params"``); an agent that copied the model keeps its nominal one
:class:`ActionNoise`   Gaussian noise on the normalised action, then clipped to the action space
:class:`ObservationNoise`  Gaussian noise on the plant-state part of the observation (the sensor)
:class:`ControlDelay`  the env applies the action of ``steps`` control steps ago (a dead time)
:class:`ActuatorLag`   the env applies a first-order lag of the actions, time constant ``tau`` (s)
=====================  ===================================================================================

Randomness: every wrapper with noise owns a :class:`numpy.random.Generator`. ``reset(seed=s)`` reseeds it
from ``s`` (with a per-wrapper salt, so two wrappers draw different streams); the first reset without
a seed spawns it from ``env.unwrapped.np_random``. Nothing uses the global NumPy state.

The stiffness of :class:`vsa_envs.models.VSAPendulum` is a *state* (``[q, q', k]``, paper 1 eq. 32), not a
parameter, so there is no stiffness "mismatch" to apply through ``params``: a perturbed initial
stiffness is a perturbed initial state (reset option ``"state"``), which an agent measures. For the
torque pendulum the fixed spring ``stiffness`` is a parameter and :class:`ParameterMismatch` scales it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["ActionNoise", "ActuatorLag", "ControlDelay", "ImpulsePush", "ObservationNoise", "ParameterMismatch"]


def _salted_rng(seed: int | None, salt: str, fallback: np.random.Generator | None) -> np.random.Generator:
    """A generator from ``seed`` and ``salt``; with no seed, spawned from ``fallback``."""
    salt_int = int.from_bytes(salt.encode()[:8].ljust(8, b"\0"), "little")
    if seed is not None:
        return np.random.default_rng([int(seed), salt_int])
    if fallback is None:
        return np.random.default_rng()
    return np.random.default_rng([int(fallback.integers(2**63)), salt_int])


class _SeededWrapper(gym.Wrapper):
    """Owns ``self.rng``; reseeded on ``reset(seed=...)``."""

    _salt = "seeded"

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.rng: np.random.Generator | None = None

    def _reseed(self, seed: int | None) -> None:
        if seed is not None or self.rng is None:
            self.rng = _salted_rng(seed, self._salt, getattr(self.env.unwrapped, "np_random", None))


class ImpulsePush(gym.Wrapper):
    """A generalised-force pulse: ``torque`` applied on ``[time, time + duration)`` of each episode.

    The pulse goes through ``env.unwrapped.disturbance``, a generalised force in the model's coordinates
    (``model.disturbance_names``, shape ``(n_w,)``), which enters the dynamics only: the reward's control
    cost does not see it, and the actuator limits do not clip it.
    A control step that overlaps the pulse in part gets the torque times the overlap fraction, so the
    impulse ``torque * duration`` is exact whatever ``dt``; for a pendulum
    ``m l^2 (delta q') ~= torque * duration`` for a short pulse.

    Args:
        env: an env of this package (with ``unwrapped.disturbance``).
        torque: the pulse, a float (on the first generalised coordinate, e.g. the pendulum's joint) or an
            array of shape ``(n_w,)``.
        time: start of the pulse (s, episode time).
        duration: length of the pulse (s), > 0.

    Example::

        env = ImpulsePush(gym.make("vsa_envs/PendulumTrack-v0"), torque=5.0, time=0.5, duration=0.05)
    """

    def __init__(self, env: gym.Env, torque: float | np.ndarray, time: float, duration: float) -> None:
        super().__init__(env)
        if not hasattr(env.unwrapped, "disturbance"):
            raise TypeError("ImpulsePush needs an env with an `unwrapped.disturbance` input")
        if not duration > 0:
            raise ValueError(f"duration must be positive, got {duration}")
        m = int(np.size(env.unwrapped.disturbance))
        t = np.asarray(torque, dtype=np.float64)
        if t.ndim == 0:
            vec = np.zeros(m)
            vec[0] = float(t)
        else:
            vec = t.reshape(-1)
            if vec.size != m:
                raise ValueError(f"torque must be a float or have shape ({m},), got {t.shape}")
        self.torque = vec
        self.time = float(time)
        self.duration = float(duration)

    def disturbance_at(self, t: float, dt: float) -> np.ndarray:
        """The disturbance held over the control step ``[t, t + dt)``."""
        overlap = min(t + dt, self.time + self.duration) - max(t, self.time)
        return self.torque * (max(overlap, 0.0) / dt)

    def reset(self, **kwargs: Any):
        out = self.env.reset(**kwargs)
        self.env.unwrapped.disturbance = np.zeros_like(self.torque)
        return out

    def step(self, action):
        base = self.env.unwrapped
        base.disturbance = self.disturbance_at(float(base.t), float(base.dt))
        try:
            return self.env.step(action)
        finally:
            base.disturbance = np.zeros_like(self.torque)


def _expand(params: Any, path: str) -> list[tuple[str | int, ...]]:
    """The concrete paths of a dotted ``path`` into a params dataclass (``"arm.m1"``, ``"arm_sets.*.m1"``,
    ``"arm_sets.0.m1"``), as tuples of field names and tuple indices; ``ValueError`` names a wrong step."""
    out: list[tuple[str | int, ...]] = [()]
    for seg in path.split("."):
        nxt = []
        for p in out:
            node = _get(params, p)
            if isinstance(node, tuple) and node and all(dataclasses.is_dataclass(n) for n in node):
                idx = range(len(node)) if seg == "*" else [int(seg)] if seg.isdigit() and int(seg) < len(node) else []
                if not idx:
                    raise ValueError(f"{path!r}: {seg!r} is not an index of a tuple of {len(node)} parameter sets")
                nxt += [p + (i,) for i in idx]
            elif dataclasses.is_dataclass(node):
                names = [f.name for f in dataclasses.fields(node)]
                if seg not in names:
                    raise ValueError(f"unknown parameter {path!r}: {type(node).__name__} has {names}")
                nxt.append(p + (seg,))
            else:
                raise ValueError(f"{path!r}: {seg!r} goes below a value")
        out = nxt
    return out


def _get(params: Any, path: tuple[str | int, ...]) -> Any:
    for seg in path:
        params = params[seg] if isinstance(seg, int) else getattr(params, seg)
    return params


def _override(params: Any, path: tuple[str | int, ...], value: Any) -> dict:
    """The nested reset-option dict that sets ``path`` of ``params`` to ``value`` (a tuple of parameter sets
    takes a list with ``None`` for the sets it leaves alone, as :func:`vsa_envs.envs.base.make_params` reads)."""
    head, rest = path[0], path[1:]
    if not rest:
        return {head: value}
    node = getattr(params, head)
    if isinstance(rest[0], int):
        items: list[Any] = [None] * len(node)
        i = rest[0]
        items[i] = _override(node[i], rest[1:], value) if rest[1:] else value
        return {head: items}
    return {head: _override(node, rest, value)}


def _merge(a: Any, b: Any) -> Any:
    """``b`` over ``a`` for nested override dicts (lists merged item by item, ``None`` keeping the other)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return {k: _merge(a[k], b[k]) if k in a and k in b else (b[k] if k in b else a[k]) for k in {**a, **b}}
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [x if y is None else y if x is None else _merge(x, y) for x, y in zip(a, b, strict=True)]
    return b


class ParameterMismatch(gym.Wrapper):
    """Scale the env's model parameters at each reset: the plant differs from the nominal model.

    The scaled values are passed as reset option ``"params"`` (merged with any the caller gives, the
    caller's taking precedence), so the env's dynamics change and the episode's ``unwrapped.model``
    is the perturbed one. An agent that deep-copied the nominal model at construction
    (:class:`planners.agent.OCAgent`) keeps it: that is the mismatch.

    Args:
        env: an env of this package whose reset accepts ``options={"params": {...}}``.
        scales: factor per parameter: a field of the model's params dataclass, or a dotted path into a nested
            parameter dataclass (``"arm.m1"``; ``"*"`` runs over a tuple of parameter sets, ``"arm_sets.*.m1"``);
            a tuple-valued field (a servo bandwidth per servo) is scaled entry by entry.
        **kw_scales: the same as keywords, for plain field names: ``mass=1.1, length=0.9, damping=1.2``.

    Example::

        env = ParameterMismatch(gym.make("vsa_envs/PendulumTrack-v0"), mass=1.2)
        env = ParameterMismatch(gym.make("vsa_envs/Brachiation-v0"), {"arm.m1": 1.2, "arm.m2": 1.2})
    """

    def __init__(self, env: gym.Env, scales: dict[str, float] | None = None, **kw_scales: float) -> None:
        super().__init__(env)
        base = env.unwrapped
        params = getattr(getattr(base, "nominal_model", base.model), "params", None)
        if params is None or not dataclasses.is_dataclass(params):
            raise TypeError("ParameterMismatch needs an env whose model has a params dataclass")
        self.scales = {k: float(v) for k, v in {**(scales or {}), **kw_scales}.items()}
        self._paths = {k: _expand(params, k) for k in self.scales}  # validates every name
        #: the nominal parameters (the env's ``nominal_model``), whatever episode the env is in
        self.nominal = params

    @property
    def perturbed_params(self) -> dict[str, Any]:
        """``{name: nominal * scale}`` per name given (a list over the sets a ``"*"`` path covers)."""
        out: dict[str, Any] = {}
        for k, s in self.scales.items():
            vals = [self._scaled(p, s) for p in self._paths[k]]
            out[k] = vals[0] if len(vals) == 1 and "*" not in k else vals
        return out

    def _scaled(self, path: tuple[str | int, ...], s: float) -> Any:
        v = _get(self.nominal, path)
        return tuple(float(e) * s for e in v) if isinstance(v, tuple) else float(v) * s

    def params_override(self) -> dict[str, Any]:
        """The nested reset-option ``"params"`` dict of the scaled parameters."""
        out: dict[str, Any] = {}
        for k, s in self.scales.items():
            for p in self._paths[k]:
                out = _merge(out, _override(self.nominal, p, self._scaled(p, s)))
        return out

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        options["params"] = _merge(self.params_override(), dict(options.get("params") or {}))
        return self.env.reset(seed=seed, options=options)


def _noise_std(std: Any, shape: tuple[int, ...]) -> np.ndarray:
    """A noise wrapper's ``std`` as a float array of ``shape``: finite and non-negative, else a ``ValueError``."""
    try:
        out = np.broadcast_to(np.asarray(std, dtype=np.float64), shape).copy()
    except (TypeError, ValueError) as e:
        raise ValueError(f"std must be a non-negative finite number or an array of shape {shape}, got {std!r}") from e
    if not (np.isfinite(out).all() and (out >= 0).all()):
        raise ValueError(f"std must be non-negative and finite, got {std!r}")
    return out


class ActionNoise(_SeededWrapper):
    """Gaussian noise on the normalised action: ``a + std * N(0, I)``, clipped to the action space.

    Models actuator noise; the env's control cost sees the noisy command.

    Args:
        env: a Box-action env.
        std: standard deviation, a float or an array of the action's shape (normalised units).
        clip: clip the noisy action to the action space (default True).
    """

    _salt = "actnoise"

    def __init__(self, env: gym.Env, std: float | np.ndarray, clip: bool = True) -> None:
        super().__init__(env)
        if not isinstance(env.action_space, gym.spaces.Box):
            raise TypeError("ActionNoise needs a Box action space")
        self.std = _noise_std(std, env.action_space.shape)
        self.clip = bool(clip)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        out = self.env.reset(seed=seed, options=options)
        self._reseed(seed)
        return out

    def step(self, action):
        a = np.asarray(action, dtype=np.float64) + self.std * self.rng.standard_normal(self.std.shape)
        if self.clip:
            a = np.clip(a, self.action_space.low, self.action_space.high)
        return self.env.step(a.astype(self.action_space.dtype))


class ObservationNoise(_SeededWrapper):
    """Gaussian noise on the observation (sensor noise).

    By default only the plant state is noisy (the first ``n = model.state_dim`` entries): for an env of this
    package the noise goes on its state and the observation is the env's ``observe_state`` of the noisy state,
    so the features it derives from the state (``sin q``, the gripper relative to the bar) see the same noise;
    the phase and reference features are the controller's own clock, not a measurement.

    Args:
        env: a Box-observation env.
        std: standard deviation, a float or an array of shape ``(len(indices),)``.
        indices: observation components to perturb (default: the plant state ``0..n-1``, or all
            components for an env without ``unwrapped.model``).
    """

    _salt = "obsnoise"

    def __init__(self, env: gym.Env, std: float | np.ndarray, indices: Any = None) -> None:
        super().__init__(env)
        if not isinstance(env.observation_space, gym.spaces.Box):
            raise TypeError("ObservationNoise needs a Box observation space")
        #: the noise is on the plant state, and the observation is the env's for the noisy state (with the
        #: derived features, e.g. ``sin q`` or the gripper relative to the bar, computed from it)
        self._on_state = indices is None and hasattr(env.unwrapped, "observe_state")
        if indices is None:
            model = getattr(env.unwrapped, "model", None)
            size = model.state_dim if model is not None else int(np.prod(env.observation_space.shape))
            indices = np.arange(size)
        self.indices = np.asarray(indices, dtype=np.int64).reshape(-1)
        self.std = _noise_std(std, self.indices.shape)

    def _noisy(self, obs):
        noise = self.std * self.rng.standard_normal(self.std.shape)
        base = self.env.unwrapped
        if self._on_state:  # a noisy plant state, and the features the env derives from it
            x = np.array(base.state, dtype=np.float64)
            x[self.indices] += noise
            return np.asarray(base.observe_state(x), dtype=self.observation_space.dtype)
        out = np.array(obs, copy=True)
        out[self.indices] = out[self.indices] + noise
        return out.astype(self.observation_space.dtype)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._reseed(seed)
        return self._noisy(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._noisy(obs), reward, terminated, truncated, info


class ControlDelay(gym.Wrapper):
    """A dead time of whole control steps: step ``k`` applies the action given at step ``k - steps``.

    Before ``steps`` actions have been given, the first action of the episode is applied (as if the controller had
    commanded it since before the start), so the start is not an artificial jolt. ``steps = 0`` is the env itself.

    Args:
        env: a Box-action env.
        steps: the delay in control steps, ``>= 0``.
    """

    def __init__(self, env: gym.Env, steps: int) -> None:
        super().__init__(env)
        if int(steps) != steps or steps < 0:
            raise ValueError(f"steps must be a non-negative integer, got {steps!r}")
        self.steps = int(steps)
        self._queue: list[np.ndarray] = []

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._queue = []
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        a = np.array(action, dtype=self.action_space.dtype)
        if not self._queue:
            self._queue = [a] * self.steps
        self._queue.append(a)
        return self.env.step(self._queue.pop(0))


class ActuatorLag(gym.Wrapper):
    """A first-order lag between the commanded and the applied action (an actuator's response): over each control
    step of length ``dt`` the applied action moves towards the command by ``1 - exp(-dt / tau)`` of the gap, the
    exact step response of ``tau a_applied' = a - a_applied`` under a held command, sampled at the steps.

    The applied action starts at the first command of the episode (no transient at the start); ``tau = 0`` is the
    env itself.

    Args:
        env: a Box-action env with a control step ``env.unwrapped.dt`` (s).
        tau: time constant (s), ``>= 0``.
    """

    def __init__(self, env: gym.Env, tau: float) -> None:
        super().__init__(env)
        tau = float(tau)
        if not (np.isfinite(tau) and tau >= 0):
            raise ValueError(f"tau must be finite and >= 0, got {tau!r}")
        self.tau = tau
        dt = float(env.unwrapped.dt)
        self.gain = 1.0 if tau == 0 else float(-np.expm1(-dt / tau))
        self._applied: np.ndarray | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self._applied = None
        return self.env.reset(seed=seed, options=options)

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        self._applied = a.copy() if self._applied is None else self._applied + self.gain * (a - self._applied)
        return self.env.step(self._applied.astype(self.action_space.dtype))
