"""The shaping potentials of training (:mod:`baselines.shaping`): the energy term's end points, its cap, and the
gripper term read from the observation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import vsa_envs  # noqa: F401  (registers the envs)
from baselines.shaping import ShapingPotential

SWINGUP = "vsa_envs/BrachiationSwingUp-v0"
VSA = "vsa_envs/BrachiationVSA-v0"


def _observe(env, x: np.ndarray) -> np.ndarray:
    """The observation of state ``x`` at the episode's start (phase 0, mode 0), ``(1, d)``."""
    obs, _ = env.reset(seed=0, options={"state": x})
    return obs[None]


@pytest.mark.parametrize("env_id", [SWINGUP, VSA])
def test_energy_term_is_zero_hanging_at_rest_and_its_weight_at_the_grasp_posture(env_id) -> None:
    """0 at the hanging rest state, ``w_e`` with the gripper on the first bar at rest (the lower-energy elbow
    posture, from the arm's inverse kinematics), and less again above that energy (no more than a slow grasp
    needs)."""
    env = gym.make(env_id).unwrapped
    model = env.nominal_model
    phi = ShapingPotential.of(env, energy_weight=250.0)
    n = model.state_dim
    assert phi.energy_term(_observe(env, np.zeros(n)))[0] == 0.0
    arm, bar = model.arm(0), model.bar_position(env.task.phases[0].transition
                                                if env.task.phases[0].transition is not None
                                                else env.task.final_transition)
    postures = [arm.inverse_kinematics(bar, elbow) for elbow in (1, -1)]
    x = np.zeros(n)
    x[:2] = min(postures, key=lambda q: model.energy(0, np.r_[q, np.zeros(n - 2)]))
    np.testing.assert_allclose(model.gripper(0, x)[:2], bar, atol=1e-12)  # the gripper is on the bar
    # the observation is float32: the term agrees with w_e to the state's rounding
    assert phi.energy_term(_observe(env, x))[0] == pytest.approx(250.0, rel=1e-5)
    half = phi.energy_term(_observe(env, np.r_[0.5 * x[:2], np.zeros(n - 2)]))[0]
    assert 0.0 < half < 250.0
    # at the grasp posture with a speed: above the grasp's energy by the kinetic energy, the term falls by it
    fast = x.copy()
    fast[2] = 1.0
    excess = float(model.energy(0, fast) - model.energy(0, x))
    span = float(model.energy(0, x) - model.energy(0, np.zeros(n)))
    expected = 250.0 * (1.0 - excess / span)
    assert phi.energy_term(_observe(env, fast))[0] == pytest.approx(expected, rel=1e-5)
    assert phi.energy_term(_observe(env, fast))[0] < 250.0


def test_gripper_term_is_minus_the_weighted_distance_in_the_observation() -> None:
    env = gym.make(SWINGUP).unwrapped
    obs = _observe(env, np.array([0.3, -0.2, 0.5, 0.1]))
    names = list(env.observation_names)
    d = np.hypot(obs[0, names.index("gripper_dx")], obs[0, names.index("gripper_dy")])
    phi = ShapingPotential.of(env, gripper_weight=1000.0)
    assert phi(obs)[0] == -1000.0 * float(d)
    both = ShapingPotential.of(env, gripper_weight=1000.0, energy_weight=10.0)
    assert both(obs)[0] == phi(obs)[0] + both.energy_term(obs)[0]


def test_shaping_refuses_what_it_cannot_compute() -> None:
    with pytest.raises(ValueError, match="gripper_dx"):
        ShapingPotential.of(gym.make("vsa_envs/PendulumVSA-v0").unwrapped, gripper_weight=1.0)
    with pytest.raises(ValueError, match="multi-phase"):
        ShapingPotential.of(gym.make("vsa_envs/PendulumVSA-v0").unwrapped, energy_weight=1.0)
    with pytest.raises(ValueError, match=r"\(B, d\)"):
        ShapingPotential.of(gym.make(SWINGUP).unwrapped, gripper_weight=1.0)(np.zeros(13))
