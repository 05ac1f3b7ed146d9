"""Simulation of hybrid models: fixed-step integrators, the event-locating simulator, the saltation matrix, and
the simulator's step compiled on a model's kernels (:mod:`vsa_envs.sim.compiled`, :class:`CompiledStepper`)."""

from vsa_envs.sim.compiled import CompiledStepper, compiled_available
from vsa_envs.sim.integrators import euler, euler_with_jacobians, field, rk4, rk4_with_jacobians
from vsa_envs.sim.saltation import saltation_matrix
from vsa_envs.sim.simulator import Event, HybridSimulator, ScheduleResult, ZenoError, simulate_schedule

__all__ = [
    "CompiledStepper",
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
