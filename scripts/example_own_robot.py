"""Add your own robot: a block pushed from ice onto sand, as a registered hybrid env, planned and run.

The README's "Add your own robot" walks through this file: a model (two modes and a guard), a multi-phase
task (a via-point and a target), an env on the generic base, its registration, a plan with
``planners.solve``, the OC agent on the event-based env, and Gymnasium's env checker.
Run ``python scripts/example_own_robot.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

import planners
from planners.agent import OCAgent
from vsa_envs.costs import QuadraticRunningCost, QuadraticStateCost
from vsa_envs.envs.base import HybridTaskEnv, HybridTaskVectorEnv, make_params
from vsa_envs.models.hybrid import HybridModel, Transition
from vsa_envs.tasks import MultiPhaseTask, TaskPhase


@dataclass(frozen=True)
class BlockParams:
    mass: float = 1.0  # kg
    friction: tuple[float, float] = (0.1, 2.0)  # viscous friction on ice, on sand (N s/m)
    edge: float = 1.0  # where the sand starts (m)


class SlidingBlock(HybridModel):
    """``m x'' = u - c_i x'`` on surface ``i``; ice -> sand when ``x`` rises through the edge (no jump)."""

    state_names, control_names, mode_names = ("x", "v"), ("force",), ("ice", "sand")
    transitions = (Transition("onto_sand", source=0, target=1, direction=+1),)
    disturbance_names = ("push",)  # a generalised force on x

    def __init__(self, params: BlockParams | None = None) -> None:
        self.params = params or BlockParams()

    def f(self, mode, x, u):
        c, m = self.params.friction[mode], self.params.mass
        return np.stack(np.broadcast_arrays(x[..., 1], (u[..., 0] - c * x[..., 1]) / m), axis=-1)

    def jacobians(self, mode, x, u):
        c, m = self.params.friction[mode], self.params.mass
        batch = np.broadcast_shapes(np.shape(x)[:-1], np.shape(u)[:-1])
        return np.broadcast_to([[0, 1], [0, -c / m]], batch + (2, 2)), np.broadcast_to([[0], [1 / m]], batch + (2, 1))

    def disturbance_field(self, mode, x, w):
        return np.stack(np.broadcast_arrays(0.0 * w[..., 0], w[..., 0] / self.params.mass), axis=-1)

    def guard(self, transition, x):
        return np.asarray(x)[..., 0] - self.params.edge

    def jump(self, transition, x):
        return np.array(x, dtype=np.float64)

    def jump_jacobian(self, transition, x):
        return np.broadcast_to(np.eye(2), np.shape(x)[:-1] + (2, 2))


def block_task(times=(1.0, 2.5), dt=0.01) -> MultiPhaseTask:
    """Reach the edge at ``T_1`` (moving: velocity free), stop at ``x = 2`` at ``T_f``, with little force."""
    effort = QuadraticRunningCost(np.zeros((2, 2)), 0.1)  # R u^2
    at_edge = QuadraticStateCost(np.diag([100.0, 0.0]), [1.0, 0.0])  # via-point on x only
    stop = QuadraticStateCost(np.diag([500.0, 500.0]), [2.0, 0.0])
    phases = (TaskPhase(0, times[0], effort, at_edge, transition=0), TaskPhase(1, times[1] - times[0], effort))
    return MultiPhaseTask(phases, x0=[0.0, 0.0], dt=dt, terminal_cost=stop)


class SlidingBlockEnv(HybridTaskEnv):
    """Push a block across the ice onto the sand and stop it at x = 2 (no drawing: no render modes)."""

    metadata = {"render_modes": [], "render_fps": 100}

    def __init__(self, render_mode=None, params=None, max_force=10.0):
        model = SlidingBlock(make_params(BlockParams(), params))  # params: a BlockParams or a dict
        super().__init__(model, block_task(), control_scale=(max_force,), render_mode=render_mode)


class SlidingBlockVectorEnv(HybridTaskVectorEnv):
    env_class = SlidingBlockEnv


def main() -> dict[str, float]:
    gym.register("my_robots/SlidingBlock-v0", entry_point=SlidingBlockEnv, vector_entry_point=SlidingBlockVectorEnv,
                 max_episode_steps=500)  # fmt: skip
    env = gym.make("my_robots/SlidingBlock-v0")
    check_env(env.unwrapped)
    result = planners.solve(planners.task_problem(env.unwrapped.model, env.unwrapped.task))
    agent = OCAgent.from_env(env)  # the same plan, behind SB3's predict()
    obs, _ = env.reset(seed=0)
    ret, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(agent.predict(obs)[0])
        ret += reward
        done = terminated or truncated
        for e in info["events"]:
            print(f"event {e.name} at t = {e.time:.4f} s (planned {env.unwrapped.task.switch_times[0]:.2f} s)")
    print(f"planned J = {result.cost:.4f}, env J = {-ret:.4f}, success = {info['success']}, x = {env.unwrapped.state}")
    return {"planned": result.cost, "env": -ret, "success": info["success"]}


if __name__ == "__main__":
    import argparse

    argparse.ArgumentParser(description=__doc__.split("\n")[0], prog="python scripts/example_own_robot.py").parse_args()
    main()
