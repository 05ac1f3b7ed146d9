"""Simulation of hybrid models: fixed-step integrators, the event-locating simulator, the saltation matrix."""

from vsa_envs.sim.integrators import euler, euler_with_jacobians, field, rk4, rk4_with_jacobians
from vsa_envs.sim.saltation import saltation_matrix
from vsa_envs.sim.simulator import Event, HybridSimulator, ScheduleResult, ZenoError, simulate_schedule

__all__ = [
    "Event",
    "HybridSimulator",
    "ScheduleResult",
    "ZenoError",
    "euler",
    "euler_with_jacobians",
    "field",
    "rk4",
    "rk4_with_jacobians",
    "saltation_matrix",
    "simulate_schedule",
]
