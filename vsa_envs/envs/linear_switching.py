"""Paper 2's linear switching system (Sec. IV-A, Table I) as a hybrid Gymnasium environment.

=====================================  ==========================================================================
``vsa_envs/LinearSwitching-v0``        :class:`LinearSwitchingEnv`: three modes ``x'' = -k_i x + u`` with
                                       ``k = 1, 2, 5`` (eq. 31), the jump ``x2+ = 0.5 x2-`` at each switch
                                       (eq. 32), via-points and a final target (eq. 33)
=====================================  ==========================================================================

The smallest hybrid task of the package, and its exact test case: the planner's problem of
``env.unwrapped.task`` (:func:`planners.task_problem`) is what the env scores with ``switching="time"``
to round-off, and with the default ``switching="event"`` the switches happen where the model's guards
fire, inside a control step. :class:`LinearSwitchingVectorEnv` is the native vector env.

The robot is in two places: its model, :mod:`vsa_envs.models.linear_switching`, and this file, which holds
everything else of it: the task builder :func:`linear_switching_task` (eq. 33; generic task classes in
:mod:`vsa_envs.tasks`), the env, its vector twin and :class:`LinearSwitchingRenderer`. A planner reads the task
from ``env.unwrapped.task``; code that wants it without an env imports :func:`linear_switching_task` from here.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from vsa_envs.costs import QuadraticRunningCost, QuadraticStateCost
from vsa_envs.envs.base import HybridTaskEnv, HybridTaskVectorEnv, make_params, positive
from vsa_envs.models.hybrid import Array
from vsa_envs.models.linear_switching import LinearSwitchingParams, LinearSwitchingSystem
from vsa_envs.tasks import MultiPhaseTask, TaskPhase

__all__ = ["TABLE_I_TIMES", "LinearSwitchingEnv", "LinearSwitchingRenderer", "LinearSwitchingVectorEnv",
           "linear_switching_task"]

#: paper 2 Table I, row 4 (complete movement with temporal optimisation): ``(T_1, T_2, T_f)`` (s)
TABLE_I_TIMES = (1.43, 2.65, 4.05)


# ---------------------------------------------------------------------------------------------- the task
def linear_switching_task(
    times: Any = (1.0, 2.0, 3.0),
    dt: float = 0.01,
    via_x1: tuple[float, float] = (2.0, 5.0),
    x_final: tuple[float, float] = (-5.0, 0.0),
    via_weight: float = 500.0,
    final_weight: tuple[float, float] = (500.0, 500.0),
    R: float = 0.1,
    x0: tuple[float, float] = (0.0, 0.0),
) -> MultiPhaseTask:
    """Paper 2 Sec. IV-A, eq. (33): three phases in modes 0, 1, 2 of the linear switching system,
    via-points ``x1(T_1^-) = 2`` and ``x1(T_2^-) = 5`` (velocity free), target ``x(T_f) = (-5, 0)``,
    ``Q_Tj = 500``, ``Q_Tf = diag(500, 500)``, ``R = 0.1``, ``x0 = 0``; ``times = (T_1, T_2, T_f)``
    (Table I starts from ``(1, 2, 3)``)."""
    running = QuadraticRunningCost(np.zeros((2, 2)), R)  # R u^2 (eq. 33)
    vias = tuple(QuadraticStateCost(np.diag([via_weight, 0.0]), np.array([v, 0.0])) for v in via_x1)  # Q_Tj
    d = np.diff(np.r_[0.0, np.asarray(times, dtype=np.float64)])
    phases = (
        TaskPhase(0, d[0], running, vias[0], 0),
        TaskPhase(1, d[1], running, vias[1], 1),
        TaskPhase(2, d[2], running),
    )
    terminal = QuadraticStateCost(np.diag(np.asarray(final_weight, dtype=np.float64)), np.asarray(x_final))  # Q_Tf
    return MultiPhaseTask(phases, np.asarray(x0, dtype=np.float64), dt, terminal_cost=terminal)


# ---------------------------------------------------------------------------------------------- the env
class LinearSwitchingEnv(HybridTaskEnv):
    r"""Drive paper 2's linear switching system through two via-points to a target (paper 2, Sec. IV-A).

    ## Description

    A unit mass on a spring whose stiffness switches, ``x1'' = -k_i x1 + u`` (eq. 31), in three modes
    ``k = (1, 2, 5)``. Each switch also halves the velocity, ``x+ = diag(1, 0.5) x-`` (eq. 32). The task
    (eq. 33) starts at rest at 0, asks for ``x1 = 2`` at the first switch and ``x1 = 5`` at the second
    (velocities free), and for ``x = (-5, 0)`` at the final time, with little force.

    Switching is **event-based** by default: the first switch fires when ``x1`` rises through 2 (the
    first via-point), the second at the apex of ``x1`` in mode 2 (``x2`` falls through 0). The paper
    switches at optimised *times*; its second via-point ``x1 = 5`` is a soft cost, which the optimal
    plan reaches at its apex to within a few mm (4.9975 at Table I's times), so a guard "``x1`` rises
    through 5" would never fire. ``guard_states``, ``guard_levels`` and ``guard_directions`` choose
    other guards; ``switching="time"`` switches at the schedule ``times`` instead, as the planner does.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the force ``u = a * max_force`` (N). Clipped; wrong shape or NaN raise.

    ## Observation Space

    ``Box(float32, (8,))``, clipped to its bounds:

    | Num | Observation                                  | Min           | Max          |
    |-----|----------------------------------------------|---------------|--------------|
    | 0   | position ``x1`` (m)                          | ``-x_max``    | ``x_max``    |
    | 1   | velocity ``x2`` (m/s)                        | ``-v_max``    | ``v_max``    |
    | 2-4 | mode one-hot (``k = 1``, ``2``, ``5``)       | 0             | 1            |
    | 5   | phase (0, 1, 2: the switches so far)         | 0             | 2            |
    | 6   | time since the current phase started (s)     | 0             | ``2 T_f``    |
    | 7   | time ``t`` (s)                               | 0             | ``2 T_f``    |

    ## Rewards

    Minus the cost of eq. (33) as it accrues: ``-R u^2 dt`` per step (left-point rule, paper 2 eq. 19),
    ``-Q_T (x1(T_j^-) - x1_j^*)^2`` in the step where switch ``j`` fires (``x(T_j^-)`` is the state at
    the event, inside the step), and ``-(x - x_f^*)^T Q_Tf (x - x_f^*)`` in the last step. The return
    of a successful episode is ``-J``. ``info``: ``cost``, ``cost_control``, ``cost_tracking`` (0),
    ``cost_events`` (via-point, final and failure costs of the step), ``time``, ``mode``, ``phase``,
    ``events`` (:class:`vsa_envs.sim.Event`: name, time, modes and states before and after), and at the
    end ``success`` / ``failure``.

    ## Starting State

    ``x0 = (0, 0)`` in mode 0 (``k = 1``), deterministic; reset options ``"state"`` and ``"params"``
    (fields of :class:`vsa_envs.models.LinearSwitchingParams`), and a start inside the task, ``"phase"``,
    ``"time"``, ``"phase_time"`` (:data:`vsa_envs.envs.base.RESET_OPTIONS`).

    ## Episode End

    Terminated with success when the last phase has run ``T_f - T_2`` after the second switch; with a
    failure when a phase lasts twice its scheduled duration without its switch (``"missed_switch"``),
    a switch the task does not expect fires, or the state leaves ``|x| < 1e6``. A failure charges the
    via-point cost of the switch it missed and the final cost at the state reached, plus ``miss_cost`` (1e4)
    per switch not reached and ``failure_rate`` (1e4 per second) of the planned ``T_f`` left
    (``info["cost_failure"]``): zero action's miss costs about 46,000, a success with random actions about 12,000,
    and failing earlier costs more. ``gym.make`` adds a ``TimeLimit`` of 1000 steps as a safety cap.

    ## Arguments

    ```python
    >>> import gymnasium as gym
    >>> import vsa_envs
    >>> env = gym.make("vsa_envs/LinearSwitching-v0", times=(1.0, 2.0, 3.0), switching="time")

    ```

    * ``times`` (``(1.43, 2.65, 4.05)`` s, Table I row 4): the schedule ``(T_1, T_2, T_f)``: the switching
      instants of ``switching="time"``, the planner's phase durations, and the last phase's length.
    * ``switching`` (``"event"``): ``"event"`` or ``"time"``.
    * ``dt`` (0.01 s), ``substeps`` (2): control step and RK4 sub-steps.
    * ``max_force`` (20 N): the force of action 1.
    * ``via_weight`` (500), ``final_weight`` (``(500, 500)``), ``R`` (0.1): the weights of eq. (33).
    * ``guard_states`` (``(0, 1)``), ``guard_levels`` (``(2, 0)``), ``guard_directions`` (``(1, -1)``): the
      event guards ``x[guard_states[j]] - guard_levels[j]`` crossing in ``guard_directions[j]``.
    * ``params`` (a :class:`LinearSwitchingParams` or a dict of its fields), ``param_ranges``,
      ``max_episode_steps``, ``render_mode`` as in :class:`vsa_envs.envs.base.HybridTaskEnv`.

    ## Version History

    * v0: Initial version.
    """

    default_max_episode_steps = None  # it terminates; the registered TimeLimit is a safety cap
    default_miss_cost = 1e4  # per switch not reached
    default_failure_rate = 1e4  # per second of the planned T_f left

    def __init__(
        self,
        render_mode: str | None = None,
        *,
        times: Sequence[float] = TABLE_I_TIMES,
        switching: str = "event",
        dt: float = 0.01,
        substeps: int = 2,
        max_force: float = 20.0,
        via_weight: float = 500.0,
        final_weight: Sequence[float] = (500.0, 500.0),
        R: float = 0.1,
        guard_states: Sequence[int] = (0, 1),
        guard_levels: Sequence[float] = (2.0, 0.0),
        guard_directions: Sequence[int] = (1, -1),
        params: LinearSwitchingParams | dict | None = None,
        param_ranges: dict | None = None,
        max_episode_steps: int | None = None,
        miss_cost: float | None = None,
        failure_rate: float | None = None,
    ) -> None:
        self.max_force = positive(max_force, "max_force")
        guards = {
            "guard_states": tuple(int(v) for v in guard_states),
            "guard_levels": tuple(float(v) for v in guard_levels),
            "guard_directions": tuple(int(v) for v in guard_directions),
        }
        p = make_params(make_params(LinearSwitchingParams(), guards), params)
        task = linear_switching_task(
            times, dt=positive(dt, "dt"), via_weight=via_weight, final_weight=tuple(final_weight), R=R
        )
        x_max, v_max = 20.0, 50.0
        super().__init__(
            LinearSwitchingSystem(p),
            task,
            control_scale=(self.max_force,),
            substeps=substeps,
            switching=switching,
            render_mode=render_mode,
            max_episode_steps=max_episode_steps, miss_cost=miss_cost, failure_rate=failure_rate,
            param_ranges=param_ranges,
            state_obs_low=(-x_max, -v_max),
            state_obs_high=(x_max, v_max),
        )

    def _draw(self, x: Array, mode: int, step: int, control: Array) -> np.ndarray | None:
        if self._renderer is None:
            render_mode = "rgb_array" if self.render_mode is None else self.render_mode
            self._renderer = LinearSwitchingRenderer(render_mode, fps=self.metadata["render_fps"])
        vias = [float(ph.via_cost.target[0]) for ph in self.task.phases if ph.via_cost is not None]
        final = float(self.task.terminal_cost.target[0]) if self.task.terminal_cost is not None else None
        return self._renderer.render(
            x1=float(x[0]),
            mode=int(mode),
            n_modes=self.model.n_modes,
            control=float(control[0] / self.control_scale[0]),
            targets=vias + ([] if final is None else [final]),
            reached=self.phase,
        )


class LinearSwitchingVectorEnv(HybridTaskVectorEnv):
    """Native vector env of :class:`LinearSwitchingEnv` (``vsa_envs/LinearSwitching-v0``); same keyword
    arguments plus ``num_envs``. See :class:`~vsa_envs.envs.base.HybridTaskVectorEnv`."""

    env_class = LinearSwitchingEnv


# ---------------------------------------------------------------------------------------------- drawing
class LinearSwitchingRenderer:
    """Draws the linear switching system: a block on a horizontal track, tied to a wall by a spring
    whose coils tighten with the mode's stiffness, the targets as ticks (reached ones filled), the force
    as a bar at the bottom."""

    def __init__(self, render_mode: str, fps: float, size: int = 500) -> None:
        from vsa_envs.envs.rendering import Canvas  # pygame is imported here, when a renderer is made

        self.canvas = Canvas(render_mode, fps, size, caption="vsa_envs linear switching")

    def close(self) -> None:
        """Close the window, if one is open."""
        self.canvas.close()

    def render(
        self, x1: float, mode: int, n_modes: int, control: float, targets: list[float], reached: int
    ) -> np.ndarray | None:
        """Draw one frame: position ``x1`` (m), ``mode`` of ``n_modes``, ``control`` in [-1, 1], the target
        positions in order, ``reached`` of them passed."""
        from vsa_envs.envs.rendering import GHOST, PIVOT, ROD, SOFT, STIFF, WHITE, control_bar

        pg, s = self.canvas.pg, self.canvas.size
        surf = pg.Surface((s, s))
        surf.fill(WHITE)
        span = 7.0  # metres shown each side of 0

        def px(v: float) -> int:
            return round(s / 2 + (min(max(v, -span), span) / span) * 0.45 * s)

        y = round(0.5 * s)
        pg.draw.line(surf, PIVOT, (px(-span), y + s // 25), (px(span), y + s // 25), 2)
        for i, tgt in enumerate(targets):
            colour = SOFT if i < reached else GHOST
            pg.draw.circle(surf, colour, (px(tgt), y + s // 25), s // 60, 0 if i < reached else 2)
        wall = px(-span)
        pg.draw.line(surf, PIVOT, (wall, y - s // 10), (wall, y + s // 25), 4)
        coils = 4 + 4 * int(mode)
        frac = mode / max(1, n_modes - 1)
        colour = tuple(round(a + (b - a) * frac) for a, b in zip(SOFT, STIFF, strict=True))
        x_end = px(x1) - s // 30
        pts = [(wall + (x_end - wall) * i / (2 * coils), y - (s // 40 if i % 2 else -s // 40) * (0 < i < 2 * coils))
               for i in range(2 * coils + 1)]
        pg.draw.lines(surf, colour, False, pts, 2)
        pg.draw.rect(surf, ROD, pg.Rect(px(x1) - s // 30, y - s // 30, s // 15, s // 15))
        control_bar(pg, surf, control)
        return self.canvas.show(surf)
