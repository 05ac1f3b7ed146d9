"""Demo: both pendulum envs under simple feedback laws; the paper's cost J of each, and a plot of q(t).

    python scripts/demo.py                      # prints the table, writes outputs/demo.png
    python scripts/demo.py --out /tmp/demo --json /tmp/demo/demo.json

Controllers (none of them optimal; paper 1's ILQG results are printed alongside, though the paper's J
values are not on this env's scale, see ``PAPER_J``):

* ``zero``: no torque, the pendulum swings freely from the reference's initial state;
* ``PD``: ``u = Kp (y - q) + Kd (y' - q')`` from the observation alone (model-free);
* ``PD + feedforward``: PD plus the torque that makes the model follow the reference exactly,
  ``u_ff = (y'' - f(x_ref, 0)_q'') / (df/du)_q''``, computed from ``env.unwrapped.model`` (its vector field
  and input Jacobian, no equation written here);
* ``PD + feedforward, k -> resonance`` (VSA only): as above, while the stiffness rate drives ``k`` to
  ``omega^2 m l^2 - m g l``, where the spring alone makes the pendulum oscillate at the reference's
  frequency (29.7 N m/rad for paper 1's pendulum), so the motor has little left to do.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np

import vsa_envs  # (registers the envs)
from baselines.reporting import figure_dir, figures_or_note, parser, pyplot, write_json

# paper 1 Sec. III-A: its ILQG costs. With the weights as stated, this env's costs come out about 2 pi
# (III-A-1) and 5-6 times (III-A-2, constant k) smaller than the paper's: compare ratios, not values.
PAPER_J = {
    "vsa_envs/PendulumTrack-v0": "ILQG at omega = 1: J = 35.598 (about 2 pi x this env's scale)",
    "vsa_envs/PendulumVSA-v0": "ILQG: J = 83.348 at constant k = 20, J = 0.8130 with optimised k(t)",
}
GAINS = {"vsa_envs/PendulumTrack-v0": (50.0, 10.0), "vsa_envs/PendulumVSA-v0": (200.0, 20.0)}

Controller = Callable[[gym.Env, np.ndarray], np.ndarray]
FIGURES = """figures written to --out (default outputs/):
  demo.png    joint angle q(t) of every controller against the reference, one panel per env
"""


def feedforward(env: gym.Env) -> float:
    """Torque that makes the model's q'' equal the reference's y'' on the reference (inverse dynamics)."""
    base = env.unwrapped
    x = base.state
    x[:2] = base.task.x_ref(base.t)  # the reference state, keeping the other components (the stiffness)
    zero = np.zeros(base.model.control_dim)
    passive = base.model.f(0, x, zero)[1]
    gain = base.model.f_u(0, x, zero)[1, 0]
    return (float(base.task.reference.yddot(base.t)) - passive) / gain


def make_controllers(env_id: str) -> dict[str, Controller]:
    kp, kd = GAINS[env_id]

    def pd(env: gym.Env, obs: np.ndarray) -> float:
        n = env.unwrapped.model.state_dim
        y, ydot = obs[n + 2], obs[n + 3]
        return kp * (y - obs[0]) + kd * (ydot - obs[1])

    def action(env: gym.Env, torque: float, kdot: float = 0.0) -> np.ndarray:
        u = np.array([torque, kdot][: env.action_space.shape[0]])
        return env.unwrapped.control_to_action(u).astype(np.float32)

    controllers: dict[str, Controller] = {
        "zero": lambda env, obs: np.zeros(env.action_space.shape, dtype=np.float32),
        "PD": lambda env, obs: action(env, pd(env, obs)),
        "PD + feedforward": lambda env, obs: action(env, pd(env, obs) + feedforward(env)),
    }
    if env_id == "vsa_envs/PendulumVSA-v0":

        def resonant(env: gym.Env, obs: np.ndarray) -> np.ndarray:
            base = env.unwrapped
            p, omega = base.model.params, base.task.reference.omega
            k_res = omega**2 * p.inertia - p.mass * p.gravity * p.length
            return action(env, pd(env, obs) + feedforward(env), 20.0 * (k_res - base.state[2]))

        controllers["PD + feedforward, k -> resonance"] = resonant
    return controllers


def run_episode(env: gym.Env, controller: Controller) -> dict[str, np.ndarray | float]:
    obs, _ = env.reset(seed=0)
    t, q, y, J, J_track, J_ctrl = [0.0], [obs[0]], [obs[env.unwrapped.model.state_dim + 2]], 0.0, 0.0, 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(controller(env, obs))
        J -= reward
        J_track += info["cost_tracking"]
        J_ctrl += info["cost_control"]
        t.append(info["time"])
        q.append(env.unwrapped.state[0])
        y.append(float(env.unwrapped.task.reference.y(info["time"])))
        if terminated or truncated:
            break
    return {"t": np.array(t), "q": np.array(q), "y": np.array(y), "J": J, "J_tracking": J_track, "J_control": J_ctrl}


def figures(results: dict, out: Path) -> list[Path]:
    """``demo.png``: q(t) of every controller against the reference."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(results), figsize=(6.5 * len(results), 4.6), squeeze=False)
    styles = ["-", "--", "-.", ":"]
    for ax, (env_id, runs) in zip(axes[0], results.items(), strict=True):
        first = next(iter(runs.values()))
        ax.plot(first["t"], first["y"], color="0.75", lw=6, solid_capstyle="butt", label="reference y", zorder=0)
        for i, (name, r) in enumerate(runs.items()):
            ax.plot(r["t"], r["q"], lw=1.4, ls=styles[i % len(styles)], label=f"{name} (J = {r['J']:.3g})")
        ax.set(title=f"{env_id.split('/')[-1]}: simple feedback laws", xlabel="time t (s)")
        ax.set_ylabel("joint angle q (rad)")
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path = figure_dir(out) / "demo.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]


def main(argv: list[str] | None = None) -> dict:
    p = parser(
        __doc__.split("\n\n")[0],
        epilog=FIGURES,
        fast_help="accepted for uniformity with the other scripts: the demo takes a few seconds either way",
    )
    args = p.parse_args(argv)

    results: dict[str, dict[str, dict]] = {}
    records = []
    print(f"{'env':28s} {'controller':34s} {'J':>11s} {'J_tracking':>11s} {'J_control':>10s}")
    for env_id in (e for e in vsa_envs.ENV_IDS if e in GAINS):  # the pendulum envs
        env = gym.make(env_id)
        results[env_id] = {}
        for name, controller in make_controllers(env_id).items():
            r = results[env_id][name] = run_episode(env, controller)
            print(f"{env_id:28s} {name:34s} {r['J']:11.4f} {r['J_tracking']:11.4f} {r['J_control']:10.4f}")
            terms = {k: float(r[k]) for k in ("J", "J_tracking", "J_control")}
            records.append({"env": env_id, "controller": name, **terms})
        print(f"{'':28s} (paper 1: {PAPER_J[env_id]})")
        env.close()
    write_json(records, args.json)
    if not args.no_figures:
        figures_or_note(lambda: figures(results, args.out))
    return results


if __name__ == "__main__":
    main()
