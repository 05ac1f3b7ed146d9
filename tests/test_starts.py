"""baselines.starts: the reverse curriculum's start sampler draws from the window it states, and a drawn start is
where the demonstration was (its state, phase and clock)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from baselines.starts import Demonstration, PlanStart, SampledStart  # noqa: E402
from baselines.vec_env import PerturbedStart  # noqa: E402

LINEAR = "vsa_envs/LinearSwitching-v0"


@pytest.fixture(scope="module")
def demo():
    """Zero action on Table I's linear system, switching on time (phase after phase, to the end)."""
    env = gym.make(LINEAR, switching="time")

    class Zero:
        def predict(self, obs, deterministic=True):
            return np.zeros(env.action_space.shape, dtype=np.float32), None

    return env, Demonstration.record(env, Zero())


def test_the_window_is_the_demonstrations_last_fraction(demo):
    _, d = demo
    K = len(d)
    assert d.steps.tolist() == list(range(K)) and d.phases[0] == 0 and d.phases[-1] == d.phases.max() > 0
    rng = np.random.default_rng(0)
    for fraction in (0.1, 0.5, 1.0):
        s = PlanStart(d, fraction)
        assert s.first == int(np.floor((1 - fraction) * K))
        ks = [int(round(s(d.states[0], rng).get("time", 0.0) / d.dt)) for _ in range(400)]
        assert min(ks) >= s.first and max(ks) == K - 1 and len(set(ks)) > 0.3 * min(400, K - s.first)
    with pytest.raises(ValueError, match="fraction"):
        PlanStart(d, 0.0)


def test_a_drawn_start_is_where_the_demonstration_was(demo):
    env, d = demo
    u = env.unwrapped
    k = len(d) // 2 + 3
    env.reset(options=d.options(k))
    assert (u.phase, u.step_index) == (int(d.phases[k]), k) and np.array_equal(u.state, d.states[k])
    assert u.phase_start_time == pytest.approx(k * d.dt - d.phase_times[k], abs=1e-12)


def test_the_tasks_beginning_is_perturbed_as_perturbed_start(demo):
    env, d = demo
    noise = PerturbedStart(0.1, 0.2, env.unwrapped.coordinate_indices)
    s = PlanStart(d, 1.0, noise)
    x0 = env.unwrapped.initial_state
    rng, ref = np.random.default_rng(5), np.random.default_rng(5)
    for _ in range(3 * len(d)):  # until k = 0 comes
        k = int(ref.integers(0, len(d)))
        got = s(x0, rng)
        if k == 0:
            assert set(got) == {"state"} and np.array_equal(got["state"], noise(x0, ref))
            break
    else:
        pytest.fail("k = 0 was never drawn")
    wrapped = SampledStart(gym.make(LINEAR, switching="time"), s)
    wrapped.reset(seed=3)  # draws from the env's generator, seeded as np.random.default_rng(3)
    want = s(x0, np.random.default_rng(3))
    assert np.array_equal(wrapped.unwrapped.state, want["state"])
    assert wrapped.unwrapped.step_index == round(want.get("time", 0.0) / d.dt)


def test_the_rest_of_the_task_from_each_start_costs_what_the_demonstration_paid_from_there(demo):
    """``rest_of_task`` with the demonstrating agent itself: every start finishes, at the demonstration's own cost
    from that step on (the rest of the same episode)."""
    from baselines.starts import rest_of_task

    env, d = demo

    class Zero:
        def predict(self, obs, deterministic=True):
            return np.zeros(env.action_space.shape, dtype=np.float32), None

    env.reset(seed=0)
    rewards, done = [], False
    while not done:
        _, r, term, trunc, _ = env.step(Zero().predict(None)[0])
        rewards.append(r)
        done = term or trunc
    out = rest_of_task(Zero(), d, env, (0.9, 0.5, 0.0))
    for r in out:
        k = int(np.floor(r["fraction"] * len(d)))
        assert r["success"] and r["phase"] == int(d.phases[-1]) and r["start_phase"] == int(d.phases[k])
        assert r["J"] == pytest.approx(-sum(rewards[k:]), rel=1e-12)
