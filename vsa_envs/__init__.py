"""vsa-envs: Gymnasium environments for robots with variable stiffness actuators and hybrid dynamics.

Importing the package registers its environments (``vsa_envs/PendulumTrack-v0``,
``vsa_envs/PendulumVSA-v0``; see :data:`vsa_envs.registration.ENV_IDS`) with Gymnasium.
"""

from vsa_envs.registration import ENV_IDS, register_envs

__version__ = "0.1.0"
__all__ = ["ENV_IDS", "register_envs"]

register_envs()
