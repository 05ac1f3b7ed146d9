"""Registration of this package's environments with Gymnasium; :func:`register_envs` runs on ``import vsa_envs``.

Entry points are strings, so registering imports nothing but Gymnasium. The envs keep their own time
limit (one period of the reference, ``env.unwrapped.max_episode_steps``), so they are registered with
``max_episode_steps=None``: ``gym.make`` adds no ``TimeLimit`` wrapper that could disagree with it.
"""

from __future__ import annotations

import gymnasium as gym

__all__ = ["ENV_IDS", "ENV_SPECS", "register_envs"]

#: id -> (entry point, vector entry point)
ENV_SPECS: dict[str, tuple[str, str]] = {
    "vsa_envs/PendulumTrack-v0": (
        "vsa_envs.envs.pendulum:PendulumTrackEnv",
        "vsa_envs.envs.pendulum:PendulumTrackVectorEnv",
    ),
    "vsa_envs/PendulumVSA-v0": (
        "vsa_envs.envs.pendulum:PendulumVSAEnv",
        "vsa_envs.envs.pendulum:PendulumVSAVectorEnv",
    ),
}

#: every env id this package registers
ENV_IDS: tuple[str, ...] = tuple(ENV_SPECS)


def register_envs() -> None:
    """Register every env of :data:`ENV_SPECS`; idempotent (an id already registered with the same entry
    points is left alone, so calling this again, or re-importing, neither warns nor raises)."""
    for env_id, (entry_point, vector_entry_point) in ENV_SPECS.items():
        spec = gym.registry.get(env_id)
        if spec is not None and spec.entry_point == entry_point and spec.vector_entry_point == vector_entry_point:
            continue
        gym.register(
            id=env_id,
            entry_point=entry_point,
            vector_entry_point=vector_entry_point,
            max_episode_steps=None,
        )
