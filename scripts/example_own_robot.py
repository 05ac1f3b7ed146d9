"""Add your own robot: a block pushed from ice onto sand, as a registered hybrid env, planned and run.

The README's "Add your own robot" walks through this file: a model (two modes and a guard), a multi-phase
task (a via-point and a target), an env on the generic base, its registration, a plan with
``planners.solve``, the OC agent on the event-based env, and Gymnasium's env checker.

A model of plain numpy methods (``SlidingBlock``) runs the simulator's one step as Python, calling its methods.
The same robot with *kernels* (``KernelSlidingBlock``: the equations written once as plain scalar functions that
numpy runs batched and numba compiles) steps compiled; the script replays the agent's episode on it and prints
how far the two runs differ. Run ``python scripts/example_own_robot.py``.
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
from vsa_envs.models.hybrid import HybridModel, KernelModel, ModelKernels, Transition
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


# --- the same robot with kernels: its env step compiles -----------------------------------------------------------
# Kernels read the state component first (x[i] is a float when compiled, an array over a batch in numpy) and the
# parameters as one float vector c, here [mass, friction on ice, friction on sand, edge]; they write into out.
def block_f(mode, x, u, c, out):
    out[0] = x[1]
    out[1] = (u[0] - c[1 + mode] * x[1]) / c[0]


def block_disturbance(mode, x, w, c, out):
    out[0] = 0.0 * w[0]
    out[1] = w[0] / c[0]


def block_guard(k, x, c):
    return x[0] - c[3]


def block_guard_gradient(k, x, c, out):
    out[0] = 1.0
    out[1] = 0.0


def block_jacobians(mode, x, u, c, fx, fu):
    fx[0, 0], fx[0, 1], fx[1, 0], fx[1, 1] = 0.0, 1.0, 0.0, -c[1 + mode] / c[0]
    fu[0, 0], fu[1, 0] = 0.0, 1.0 / c[0]


BLOCK_KERNELS = ModelKernels("sliding_block", block_f, block_disturbance, block_guard, block_guard_gradient,
                             jacobians=block_jacobians)  # (the jump: the identity, the default)


class KernelSlidingBlock(KernelModel, SlidingBlock):
    """:class:`SlidingBlock` with its equations as kernels (``f``, the disturbance, the guard and the Jacobians come
    from :data:`BLOCK_KERNELS`; the jump's Jacobian from :class:`SlidingBlock`)."""

    kernels = BLOCK_KERNELS

    def __init__(self, params: BlockParams | None = None) -> None:
        super().__init__(params)
        self._set_constants()

    def kernel_constants(self):
        p = self.params
        return np.array([p.mass, *p.friction, p.edge], dtype=np.float64)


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

    def __init__(self, render_mode=None, params=None, max_force=10.0, kernels=False):
        robot = KernelSlidingBlock if kernels else SlidingBlock
        model = robot(make_params(BlockParams(), params))  # params: a BlockParams or a dict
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
    ret, done, actions = 0.0, False, []
    while not done:
        actions.append(agent.predict(obs)[0])
        obs, reward, terminated, truncated, info = env.step(actions[-1])
        ret += reward
        done = terminated or truncated
        for e in info["events"]:
            print(f"event {e.name} at t = {e.time:.4f} s (planned {env.unwrapped.task.switch_times[0]:.2f} s)")
    print(f"planned J = {result.cost:.4f}, env J = {-ret:.4f}, success = {info['success']}, x = {env.unwrapped.state}")
    # the same episode on the robot with kernels: the same step, compiled
    fast = SlidingBlockEnv(kernels=True)
    fast.reset(seed=0)
    ret_fast = -sum(fast.step(a)[1] for a in actions)
    gap = float(np.max(np.abs(fast.state - env.unwrapped.state)))
    print(f"with kernels: compiled = {fast.compiled} (the methods' env: {env.unwrapped.compiled}), env J = "
          f"{ret_fast:.4f}, end states {gap:.1e} apart")
    return {"planned": result.cost, "env": -ret, "success": info["success"], "kernels_env": ret_fast,
            "kernels_gap": gap}


if __name__ == "__main__":
    import argparse

    argparse.ArgumentParser(description=__doc__.split("\n")[0], prog="python scripts/example_own_robot.py").parse_args()
    main()
