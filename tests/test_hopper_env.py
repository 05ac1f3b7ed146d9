"""The VSA hopper env (paper 2 Sec. IV-C): the passive gait as the exact case, hop by hop.

References independent of the env code: :func:`vsa_envs.models.hopper.passive_gait` (a scipy DOP853 event
integration at tolerance 1e-12) for the event times, the task's cost terms evaluated by hand for the rewards,
``impulse / M_total`` for the pushes, the env's own single instances through Gymnasium's ``SyncVectorEnv`` for the
native vector env. The every-id checks (spec round trip, step before reset, ...) are in test_hybrid_env.py.
"""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

import vsa_envs  # noqa: F401
from vsa_envs.envs.hopper import PAPER2_PUSHES, HopperVSAEnv
from vsa_envs.models.hopper import STANCE

ID = "vsa_envs/HopperVSA-v0"


@pytest.fixture(autouse=True)
def _headless(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("SDL_AUDIODRIVER", "dummy")


def _episode(env, policy, max_steps=10**6, **reset):
    """One episode: (return, infos)."""
    env.reset(**reset)
    ret, infos = 0.0, []
    for k in range(max_steps):
        _, r, term, trunc, info = env.step(policy(env.unwrapped, k))
        ret += r
        infos.append(info)
        if term or trunc:
            break
    return ret, infos


def _passive(env, k):
    return env.passive_action


def _pull_before_liftoff(env, k):
    """Passive, but the leg force at -200 N once the leg has nearly extended in the first stance."""
    a = env.passive_action.copy()
    if env.mode == STANCE and env.state[4] > 0.745 and env.state[9] > 0:
        a[1] = -1.0
    return a


def test_env_checkers_and_spaces() -> None:
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(ID, n_hops=2).unwrapped)
        env = gym.make(ID, n_hops=2)  # the passive checker
        env.reset(seed=0)
        env.step(env.action_space.sample())
    base = env.unwrapped
    assert env.spec.max_episode_steps == 50_000 and base.n_hops == 2 and base.dt == 0.001
    assert gym.make(ID).unwrapped.n_hops == 100 and gym.make(ID).unwrapped.task.n_phases == 200
    assert env.action_space.shape == (4,) and env.observation_space.shape == (21,)
    lay, names = base.observation_layout, base.observation_names
    assert lay.state == tuple(range(10)) and lay.mode == (16, 17)
    assert names[lay.phase] == "phase" and names[lay.phase_time] == "phase_time" and names[-1] == "time"
    obs, _ = env.reset(seed=0)
    x = base.state
    np.testing.assert_allclose(obs[:10], x, rtol=1e-6)
    np.testing.assert_allclose(obs[10:14], [np.sin(x[2]), np.cos(x[2]), np.sin(x[3]), np.cos(x[3])], atol=1e-6)
    np.testing.assert_allclose(obs[14:16], base.model.touchdown_outputs(x), atol=1e-6)  # foot height 0, mu 0
    np.testing.assert_array_equal(obs[16:], [1, 0, 0, 0, 0])
    np.testing.assert_array_equal(x, base.gait.x0)


def test_action_mapping_hits_the_command_limits() -> None:
    base = gym.make(ID, n_hops=1).unwrapped
    p = base.model.params
    np.testing.assert_allclose(base.action_to_control(-np.ones(4)), p.u_low)
    np.testing.assert_allclose(base.action_to_control(np.ones(4)), p.u_high)
    np.testing.assert_allclose(base.action_to_control(5 * np.ones(4)), p.u_high)  # clipped
    u = base.action_to_control(np.random.default_rng(0).uniform(-3, 3, (100, 4)))
    assert (u[:, 2:] >= 0).all() and base.model.stiffness_ok(u).all()  # no negative stiffness
    np.testing.assert_allclose(base.action_to_control(base.passive_action), base.passive_control, rtol=1e-15)


def test_seeding_is_deterministic() -> None:
    kw = {"n_hops": 1, "param_ranges": {"M": (11.5, 12.5)}}
    runs = []
    for _ in range(2):
        env = gym.make(ID, **kw)
        rng = np.random.default_rng(3)
        ret, infos = _episode(env, lambda e, k: np.clip(e.passive_action + rng.normal(0, 0.05, 4), -1, 1), seed=7)
        runs.append((ret, len(infos), env.unwrapped.state, env.unwrapped.model.params.M))
    assert runs[0][:2] == runs[1][:2] and runs[0][3] == runs[1][3] != 12.0
    np.testing.assert_array_equal(runs[0][2], runs[1][2])


def test_passive_gait_hops_at_the_gaits_times_with_zero_mu() -> None:
    """The passive command from the gait's lift-off state: every touchdown and lift-off at the times of
    ``passive_gait``'s stride (measured: within 2e-10 s over 3 hops; the gait is unstable, the error grows to 3 ms
    at the 100th hop of the default, which completes), ``mu`` at touchdown ~1e-9 m/s, success at the last lift-off."""
    env = gym.make(ID, n_hops=3)
    base = env.unwrapped
    gait = base.gait
    ret, infos = _episode(env, _passive)
    assert infos[-1]["success"] and infos[-1]["hops"] == 3 and "failure" not in infos[-1]
    events = [e for i in infos for e in i["events"]]
    assert [e.name for e in events] == ["touchdown", "liftoff"] * 3
    expected = [k * gait.period + (gait.t_flight if j == 0 else gait.period) for k in range(3) for j in range(2)]
    np.testing.assert_allclose([e.time for e in events], expected, rtol=0, atol=1e-9)
    mus = [i["mu"] for i in infos if "mu" in i]
    assert len(mus) == 3 and max(map(abs, mus)) < 1e-8
    assert [i["hops"] for i in infos if i["events"]] == [0, 1, 1, 2, 2, 3]
    assert 0 < -ret < 0.04 * 3  # the stiffness commands' control cost, ~0.033 a hop


def test_reward_of_a_hop_is_minus_the_task_cost_terms() -> None:
    """Sum of rewards up to the first lift-off == -(sum u^T R u dt + Psi(x(T1-)) + periodicity(x(Tf-))), from the
    task's weights evaluated by hand; the last hop's running cost stops at the final lift-off."""
    env = gym.make(ID, n_hops=2)
    base, task = env.unwrapped, env.unwrapped.task
    rng = np.random.default_rng(1)
    actions = [np.clip(base.passive_action + rng.normal(0, 0.01, 4), -1, 1) for _ in range(1100)]
    ret, infos = _episode(env, lambda e, k: actions[k])
    assert infos[-1]["success"]
    R = np.diag([1e-2, 1e-5, 1e-4, 1e-10])
    Q1 = (1e4, 10.0)
    Qf = np.diag([0.0, 100, 100, 100, 0, 10, 10, 10, 10, 0])
    x0, dt = base.gait.x0, base.dt
    model = base.model
    k_lo = [k for k, i in enumerate(infos) if any(e.name == "liftoff" for e in i["events"])]
    costs, start = [], 0
    for n, k in enumerate(k_lo):
        running = [base.action_to_control(actions[j]) @ R @ base.action_to_control(actions[j]) * dt
                   for j in range(start, k + 1)]  # fmt: skip
        evs = [e for i in infos[start : k + 1] for e in i["events"]]
        td, lo = evs
        if n == len(k_lo) - 1:  # the final lift-off: the step's running cost up to the event only
            running[-1] *= (lo.time - k * dt) / dt
        y, mu = model.touchdown_outputs(td.state_before)
        dx = lo.state_before - x0
        costs.append(sum(running) + Q1[0] * y**2 + Q1[1] * mu**2 + dx @ Qf @ dx)
        assert sum(i["cost"] for i in infos[start : k + 1]) == pytest.approx(costs[-1], rel=1e-9)
        start = k + 1
    assert ret == pytest.approx(-sum(costs), rel=1e-9)
    assert task.terminal_cost.cost(lo.state_before) == pytest.approx(dx @ Qf @ dx, rel=1e-12)


def test_a_fall_terminates_and_never_pays() -> None:
    base = gym.make(ID, n_hops=3).unwrapped
    passive, _ = _episode(base, _passive)
    # max hip torque: the leg swings out in the first flight
    ret, infos = _episode(base, lambda e, k: np.r_[1.0, e.passive_action[1:]])
    assert infos[-1]["failure"] == "leg_angle_out_of_range" and not infos[-1]["success"]
    assert infos[-1]["hops"] == 0 and ret < passive - 100
    # pulling the leg off the ground just before lift-off: near x0, so the task's failure cost alone is ~0.2
    ret, infos = _episode(base, _pull_before_liftoff)
    assert infos[-1]["failure"] == "negative_normal_force"
    last = infos[-1]
    missed = base.n_goal_events - last["phase"]  # the stance's lift-off and the 2 hops after it: 5 events
    assert base.n_goal_events == 6 and missed == 5
    charge = base.miss_cost * missed + base.failure_rate * (base.task.horizon - last["time"])
    assert last["cost_failure"] == pytest.approx(charge, rel=1e-12) and ret < passive - 1000
    free = gym.make(ID, n_hops=3, miss_cost=0.0, failure_rate=0.0).unwrapped
    ret0, infos0 = _episode(free, _pull_before_liftoff)
    assert infos0[-1]["cost_failure"] == 0.0
    assert ret == pytest.approx(ret0 - charge, rel=1e-12) and ret0 > 2 * passive  # the cost it stops
    # the mid-range command: the first touchdown does not move the hip towards the foot
    ret, infos = _episode(base, lambda e, k: np.zeros(4))
    assert infos[-1]["failure"] == "degenerate_touchdown" and infos[-1]["hops"] == 1 and ret < passive


def test_push_changes_the_forward_speed_by_impulse_over_total_mass() -> None:
    """In flight with ``d = 0``, ``x'' = F / M_t`` exactly: a pulse overlapping steps in part (off the grid) and
    paper 2's +150 N at 1 s (on the grid, in the second flight) change ``x'`` by ``F * duration / M_t``."""
    M_t = HopperVSAEnv(n_hops=1).push_inertia
    assert M_t == pytest.approx(13.5)
    for schedule, n_steps in ((((0.0105, 100.0, 0.0102),), 30), (PAPER2_PUSHES, 1060)):
        pushed, free = gym.make(ID, n_hops=3, push_schedule=schedule), gym.make(ID, n_hops=3)
        _episode(pushed, _passive, max_steps=n_steps)
        _episode(free, _passive, max_steps=n_steps)
        assert pushed.unwrapped.mode == free.unwrapped.mode == 0
        dv = pushed.unwrapped.state - free.unwrapped.state
        t0, F, d = schedule[0]
        assert dv[5] == pytest.approx(F * d / M_t, rel=1e-9)
        np.testing.assert_allclose(dv[6:], 0.0, atol=1e-9)
    np.testing.assert_allclose(HopperVSAEnv(n_hops=1, push_schedule=PAPER2_PUSHES).push_at([0.999, 1.0, 1.049, 1.05]),
                               [0.0, 150.0, 150.0, 0.0], atol=1e-9)  # fmt: skip


def test_native_vector_env_equals_sync_vector_env() -> None:
    """Sub-env 0 hops passively (touchdowns, lift-offs, success, autoreset), the others act at random about the
    passive command (failures of several kinds, autoresets), with randomised masses and paper 2's pushes."""
    kw = {"n_hops": 1, "param_ranges": {"M": (11.8, 12.2)}, "push_schedule": ((0.3, 80.0, 0.05),)}
    B = 3
    native = gym.make_vec(ID, num_envs=B, vectorization_mode="vector_entry_point", **kw)
    sync = gym.make_vec(ID, num_envs=B, vectorization_mode="sync", **kw)
    o_n, _ = native.reset(seed=[4, None, 6])
    o_s, _ = sync.reset(seed=[4, None, 6])
    o_n, _ = native.reset(seed=1)
    o_s, _ = sync.reset(seed=1)
    np.testing.assert_array_equal(o_n, o_s)
    rng = np.random.default_rng(0)
    passive = native.unwrapped.template.passive_action
    failures, keys = set(), set()
    for _ in range(650):
        a = np.clip(passive + rng.normal(0, 0.3, size=(B, 4)), -1, 1)
        a[0] = passive
        out_n, out_s = native.step(a), sync.step(a)
        np.testing.assert_allclose(out_n[0], out_s[0], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(out_n[1], out_s[1], rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(out_n[2], out_s[2])
        np.testing.assert_array_equal(out_n[3], out_s[3])
        info_n, info_s = out_n[4], out_s[4]
        assert sorted(info_n) == sorted(info_s)
        keys |= set(info_s)
        for key, v_s in info_s.items():
            v_n = info_n[key]
            assert v_n.dtype == v_s.dtype and v_n.shape == v_s.shape, key
            if key == "events":
                for e_n, e_s in zip(v_n, v_s, strict=True):
                    assert [e.name for e in e_n or []] == [e.name for e in e_s or []]
                    np.testing.assert_allclose([e.time for e in e_n or []], [e.time for e in e_s or []], rtol=1e-9)
            elif v_s.dtype == object:
                assert list(v_n) == list(v_s), key
                if key == "failure":
                    failures |= {f for f in v_s if f}
            else:
                np.testing.assert_allclose(v_n, v_s, rtol=1e-9, atol=1e-12, err_msg=key)
    assert {"hops", "mu", "success", "failure"} <= keys and "negative_normal_force" in failures, failures


def test_time_based_switching_runs_at_the_schedule() -> None:
    env = gym.make(ID, n_hops=2, switching="time")
    ret, infos = _episode(env, _passive)
    events = [e for i in infos for e in i["events"]]
    assert infos[-1]["success"] and infos[-1]["hops"] == 2 and len(infos) == 974
    np.testing.assert_allclose([e.time for e in events], [0.41, 0.487, 0.897], atol=1e-12)
    assert [e.name for e in events] == ["touchdown", "liftoff", "touchdown"]  # the last stance ends by time


def test_pickle_and_render() -> None:
    env = gym.make(ID, n_hops=2, render_mode="rgb_array")
    env.reset(seed=0)
    base = env.unwrapped
    for _ in range(420):  # into the first stance
        env.step(base.passive_action)
    frame = env.render()
    assert frame.shape == (500, 500, 3) and frame.dtype == np.uint8 and frame.std() > 0
    clone = pickle.loads(pickle.dumps(env))
    np.testing.assert_array_equal(clone.render(), frame)
    for _ in range(100):
        a = env.step(base.passive_action)
        b = clone.step(base.passive_action)
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1] and clone.unwrapped.hops == base.hops == 1
    vec = gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point", render_mode="rgb_array", n_hops=1)
    vec.reset(seed=0)
    frames = vec.render()
    assert len(frames) == 2 and frames[0].shape == (500, 500, 3)
