"""vsa-envs: Gymnasium environments for robots with variable stiffness actuators and hybrid dynamics.

Importing the package registers its environments (``vsa_envs/PendulumTrack-v0``,
``vsa_envs/PendulumVSA-v0``, ``vsa_envs/LinearSwitching-v0``, the brachiators, ``vsa_envs/HopperVSA-v0``; see
:data:`vsa_envs.registration.ENV_IDS`) with Gymnasium. The env classes are in :mod:`vsa_envs.envs`
(``help(vsa_envs.envs.HybridTaskEnv)``: the generic base every robot stands on;
``help(vsa_envs.envs.pendulum.PendulumVSAEnv)``: an env's documentation page).
"""

from vsa_envs import envs
from vsa_envs.registration import ENV_IDS, register_envs

__version__ = "0.1.0"
__all__ = ["ENV_IDS", "envs", "register_envs"]

register_envs()
