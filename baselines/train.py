"""Train an SB3 baseline (SAC or PPO) on a registered env; evaluate it on the env's true cost.

Usage::

    python -m baselines.train --env vsa_envs/PendulumVSA-v0 --algo sac --timesteps 25000 --seed 0 \
        [--out outputs/models] [--tensorboard DIR] [--no-progress] [--eval-episodes 10] [--json PATH] \
        [--vec-env {dummy,subproc,native}] [--seeds 0 1 2 3 4] [--curve-points 10]

writes ``<out>/<EnvName>_<algo>.zip`` (e.g. ``PendulumVSA-v0_sac.zip``) and updates
``<out>/manifest.json`` with the exact command, budget, wall time and final evaluation (mean and
std of the cost ``J = -return`` on the unscaled env). ``--seeds K ...`` trains one model per training seed
into ``<out>/seeds/<EnvName>_<algo>_seed<K>.zip`` (seed 0 is also written as the default zip) and logs each
one's learning curve, the true cost of deterministic evaluation episodes at ``--curve-points`` budgets, to
``<out>/curves/<EnvName>_<algo>_seed<K>.csv`` (``timesteps,J_mean,J_std,episodes``). Hyperparameters come from
:mod:`baselines.hyperparams`. ``--out`` defaults to the untracked ``outputs/models/``; the shipped
models are in ``baselines/models/`` (``--out baselines/models`` replaces them, as
``scripts/train_all.sh`` does).
"""

from __future__ import annotations

import json
import os
import platform
import shlex
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from baselines.hyperparams import ALGOS, PPOConfig, SACConfig, config_for, registered_env_ids
from baselines.shaping import ShapingPotential
from baselines.starts import PerturbedStart, SampledStart

__all__ = [
    "GripperShaping",
    "PerturbInitialState",
    "PotentialShaping",
    "ScaleReward",
    "evaluate_cost",
    "EvalCurve",
    "main",
    "make_train_env",
    "model_path",
    "perturbed_initial_states",
    "train",
]

#: where ``--out`` writes by default: an untracked folder (the shipped models are in ``SHIPPED_DIR``)
DEFAULT_OUT = Path("outputs/models")
SHIPPED_DIR = Path(__file__).resolve().parent / "models"
EPILOG = f"""files written to --out (default {DEFAULT_OUT}/, untracked):
  <EnvName>_<algo>.zip    the trained SB3 model (e.g. PendulumVSA-v0_sac.zip)
  manifest.json           one record per zip: command, budget, wall time, hyperparameters, eval J
  manifest.md             the same as a table
no figures. The shipped models are in {SHIPPED_DIR}
(python -m baselines.train ... --out baselines/models replaces them; scripts/train_all.sh retrains the
default zip, seed 0, of PPO and SAC on five envs: the pendulums and the three brachiators).
"""


class ScaleReward(gym.RewardWrapper):
    """Multiply the reward by a constant (training only; see :mod:`baselines.hyperparams`)."""

    def __init__(self, env: gym.Env, scale: float) -> None:
        super().__init__(env)
        self.scale = float(scale)

    def reward(self, reward):
        return self.scale * reward


class PotentialShaping(gym.Wrapper):
    """Potential-based shaping (Ng, Harada & Russell 1999), for training only: ``r + gamma * Phi(s') - Phi(s)``
    with ``Phi`` a :class:`~baselines.shaping.ShapingPotential` of the observation (toward the target bar, the arm's
    energy) and ``Phi = 0`` after the episode ends. It leaves the optimal policies of the discounted task unchanged
    and gives a swing-up a signal before the first grasp (the env's own reward, minus paper 1's / 2's cost, pays the
    gripper's miss only at the end). Evaluation always reports the env's cost."""

    def __init__(self, env: gym.Env, gamma: float, gripper_weight: float = 0.0, energy_weight: float = 0.0) -> None:
        super().__init__(env)
        self.potential = ShapingPotential.of(env.unwrapped, gripper_weight, energy_weight)
        self.gamma = float(gamma)
        self._phi = 0.0

    def _potential(self, obs) -> float:
        return float(self.potential(np.asarray(obs)[None])[0])

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._phi = self._potential(obs)
        return obs, info

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        phi = 0.0 if term else self._potential(obs)
        r = float(r) + self.gamma * phi - self._phi
        self._phi = phi
        return obs, r, term, trunc, info


class GripperShaping(PotentialShaping):
    """:class:`PotentialShaping` toward the target bar alone: ``Phi = -weight * |gripper - bar|`` (m), from the
    observation's ``gripper_dx, gripper_dy`` features (the brachiation envs)."""

    def __init__(self, env: gym.Env, weight: float, gamma: float) -> None:
        super().__init__(env, gamma, gripper_weight=weight)
        self.weight = float(weight)


class PerturbInitialState(SampledStart):
    """Start each training episode at the env's initial state plus Gaussian noise on ``(q, q')``
    (``q_std`` rad, ``qdot_std`` rad/s), drawn from the env's ``np_random``
    (:class:`baselines.starts.PerturbedStart`, the native adapter's noise): the policy sees the neighbourhood of the
    reference it is evaluated on. Training only; a caller's ``options["state"]`` wins."""

    def __init__(self, env: gym.Env, q_std: float, qdot_std: float) -> None:
        self.std = (float(q_std), float(qdot_std))
        noise = PerturbedStart(*self.std, env.unwrapped.coordinate_indices) if any(self.std) else None
        super().__init__(env, noise)


def perturbed_initial_states(env: gym.Env, n: int, seed: int, q_std: float = 0.05, qdot_std: float = 0.1):
    """``n`` initial states for evaluation: the env's nominal ``x0`` first, then ``x0`` plus seeded
    Gaussian noise of ``q_std`` (rad) and ``qdot_std`` (rad/s) on the coordinates and rates ``(q, q')``
    (the env's ``coordinate_indices``)."""
    base = env.unwrapped
    x_nom = np.array(base.initial_state, dtype=np.float64)
    iq, iqd = (list(i) for i in base.coordinate_indices)
    rng = np.random.default_rng(seed)
    out = [x_nom.copy()]
    for _ in range(n - 1):
        x = x_nom.copy()
        x[iq] += q_std * rng.standard_normal(len(iq))
        x[iqd] += qdot_std * rng.standard_normal(len(iqd))
        out.append(x)
    return out


def model_path(env_id: str, algo: str, out: str | os.PathLike = DEFAULT_OUT, seed: int | None = None) -> Path:
    """``<out>/<EnvName>_<algo>.zip`` for ``vsa_envs/<EnvName>`` (the default model); with a training ``seed``,
    ``<out>/seeds/<EnvName>_<algo>_seed<seed>.zip``."""
    name = f"{env_id.split('/')[-1]}_{algo.lower()}"
    return Path(out) / (f"{name}.zip" if seed is None else f"seeds/{name}_seed{int(seed)}.zip")


def curve_path(env_id: str, algo: str, out: str | os.PathLike, seed: int) -> Path:
    """``<out>/curves/<EnvName>_<algo>_seed<seed>.csv``: the learning curve of one training seed."""
    return Path(out) / "curves" / f"{env_id.split('/')[-1]}_{algo.lower()}_seed{int(seed)}.csv"


#: the evaluation seed of learning curves (the final evaluation uses 1000, tuning 2000: three disjoint sets of starts)
CURVE_EVAL_SEED = 3000


def _eval_curve_callback(env_id: str, points: int, total: int, episodes: int):
    """An SB3 callback (:class:`EvalCurve`); built here so that this module imports without SB3."""
    from stable_baselines3.common.callbacks import BaseCallback

    class _EvalCurve(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.at = [round(total * k / points) for k in range(points + 1)]
            self.rows: list[tuple[int, float, float, int]] = []

        def _evaluate(self) -> None:
            t0 = time.perf_counter()
            mean, std = evaluate_cost(self.model, env_id, episodes, seed=CURVE_EVAL_SEED)
            self.rows.append((int(self.num_timesteps), mean, std, episodes))
            self.eval_s = getattr(self, "eval_s", 0.0) + time.perf_counter() - t0

        def _on_training_start(self) -> None:
            self._evaluate()
            self.at = [a for a in self.at if a > 0]

        def _on_step(self) -> bool:
            # the last point waits for the end of training: SB3 updates after the steps of a rollout
            if self.at and self.num_timesteps >= self.at[0] and self.at[0] < total:
                while self.at and self.num_timesteps >= self.at[0] and self.at[0] < total:
                    self.at.pop(0)
                self._evaluate()
            return True

        def _on_training_end(self) -> None:
            self._evaluate()  # the final model

    return _EvalCurve()


class EvalCurve:
    """The learning curve of a training run: the true cost ``J = -return`` (mean, std over ``episodes``
    deterministic episodes of :func:`evaluate_cost` at :data:`CURVE_EVAL_SEED`) before training and at
    ``points`` evenly spaced budgets. ``callback`` is the SB3 callback to pass to ``learn``; ``rows`` holds
    ``(timesteps, J_mean, J_std, episodes)``."""

    def __init__(self, env_id: str, total_timesteps: int, points: int = 10, episodes: int = 5) -> None:
        self.callback = _eval_curve_callback(env_id, points, total_timesteps, episodes)

    @property
    def rows(self) -> list[tuple[int, float, float, int]]:
        return self.callback.rows

    def write(self, path: str | os.PathLike) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        lines = ["timesteps,J_mean,J_std,episodes"] + [f"{t},{m!r},{s!r},{n}" for t, m, s, n in self.rows]
        path.write_text("\n".join(lines) + "\n")
        return path


#: the SB3 VecEnv kinds of ``--vec-env``: SB3's ``DummyVecEnv`` (one process, the default), ``SubprocVecEnv`` (a
#: process per env) or :class:`baselines.vec_env.NativeVecEnv` (the package's native vector env, one batch)
VEC_ENVS = ("dummy", "subproc", "native")


def make_train_env(
    env_id: str, cfg: SACConfig | PPOConfig, seed: int, vec_env: str = "dummy", start_method: str | None = None
):
    """The training VecEnv: ``n_envs`` copies, each :class:`PerturbInitialState`, ``Monitor`` (true returns
    logged), :class:`GripperShaping` (if on) then :class:`ScaleReward`, in a ``DummyVecEnv`` or a
    ``SubprocVecEnv`` (``vec_env``); ``vec_env="native"``: the native vector env with the same starts, steps
    and rewards (:mod:`baselines.vec_env`: ``NativeVecEnv`` with ``PerturbedStart``, ``VecMonitor``,
    ``VecGripperShaping``, ``VecScaleReward``). ``start_method``: ``SubprocVecEnv``'s (``None``: SB3's default,
    ``forkserver`` on Linux, whose workers import the package and SB3 again; ``"fork"`` starts in a fraction)."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.monitor import Monitor

    if vec_env not in VEC_ENVS:
        raise ValueError(f"vec_env must be one of {VEC_ENVS}, got {vec_env!r}")
    if vec_env == "native":
        return _make_native_train_env(env_id, cfg, seed)
    env_kwargs = train_env_kwargs(cfg)
    sampler = plan_start_sampler(env_id, cfg)

    def wrap(env: gym.Env) -> gym.Env:
        if sampler is not None:
            env = SampledStart(env, sampler)
        else:
            env = PerturbInitialState(env, cfg.init_q_std, cfg.init_qdot_std)
        env = Monitor(env)  # logs the env's own returns
        if cfg.gripper_shaping or cfg.energy_shaping:
            env = PotentialShaping(env, cfg.gamma, cfg.gripper_shaping, cfg.energy_shaping)
        return ScaleReward(env, cfg.reward_scale)

    registered_env_ids()
    if vec_env == "subproc":
        from stable_baselines3.common.vec_env import SubprocVecEnv

        kw = {"vec_env_cls": SubprocVecEnv, "vec_env_kwargs": {"start_method": start_method}}
        return make_vec_env(env_id, n_envs=cfg.n_envs, seed=seed, wrapper_class=wrap, env_kwargs=env_kwargs, **kw)
    return make_vec_env(env_id, n_envs=cfg.n_envs, seed=seed, wrapper_class=wrap, env_kwargs=env_kwargs)


def train_env_kwargs(cfg: SACConfig | PPOConfig) -> dict[str, Any]:
    """The ``gym.make`` keywords of the training envs (not of the evaluation ones): a capture radius of the grasp
    other than the env's (``cfg.capture_radius > 0``; a curriculum: train with a larger disc, then resume with the
    env's own, :mod:`baselines.long_run`) and the hopper's hops per episode (``cfg.n_hops > 0``)."""
    kwargs: dict[str, Any] = {}
    if cfg.capture_radius > 0:
        kwargs["params"] = {"capture_radius": float(cfg.capture_radius)}
    if cfg.n_hops > 0:
        kwargs["n_hops"] = int(cfg.n_hops)
    return kwargs


def plan_start_sampler(env_id: str, cfg: SACConfig | PPOConfig) -> Any:
    """The training starts along the OC agent's episode (:class:`baselines.starts.PlanStart`, ``cfg.plan_starts >
    0``, on the training env's keywords, its beginning perturbed as :class:`PerturbInitialState`), else ``None``."""
    if cfg.plan_starts <= 0:
        return None
    from baselines.starts import Demonstration, PlanStart

    registered_env_ids()
    kwargs = train_env_kwargs(cfg)
    demo = Demonstration.of_oc_agent(env_id, **kwargs)
    env = gym.make(env_id, **kwargs)
    noise = None
    if cfg.init_q_std or cfg.init_qdot_std:
        noise = PerturbedStart(cfg.init_q_std, cfg.init_qdot_std, env.unwrapped.coordinate_indices)
    env.close()
    return PlanStart(demo, float(cfg.plan_starts), noise)


def _make_native_train_env(env_id: str, cfg: SACConfig | PPOConfig, seed: int):
    """:func:`make_train_env`'s env on the native vector env (the wrappers' vector twins, same order)."""
    from baselines.vec_env import NativeVecEnv, VecEpisodeMonitor, VecPotentialShaping, VecScaleReward

    registered_env_ids()
    venv = gym.make_vec(env_id, num_envs=cfg.n_envs, vectorization_mode="vector_entry_point",
                        **train_env_kwargs(cfg))
    start = plan_start_sampler(env_id, cfg)
    if start is None and (cfg.init_q_std or cfg.init_qdot_std):
        start = PerturbedStart(cfg.init_q_std, cfg.init_qdot_std, venv.template.coordinate_indices)
    native = NativeVecEnv(venv, initial_state=start)
    native.seed(seed)  # as make_vec_env: sub-env i gets seed + i at the first reset
    env = VecEpisodeMonitor(native)  # logs the env's own returns, as Monitor does in a DummyVecEnv
    if cfg.gripper_shaping or cfg.energy_shaping:
        potential = ShapingPotential.of(venv.template, cfg.gripper_shaping, cfg.energy_shaping)
        env = VecPotentialShaping(env, potential, cfg.gamma)
    return VecScaleReward(env, cfg.reward_scale)


def evaluate_cost(model: Any, env_id: str, n_episodes: int = 10, seed: int = 1000) -> tuple[float, float]:
    """Mean and std of the true episode cost ``J = -return`` (unscaled env) over ``n_episodes``
    episodes from :func:`perturbed_initial_states` (the nominal start first), with the benchmark's episode keywords
    (``baselines.compare.ENV_KWARGS``: the hopper's 10 hops)."""
    from baselines.compare import ENV_KWARGS

    registered_env_ids()
    env = gym.make(env_id, **ENV_KWARGS.get(env_id, {}))
    costs = []
    for i, x0 in enumerate(perturbed_initial_states(env, n_episodes, seed)):
        obs, _ = env.reset(seed=seed + i, options={"state": x0})
        ret, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, term, trunc, _ = env.step(action)
            ret += float(r)
            done = term or trunc
        costs.append(-ret)
    env.close()
    return float(np.mean(costs)), float(np.std(costs))


def steps_trained(model: Any, total_timesteps: int) -> int:
    """The env steps ``model.learn(total_timesteps)`` takes: SB3 stops at the first whole rollout past the budget, so
    PPO trains a multiple of ``n_steps * n_envs`` (4,096 steps for a 1,000-step budget) and an off-policy algo a
    multiple of ``train_freq * n_envs``."""
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
    from stable_baselines3.common.type_aliases import TrainFrequencyUnit

    if isinstance(model, OnPolicyAlgorithm):
        chunk = model.n_steps * model.n_envs
    elif getattr(model, "train_freq", None) is not None and model.train_freq.unit == TrainFrequencyUnit.STEP:
        chunk = model.train_freq.frequency * model.n_envs
    else:  # rollouts of whole episodes: their length is not known before
        return int(total_timesteps)
    return -(-int(total_timesteps) // chunk) * chunk


def _progress_bar(model: Any, total_timesteps: int) -> Any:
    """SB3's progress bar with the total it will train (:func:`steps_trained`), not the budget asked for."""
    from stable_baselines3.common import callbacks

    class TrainedStepsBar(callbacks.ProgressBarCallback):
        def _on_training_start(self) -> None:
            self.pbar = callbacks.tqdm(total=steps_trained(self.model, total_timesteps) - self.model.num_timesteps)

    return TrainedStepsBar()


def train(
    env_id: str,
    algo: str,
    timesteps: int | None = None,
    seed: int = 0,
    out: str | os.PathLike | None = DEFAULT_OUT,
    tensorboard: str | None = None,
    progress: bool = False,
    verbose: int = 0,
    eval_episodes: int = 10,
    vec_env: str = "dummy",
    per_seed: bool = False,
    curve_points: int = 0,
    curve_episodes: int = 5,
    **overrides: Any,
) -> tuple[Any, dict[str, Any]]:
    """Train ``algo`` on ``env_id`` with :func:`baselines.hyperparams.config_for`; save to ``out``
    (skipped for ``out=None``); ``vec_env``: the training VecEnv (:data:`VEC_ENVS`, see :func:`make_train_env`).
    ``per_seed``: save as ``out``'s per-seed model (:func:`model_path` with ``seed``; seed 0 also as the
    default zip). ``curve_points > 0``: log the learning curve (:class:`EvalCurve`, ``curve_episodes`` episodes
    per point), written to :func:`curve_path` when saving. Returns ``(model, record)`` where ``record`` is the
    manifest entry."""
    import torch

    from baselines.implementations import algorithm_class

    torch.set_num_threads(1)  # 2 threads ran SAC ~12x slower on the 2-core CI machine
    algo = algo.lower()
    if timesteps is not None:
        overrides["total_timesteps"] = int(timesteps)
    cfg = config_for(env_id, algo, **overrides)
    if cfg.impl != "sb3":
        raise ValueError("baselines.train trains with SB3; SBX runs go through baselines.long_run (which ships SB3)")
    env = make_train_env(env_id, cfg, seed, vec_env)
    cls = algorithm_class(algo)
    model = cls(
        "MlpPolicy", env, seed=seed, verbose=verbose, tensorboard_log=tensorboard, device="cpu", **cfg.sb3_kwargs()
    )
    curve = EvalCurve(env_id, cfg.total_timesteps, curve_points, curve_episodes) if curve_points > 0 else None
    start = time.perf_counter()
    callbacks = [c for c in (curve.callback if curve else None, _progress_bar(model, cfg.total_timesteps)
                             if progress else None) if c is not None]  # fmt: skip
    with warnings.catch_warnings():  # SB3's bar is tqdm.rich, which warns that it is experimental
        warnings.filterwarnings("ignore", message=".*rich is experimental.*")
        model.learn(total_timesteps=cfg.total_timesteps, callback=callbacks or None)
    wall = time.perf_counter() - start
    env.close()
    record: dict[str, Any] = {
        "env": env_id,
        "algo": algo,
        "seed": seed,
        "total_timesteps": cfg.total_timesteps,
        "train_wall_time_s": round(wall, 1),
        "steps_trained": int(model.num_timesteps),
        "steps_per_s": round(model.num_timesteps / wall, 1),  # the steps SB3 trained (whole rollouts), not the budget
        **({"vec_env": vec_env} if vec_env != "dummy" else {}),
        "hyperparams": {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(cfg).items()},
    }
    if eval_episodes > 0:
        mean, std = evaluate_cost(model, env_id, eval_episodes)
        record.update(eval_episodes=eval_episodes, eval_cost_mean=mean, eval_cost_std=std)
    if curve is not None:  # the wall time above includes these evaluations
        record["curve_points"] = len(curve.rows)
        record["curve_eval_s"] = round(curve.callback.eval_s, 1)
    if out is not None:
        path = model_path(env_id, algo, out, seed if per_seed else None)
        path.parent.mkdir(parents=True, exist_ok=True)
        model.save(path)
        record["file"] = path.relative_to(Path(out)).as_posix()
        record["size_kb"] = round(path.stat().st_size / 1024, 1)
        if per_seed and seed == 0:  # the default model is training seed 0's (git stores the one blob)
            model.save(model_path(env_id, algo, out))
        if curve is not None:
            record["curve"] = curve.write(curve_path(env_id, algo, out, seed)).relative_to(Path(out)).as_posix()
    return model, record


def update_manifest(out: str | os.PathLike, record: dict[str, Any]) -> Path:
    """Insert ``record`` into ``<out>/manifest.json`` (keyed by ``file``) and rewrite ``manifest.md``."""
    import fcntl
    import tempfile

    out = Path(out)
    path = out / "manifest.json"
    with open(
        Path(tempfile.gettempdir()) / "vsa_envs_manifest.lock", "w"
    ) as lock:  # trainings run in parallel write one manifest
        fcntl.flock(lock, fcntl.LOCK_EX)
        data = json.loads(path.read_text()) if path.exists() else {}
        data[record["file"]] = record
        path.write_text(json.dumps(dict(sorted(data.items())), indent=2) + "\n")
        _write_manifest_md(out, data)
    return path


#: the training seeds each algorithm should ship per env (issue 12: at least 5 for PPO and 3 for SAC)
SEED_TARGETS = {"ppo": 5, "sac": 3}


def _seed_table(data: dict[str, Any]) -> list[str]:
    """Per (env, algo): the training seeds shipped under seeds/ against :data:`SEED_TARGETS`."""
    shipped: dict[tuple[str, str], list[int]] = {}
    for r in data.values():
        key = (r["env"], r["algo"])
        shipped.setdefault(key, [])
        if r["file"].startswith("seeds/"):
            shipped[key].append(int(r["seed"]))
    lines = [
        "## Training seeds",
        "",
        "| env | algo | training seeds shipped | target | shortfall |",
        "|---|---|---|---|---|",
    ]
    for (env, algo), seeds in sorted(shipped.items()):
        target = SEED_TARGETS[algo]
        got = ", ".join(map(str, sorted(seeds))) if seeds else "0 (the default model only)"
        short = max(0, target - max(1, len(seeds)))
        lines.append(f"| {env} | {algo} | {got} | {target} | {short or '-'} |")
    return lines + [""]


def _write_manifest_md(out: Path, data: dict[str, Any]) -> None:
    budget = out / "BUDGET.md"  # the hand-written account of the budget and the shortfall, if any
    lines = [
        "# Shipped RL baselines",
        "",
        "Written by `python -m baselines.train` (see `manifest.json` for the hyperparameters). "
        "Cost J = minus the true env return, mean ± std over the evaluation episodes "
        "(the nominal start, then seeded perturbed starts). The shipped models were trained two at a "
        "time on 2 CPU cores (the brachiators' and the hopper's beside other jobs, up to 5 processes), so their "
        "wall times include that contention. Commands with --timesteps ran a budget cut below "
        "baselines/hyperparams.py's to fit the session that trained them.",
        "",
        *([f"The budget and the shortfall against {SEED_TARGETS}: [BUDGET.md](BUDGET.md).", ""]
          if budget.exists() else []),
        *_seed_table(data),
        "## Models",
        "",
        "| file | env | algo | seed | steps | wall time (s) | eval J | command |",
        "|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for r in data.values():
        j = f"{r['eval_cost_mean']:.4g} ± {r['eval_cost_std']:.2g}" if "eval_cost_mean" in r else "-"
        lines.append(
            f"| {r['file']} | {r['env']} | {r['algo']} | {r['seed']} | {r['total_timesteps']} "
            f"| {r['train_wall_time_s']} | {j} | `{r['command']}` |"
        )
    (out / "manifest.md").write_text("\n".join(lines) + "\n")


def _have(*modules: str) -> bool:
    import importlib.util

    return all(importlib.util.find_spec(m) is not None for m in modules)


def main(argv: list[str] | None = None) -> int:
    from baselines.reporting import parser as common_parser
    from baselines.reporting import require, write_json

    parser = common_parser(
        __doc__.split("\n")[0],
        epilog=EPILOG,
        prog="python -m baselines.train",
        out_default=DEFAULT_OUT,
        fast_help="a smoke run: a budget of 1000 timesteps (SB3 trains whole rollouts: PPO 4,096 steps, as the "
        "progress bar shows) and 2 evaluation episodes (unless given)",
    )
    parser.set_defaults(out=DEFAULT_OUT)
    for action in parser._actions:  # the common parser's wording, for this command's files
        if action.dest == "out":
            action.help = "folder for the zip and the manifest (not a tracked folder unless asked)"
        elif action.dest == "no_figures":
            action.help = "accepted for uniformity: training writes no figures"
        elif action.dest == "json":
            action.help = "also write the manifest record(s) of this run as JSON to PATH"
    parser.add_argument(
        "--env", required=True, metavar="ID", help="registered id, e.g. vsa_envs/PendulumVSA-v0 ('all': every one)"
    )
    parser.add_argument("--algo", required=True, choices=[*ALGOS, "all"], help="the SB3 algorithm ('all': both)")
    parser.add_argument(
        "--timesteps", type=int, default=None, help="training budget in env steps (default: baselines.hyperparams)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the model, the envs and the evaluation")
    parser.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=None,
        metavar="K",
        help="train one model per training seed K into <out>/seeds/<EnvName>_<algo>_seed<K>.zip (seed 0 also as "
        "the default zip), each with its learning curve in <out>/curves/ (overrides --seed)",
    )
    parser.add_argument(
        "--curve-points",
        type=int,
        default=None,
        help="learning-curve evaluations after the initial one, evenly spaced over the budget (default 10 with "
        "--seeds, else 0: none)",
    )
    parser.add_argument("--curve-episodes", type=int, default=5, help="episodes per learning-curve evaluation")
    parser.add_argument(
        "--tensorboard", default=None, metavar="DIR", help='TensorBoard log folder (pip install -e ".[tensorboard]")'
    )
    parser.add_argument(
        "--progress", action="store_true", help="show SB3's progress bar (the default when tqdm and rich are installed)"
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument(
        "--eval-episodes",
        type=int,
        default=None,
        help="episodes of the final evaluation on the true cost (default 10, 2 with --fast; 0: none)",
    )
    parser.add_argument("--verbose", type=int, default=0, help="SB3 verbosity: 0 quiet, 1 training logs, 2 debug")
    parser.add_argument(
        "--vec-env",
        choices=VEC_ENVS,
        default="dummy",
        help="training VecEnv: SB3's DummyVecEnv (default), SubprocVecEnv, or the package's native vector env "
        "(baselines.vec_env.NativeVecEnv, same episodes, one batched step)",
    )
    args = parser.parse_args(argv)
    require("torch", "training")
    require("stable_baselines3", "training")
    if args.tensorboard:
        require("tensorboard", "--tensorboard")
    if args.fast and args.timesteps is None:
        args.timesteps = 1000
    if args.eval_episodes is None:
        args.eval_episodes = 2 if args.fast else 10
    progress = not args.no_progress and (args.progress or _have("tqdm", "rich"))
    if args.progress and not _have("tqdm", "rich"):
        require("tqdm", "--progress")
        require("rich", "--progress")
    argv_used = sys.argv[1:] if argv is None else list(argv)
    records = []
    env_ids = registered_env_ids() if args.env == "all" else [args.env]
    algos = list(ALGOS) if args.algo == "all" else [args.algo]
    per_seed = args.seeds is not None
    seeds = args.seeds if per_seed else [args.seed]
    points = args.curve_points if args.curve_points is not None else (10 if per_seed else 0)
    for env_id in env_ids:
        for algo in algos:
            for seed in seeds:
                _, record = train(
                    env_id,
                    algo,
                    args.timesteps,
                    seed,
                    args.out,
                    args.tensorboard,
                    progress,
                    args.verbose,
                    args.eval_episodes,
                    args.vec_env,
                    per_seed=per_seed,
                    curve_points=points,
                    curve_episodes=args.curve_episodes,
                )
                one = [a for a in argv_used]
                if args.env == "all" or args.algo == "all" or len(seeds) > 1:
                    one = ["--env", env_id, "--algo", algo, *(["--seeds"] if per_seed else ["--seed"]), str(seed)]
                    if args.timesteps is not None:
                        one += ["--timesteps", str(args.timesteps)]
                    if args.vec_env != "dummy":
                        one += ["--vec-env", args.vec_env]
                    if args.curve_points is not None:
                        one += ["--curve-points", str(args.curve_points)]
                    if args.out != DEFAULT_OUT:
                        one += ["--out", str(args.out)]
                record["command"] = "python -m baselines.train " + shlex.join(one)
                record["machine"] = f"{platform.machine()}, {os.cpu_count()} cores, torch threads 1"
                update_manifest(args.out, record)
                if per_seed and seed == 0:  # the default zip is seed 0's model
                    update_manifest(args.out, {**record, "file": model_path(env_id, algo, ".").name})
                records.append(record)
                print(json.dumps({k: v for k, v in record.items() if k != "hyperparams"}))
    print(f"wrote {Path(args.out) / 'manifest.json'} (shipped models: {SHIPPED_DIR})")
    write_json(records, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
