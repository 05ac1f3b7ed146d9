"""Training starts along the OC agent's episode: a reverse curriculum for the RL baselines (issue 22, item 3).

A long task fails RL where the reward of its end is far from its start: the hopper's tenth lift-off is 4,900
steps away. Starting some training episodes *inside* the task, at the states the optimal-control agent's
closed loop passes through (the env's reset options ``"state"``, ``"phase"``, ``"time"``, ``"phase_time"``),
puts the agent near the end first; a curriculum then widens the window towards the task's beginning (as in
Salimans and Chen's "Learning Montezuma's Revenge from a single demonstration", 2018, and the reverse curriculum
of Florensa et al., 2017). Training only: evaluation always starts at the registered env's start.

* :class:`Demonstration`: the OC agent's closed-loop episode from the nominal start, per control step: the
  state, the phase, the step and the time spent in the phase (:meth:`Demonstration.record`).
* :class:`PlanStart`: a start sampler ``(x0, rng) -> reset options``: a step drawn uniformly from the
  demonstration's last ``fraction`` of steps; its first step (the task's beginning, drawn where ``fraction = 1``)
  is perturbed as :class:`PerturbedStart` perturbs the default start. One object serves both
  training paths: :class:`SampledStart` (a wrapper of one env, for ``DummyVecEnv``) and
  :class:`baselines.vec_env.NativeVecEnv` (``initial_state``), with the same draws from the same generators.

``python -m baselines.long_run ... --set plan_starts=0.25`` trains with it (:func:`baselines.train.make_train_env`);
``plan_starts = 0`` (the default) is off. How much of the task a policy has learned, from the end back::

    python -m baselines.starts --env vsa_envs/HopperVSA-v0 --algo ppo --model RUN/best.zip [--env-kwargs n_hops=10]

runs it deterministically from 95 %, 90 %, 75 %, 50 %, 25 % and 0 % of the OC agent's episode
(:func:`rest_of_task`) and prints, per start, whether it finishes the task, the phase it reaches and its J.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["Demonstration", "PerturbedStart", "PlanStart", "SampledStart", "rest_of_task"]

#: the starts :func:`rest_of_task` tries by default: fractions of the demonstration's steps
FRACTIONS = (0.95, 0.9, 0.75, 0.5, 0.25, 0.0)


@dataclass(frozen=True)
class PerturbedStart:
    """Gaussian noise on the generalised coordinates and rates of the default initial state: ``x[q] += q_std *
    N(0, 1)``, then ``x[q'] += qdot_std * N(0, 1)``, drawn from the env's (a sub-env's) generator in that order:
    the one start noise of both training paths, :class:`baselines.train.PerturbInitialState` (one env, in a
    ``DummyVecEnv``) and :class:`~baselines.vec_env.NativeVecEnv` (``initial_state``), which so start alike on the
    same seeds.

    Attributes:
        q_std: standard deviation on the coordinates (rad or m).
        qdot_std: standard deviation on the rates (rad/s or m/s).
        coordinate_indices: ``(q indices, q' indices)`` into the state (the env's ``coordinate_indices``).
    """

    q_std: float
    qdot_std: float
    coordinate_indices: tuple[tuple[int, ...], tuple[int, ...]]

    def __call__(self, x0: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The perturbed start ``(n,)`` of the default initial state ``x0 (n,)``."""
        x = np.array(x0, dtype=np.float64)
        iq, iqd = (list(i) for i in self.coordinate_indices)
        x[iq] += self.q_std * rng.standard_normal(len(iq))
        x[iqd] += self.qdot_std * rng.standard_normal(len(iqd))
        return x


@dataclass(frozen=True)
class Demonstration:
    """An episode of an agent, per control step ``k = 0 .. K - 1`` (where the step started).

    Attributes:
        states: the plant states, ``(K, n)``.
        phases: the task phases, ``(K,)`` int.
        steps: the control steps since the episode began, ``(K,)`` int (``0 .. K - 1``).
        phase_times: the time already spent in the phase (s), ``(K,)``.
        dt: the control step (s).
        success: whether the episode ended in success.
    """

    states: np.ndarray
    phases: np.ndarray
    steps: np.ndarray
    phase_times: np.ndarray
    dt: float
    success: bool

    def __len__(self) -> int:
        return int(self.steps.shape[0])

    def options(self, k: int) -> dict[str, Any]:
        """The reset options that start an episode at step ``k`` of this one."""
        return {"state": self.states[k].copy(), "phase": int(self.phases[k]), "time": int(self.steps[k]) * self.dt,
                "phase_time": float(self.phase_times[k])}

    @classmethod
    def record(cls, env: gym.Env, agent: Any, seed: int = 0) -> Demonstration:
        """Run ``agent`` (SB3's ``predict``) on ``env`` from its default start (``reset(seed=seed)``) to the end."""
        base = env.unwrapped
        obs, _ = env.reset(seed=seed)
        states, phases, steps, phase_times = [], [], [], []
        done, info = False, {}
        while not done:
            states.append(base.state)
            phases.append(base.phase)
            steps.append(base.step_index)
            phase_times.append(base.step_index * base.dt - base.phase_start_time)
            action, _ = agent.predict(obs, deterministic=True)
            obs, _, term, trunc, info = env.step(action)
            done = term or trunc
        return cls(np.array(states), np.array(phases, dtype=np.int64), np.array(steps, dtype=np.int64),
                   np.array(phase_times), float(base.dt), bool(info.get("success", False)))

    @classmethod
    def of_oc_agent(cls, env_id: str, **env_kwargs: Any) -> Demonstration:
        """The closed-loop OC agent's episode (:meth:`planners.agent.OCAgent.from_env`, its shipped or recipe plan)
        on ``gym.make(env_id, **env_kwargs)`` from the default start; ``ValueError`` if it does not succeed."""
        from planners.agent import OCAgent

        env = gym.make(env_id, **env_kwargs)
        demo = cls.record(env, OCAgent.from_env(env))
        env.close()
        if not demo.success:
            raise ValueError(f"the OC agent's closed loop does not succeed on {env_id} {env_kwargs}: no demonstration")
        return demo


@dataclass(frozen=True)
class PlanStart:
    """A start sampler ``(x0 (n,), rng) -> reset options`` (see the module docstring): step ``k`` drawn as
    ``rng.integers(floor((1 - fraction) K), K)`` of the demonstration's ``K``; ``k = 0`` is the default start
    ``x0``, perturbed by ``perturbed`` where given (drawn from ``rng`` after ``k``), any other ``k`` the
    demonstration's state, phase and clock there.

    Attributes:
        demo: the demonstration.
        fraction: the share of its steps, at its end, to start from; in ``(0, 1]``.
        perturbed: the noise of the task's beginning (:class:`PerturbedStart`), or ``None``.
    """

    demo: Demonstration
    fraction: float
    perturbed: Any = None

    def __post_init__(self) -> None:
        if not 0 < self.fraction <= 1:
            raise ValueError(f"fraction must be in (0, 1], got {self.fraction!r}")

    @property
    def first(self) -> int:
        """The earliest step drawn."""
        return min(int(np.floor((1.0 - self.fraction) * len(self.demo))), len(self.demo) - 1)

    def __call__(self, x0: np.ndarray, rng: np.random.Generator) -> dict[str, Any]:
        k = int(rng.integers(self.first, len(self.demo)))
        if k == 0:
            return {"state": np.array(x0, dtype=np.float64) if self.perturbed is None else self.perturbed(x0, rng)}
        return self.demo.options(k)


class SampledStart(gym.Wrapper):
    """Start each episode where ``sampler(x0, env.np_random)`` says (reset options, or a state ``(n,)``; ``None``:
    the env's own start), drawn after the reset's seeding (training only; a caller's ``options["state"]`` wins): a
    seeded reset, the draws, then the reset at the drawn start, as :class:`~baselines.vec_env.NativeVecEnv` draws
    from each sub-env's generator."""

    def __init__(self, env: gym.Env, sampler: Any) -> None:
        super().__init__(env)
        self.sampler = sampler

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = dict(options or {})
        if self.sampler is not None and "state" not in options:
            self.env.reset(seed=seed)  # seeds np_random
            seed = None
            base = self.env.unwrapped
            drawn = self.sampler(np.array(base.initial_state, dtype=np.float64), base.np_random)
            options.update(drawn if isinstance(drawn, Mapping) else {"state": drawn})
        return self.env.reset(seed=seed, options=options)


def rest_of_task(model: Any, demo: Demonstration, env: gym.Env,
                 fractions: Sequence[float] = FRACTIONS) -> list[dict[str, Any]]:  # fmt: skip
    """Run ``model`` (``predict``, deterministic) on ``env`` from step ``floor(f K)`` of ``demo`` for each fraction
    ``f`` (0: the env's default start) to the episode's end: per start, ``{"fraction", "start_phase", "success",
    "phase", "failure", "J"}`` (the phase reached, the episode's cost from that start)."""
    out = []
    for f in fractions:
        k = min(int(np.floor(f * len(demo))), len(demo) - 1)
        obs, _ = env.reset(options=demo.options(k) if k else None)
        start_phase, J, info = env.unwrapped.phase, 0.0, {}
        done = False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, term, trunc, info = env.step(action)
            J -= float(r)
            done = term or trunc
        out.append({"fraction": float(f), "start_phase": int(start_phase), "success": bool(info.get("success", False)),
                    "phase": int(env.unwrapped.phase), "failure": info.get("failure"), "J": J})
    return out


def main(argv: Sequence[str] | None = None) -> int:
    import argparse

    from baselines import load
    from baselines.hyperparams import parse_settings, registered_env_ids

    p = argparse.ArgumentParser(prog="python -m baselines.starts", description=rest_of_task.__doc__)
    p.add_argument("--env", required=True, metavar="ID")
    p.add_argument("--algo", required=True, choices=("sac", "ppo"))
    p.add_argument("--model", required=True, help="a model zip (SB3, or SBX where the extra is installed)")
    p.add_argument("--env-kwargs", nargs="*", default=[], metavar="KEY=VALUE", help="gym.make keywords (JSON values)")
    args = p.parse_args(argv)
    registered_env_ids()
    kwargs = parse_settings(args.env_kwargs)
    demo = Demonstration.of_oc_agent(args.env, **kwargs)
    env = gym.make(args.env, **kwargs)
    print(f"{args.env} {kwargs}: the OC agent's episode has {len(demo)} steps, phases 0-{int(demo.phases.max())}")
    print("| start (share of the OC episode) | start phase | success | phase reached | failure | J |")
    print("|---|---|---|---|---|---|")
    for r in rest_of_task(load(args.env, args.algo, args.model), demo, env):
        print(f"| {r['fraction']:.2f} | {r['start_phase']} | {r['success']} | {r['phase']} | {r['failure'] or '-'} | "
              f"{r['J']:.4g} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
