"""Perturbation wrappers do what they say: a push is an impulse, a mismatch changes the env's
parameter (not an agent's copy), the noise wrappers are seeded and sized."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest

import vsa_envs  # noqa: F401
from vsa_envs.wrappers import ActionNoise, ImpulsePush, ObservationNoise, ParameterMismatch

ENV_IDS = ("vsa_envs/PendulumTrack-v0", "vsa_envs/PendulumVSA-v0")


@pytest.fixture(autouse=True, scope="module")
def _registered():
    try:
        import vsa_envs.registration  # noqa: F401
    except ImportError:
        pass
    missing = [e for e in ENV_IDS if e not in gym.registry]
    if missing:
        pytest.skip(f"envs not registered: {missing}")


def _zero_action(env):
    base = env.unwrapped
    return np.asarray(base.control_to_action(np.zeros(base.model.control_dim)), dtype=np.float32)


def _velocity_after(env, n_steps, x0):
    env.reset(seed=0, options={"state": x0})
    a = _zero_action(env)
    for _ in range(n_steps):
        env.step(a)
    return float(env.unwrapped.state[1])


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_push_changes_velocity_by_impulse_over_inertia(env_id):
    """m l^2 (delta q') = torque * duration, against the unpushed run (zero control, from rest)."""
    torque, duration = 4.0, 0.05
    plain = gym.make(env_id)
    base = plain.unwrapped
    x0 = np.zeros(base.model.state_dim)
    if x0.size == 3:  # VSA: a spring, so the pushed and unpushed runs differ only by the push
        x0[2] = 1.0
    dt = base.dt
    t_push = 5 * dt
    n = int(round((t_push + duration) / dt))
    pushed = ImpulsePush(gym.make(env_id), torque=torque, time=t_push, duration=duration)
    dv = _velocity_after(pushed, n, x0) - _velocity_after(plain, n, x0)
    inertia = base.model.params.inertia
    # gravity and the spring act during the 0.05 s pulse: a few percent
    assert dv * inertia == pytest.approx(torque * duration, rel=0.05)


def test_push_is_exact_for_a_fractional_overlap():
    env = ImpulsePush(gym.make(ENV_IDS[0]), torque=2.0, time=0.013, duration=0.021)
    dt = env.unwrapped.dt
    total = sum(env.disturbance_at(k * dt, dt)[0] * dt for k in range(100))
    assert total == pytest.approx(2.0 * 0.021)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_mismatch_changes_env_parameter_not_agents(env_id):
    env = gym.make(env_id)
    agent_model = copy.deepcopy(env.unwrapped.model)  # what OCAgent keeps
    nominal = env.unwrapped.model.params
    wrapped = ParameterMismatch(env, mass=1.2, length=0.9, damping=1.5)
    wrapped.reset(seed=0)
    p = wrapped.unwrapped.model.params
    assert p.mass == pytest.approx(1.2 * nominal.mass)
    assert p.length == pytest.approx(0.9 * nominal.length)
    assert p.damping == pytest.approx(1.5 * nominal.damping)
    assert agent_model.params == nominal
    with pytest.raises(ValueError):
        ParameterMismatch(gym.make(env_id), not_a_param=1.1)


def test_action_noise_seeded_and_sized():
    def run(seed):
        env = ActionNoise(gym.make(ENV_IDS[0]), std=0.1)
        env.reset(seed=seed)
        a = _zero_action(env)
        return [env.step(a)[4]["cost_control"] for _ in range(50)]

    c1, c2, c3 = run(1), run(1), run(2)
    np.testing.assert_array_equal(c1, c2)
    assert not np.allclose(c1, c3)
    assert np.max(c1) > 0


def test_observation_noise_only_on_the_plant_state():
    env = gym.make(ENV_IDS[1])
    noisy = ObservationNoise(gym.make(ENV_IDS[1]), std=0.05)
    o1, _ = env.reset(seed=3)
    o2, _ = noisy.reset(seed=3)
    n = env.unwrapped.model.state_dim
    np.testing.assert_array_equal(o1[n:], o2[n:])
    d = o2[:n] - o1[:n]
    assert np.all(d != 0) and np.all(np.abs(d) < 0.05 * 5)
    o3, _ = ObservationNoise(gym.make(ENV_IDS[1]), std=0.05).reset(seed=3)
    np.testing.assert_array_equal(o2, o3)


def test_mismatch_scales_the_nominal_parameters_even_after_an_override():
    env = gym.make("vsa_envs/PendulumTrack-v0")
    env.reset(seed=0, options={"params": {"mass": 3.0}})  # an episode with other parameters
    wrapped = ParameterMismatch(env, mass=1.1)
    assert wrapped.nominal.mass == 1.0
    wrapped.reset(seed=0)
    assert env.unwrapped.model.params.mass == pytest.approx(1.1)
    env.close()


def test_mismatch_of_nested_parameters_brachiation():
    env = gym.make("vsa_envs/Brachiation-v0")
    nominal = env.unwrapped.model.params.arm
    wrapped = ParameterMismatch(env, {"arm.m1": 1.2, "arm.l2": 0.9})
    wrapped.reset(seed=0)
    arm = wrapped.unwrapped.model.params.arm
    assert arm.m1 == pytest.approx(1.2 * nominal.m1) and arm.l2 == pytest.approx(0.9 * nominal.l2)
    assert arm.m2 == nominal.m2 and arm.l1 == nominal.l1
    with pytest.raises(ValueError, match="unknown parameter"):
        ParameterMismatch(env, {"arm.mass": 1.1})
    with pytest.raises(ValueError, match="below a value"):
        ParameterMismatch(env, {"arm.m1.x": 1.1})


def test_mismatch_over_every_link_set_and_a_tuple_field():
    env = gym.make("vsa_envs/BrachiationVSA-v0")
    p0 = env.unwrapped.model.params
    wrapped = ParameterMismatch(env, {"arm_sets.*.m2": 1.1, "alpha": 2.5})
    assert wrapped.perturbed_params["alpha"] == pytest.approx((50.0, 50.0))
    wrapped.reset(seed=0)
    p = wrapped.unwrapped.model.params
    assert p.alpha == pytest.approx((2.5 * p0.alpha[0], 2.5 * p0.alpha[1]))
    for s, s0 in zip(p.arm_sets, p0.arm_sets, strict=True):
        assert s.m2 == pytest.approx(1.1 * s0.m2) and s.m1 == s0.m1
    # the caller's own params win over the mismatch, field by field
    wrapped.reset(seed=0, options={"params": {"alpha": [30.0, 30.0]}})
    p = wrapped.unwrapped.model.params
    assert p.alpha == (30.0, 30.0) and p.arm_sets[0].m2 == pytest.approx(1.1 * p0.arm_sets[0].m2)


def test_observation_noise_reaches_the_features_derived_from_the_state():
    env = ObservationNoise(gym.make("vsa_envs/Brachiation-v0"), std=0.05)
    obs, _ = env.reset(seed=1)
    base = env.unwrapped
    x = base.state
    names = base.observation_names
    q1 = float(obs[0])
    assert q1 != pytest.approx(float(x[0]), abs=1e-6)  # noisy
    assert obs[names.index("sin_q1")] == pytest.approx(np.sin(q1), abs=1e-6)  # from the noisy q1
    # the clock features are not a measurement
    clean = base.observe_state(x)
    np.testing.assert_array_equal(obs[base.model.state_dim + 6 :], clean[base.model.state_dim + 6 :])


def _applied_controls(env, actions):
    env.reset(seed=0)
    out = []
    for a in actions:
        env.step(a)
        out.append(env.unwrapped.last_control.copy())
    return np.array(out)


def test_control_delay_applies_the_action_of_k_steps_ago():
    from vsa_envs.wrappers import ControlDelay

    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (12, 2)).astype(np.float32)
    plain = _applied_controls(gym.make("vsa_envs/PendulumVSA-v0"), actions)
    np.testing.assert_array_equal(_applied_controls(ControlDelay(gym.make("vsa_envs/PendulumVSA-v0"), 0), actions),
                                  plain)
    delayed = _applied_controls(ControlDelay(gym.make("vsa_envs/PendulumVSA-v0"), 3), actions)
    np.testing.assert_array_equal(delayed[3:], plain[:-3])  # step k applies action k - 3
    np.testing.assert_array_equal(delayed[:3], np.repeat(plain[:1], 3, axis=0))  # the first action before that
    env = ControlDelay(gym.make("vsa_envs/PendulumVSA-v0"), 3)
    again = _applied_controls(env, actions)  # a reset empties the queue
    np.testing.assert_array_equal(again, delayed)
    with pytest.raises(ValueError):
        ControlDelay(gym.make("vsa_envs/PendulumVSA-v0"), 1.5)


def test_actuator_lag_is_a_first_order_step_response():
    from vsa_envs.wrappers import ActuatorLag

    env = gym.make("vsa_envs/PendulumVSA-v0")
    dt, tau = env.unwrapped.dt, 0.05
    actions = np.array([[0.0, 0.0]] + [[0.8, -0.4]] * 30, dtype=np.float32)
    lagged = _applied_controls(ActuatorLag(gym.make("vsa_envs/PendulumVSA-v0"), tau), actions)
    scale = env.unwrapped.control_scale
    k = np.arange(30)
    want = np.outer(1.0 - np.exp(-(k + 1) * dt / tau), np.array([0.8, -0.4])) * scale  # tau a' = a - a_applied
    np.testing.assert_allclose(lagged[1:], want, rtol=1e-6, atol=1e-9)
    plain = _applied_controls(gym.make("vsa_envs/PendulumVSA-v0"), actions)
    np.testing.assert_array_equal(_applied_controls(ActuatorLag(gym.make("vsa_envs/PendulumVSA-v0"), 0.0), actions),
                                  plain)


@pytest.mark.parametrize("std", [float("nan"), float("inf"), -0.1, "wide"])
def test_noise_wrappers_reject_a_bad_std(std) -> None:
    """NaN noise once gave NaN observations silently and inf a raw math error: both are ValueErrors now."""
    env = gym.make("vsa_envs/PendulumTrack-v0")
    for wrapper in (ActionNoise, ObservationNoise):
        with pytest.raises(ValueError, match="std"):
            wrapper(env, std=std)
