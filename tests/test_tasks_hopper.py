"""The hopper task (paper 2 eqs. 44-45) and the repeating-cycle form of a multi-phase task."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from vsa_envs.envs.hopper import PAPER2_HOPPER_Q_T1, hopper_gait, hopper_task
from vsa_envs.models import VSAHopper
from vsa_envs.tasks import MultiPhaseTask


@pytest.fixture(scope="module")
def model():
    return VSAHopper()


def test_one_cycle_is_paper_2s_problem(model):
    task = hopper_task(model)
    assert [ph.mode for ph in task.phases] == [0, 1]
    assert task.durations == pytest.approx([0.410, 0.077])
    assert task.final_transition == model.transition_index("liftoff")
    np.testing.assert_array_equal(task.x0, hopper_gait(model.params).x0)
    # eq. 45 at touchdown: Q_T1,1 y_foot^2 + Q_T1,2 mu^2
    x = task.x0.copy()
    x[1] += 0.01  # the foot 1 cm (minus r0 cos theta0's share) off the ground
    y_foot = x[1] - x[4] * np.cos(x[2])
    mu = float(model.mu(x))
    assert task.phases[0].via_cost.cost(x) == pytest.approx(PAPER2_HOPPER_Q_T1[0] * y_foot**2 + 10.0 * mu**2)
    # eq. 44's periodicity term: nothing on x (a stride on) or on r, r'
    moved = task.x0.copy()
    moved[[0, 4, 9]] += (0.977, -0.01, 1.0)
    assert task.terminal_cost.cost(moved) == 0.0


def test_many_hops_repeat_the_cycle(model):
    task = hopper_task(model, n_hops=4)
    assert task.n_phases == 8 and task.cycle == 2
    for j in range(2, 8):
        a, b = task.phases[j], task.phases[j - 2]
        assert (a.mode, a.duration, a.running_cost) == (b.mode, b.duration, b.running_cost)
    # every lift-off but the last charges the periodicity term as a via-point cost
    assert all(task.phases[j].via_cost is task.terminal_cost for j in (1, 3, 5))
    one = task.first_cycle()
    assert one.n_phases == 2 and one.cycle is None and one.phases[-1].transition is None
    assert one.phases[-1].via_cost is None and one.terminal_cost is task.terminal_cost
    with pytest.raises(ValueError, match="cycle must divide"):
        MultiPhaseTask((*task.phases[:2], replace(task.phases[0], transition=None)), task.x0, task.dt, cycle=2)
    with pytest.raises(ValueError, match="n_hops"):
        hopper_task(model, n_hops=0)
