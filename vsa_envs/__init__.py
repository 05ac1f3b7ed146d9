"""vsa-envs: Gymnasium environments for robots with variable stiffness actuators and hybrid dynamics."""

__version__ = "0.1.0"
