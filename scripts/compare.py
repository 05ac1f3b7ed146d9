"""OC vs RL: cost and robustness of every agent on the same seeded episodes.

Agents (``--agents``, comma-separated):

* ``oc_open``, ``oc_closed``, ``oc_rh``: :class:`planners.agent.OCAgent` in ``open_loop``,
  ``closed_loop`` (paper 1 eq. 10) and ``receding_horizon`` mode, planned on the env's nominal model;
* ``sac``, ``ppo``: the shipped Stable-Baselines3 models ``baselines/models/<EnvName>_<algo>.zip``
  (skipped with a note when a zip is missing);
* ``zero``: zero physical control.

Every agent runs the same list of initial states (seeded perturbations around ``x_ref(0)``), in the
nominal env and under perturbations (:mod:`vsa_envs.wrappers`): impulse pushes of several sizes,
parameter mismatch (mass, length, damping by -20, -10, +10, +20 %), action noise and observation
noise. For each (agent, condition) it reports the cost ``J = -return`` (mean, std) and its terms
(tracking, control: the sums of the env's per-step ``info`` terms ``cost_tracking``, ``cost_control``).

Outputs in ``--out`` (default ``outputs/compare``): ``results.md`` (also printed), ``results.csv``,
``cost_vs_<family>.png`` (cost vs perturbation size per agent) and ``trajectories_<env>.png``
(reference, OC and RL on the first nominal episode).

Usage::

    python -m scripts.compare --quick                 # a few minutes on 2 cores
    python -m scripts.compare --env vsa_envs/PendulumVSA-v0 --agents oc_closed,sac --episodes 10
"""

from __future__ import annotations

import argparse
import csv
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["Condition", "ZeroAgent", "conditions", "initial_states", "main", "make_agents", "rollout"]

ALL_AGENTS = ("oc_open", "oc_closed", "oc_rh", "sac", "ppo", "zero")
DEFAULT_ENVS = ("vsa_envs/PendulumTrack-v0", "vsa_envs/PendulumVSA-v0")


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


def conditions(env: gym.Env, quick: bool = False) -> list[Condition]:
    """The perturbations for ``env``: pushes sized on the pendulum's inertia, +-10/20 % parameter
    mismatch, action and observation noise. ``quick`` keeps the larger sizes only."""
    from vsa_envs.wrappers import ActionNoise, ImpulsePush, ObservationNoise, ParameterMismatch

    base = env.unwrapped
    period = base.task.reference.period
    inertia = float(getattr(base.model.params, "inertia", 1.0))
    out = [Condition("nominal", 0.0, "nominal", lambda e: e)]
    duration = 0.05
    # impulses giving a velocity jump dq' = impulse / (m l^2) of 0.25, 0.5 and 1 rad/s
    dqs = (0.5, 1.0) if quick else (0.25, 0.5, 1.0)
    for dq in dqs:
        torque = dq * inertia / duration
        out.append(
            Condition(
                "push",
                dq,
                f"push dq'={dq:g} rad/s",
                lambda e, tq=torque: ImpulsePush(e, torque=tq, time=0.25 * period, duration=duration),
            )
        )
    scales = (-0.2, 0.2) if quick else (-0.2, -0.1, 0.1, 0.2)
    families = ("mass", "length") if quick else ("mass", "length", "damping")
    for name in families:
        for s in scales:
            out.append(
                Condition(name, s, f"{name} {s:+.0%}", lambda e, n=name, f=1.0 + s: ParameterMismatch(e, **{n: f}))
            )
    for std in (0.1,) if quick else (0.05, 0.1, 0.2):
        out.append(Condition("action_noise", std, f"action noise {std:g}", lambda e, sd=std: ActionNoise(e, sd)))
    for std in (0.02,) if quick else (0.01, 0.02, 0.05):
        out.append(Condition("obs_noise", std, f"obs noise {std:g}", lambda e, sd=std: ObservationNoise(e, sd)))
    return out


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
    ts, xs, us = [float(base.t)], [np.array(base.state, dtype=np.float64)], []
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
        if record:
            ts.append(float(base.t))
            xs.append(np.array(base.state, dtype=np.float64))
            us.append(np.asarray(base.action_to_control(np.clip(action, -1, 1)), dtype=np.float64))
    # info's terms are already integrated over the step (h_term * dt)
    out = {"J": -ret, "J_tracking": tracking, "J_control": control, "terminated": bool(terminated)}
    if record:
        out.update(t=np.asarray(ts), x=np.asarray(xs), u=np.asarray(us))
    return out


def make_agents(
    env: gym.Env, env_id: str, names: Sequence[str], models_dir: Path | None = None, replan_every: int = 20
):
    """``{name: agent}`` for the requested names; a missing RL zip is reported and skipped."""
    from planners.agent import OCAgent

    agents: dict[str, Any] = {}
    notes: list[str] = []
    oc = None
    for name in names:
        if name.startswith("oc_"):
            if oc is None:
                t0 = time.perf_counter()
                oc = OCAgent.from_env(env, mode="closed_loop")
                notes.append(
                    f"{env_id}: OC plan J={oc.plan.cost:.6g} in {time.perf_counter() - t0:.2f} s "
                    f"(converged={oc.plan.converged})"
                )
            mode = {"oc_open": "open_loop", "oc_closed": "closed_loop", "oc_rh": "receding_horizon"}[name]
            agents[name] = OCAgent(
                oc.model,
                oc.task,
                oc.plan,
                obs_dim=oc.obs_dim,
                action_offset=oc.action_offset,
                action_gain=oc.action_gain,
                mode=mode,
                replan_every=replan_every if mode == "receding_horizon" else None,
                replan_options=_replan_options(),
            )
        elif name in ("sac", "ppo"):
            import baselines

            path = (Path(models_dir) if models_dir else baselines.MODELS_DIR) / f"{env_id.split('/')[-1]}_{name}.zip"
            if not path.exists():
                notes.append(f"{env_id}: no {name} model at {path}, skipped")
                continue
            agents[name] = baselines.load(env_id, name, path)
        elif name == "zero":
            agents[name] = ZeroAgent(env)
        else:
            raise ValueError(f"unknown agent {name!r}; choose from {ALL_AGENTS}")
    return agents, notes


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
):
    """Rows ``{env, agent, family, size, condition, J_mean, J_std, ...}`` and the recorded nominal
    trajectories ``{agent: trace}``."""
    env0 = gym.make(env_id)
    agents, notes = make_agents(env0, env_id, agent_names, models_dir)
    for n in notes:
        log(n)
    x0s = initial_states(env0, n_episodes, seed)
    rows, traces = [], {}
    for cond in conditions(env0, quick):
        env = cond.wrap(gym.make(env_id))
        for name, agent in agents.items():
            t0 = time.perf_counter()
            res = [
                rollout(env, agent, x0, seed + i, record=(cond.family == "nominal" and i == 0))
                for i, x0 in enumerate(x0s)
            ]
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
                    "wall_s": time.perf_counter() - t0,
                }
            )
        env.close()
    env0.close()
    return rows, traces, notes


def markdown(rows: list[dict[str, Any]], agent_names: Sequence[str]) -> str:
    """One table per env: conditions down, agents across, ``J mean ± std``; then the cost terms."""
    out = []
    for env_id in dict.fromkeys(r["env"] for r in rows):
        er = [r for r in rows if r["env"] == env_id]
        names = [a for a in agent_names if any(r["agent"] == a for r in er)]
        out += [f"### {env_id}: cost J = -return (mean ± std over {er[0]['episodes']} episodes)", ""]
        out += ["| condition | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
        for label in dict.fromkeys(r["condition"] for r in er):
            cells = []
            for a in names:
                r = next((r for r in er if r["agent"] == a and r["condition"] == label), None)
                cells.append("-" if r is None else f"{r['J_mean']:.4g} ± {r['J_std']:.2g}")
            out.append(f"| {label} | " + " | ".join(cells) + " |")
        out += [
            "",
            f"Nominal cost terms ({env_id}): "
            + "; ".join(
                f"{r['agent']}: tracking {r['J_tracking']:.4g}, control {r['J_control']:.4g}"
                for r in er
                if r["family"] == "nominal"
            ),
            "",
        ]
    return "\n".join(out)


def write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def plot_costs(rows: list[dict[str, Any]], out: Path) -> list[Path]:
    """``cost_vs_<family>.png``: J vs perturbation size, one line per agent, one panel per env."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    envs = list(dict.fromkeys(r["env"] for r in rows))
    for fam in dict.fromkeys(r["family"] for r in rows if r["family"] != "nominal"):
        fig, axes = plt.subplots(1, len(envs), figsize=(5 * len(envs), 3.6), squeeze=False)
        for ax, env_id in zip(axes[0], envs, strict=True):
            for agent in dict.fromkeys(r["agent"] for r in rows if r["env"] == env_id):
                pts = [
                    r for r in rows if r["env"] == env_id and r["agent"] == agent and r["family"] in (fam, "nominal")
                ]
                pts.sort(key=lambda r: r["size"])
                x = [r["size"] for r in pts]
                y = [r["J_mean"] for r in pts]
                e = [r["J_std"] for r in pts]
                ax.errorbar(x, y, yerr=e, marker="o", capsize=3, label=agent)
            ax.set_yscale("log")
            ax.set_title(env_id.split("/")[-1])
            ax.set_xlabel(
                {
                    "push": "velocity jump dq' (rad/s)",
                    "action_noise": "std (normalised)",
                    "obs_noise": "std (rad, rad/s)",
                }.get(fam, f"relative {fam} error")
            )
            ax.set_ylabel("cost J")
            ax.grid(True, which="both", alpha=0.3)
        axes[0][0].legend(fontsize=8)
        fig.suptitle(f"cost vs {fam}")
        fig.tight_layout()
        p = out / f"cost_vs_{fam}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def plot_trajectories(env_id: str, traces: dict[str, dict[str, Any]], out: Path) -> Path | None:
    """Reference, OC and RL joint angle and control on the first nominal episode."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not traces:
        return None
    env = gym.make(env_id)
    task = env.unwrapped.task
    iq = task.tracked[0]
    names = env.unwrapped.model.state_names
    env.close()
    extra = [i for i in range(next(iter(traces.values()))["x"].shape[1]) if i not in task.tracked]
    fig, axes = plt.subplots(2 + len(extra), 1, figsize=(7, 5.5 + 2.2 * len(extra)), sharex=True)
    ax1, ax2 = axes[0], axes[1]
    t_any = next(iter(traces.values()))["t"]
    ax1.plot(t_any, task.x_ref(t_any)[:, 0], "k--", lw=2, label="reference")
    for name, tr in traces.items():
        ax1.plot(tr["t"], tr["x"][:, iq], label=name)
        ax2.step(tr["t"][:-1], tr["u"][:, 0], where="post", label=name)
        for ax, i in zip(axes[2:], extra, strict=True):
            ax.plot(tr["t"], tr["x"][:, i], label=name)
    for ax, i in zip(axes[2:], extra, strict=True):
        ax.set_ylabel(names[i])
    ax1.set_ylabel("q (rad)")
    ax2.set_ylabel("u[0] (physical)")
    axes[-1].set_xlabel("t (s)")
    ax1.legend(fontsize=8, ncol=3)
    ax1.set_title(f"{env_id}: nominal episode 0")
    fig.tight_layout()
    p = out / f"trajectories_{env_id.split('/')[-1]}.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m scripts.compare", description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="3 episodes and fewer perturbation sizes")
    parser.add_argument("--env", action="append", help=f"env id (repeatable; default {', '.join(DEFAULT_ENVS)})")
    parser.add_argument("--agents", default=",".join(ALL_AGENTS), help=f"comma-separated from {ALL_AGENTS}")
    parser.add_argument("--episodes", type=int, default=None, help="episodes per condition (default 10, quick 3)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--models", default=None, help="folder of the RL zips (default baselines/models)")
    parser.add_argument("--out", default="outputs/compare")
    args = parser.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    import vsa_envs  # noqa: F401

    try:
        import vsa_envs.registration  # noqa: F401
    except ImportError:
        pass
    names = [a.strip() for a in args.agents.split(",") if a.strip()]
    episodes = args.episodes or (3 if args.quick else 10)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows, all_notes, plots = [], [], []
    for env_id in args.env or DEFAULT_ENVS:
        r, traces, notes = evaluate(env_id, names, episodes, args.seed, args.quick, args.models)
        rows += r
        all_notes += notes
        p = plot_trajectories(env_id, traces, out)
        if p is not None:
            plots.append(p)
    plots += plot_costs(rows, out)
    cmd = "python -m scripts.compare " + " ".join(argv if argv is not None else os.sys.argv[1:])
    md = "\n".join(
        [
            "# OC vs RL comparison",
            "",
            f"Command: `{cmd.strip()}` ({time.perf_counter() - t0:.0f} s)",
            "",
            *[f"- {n}" for n in all_notes],
            "",
            markdown(rows, names),
        ]
    )
    (out / "results.md").write_text(md + "\n")
    write_csv(rows, out / "results.csv")
    print(md)
    print(f"\nwrote {out / 'results.md'}, {out / 'results.csv'}, " + ", ".join(str(p) for p in plots))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
