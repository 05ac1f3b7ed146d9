"""Registration of this package's environments with Gymnasium; :func:`register_envs` runs on ``import vsa_envs``.

Entry points are strings, so registering imports nothing but Gymnasium. Each id is registered with its
default episode length as ``max_episode_steps``, so ``gym.make`` wraps the env in a ``TimeLimit`` of that
length and ``gym.make(id, max_episode_steps=N)`` makes it longer or shorter, as for Gymnasium's own envs.
The periodic pendulum tasks last one period of the default reference; an env made with other
horizon arguments (``omega``, ``n_periods``, ``dt``) ends at its own horizon, see
:class:`vsa_envs.envs.base.HybridTaskEnv`. A multi-phase task terminates by itself (its last phase done,
or a failure): its registered limit is a safety cap.
"""

from __future__ import annotations

from typing import NamedTuple

import gymnasium as gym

__all__ = ["ENV_IDS", "ENV_SPECS", "EnvEntry", "register_envs"]


class EnvEntry(NamedTuple):
    """What :func:`register_envs` registers for one id."""

    entry_point: str
    vector_entry_point: str
    max_episode_steps: int


#: id -> entry
ENV_SPECS: dict[str, EnvEntry] = {
    "vsa_envs/PendulumTrack-v0": EnvEntry(
        "vsa_envs.envs.pendulum:PendulumTrackEnv", "vsa_envs.envs.pendulum:PendulumTrackVectorEnv", 628
    ),
    "vsa_envs/PendulumVSA-v0": EnvEntry(
        "vsa_envs.envs.pendulum:PendulumVSAEnv", "vsa_envs.envs.pendulum:PendulumVSAVectorEnv", 100
    ),
    "vsa_envs/LinearSwitching-v0": EnvEntry(
        "vsa_envs.envs.linear_switching:LinearSwitchingEnv",
        "vsa_envs.envs.linear_switching:LinearSwitchingVectorEnv",
        1000,
    ),
    "vsa_envs/Brachiation-v0": EnvEntry(
        "vsa_envs.envs.brachiation:BrachiationEnv", "vsa_envs.envs.brachiation:BrachiationVectorEnv", 500
    ),
    "vsa_envs/BrachiationSwingUp-v0": EnvEntry(
        "vsa_envs.envs.brachiation:BrachiationSwingUpEnv", "vsa_envs.envs.brachiation:BrachiationSwingUpVectorEnv", 1000
    ),
    "vsa_envs/BrachiationVSA-v0": EnvEntry(
        "vsa_envs.envs.brachiation:BrachiationVSAEnv", "vsa_envs.envs.brachiation:BrachiationVSAVectorEnv", 1000
    ),
    # 100 hops of 0.490 s at dt = 1 ms: 49 040 steps
    "vsa_envs/HopperVSA-v0": EnvEntry(
        "vsa_envs.envs.hopper:HopperVSAEnv", "vsa_envs.envs.hopper:HopperVSAVectorEnv", 50_000
    ),
}

#: every env id this package registers
ENV_IDS: tuple[str, ...] = tuple(ENV_SPECS)


def register_envs() -> None:
    """Register every env of :data:`ENV_SPECS`; idempotent (an id already registered with the same entry
    points is left alone, so calling this again, or re-importing, neither warns nor raises)."""
    for env_id, entry in ENV_SPECS.items():
        spec = gym.registry.get(env_id)
        if (
            spec is not None
            and spec.entry_point == entry.entry_point
            and spec.vector_entry_point == entry.vector_entry_point
            and spec.max_episode_steps == entry.max_episode_steps
        ):
            continue
        gym.register(
            id=env_id,
            entry_point=entry.entry_point,
            vector_entry_point=entry.vector_entry_point,
            max_episode_steps=entry.max_episode_steps,
        )
