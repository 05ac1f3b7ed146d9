"""OC vs RL: cost and robustness of every agent on the same seeded episodes.

Agents (``--agents``, comma-separated):

* ``oc_open``, ``oc_closed``, ``oc_rh``: :class:`planners.agent.OCAgent` in ``open_loop``,
  ``closed_loop`` (paper 1 eq. 10) and ``receding_horizon`` mode, planned on the env's nominal model;
* ``sac``, ``ppo``: the shipped Stable-Baselines3 models ``baselines/models/<EnvName>_<algo>.zip``
  (skipped with a note when a zip is missing; they need the ``rl`` extra);
* ``zero``: zero physical control.

Envs: the pendulums (``--quick``) and the three brachiators (the default adds them). Every agent runs the
same list of initial states (the env's start, then seeded perturbations of its coordinates and rates), in
the nominal env and under perturbations (:mod:`vsa_envs.wrappers`): impulse pushes of several sizes (on the
first coordinate: the pendulum's joint, the brachiator's shoulder), model-plant mismatch of the families
each env lists (``mismatch_parameters``: mass, length, damping x0.7 .. x1.3; the brachiators' link lengths
x0.9 .. x1.1, the hopper's x0.95 .. x1.05; the MACCEPA servo bandwidth 20 -> 10 .. 50 1/s), action and
observation noise (on the state; the features derived from it see it), control delay and actuator lag: five
magnitudes or more per family (:func:`condition_sizes`; ``--quick`` fewer). For each (agent, condition) it
reports the cost ``J = -return`` (mean, std), its terms (tracking, control: the sums of the env's per-step
``info`` terms ``cost_tracking``, ``cost_control``) and, for tasks with switches, the success rate: bars grasped of bars
to grasp. Each env also states its own success per episode (``success_criterion``, :func:`episode_success`: a
tracking error below a bound, all bars grasped, all hops), which the benchmark reports. The receding horizon
re-plans periodic tasks only (skipped on the brachiators, with a note).

``--quick`` runs the benchmark config ``baselines/configs/quick.toml`` through :mod:`baselines.benchmark` (the
pendulums under the quick conditions, 3 seeds x 3 episodes; ``--env``, ``--agents``, ``--episodes``, ``--seed``
narrow it): its report (IQM [95 % CI] of J, success fraction and normalised cost per sweep) and figures.

Usage::

    vsa-compare --quick                               # or python -m scripts.compare --quick; ~3 min on 2 cores
    vsa-compare --env vsa_envs/PendulumVSA-v0 --agents oc_closed,sac --episodes 10
    vsa-compare --env vsa_envs/Brachiation-v0 --episodes 5
"""

from __future__ import annotations

import csv
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from baselines.reporting import (
    command_line,
    figure_dir,
    figures_or_note,
    fmt_sig,
    parser,
    progress,
    pyplot,
    require,
    write_json,
)

__all__ = [
    "AGENT_LABELS",
    "ALL_AGENTS",
    "Condition",
    "ZeroAgent",
    "condition",
    "condition_env",
    "condition_families",
    "condition_sizes",
    "conditions",
    "episode_success",
    "evaluate",
    "initial_states",
    "main",
    "make_agents",
    "markdown",
    "model_file",
    "rl_available",
    "rollout",
    "success_criterion",
    "success_rate",
]

ALL_AGENTS = ("oc_open", "oc_closed", "oc_rh", "sac", "ppo", "zero")
RL_AGENTS = ("sac", "ppo")
#: the envs of ``--quick`` (a minute): the pendulums; the full run adds the brachiators
QUICK_ENVS = ("vsa_envs/PendulumTrack-v0", "vsa_envs/PendulumVSA-v0")
DEFAULT_ENVS = (
    *QUICK_ENVS,
    "vsa_envs/Brachiation-v0",
    "vsa_envs/BrachiationSwingUp-v0",
    "vsa_envs/BrachiationVSA-v0",
    "vsa_envs/HopperVSA-v0",
)
#: keyword arguments of an env in the comparison: the hopper's episodes are 10 hops (4,900 steps of 1 ms), not
#: the registered 100, so that a condition takes seconds, not minutes
ENV_KWARGS: dict[str, dict[str, Any]] = {"vsa_envs/HopperVSA-v0": {"n_hops": 10}}
#: column headings of the printed table (and of the figures' legends)
AGENT_LABELS = {
    "oc_open": "OC open loop",
    "oc_closed": "OC closed loop",
    "oc_rh": "OC receding horizon",
    "sac": "SAC",
    "ppo": "PPO",
    "zero": "zero action",
}
#: distinct colour, line style and marker per agent: every line stays visible where two coincide
AGENT_STYLES = {
    "oc_open": dict(color="tab:gray", ls=":", marker="s", ms=5),
    "oc_closed": dict(color="tab:blue", ls="-", marker="o", ms=8, mfc="none", lw=2.2),
    "oc_rh": dict(color="tab:cyan", ls="--", marker="x", ms=6, lw=1.2),
    "sac": dict(color="tab:red", ls="-.", marker="^", ms=5),
    "ppo": dict(color="tab:orange", ls=(0, (5, 1, 1, 1)), marker="v", ms=5),
    "zero": dict(color="black", ls=(0, (1, 1)), marker="D", ms=4),
}
FAMILY_TITLES = {
    "push": "impulse push during the episode",
    "mass": "mass mismatch (model vs plant)",
    "length": "length mismatch (model vs plant)",
    "damping": "damping mismatch (model vs plant)",
    "inertia": "inertia mismatch (model vs plant)",
    "servo_bandwidth": "servo bandwidth mismatch (model vs plant)",
    "paper_pushes": "the paper's push schedule",
    "action_noise": "Gaussian action noise",
    "obs_noise": "Gaussian observation noise",
    "delay": "control delay (whole control steps)",
    "lag": "actuator lag (first-order, time constant)",
}
FAMILY_AXES = {
    "push": "jump of the push in the first coordinate's rate (its units: rad/s; the hopper's x', m/s)",
    "obs_noise": "observation noise std (in the state's units)",
    "action_noise": "action noise std (fraction of the action range's half-width)",
    "delay": "delay of the applied action (control steps)",
    "lag": "actuator time constant tau (s)",
}  # one env's own units for push and obs_noise: :func:`family_axis`


def _quantity(name: str) -> str:
    """A state or input name as figures print it: ``qdot`` -> ``q'``."""
    return name[: -len("dot")] + "'" if name.endswith("dot") and len(name) > 3 else name


def quantity_label(names: Sequence[str], units: Sequence[str], i: int) -> str:
    """``name (unit)`` of component ``i`` from the model's ``state_names`` / ``state_units`` (or the inputs'):
    ``q' (rad/s)``, ``x2 (dimensionless)``; the bare name where the model gives no units."""
    name = _quantity(names[i])
    if i >= len(units):
        return name
    return f"{name} ({units[i] or 'dimensionless'})"


def push_coordinate(base: Any) -> tuple[str, str]:
    """``(name, unit)`` of the rate a push changes (the first coordinate's, :attr:`push_inertia`), from the env's
    model: ``("q'", "rad/s")``, the hopper's ``("x'", "m/s")``, the linear system's ``("x2", "")``."""
    model = base.model
    i = base.coordinate_indices[1][0]
    units = getattr(model, "state_units", ())
    unit = units[i] if i < len(units) else base.push_units
    return _quantity(model.state_names[i]), unit


def family_axis(fam: str, base: Any) -> str:
    """The x-axis label of ``fam``'s sweep on ``base``'s env, in its model's units."""
    if fam == "push":
        name, unit = push_coordinate(base)
        return f"jump of the push in {name}" + (f" ({unit})" if unit else " (dimensionless)")
    if fam == "obs_noise":
        units = [u or "dimensionless" for u in dict.fromkeys(getattr(base.model, "state_units", ()))]
        return "observation noise std" + (f" ({', '.join(units)}: the state's units)" if units else "")
    return FAMILY_AXES.get(fam, f"{fam} of the plant relative to the model (%)")
FIGURES = """files and figures written to --out (default outputs/compare), with --quick (the benchmark config
quick.toml; vsa-benchmark --help describes them):
  cells/, episodes.csv, report.md, benchmark_<EnvName>.png, benchmark_<EnvName>_summary.png
figures written to --out (default outputs/compare) without --quick:
  results.md                     the printed tables (with the command line that ran)
  results.csv                    one row per (env, agent, condition): J mean, std, terms, wall time
  trajectories_<EnvName>.png     reference, coordinates, controls (and the other states) of every
                                 agent, first nominal episode, in the model's units; events dotted
  cost_vs_push.png               J vs push size, one line per agent, one panel per env
  cost_vs_mass.png, cost_vs_length.png, cost_vs_damping.png
                                 J vs model/plant parameter mismatch (%)
  cost_vs_action_noise.png, cost_vs_obs_noise.png, cost_vs_delay.png, cost_vs_lag.png
                                 J vs noise std, delay, actuator lag
"""


class ZeroAgent:
    """Zero physical control (the passive plant): the env's ``control_to_action(0)``."""

    def __init__(self, env: gym.Env) -> None:
        base = env.unwrapped
        m = base.model.control_dim
        self.action = np.asarray(base.control_to_action(np.zeros(m)), dtype=np.float32).reshape(m)

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(observation)
        if obs.ndim == 1:
            return self.action.copy(), None
        return np.tile(self.action, (obs.shape[0], 1)), None


@dataclass(frozen=True)
class Condition:
    """A perturbation: ``family`` (``nominal``, ``push``, ``mass``, ...), signed ``size`` (for the
    plot's x axis), a label and the wrapper that applies it."""

    family: str
    size: float
    label: str
    wrap: Callable[[gym.Env], gym.Env]
    #: keyword arguments of the condition's env (``gym.make(env_id, **kwargs)``), e.g. a push schedule
    kwargs: dict[str, Any] = field(default_factory=dict)


def _push_time(base: Any) -> float:
    """When the comparison's push starts: a quarter into the movement (the reference's period, or the first
    phase of a multi-phase task)."""
    ref = getattr(base.task, "reference", None)
    if ref is not None:
        return 0.25 * float(ref.period)
    return 0.25 * float(base.task.phases[0].duration)


#: the condition families every env has (the model-plant mismatch families are the env's ``mismatch_parameters``,
#: ``paper_pushes`` is the env's ``paper_push_schedule`` where it has one)
FAMILIES = ("nominal", "push", "paper_pushes", "action_noise", "obs_noise", "delay", "lag")
#: the sweeps of the actuator's response (the full run only; issue 12 asks five magnitudes per sweep): a dead time
#: of whole control steps, and a first-order lag's time constant (s)
DELAY_STEPS = (1, 2, 3, 5, 8)
LAG_TAUS = (0.005, 0.01, 0.02, 0.05, 0.1)
#: the full run's sweeps (five magnitudes or more each): push sizes (rad/s; the hopper: m/s), model-plant mismatch
#: factors of a family without the env's own ``mismatch_factors``, action noise std (fraction of the action range's
#: half-width) and observation noise std (rad, rad/s)
PUSH_SIZES = (0.1, 0.25, 0.5, 1.0, 2.0)
MISMATCH_FACTORS = (0.7, 0.8, 0.9, 1.1, 1.2, 1.3)
ACTION_NOISE_STDS = (0.02, 0.05, 0.1, 0.2, 0.4)
OBS_NOISE_STDS = (0.005, 0.01, 0.02, 0.05, 0.1)
#: duration of the comparison's impulse push (s)
PUSH_DURATION = 0.05


def condition_sizes(env: gym.Env, quick: bool = False) -> list[tuple[str, float]]:
    """``(family, size)`` of each perturbation of the comparison for ``env``, in order (see :func:`conditions`):
    the sizes of :func:`condition`: five magnitudes or more per family (:data:`PUSH_SIZES`,
    :data:`MISMATCH_FACTORS` or the env's own ``mismatch_factors``, :data:`ACTION_NOISE_STDS`,
    :data:`OBS_NOISE_STDS`, :data:`DELAY_STEPS`, :data:`LAG_TAUS`). ``quick`` keeps two pushes, the extreme
    mismatch factors (the env's ``mismatch_factors_quick`` where it gives them), one noise std each, and skips
    damping, delay and lag."""
    base = env.unwrapped
    out = [("nominal", 0.0)]
    out += [("push", dq) for dq in ((0.5, 1.0) if quick else PUSH_SIZES)]
    if getattr(base, "paper_push_schedule", None):
        out.append(("paper_pushes", 0.0))
    default = (0.8, 1.2) if quick else MISMATCH_FACTORS
    for name in base.mismatch_parameters:
        own = base.mismatch_factors.get(name)
        if quick and own is None and name == "damping":
            continue
        factors = own or default
        if quick and name in getattr(base, "mismatch_factors_quick", {}):
            factors = base.mismatch_factors_quick[name]
        elif quick and len(factors) > 2:
            factors = (factors[0], factors[-1])
        out += [(name, f - 1.0) for f in factors]
    out += [("action_noise", std) for std in ((0.1,) if quick else ACTION_NOISE_STDS)]
    out += [("obs_noise", std) for std in ((0.02,) if quick else OBS_NOISE_STDS)]
    if not quick:
        out += [("delay", float(k)) for k in DELAY_STEPS]
        out += [("lag", tau) for tau in LAG_TAUS]
    return out


def condition_families(env: gym.Env) -> tuple[str, ...]:
    """The condition families :func:`condition` knows for ``env``."""
    base = env.unwrapped
    papers = ("paper_pushes",) if getattr(base, "paper_push_schedule", None) else ()
    return ("nominal", "push", *papers, *base.mismatch_parameters, "action_noise", "obs_noise", "delay", "lag")


def condition(env: gym.Env, family: str, size: float) -> Condition:
    """One perturbation of ``env``'s comparison, by ``family`` and signed ``size``:

    * ``nominal`` (size 0);
    * ``push``: an impulse giving a velocity jump ``dq' = size`` (rad/s; the hopper: m/s) on the first coordinate
      (``impulse = size * push_inertia``, over :data:`PUSH_DURATION` a quarter into the movement);
    * ``paper_pushes`` (size 0): the paper's push schedule, an env argument (the hopper);
    * a family of the env's ``mismatch_parameters`` (mass, length, damping, ...): the plant's parameters times
      ``1 + size`` (the model keeps the nominal ones);
    * ``action_noise``, ``obs_noise``: Gaussian noise of std ``size``;
    * ``delay``: the env applies the action of ``size`` control steps ago (:class:`vsa_envs.wrappers.ControlDelay`);
    * ``lag``: a first-order lag of time constant ``size`` (s) on the applied action
      (:class:`vsa_envs.wrappers.ActuatorLag`).

    Raises:
        ValueError: a family the env does not have (:func:`condition_families`).
    """
    from vsa_envs.wrappers import (
        ActionNoise,
        ActuatorLag,
        ControlDelay,
        ImpulsePush,
        ObservationNoise,
        ParameterMismatch,
    )

    base = env.unwrapped
    size = float(size)
    if family == "nominal":
        return Condition("nominal", 0.0, "nominal", lambda e: e)
    if family == "push":
        t_push = _push_time(base)
        torque = size * float(base.push_inertia) / PUSH_DURATION
        name, unit = push_coordinate(base)
        return Condition(
            "push",
            size,
            f"push {size:g} {unit}" if unit else f"push {size:g} on {name}",
            lambda e, tq=torque: ImpulsePush(e, torque=tq, time=t_push, duration=PUSH_DURATION),
        )
    schedule = getattr(base, "paper_push_schedule", None)
    if family == "paper_pushes" and schedule:  # the paper's own pushes (paper 2 Fig. 7: the hopper), an env argument
        return Condition("paper_pushes", 0.0, "paper's push schedule", lambda e: e, {"push_schedule": schedule})
    if family in base.mismatch_parameters:
        paths = base.mismatch_parameters[family]
        f = round(1.0 + size, 12)  # the factor as written (0.8, not 0.8000000000000000444 - 1 + 1)
        what = family.replace("_", " ")
        label = f"{what} x{f:g}" if abs(f - 1) >= 1 else f"{what} {100 * (f - 1):+.0f} %"
        return Condition(family, size, label, lambda e, p=paths, f=f: ParameterMismatch(e, dict.fromkeys(p, f)))
    if family == "action_noise":
        return Condition("action_noise", size, f"action noise {size:g}", lambda e, sd=size: ActionNoise(e, sd))
    if family == "obs_noise":
        return Condition("obs_noise", size, f"obs. noise {size:g}", lambda e, sd=size: ObservationNoise(e, sd))
    if family == "delay":
        if size != int(size) or size < 0:
            raise ValueError(f"a delay is a whole number of control steps, got {size!r}")
        k = int(size)
        return Condition("delay", size, f"delay {k} step{'s' if k != 1 else ''}", lambda e, k=k: ControlDelay(e, k))
    if family == "lag":
        return Condition("lag", size, f"actuator lag {size:g} s", lambda e, tau=size: ActuatorLag(e, tau))
    raise ValueError(f"{base.spec.id if base.spec else type(base).__name__} has no condition family {family!r}; "
                     f"it has {', '.join(condition_families(env))}")  # fmt: skip


def conditions(env: gym.Env, quick: bool = False) -> list[Condition]:
    """The perturbations for ``env``: pushes sized on the inertia of its first coordinate
    (``push_inertia``), model-plant mismatch of each family the env lists (``mismatch_parameters``: mass,
    length, damping by +-10 / 20 %; the env's own factors where it gives them, e.g. the MACCEPA servo bandwidth
    20 -> 50 1/s), action and observation noise. ``quick`` keeps the larger sizes and skips damping.
    (:func:`condition` of each of :func:`condition_sizes`.)"""
    return [condition(env, family, size) for family, size in condition_sizes(env, quick)]


def condition_env(env_id: str, cond: Condition, env_kwargs: dict[str, Any] | None = None) -> gym.Env:
    """The plant of ``cond``: ``gym.make(env_id, **env_kwargs, **cond.kwargs)`` wrapped by the condition."""
    return cond.wrap(gym.make(env_id, **{**(env_kwargs or {}), **cond.kwargs}))


def initial_states(env: gym.Env, n: int, seed: int) -> list[np.ndarray]:
    """``n`` initial states: the env's nominal ``x0`` (on ``x_ref(0)``) first, then ``x0`` plus seeded
    Gaussian noise of 0.05 rad and 0.1 rad/s on ``(q, q')`` (:func:`baselines.train.perturbed_initial_states`,
    the same starts the shipped models were evaluated on)."""
    from baselines.train import perturbed_initial_states

    return perturbed_initial_states(env, n, seed)


def rollout(env: gym.Env, agent: Any, x0: np.ndarray, seed: int, record: bool = False) -> dict[str, Any]:
    """One episode of ``agent`` from ``x0``: ``J = -return`` and its terms; with ``record`` the
    time, state and control traces too."""
    obs, info = env.reset(seed=seed, options={"state": np.asarray(x0, dtype=np.float64)})
    base = env.unwrapped
    state, start = None, np.ones(1, dtype=bool)
    ret, tracking, control = 0.0, 0.0, 0.0
    ts, xs, us, events = [float(base.t)], [np.array(base.state, dtype=np.float64)], [], []
    x_ref = getattr(base.task, "x_ref", None)  # a tracking task: the joint angle's error after each step
    iq = base.coordinate_indices[0][0]
    sq_err, n_steps = 0.0, 0
    done = False
    while not done:
        action, state = agent.predict(obs[None], state=state, episode_start=start, deterministic=True)
        start = np.zeros(1, dtype=bool)
        action = np.asarray(action).reshape(env.action_space.shape)
        obs, reward, terminated, truncated, info = env.step(action)
        ret += float(reward)
        tracking += float(info.get("cost_tracking", np.nan))
        control += float(info.get("cost_control", np.nan))
        done = terminated or truncated
        if x_ref is not None:
            sq_err += (float(base.state[iq]) - float(np.asarray(x_ref(float(base.t))).reshape(-1)[iq])) ** 2
            n_steps += 1
        if record:
            ts.append(float(base.t))
            xs.append(np.array(base.state, dtype=np.float64))
            us.append(np.asarray(base.action_to_control(np.clip(action, -1, 1)), dtype=np.float64))
            events += [(float(ev.time), str(ev.name)) for ev in info.get("events", ())]
    # info's terms are already integrated over the step (h_term * dt)
    success = bool(info.get("success", False))
    out = {
        "J": -ret,
        "J_tracking": tracking,
        "J_control": control,
        "terminated": bool(terminated),
        "failure": info.get("failure"),
        "reached": base.events_reached(success),
        "goal": base.n_goal_events,
        # RMS of the true joint angle's error against the reference over the steps (tracking tasks; else nan)
        "q_rms": float(np.sqrt(sq_err / n_steps)) if n_steps else float("nan"),
    }
    if record:
        out.update(t=np.asarray(ts), x=np.asarray(xs), u=np.asarray(us), events=events)
    return out


def make_agents(
    env: gym.Env,
    env_id: str,
    names: Sequence[str],
    models_dir: Path | None = None,
    replan_every: int = 20,
    plans: dict[str, Any] | None = None,
    model_paths: dict[str, Path] | None = None,
):
    """``{name: agent}`` for the requested names, and notes; a missing RL zip is reported and skipped.

    The OC agents share one plan of ``env`` (its nominal model); ``plans``: a cache of it, ``{"oc": agent}``,
    filled on the first call and reused by the next ones with the same dict (one plan per env and worker of
    :mod:`baselines.benchmark`). ``model_paths``: the zip of an RL agent other than :func:`model_file`'s default
    (the benchmark's per-training-seed models)."""
    from planners.agent import OCAgent

    agents: dict[str, Any] = {}
    notes: list[str] = []
    oc = None if plans is None else plans.get("oc")
    for name in names:
        if name.startswith("oc_"):
            if oc is None:
                t0 = time.perf_counter()
                oc = OCAgent.from_env(env, mode="closed_loop")  # the env's recipe, or its shipped plan
                notes.append(
                    f"{env_id}: OC plan J={oc.plan.cost:.6g} in {time.perf_counter() - t0:.2f} s "
                    f"(converged={oc.plan.converged}, {getattr(oc, 'plan_source', 'solve')})"
                )
                if plans is not None:
                    plans["oc"] = oc
            mode = {"oc_open": "open_loop", "oc_closed": "closed_loop", "oc_rh": "receding_horizon"}[name]
            if mode == "receding_horizon" and not hasattr(oc.task, "reference"):
                notes.append(f"{env_id}: {name} skipped (the receding horizon re-plans periodic tasks only)")
                continue
            rh = mode == "receding_horizon"
            agents[name] = oc.with_mode(
                mode, replan_every=replan_every if rh else None, replan_options=_replan_options() if rh else None
            )
        elif name in RL_AGENTS:
            import baselines

            path = Path((model_paths or {}).get(name) or model_file(env_id, name, models_dir))
            if not path.exists():
                notes.append(f"{env_id}: no {name} model at {path}, skipped")
                continue
            agents[name] = baselines.load(env_id, name, path)
        elif name == "zero":
            agents[name] = ZeroAgent(env)
        else:
            raise ValueError(f"unknown agent {name!r}; choose from {ALL_AGENTS}")
    return agents, notes


def model_file(env_id: str, algo: str, models_dir: str | Path | None = None, seed: int | None = None) -> Path:
    """The RL zip of ``algo`` on ``env_id`` in ``models_dir`` (default: the shipped ``baselines/models``): with a
    training ``seed``, ``seeds/<EnvName>_<algo>_seed<seed>.zip`` where it exists, else (and without a seed) the
    default model ``<EnvName>_<algo>.zip``."""
    import baselines

    root = Path(models_dir) if models_dir else baselines.MODELS_DIR
    name = env_id.split("/")[-1]
    if seed is not None:
        per_seed = root / "seeds" / f"{name}_{algo}_seed{int(seed)}.zip"
        if per_seed.exists():
            return per_seed
    return root / f"{name}_{algo}.zip"


def episode_success(env: gym.Env, result: dict[str, Any]) -> bool:
    """Whether a :func:`rollout` episode succeeded by the env's own definition (its ``success_criterion``):

    * a tracking task (the pendulums: ``success_rms_bound``): the RMS error of the joint angle against the
      reference over the episode (``result["q_rms"]``) below the env's bound, and no failure;
    * a task with switches (the brachiators' grasps, the hopper's touchdowns and lift-offs): every goal event
      reached (``reached == goal``: all bars grasped, all hops done), and no failure (a fall, a grasp too fast).
    """
    base = env.unwrapped
    if result["failure"] is not None:
        return False
    bound = getattr(base, "success_rms_bound", None)
    if bound is not None:
        return bool(result["q_rms"] < bound)
    return result["reached"] >= result["goal"]  # 0 >= 0 for a task without switches: no failure is success


def success_criterion(env: gym.Env) -> str:
    """The env's ``success_criterion`` (what :func:`episode_success` checks), in words."""
    base = env.unwrapped
    default = "all goal events reached, no failure" if base.n_goal_events else "no failure over the episode"
    return str(getattr(base, "success_criterion", default))


def success_rate(results: Sequence[dict[str, Any]]) -> float:
    """The success of :func:`rollout` results: for tasks with switches (the bars of brachiation, the hopper's
    touchdowns) the switches reached of those to reach, summed over the episodes; for a tracking task the
    fraction of episodes that did not fail."""
    if results[0]["goal"]:
        return sum(r["reached"] for r in results) / sum(r["goal"] for r in results)
    return 1.0 - sum(r["failure"] is not None for r in results) / len(results)


def _replan_options():
    """Cheaper iLQR settings for the receding-horizon re-plans (warm-started)."""
    try:
        from planners.ilqr import ILQROptions
    except ImportError:
        return None
    try:
        return ILQROptions(max_iter=10)
    except TypeError:
        return None


def evaluate(
    env_id: str,
    agent_names: Sequence[str],
    n_episodes: int,
    seed: int,
    quick: bool,
    models_dir: Path | None = None,
    log: Callable[[str], None] = print,
    show_progress: bool = True,
):
    """Rows ``{env, agent, family, size, condition, J_mean, J_std, ...}`` and the recorded nominal
    trajectories ``{agent: trace}``."""
    kwargs = ENV_KWARGS.get(env_id, {})
    env0 = gym.make(env_id, **kwargs)
    agents, notes = make_agents(env0, env_id, agent_names, models_dir)
    if kwargs:
        notes.append(f"{env_id}: made with {kwargs}")
    for n in notes:
        log(n)
    x0s = initial_states(env0, n_episodes, seed)
    conds = conditions(env0, quick)
    rows, traces = [], {}
    bar = progress(
        total=len(conds) * len(agents) * len(x0s), desc=f"{env_id.split('/')[-1]} episodes", disable=not show_progress
    )
    for cond in conds:
        env = condition_env(env_id, cond, kwargs)
        for name, agent in agents.items():
            bar.set_postfix_str(f"{cond.label}, {name}", refresh=False)
            t0 = time.perf_counter()
            res = []
            for i, x0 in enumerate(x0s):
                res.append(rollout(env, agent, x0, seed + i, record=(cond.family == "nominal" and i == 0)))
                bar.update(1)
            if cond.family == "nominal":
                traces[name] = res[0]
            js = np.array([r["J"] for r in res])
            rows.append(
                {
                    "env": env_id,
                    "agent": name,
                    "family": cond.family,
                    "size": cond.size,
                    "condition": cond.label,
                    "episodes": len(res),
                    "J_mean": js.mean(),
                    "J_std": js.std(),
                    "J_tracking": float(np.mean([r["J_tracking"] for r in res])),
                    "J_control": float(np.mean([r["J_control"] for r in res])),
                    "terminated": int(sum(r["terminated"] for r in res)),
                    "failures": int(sum(r["failure"] is not None for r in res)),
                    "goal_events": res[0]["goal"],
                    # bars grasped of bars to grasp (the task's switches); 1 - failures for a tracking task
                    "success": success_rate(res),
                    "wall_s": time.perf_counter() - t0,
                }
            )
        env.close()
    bar.close()
    env0.close()
    return rows, traces, notes


def cell(mean: float, std: float) -> str:
    """``mean ± std``: the mean to 4 significant digits, the std to 2, in plain notation."""
    return f"{fmt_sig(mean, 4)} ± {fmt_sig(std, 2)}"


def table_header(agent_names: Sequence[str]) -> list[str]:
    names = [AGENT_LABELS.get(a, a) for a in agent_names]
    return ["| env | condition | " + " | ".join(names) + " |", "|---" * (len(names) + 2) + "|"]


def table_rows(rows: list[dict[str, Any]], agent_names: Sequence[str]) -> list[str]:
    """One line per (env, condition): ``| EnvName | condition | J of each agent |``."""
    out = []
    for env_id in dict.fromkeys(r["env"] for r in rows):
        er = [r for r in rows if r["env"] == env_id]
        for label in dict.fromkeys(r["condition"] for r in er):
            cells = []
            for a in agent_names:
                r = next((r for r in er if r["agent"] == a and r["condition"] == label), None)
                if r is None:
                    cells.append("-")
                elif r.get("goal_events"):  # bars grasped of bars to grasp next to J
                    cells.append(f"{cell(r['J_mean'], r['J_std'])} ({100 * r['success']:.0f} %)")
                else:
                    cells.append(cell(r["J_mean"], r["J_std"]))
            out.append(f"| {env_id.split('/')[-1]} | {label} | " + " | ".join(cells) + " |")
    return out


def markdown(rows: list[dict[str, Any]], agent_names: Sequence[str]) -> str:
    """The cost table (envs and conditions down, agents across, ``J mean ± std``), then the nominal
    cost terms."""
    names = [a for a in agent_names if any(r["agent"] == a for r in rows)]
    episodes = sorted({r["episodes"] for r in rows})
    goals = any(r.get("goal_events") for r in rows)
    out = [
        f"Cost J = minus the return, mean ± std over {', '.join(map(str, episodes))} episodes per condition "
        "(lower is better)"
        + ("; in brackets, for tasks with switches (the bars of brachiation), the switches reached of those to "
           "reach, over the episodes:" if goals else ":"),
        "",
        *table_header(names),
        *table_rows(rows, names),
        "",
        "Nominal cost terms, tracking + control + events = J (means; events: the costs charged at the switches "
        "and at the end, via-points, terminal and failure costs, i.e. J - tracking - control):",
        "",
        "| env | agent | tracking | control | events | J |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["family"] == "nominal":
            events = r["J_mean"] - r["J_tracking"] - r["J_control"]
            events = 0.0 if abs(events) <= 1e-9 * max(1.0, abs(r["J_mean"])) else events  # round-off of the sum
            out.append(
                f"| {r['env'].split('/')[-1]} | {AGENT_LABELS.get(r['agent'], r['agent'])} | "
                f"{fmt_sig(r['J_tracking'], 4)} | {fmt_sig(r['J_control'], 4)} | {fmt_sig(events, 4)} | "
                f"{fmt_sig(r['J_mean'], 4)} |"
            )
    return "\n".join(out)


def write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def _size_ticks(fam: str, sizes: list[float]) -> tuple[list[float], list[str]]:
    if fam in ("mass", "length", "damping"):
        return sizes, [f"{100 * s:+.0f} %" if s else "0" for s in sizes]
    return sizes, [f"{s:g}" for s in sizes]


def plot_costs(rows: list[dict[str, Any]], out: Path) -> list[Path]:
    """``cost_vs_<family>.png``: J vs perturbation size, one line per agent, one panel per env.

    Log y axis; the error bars are ± std, with the lower bar clipped at mean / 10 so that it stays on the
    axis (std > mean happens for the open loop). Agents are offset slightly along x (dodged) and drawn
    in distinct styles, so that coinciding lines stay visible."""
    plt = pyplot()
    paths = []
    envs = list(dict.fromkeys(r["env"] for r in rows))
    for fam in dict.fromkeys(r["family"] for r in rows if r["family"] not in ("nominal", "paper_pushes")):
        fig, axes = plt.subplots(1, len(envs), figsize=(5.2 * len(envs) + 2.2, 3.9), squeeze=False)
        handles = {}
        for ax, env_id in zip(axes[0], envs, strict=True):
            env = gym.make(env_id, **ENV_KWARGS.get(env_id, {}))
            xlabel = family_axis(fam, env.unwrapped)
            env.close()
            agents = list(dict.fromkeys(r["agent"] for r in rows if r["env"] == env_id))
            sizes = sorted({r["size"] for r in rows if r["env"] == env_id and r["family"] in (fam, "nominal")})
            span = (max(sizes) - min(sizes)) or 1.0
            for j, agent in enumerate(agents):
                pts = [
                    r for r in rows if r["env"] == env_id and r["agent"] == agent and r["family"] in (fam, "nominal")
                ]
                pts.sort(key=lambda r: r["size"])
                dodge = (j - (len(agents) - 1) / 2) * 0.012 * span
                x = np.array([r["size"] for r in pts]) + dodge
                y = np.array([r["J_mean"] for r in pts])
                e = np.array([r["J_std"] for r in pts])
                lower = np.minimum(e, 0.9 * y)
                label = AGENT_LABELS.get(agent, agent)
                h = ax.errorbar(x, y, yerr=[lower, e], capsize=3, label=label, **AGENT_STYLES.get(agent, {}))
                handles.setdefault(agent, h)
            ax.set_yscale("log")
            ax.set_title(env_id.split("/")[-1])
            ticks, labels = _size_ticks(fam, sizes)
            ax.set_xticks(ticks, labels)
            ax.set_xlabel(xlabel)
            ax.set_ylabel("cost J (log scale)")
            ax.grid(True, which="both", alpha=0.3)
        fig.legend(
            list(handles.values()),
            [AGENT_LABELS.get(a, a) for a in handles],
            loc="center right",
            fontsize=8,
            frameon=False,
        )
        fig.suptitle(f"Cost vs {FAMILY_TITLES.get(fam, fam)} (mean ± std; lower bar clipped at mean/10)", fontsize=10)
        fig.tight_layout(rect=(0, 0, 1 - 2.0 / fig.get_figwidth(), 1))
        p = out / f"cost_vs_{fam}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def plot_trajectories(env_id: str, traces: dict[str, dict[str, Any]], out: Path) -> Path | None:
    """Reference, coordinates, controls (and the extra states, e.g. the stiffness) of every agent on the first
    nominal episode, labelled with the model's names and units; the events (switches, grasps, touchdowns) of the
    first agent that has any as dotted lines."""
    if not traces:
        return None
    plt = pyplot()
    env = gym.make(env_id, **ENV_KWARGS.get(env_id, {}))
    base = env.unwrapped
    task = base.task
    iqs, iqds = base.coordinate_indices
    model = base.model
    names, units = model.state_names, getattr(model, "state_units", ())
    controls, control_units = model.control_names, getattr(model, "control_units", ())
    transitions = [tr.name for tr in model.transitions]
    env.close()
    n = next(iter(traces.values()))["x"].shape[1]
    extra = [i for i in range(n) if i not in iqs and i not in iqds]  # e.g. the stiffness, the servo states
    m = next(iter(traces.values()))["u"].shape[1]
    nq = len(iqs)
    n_ax = nq + m + len(extra)
    fig, axes = plt.subplots(n_ax, 1, figsize=(9.5, 1.0 + 2.1 * n_ax), sharex=True)
    t_any = next(iter(traces.values()))["t"]
    if hasattr(task, "x_ref"):  # the reference: a wide light band under the curves, where they follow it
        axes[0].plot(t_any, task.x_ref(t_any)[:, 0], color="0.75", lw=6, solid_capstyle="butt", label="reference",
                     zorder=0)  # fmt: skip
    for name, tr in traces.items():
        st = {k: v for k, v in AGENT_STYLES.get(name, {}).items() if k in ("color", "ls", "lw")}
        st.setdefault("lw", 1.4)
        lab = AGENT_LABELS.get(name, name)
        if tr.get("failure"):  # the episode ended before its time: say when and why
            lab += f"\n(ends at {tr['t'][-1]:.2f} s: {tr['failure']})"
        for ax, i in zip(axes[:nq], iqs, strict=True):
            ax.plot(tr["t"], tr["x"][:, i], label=lab, **st)
        for j in range(m):
            axes[nq + j].step(tr["t"][:-1], tr["u"][:, j], where="post", label=lab, **st)
        for ax, i in zip(axes[nq + m :], extra, strict=True):
            ax.plot(tr["t"], tr["x"][:, i], label=lab, **st)
    for ax, i in zip(axes[:nq], iqs, strict=True):
        ax.set_ylabel(quantity_label(names, units, i), fontsize=9)
    for j in range(m):
        axes[nq + j].set_ylabel(quantity_label(controls, control_units, j), fontsize=9)
    for ax, i in zip(axes[nq + m :], extra, strict=True):
        ax.set_ylabel(quantity_label(names, units, i), fontsize=9)
    who, events = next(((a, tr["events"]) for a, tr in traces.items() if tr.get("events")), (None, []))
    for ax in axes:
        ax.grid(alpha=0.3)
        for t_ev, _ in events:
            ax.axvline(t_ev, color="0.4", ls=":", lw=0.9, zorder=0)
    axes[-1].set_xlabel("time t (s)")
    axes[0].legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    title = f"{env_id.split('/')[-1]}: first nominal episode, " + (
        "from the reference's start" if hasattr(task, "x_ref") else "from the nominal start")
    if events:
        kinds = [name.rstrip("_0123456789") for _, name in events]
        kinds = ", ".join(f"{kinds.count(k)} x {k}" for k in dict.fromkeys(kinds))
        title += f"\ndotted: the events of {AGENT_LABELS.get(who, who)} ({kinds}), where the jump map applies"
        if any(name.startswith("grasp") for name in transitions):
            title += ";\nat a grasp the angles re-base on the new bar"
    elif transitions:
        title += " (no agent reached an event)"
    axes[0].set_title(title, fontsize=10)
    fig.tight_layout()
    p = out / f"trajectories_{env_id.split('/')[-1]}.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def _build_parser():
    p = parser(
        __doc__.split("\n")[0],
        epilog=FIGURES,
        prog="vsa-compare",
        out_default="outputs/compare",
        fast_help="the benchmark config quick.toml: the pendulums, fewer perturbation sizes, 3 seeds x 3 episodes "
    "(alias --quick)",
    )
    p.add_argument("--quick", dest="fast", action="store_true", help="same as --fast")
    p.add_argument(
        "--env",
        action="append",
        metavar="ID",
        help=f"env id, repeatable (default: {', '.join(DEFAULT_ENVS)}; with --quick: {', '.join(QUICK_ENVS)})",
    )
    p.add_argument(
        "--agents",
        default=None,
        help=f"comma-separated, from {','.join(ALL_AGENTS)} (default: all; sac and ppo need the rl extra)",
    )
    p.add_argument("--episodes", type=int, default=None, help="episodes per condition (default 10, 3 with --fast)")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the initial states and of the env resets (default 0; --quick: the config's seeds)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="--quick: local processes of the benchmark runner (default: all cores)")  # fmt: skip
    p.add_argument(
        "--models", default=None, metavar="DIR", help="folder of the RL zips (default: the shipped baselines/models)"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def rl_available() -> bool:
    """Whether torch and Stable-Baselines3 import (the ``rl`` extra: the ``sac`` and ``ppo`` agents)."""
    try:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError:
        return False
    return True


#: the benchmark config that ``--quick`` runs (``baselines/configs/quick.toml``)
QUICK_CONFIG = "quick"


def _quick(args: Any, names: Sequence[str], cmd: str) -> int:
    """``--quick``: :data:`QUICK_CONFIG` through :func:`baselines.benchmark.run_and_report`, narrowed by the
    command's ``--env``, ``--agents``, ``--episodes``, ``--seed`` and ``--models``."""
    from baselines import benchmark

    config = benchmark.load_config(QUICK_CONFIG)
    changes: dict[str, Any] = {"agents": tuple(names)}
    if args.env:
        changes["envs"] = tuple(args.env)
    if args.episodes:
        changes["episodes"] = int(args.episodes)
    if args.seed is not None:
        changes["seeds"] = (int(args.seed),)
    if args.models:
        changes["models"] = str(args.models)
    return benchmark.run_and_report(config.replace(**changes), Path(args.out), cmd, workers=args.workers,
                                    show_progress=not args.no_progress, json_path=args.json,
                                    figures=not args.no_figures)  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    args = _build_parser().parse_args(argv)
    cmd = command_line("python -m baselines.compare", argv)
    names = [a.strip() for a in (args.agents or ",".join(ALL_AGENTS)).split(",") if a.strip()]
    unknown = [a for a in names if a not in ALL_AGENTS]
    if unknown:
        print(f"error: unknown agent(s) {', '.join(unknown)}; choose from {','.join(ALL_AGENTS)}", file=sys.stderr)
        return 2
    pre_notes = []
    if any(a in RL_AGENTS for a in names):
        if args.agents is not None:  # asked for explicitly: an error without the rl extra
            for mod in ("torch", "stable_baselines3"):
                require(mod, f"agent(s) {','.join(a for a in names if a in RL_AGENTS)}")
        elif not rl_available():
            names = [a for a in names if a not in RL_AGENTS]
            pre_notes.append('sac, ppo skipped: torch / stable-baselines3 not installed (pip install -e ".[rl]")')
    if any(a in RL_AGENTS for a in names):
        import torch

        torch.set_num_threads(1)
    import vsa_envs  # noqa: F401  (registers the envs)

    if args.fast:
        return _quick(args, names, cmd)
    episodes = args.episodes or 10
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for n in pre_notes:
        print(f"note: {n}")
    t0 = time.perf_counter()
    rows, all_notes, all_traces = [], list(pre_notes), {}
    for env_id in args.env or (QUICK_ENVS if args.fast else DEFAULT_ENVS):
        r, traces, notes = evaluate(
            env_id, names, episodes, args.seed or 0, False, args.models, show_progress=not args.no_progress
        )
        rows += r
        all_notes += notes
        all_traces[env_id] = traces
    md = "\n".join(
        [
            "# OC vs RL comparison",
            "",
            f"Command: `{cmd}` ({time.perf_counter() - t0:.0f} s)",
            "",
            *[f"- {n}" for n in all_notes],
            "",
            markdown(rows, names),
        ]
    )
    (out / "results.md").write_text(md + "\n")
    write_csv(rows, out / "results.csv")
    print(md)
    print(f"\nwrote {out / 'results.md'}, {out / 'results.csv'}")
    write_json(rows, args.json)
    if not args.no_figures:

        def make() -> list[Path]:
            figure_dir(out)
            paths = [plot_trajectories(env_id, tr, out) for env_id, tr in all_traces.items()]
            return paths + plot_costs(rows, out)

        figures_or_note(make)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
