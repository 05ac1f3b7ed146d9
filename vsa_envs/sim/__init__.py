"""Simulation of hybrid models: fixed-step integrators, the event-locating simulator (its one step compiled on a
model's kernels or run as Python on its methods, :mod:`vsa_envs.sim.compiled`) and the saltation matrix."""

from vsa_envs.sim.compiled import compiled_available
from vsa_envs.sim.integrators import euler, euler_with_jacobians, field, rk4, rk4_with_jacobians
from vsa_envs.sim.saltation import saltation_matrix
from vsa_envs.sim.simulator import Event, HybridSimulator, ScheduleResult, ZenoError, simulate_schedule

__all__ = [
    "Event",
    "HybridSimulator",
    "ScheduleResult",
    "ZenoError",
    "compiled_available",
    "euler",
    "euler_with_jacobians",
    "field",
    "rk4",
    "rk4_with_jacobians",
    "saltation_matrix",
    "simulate_schedule",
]
