"""Reset options ``"phase"``, ``"time"``, ``"phase_time"``: an episode started inside its task, at a state, phase
and clock that an earlier episode passed through, is the rest of that episode step for step (the same
observations, rewards, events and end), in the single env and in every row of the native vector env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import vsa_envs  # noqa: F401 - registers the ids

HOPPER = "vsa_envs/HopperVSA-v0"
LINEAR = "vsa_envs/LinearSwitching-v0"


def _record(env, actions) -> list[dict]:
    """Step ``env`` (just reset) through ``actions`` (a callable of the step) until it ends: per step, where it was
    (state, phase, clock, the phase's start) and what came (action, reward, observation, flags, failure)."""
    u = env.unwrapped
    out, k = [], 0
    while True:
        where = {"state": u.state, "phase": u.phase, "step": u.step_index, "phase_t0": float(u._rows.phase_t0[0])}
        a = actions(k)
        obs, r, term, trunc, info = env.step(a)
        out.append({**where, "action": a, "reward": r, "obs": obs, "end": (term, trunc), "failure": info.get("failure"),
                    "n_events": len(info["events"])})
        k += 1
        if term or trunc:
            return out


def _options(rec: dict, dt: float) -> dict:
    return {"state": rec["state"], "phase": rec["phase"], "time": rec["step"] * dt,
            "phase_time": rec["step"] * dt - rec["phase_t0"]}


@pytest.fixture(scope="module")
def hopper_episode():
    """Two hops of the passive gait's command (its events: touchdowns and lift-offs located inside steps)."""
    env = gym.make(HOPPER, n_hops=2)
    env.reset(seed=0)
    a = env.unwrapped.passive_action
    return env, _record(env, lambda k: a)


def test_a_start_inside_the_hopper_task_is_the_rest_of_the_episode(hopper_episode):
    env, rec = hopper_episode
    dt = env.unwrapped.dt
    assert rec[-1]["end"] == (True, False) and rec[-1]["failure"] is None  # the two hops, done
    events = [k for k, r in enumerate(rec) if r["n_events"]]
    assert len(events) == 4  # touchdown, lift-off, touchdown, lift-off
    # mid-flight, one step after a touchdown (mid-stance), a lift-off's next step, the last step
    for k in (150, events[0] + 1, events[1] + 1, len(rec) - 1):
        obs, _ = env.reset(options=_options(rec[k], dt))
        assert np.array_equal(obs, rec[k - 1]["obs"])
        again = _record(env, lambda j: rec[k + j]["action"])
        assert len(again) == len(rec) - k
        for a, b in zip(again, rec[k:], strict=True):
            assert np.array_equal(a["obs"], b["obs"]) and a["reward"] == b["reward"]
            assert (a["end"], a["failure"], a["n_events"]) == (b["end"], b["failure"], b["n_events"])


def test_the_vector_env_starts_each_row_where_it_is_told(hopper_episode):
    env, rec = hopper_episode
    dt = env.unwrapped.dt
    ks = np.array([150, 450, 700])
    venv = gym.make_vec(HOPPER, num_envs=3, vectorization_mode="vector_entry_point", n_hops=2)
    opts = {"state": np.stack([rec[k]["state"] for k in ks]), "phase": [rec[k]["phase"] for k in ks],
            "time": ks * dt, "phase_time": [k * dt - rec[k]["phase_t0"] for k in ks]}
    obs, _ = venv.reset(options=opts)
    assert np.array_equal(obs, np.stack([rec[k - 1]["obs"] for k in ks]))
    for j in range(200):
        obs, r, term, trunc, _ = venv.step(np.stack([rec[k + j]["action"] for k in ks]))
        assert np.array_equal(obs, np.stack([rec[k + j]["obs"] for k in ks]))
        assert r.tolist() == [rec[k + j]["reward"] for k in ks]
    venv.close()


def test_a_start_at_a_phase_defaults_to_its_planned_start():
    env = gym.make(LINEAR)
    u = env.unwrapped
    env.reset(options={"phase": 1})
    planned = u.task.phases[0].duration
    assert u.phase == 1 and u.mode == u.task.phases[1].mode
    assert u.step_index == round(planned / u.dt)
    assert float(u._rows.phase_t0[0]) == u.step_index * u.dt
    env.reset()
    assert (u.phase, u.step_index) == (0, 0)


@pytest.mark.parametrize("options,match", [
    ({"phase": 7}, "phase"), ({"phase": 0.5}, "phase"), ({"phase": -1}, "phase"),
    ({"time": 0.0105}, "multiple of dt"), ({"time": -0.01}, "multiple of dt"),
    ({"time": 0.1, "phase_time": 0.2}, "phase_time"), ({"time": float("nan")}, "finite"),
])  # fmt: skip
def test_bad_starts_are_refused(options, match):
    env = gym.make(LINEAR)
    with pytest.raises(ValueError, match=match):
        env.reset(options=options)


def test_a_periodic_task_starts_in_its_one_phase_only():
    env = gym.make("vsa_envs/PendulumTrack-v0")
    with pytest.raises(ValueError, match=r"in \[0, 1\)"):
        env.reset(options={"phase": 1})
    env.reset(options={"time": 0.5})  # a start along the reference
    assert env.unwrapped.step_index == round(0.5 / env.unwrapped.dt)
