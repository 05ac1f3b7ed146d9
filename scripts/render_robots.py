"""One picture of each robot in a row, from the envs' own ``rgb_array`` rendering: the README's strip.

    python scripts/render_robots.py                  # writes docs/robots.png
    python scripts/render_robots.py --out outputs    # writes outputs/robots.png

Each env is made with ``render_mode="rgb_array"``, reset with ``seed=0`` and, where its start hides the robot's
shape (a pendulum hanging straight down), to a posed state (``reset(options={"state": ...})``); the frame is cut to a
square around the robot and labelled with the env id. Needs the ``render`` extra (pygame, matplotlib, Pillow).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import vsa_envs  # noqa: F401  (registers the ids)

#: (env id, label, the state to pose the robot in, or None for the env's own start)
ROBOTS = (
    ("vsa_envs/PendulumTrack-v0", "PendulumTrack-v0\ntorque pendulum", [0.7, 0.0]),
    ("vsa_envs/PendulumVSA-v0", "PendulumVSA-v0\nVSA pendulum", [-0.7, 0.0, 30.0]),
    ("vsa_envs/LinearSwitching-v0", "LinearSwitching-v0\nmass, switching spring", [2.6, 1.0]),
    ("vsa_envs/Brachiation-v0", "Brachiation-v0 (and SwingUp)\ntorque brachiator", None),
    ("vsa_envs/BrachiationVSA-v0", "BrachiationVSA-v0\nMACCEPA brachiator", [0.5, 0.9, 0, 0, 0.9, 0, 0, 0]),
    ("vsa_envs/HopperVSA-v0", "HopperVSA-v0\nVSA hopper", None),
)


def frame(env_id: str, state: list[float] | None, size: int = 320) -> np.ndarray:
    """The env's ``rgb_array`` frame after ``reset(seed=0)`` (posed at ``state``): a square around the coloured
    parts (the robot; the grey ground, bars and references may be cut), ``size`` pixels a side."""
    from PIL import Image

    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0, options=None if state is None else {"state": np.asarray(state, dtype=np.float64)})
    img = np.asarray(env.render())
    env.close()
    colour = img.astype(int).max(axis=2) - img.astype(int).min(axis=2) > 60
    rows, cols = np.flatnonzero(colour.any(axis=1)), np.flatnonzero(colour.any(axis=0))
    side = int(1.5 * max(rows[-1] - rows[0], cols[-1] - cols[0], 150))
    cy, cx = (rows[0] + rows[-1]) // 2, (cols[0] + cols[-1]) // 2
    pad = np.pad(img, ((side, side), (side, side), (0, 0)), constant_values=255)  # room to centre near an edge
    crop = pad[cy + side - side // 2 : cy + side + side // 2, cx + side - side // 2 : cx + side + side // 2]
    return np.asarray(Image.fromarray(crop).resize((size, size), Image.LANCZOS))


def strip(out_png: Path) -> Path:
    """Write the strip of :data:`ROBOTS` to ``out_png``."""
    from baselines.reporting import pyplot

    plt = pyplot()
    frames = [frame(env_id, state) for env_id, _, state in ROBOTS]
    fig, axes = plt.subplots(1, len(frames), figsize=(1.9 * len(frames), 2.3))
    for ax, img, (_, label, _) in zip(axes, frames, ROBOTS, strict=True):
        ax.imshow(img)
        ax.set_axis_off()
        ax.set_title(label, fontsize=8)
    fig.tight_layout(w_pad=0.6)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110, bbox_inches="tight", pad_inches=0.05)
    plt.close(fig)
    return out_png


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("docs"), help="folder of robots.png (default: docs)")
    args = p.parse_args(argv)
    print(f"saved {strip(args.out / 'robots.png')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
