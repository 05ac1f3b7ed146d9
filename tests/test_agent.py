"""OCAgent: SB3's predict contract, evaluate_policy, plan vs env cost, feedback vs open loop, save/load."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from planners.agent import _TUPLE_ERROR, OCAgent, Plan
from vsa_envs.models import Pendulum
from vsa_envs.primitives import PeriodicPrimitive
from vsa_envs.tasks import PeriodicTrackingTask


# ---------------------------------------------------------------------------- contract, no env
def _synthetic_agent(mode: str = "closed_loop") -> OCAgent:
    """An agent with a hand-made plan: u_opt[k] = k / N, L = [-1, -2], x_opt = 0 (scale 5 N m)."""
    task = PeriodicTrackingTask(PeriodicPrimitive.sine(0.5, 3.0), Q=[1000, 1000], R=[[0.1]], state_dim=2, dt=0.01)
    n_steps = task.n_steps
    plan = Plan(
        t=np.arange(n_steps + 1) * task.dt,
        x=np.zeros((n_steps + 1, 2)),
        u=(np.arange(n_steps, dtype=float) / n_steps)[:, None],
        L=np.tile(np.array([[[-1.0, -2.0]]]), (n_steps, 1, 1)),
        cost=1.0,
    )
    return OCAgent(Pendulum(), task, plan, obs_dim=6, action_offset=np.zeros(1), action_gain=np.full(1, 0.2), mode=mode)


def _obs(agent: OCAgent, x, step: int) -> np.ndarray:
    t = step * agent.dt
    ph = agent.task.reference.phase(t)
    y = agent.task.x_ref(t)
    return np.array([*x, np.sin(ph), np.cos(ph), *y], dtype=np.float32)


def test_predict_shapes_single_and_batched():
    agent = _synthetic_agent()
    obs = _obs(agent, [0.1, 0.0], 0)
    a, state = agent.predict(obs)
    assert a.shape == (1,) and a.dtype == np.float32
    assert state.shape == (1,) and state[0] == 1
    batch = np.stack([obs, obs, obs])
    a, state = agent.predict(batch, state=np.array([0, 5, 9]), episode_start=np.zeros(3, bool))
    assert a.shape == (3, 1)
    np.testing.assert_array_equal(state, [1, 6, 10])


def test_predict_follows_eq10_and_state_reset():
    agent = _synthetic_agent()
    x = np.array([0.01, -0.02])
    obs = np.stack([_obs(agent, x, 7)] * 2)
    a, state = agent.predict(obs, state=np.array([7, 7]), episode_start=np.array([False, True]))
    n = agent.plan.n_steps
    u_expected = np.array([7 / n, 0.0]) + (-1.0 * x[0] - 2.0 * x[1])  # eq. (10)
    np.testing.assert_allclose(a[:, 0], 0.2 * u_expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(state, [8, 1])


def test_open_loop_ignores_state():
    agent = _synthetic_agent("open_loop")
    a1, _ = agent.predict(_obs(agent, [0.3, 0.3], 4), state=np.array([4]))
    a2, _ = agent.predict(_obs(agent, [-0.3, 0.0], 4), state=np.array([4]))
    np.testing.assert_allclose(a1, a2)


def test_state_none_reads_the_phase():
    agent = _synthetic_agent("open_loop")
    for step in (0, 13, 150):
        _, state = agent.predict(_obs(agent, [0.0, 0.0], step))
        assert state[0] == step + 1


def test_actions_are_clipped():
    agent = _synthetic_agent()
    a, _ = agent.predict(np.stack([_obs(agent, [50.0, 50.0], 3), _obs(agent, [-50.0, -50.0], 3)]))
    np.testing.assert_array_equal(a[:, 0], [-1.0, 1.0])


def test_tuple_observation_error_matches_sb3():
    agent = _synthetic_agent()
    obs = _obs(agent, [0.0, 0.0], 0)
    with pytest.raises(ValueError) as ours:
        agent.predict((obs, {}))
    assert str(ours.value) == _TUPLE_ERROR
    sb3 = pytest.importorskip("stable_baselines3")
    import gymnasium as gym

    policy = sb3.PPO("MlpPolicy", _BoxEnv(gym), device="cpu", n_steps=8, batch_size=8).policy
    with pytest.raises(ValueError) as theirs:
        policy.predict((np.zeros(6, np.float32), {}))
    assert str(theirs.value) == str(ours.value)


def _BoxEnv(gym):
    class _E(gym.Env):
        observation_space = gym.spaces.Box(-1, 1, (6,), np.float32)
        action_space = gym.spaces.Box(-1, 1, (1,), np.float32)

    return _E()


def test_save_load_roundtrip_without_pickle(tmp_path):
    agent = _synthetic_agent()
    path = tmp_path / "plan.npz"
    agent.save(path)
    with np.load(path, allow_pickle=False) as data:
        assert {"t", "x", "u", "L", "cost", "meta"} <= set(data.files)

    class _Env:  # the bits of an env that load() reads
        pass

    env = _Env()
    env.unwrapped = env
    env.model, env.task = agent.model, agent.task
    env.observation_space = gym.spaces.Box(-np.inf, np.inf, (agent.obs_dim,))
    loaded = OCAgent.load(path, env)
    obs = np.stack([_obs(agent, [0.05, -0.1], k) for k in (0, 17)])
    st = np.array([0, 17])
    np.testing.assert_array_equal(agent.predict(obs, st)[0], loaded.predict(obs, st)[0])
    assert loaded.mode == "closed_loop" and loaded.plan.cost == agent.plan.cost


# ---------------------------------------------------------------------------- on the envs
ENV_IDS = ("vsa_envs/PendulumTrack-v0", "vsa_envs/PendulumVSA-v0")


def _make(env_id):
    import gymnasium as gym

    import vsa_envs  # noqa: F401

    try:
        import vsa_envs.registration  # noqa: F401
    except ImportError:
        pass
    if env_id not in gym.registry:
        pytest.skip(f"{env_id} not registered")
    pytest.importorskip("planners.ilqr")
    return gym.make(env_id)


_AGENTS: dict[str, OCAgent] = {}


def _agent_for(env_id, env, mode="closed_loop"):
    """One plan per env id for the whole module (planning is the slow part)."""
    if env_id not in _AGENTS:
        _AGENTS[env_id] = OCAgent.from_env(env)
    a = _AGENTS[env_id]
    return OCAgent(
        a.model,
        a.task,
        a.plan,
        obs_dim=a.obs_dim,
        action_offset=a.action_offset,
        action_gain=a.action_gain,
        mode=mode,
        replan_every=10 if mode == "receding_horizon" else None,
    )


def _episode_cost(env, agent, x0=None, seed=0):
    options = None if x0 is None else {"state": x0}
    obs, _ = env.reset(seed=seed, options=options)
    state, start, ret, done = None, np.ones(1, bool), 0.0, False
    while not done:
        action, state = agent.predict(obs[None], state=state, episode_start=start)
        start = np.zeros(1, bool)
        obs, r, term, trunc, _ = env.step(action[0])
        ret += r
        done = term or trunc
    return -ret


#: |J_env - J_plan| / J_plan of the closed loop from the plan's start, 10x what is measured: 8.3e-9 (Track) and
#: 2.1e-6 (VSA: the float32 observations of the stiffness k ~ 20-30 N m/rad feed the feedback law)
CLOSED_LOOP_REL = {"vsa_envs/PendulumTrack-v0": 1e-7, "vsa_envs/PendulumVSA-v0": 2e-5}


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_closed_loop_env_cost_matches_planned_cost(env_id):
    env = _make(env_id)
    agent = _agent_for(env_id, env)
    j_env = _episode_cost(env, agent, x0=agent.plan.x[0])
    assert j_env == pytest.approx(agent.plan.cost, rel=CLOSED_LOOP_REL[env_id])


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_evaluate_policy_single_env_and_vecenv(env_id):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    env = _make(env_id)
    agent = _agent_for(env_id, env)
    mean, _ = evaluate_policy(agent, env, n_eval_episodes=2, warn=False)
    venv = make_vec_env(env_id, n_envs=2, seed=0)
    vmean, _ = evaluate_policy(agent, venv, n_eval_episodes=4, warn=False)
    zero = -evaluate_policy(_ZeroPolicy(env), env, n_eval_episodes=2, warn=False)[0]
    assert -mean < zero and -vmean < zero


class _ZeroPolicy:
    def __init__(self, env):
        base = env.unwrapped
        self.a = np.asarray(base.control_to_action(np.zeros(base.model.control_dim)), np.float32)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.tile(self.a, (len(obs), 1)), None


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_feedback_beats_open_loop_under_a_push(env_id):
    from vsa_envs.wrappers import ImpulsePush

    env = _make(env_id)
    agent = _agent_for(env_id, env)
    inertia = env.unwrapped.model.params.inertia
    pushed = ImpulsePush(env, torque=0.5 * inertia / 0.05, time=0.3, duration=0.05)
    x0 = agent.plan.x[0]
    j_closed = _episode_cost(pushed, agent, x0)
    j_open = _episode_cost(pushed, _agent_for(env_id, env, "open_loop"), x0)
    assert j_closed < 0.5 * j_open


def test_receding_horizon_replans_from_the_measured_state():
    env = _make(ENV_IDS[0])
    agent = _agent_for(ENV_IDS[0], env, "receding_horizon")
    x0 = agent.plan.x[0] + np.array([0.1, -0.2])
    j_rh = _episode_cost(env, agent, x0)
    assert agent.n_replans >= agent.plan.n_steps // agent.replan_every
    j_closed = _episode_cost(env, _agent_for(ENV_IDS[0], env), x0)
    assert j_rh <= 1.05 * j_closed


def test_frequency_optimised_agent_tracks_on_an_env_at_its_omega():
    """Paper 1 Sec. III-A-1: omega from 1.0 to near the natural frequency (3.083 in the paper)."""
    import gymnasium as gym

    env = _make(ENV_IDS[0])
    agent = OCAgent.from_env(env, optimize_frequency=True)
    assert agent.omega == pytest.approx(3.083, rel=0.02)
    at_omega = gym.make(ENV_IDS[0], omega=agent.omega)
    # measured |J_env - J_plan| / J_plan = 8.1e-8
    assert _episode_cost(at_omega, agent, x0=agent.plan.x[0]) == pytest.approx(agent.plan.cost, rel=1e-6)
    assert agent.plan.cost < 0.01 * _AGENTS.get(ENV_IDS[0], OCAgent.from_env(env)).plan.cost


def test_stiffness_profile_of_the_vsa_agent():
    """Paper 1 Sec. III-A-2: k from 20 moves towards omega^2 - g = 29.7 (2 pi rad/s reference)."""
    env = _make(ENV_IDS[1])
    agent = OCAgent.from_env(env, optimize_stiffness=True)
    k = agent.stiffness_schedule
    assert k[0] == pytest.approx(20.0) and 27.0 < k[len(k) // 2] < 33.0
    with pytest.raises(ValueError):
        OCAgent.from_env(_make(ENV_IDS[0]), optimize_stiffness=True)


# ---------------------------------------------------------------------------- a repeating cycle (hop after hop)
def _hopper_cycle_agent(layout_phase: bool = True, n_hops: int = 3) -> OCAgent:
    """A hand-made one-hop plan (flight 410 steps, stance 77; ``u1[k] = k``, ``L = 0`` but ``L[k, 1, 1] = 1``)
    on the hopper task of ``n_hops`` hops (``cycle = 2``); observation ``[x (10), mode one-hot (2), phase,
    phase_time, time]`` (without the phase feature if not ``layout_phase``)."""
    from vsa_envs.envs.base import ObservationLayout
    from vsa_envs.envs.hopper import hopper_task
    from vsa_envs.models.hopper import VSAHopper

    model = VSAHopper()
    task = hopper_task(model, n_hops=n_hops, x0=np.r_[0.0, 0.75, np.zeros(8)])
    n1, n = task.phase_steps[0], sum(task.phase_steps[:2])
    u = np.zeros((n, 4))
    u[:, 0] = np.arange(n)
    L = np.zeros((n, 4, 10))
    L[:, 1, 1] = 1.0
    plan = Plan(t=np.arange(n + 1) * task.dt, x=np.zeros((n + 1, 10)), u=u, L=L, cost=1.0,
                phase_starts=np.array([0, n1, n]), phase_modes=np.array([0, 1]))  # fmt: skip
    if layout_phase:
        layout, d = ObservationLayout(tuple(range(10)), (10, 11), phase=12, phase_time=13), 15
    else:
        layout, d = ObservationLayout(tuple(range(10)), (10, 11), phase_time=12), 14
    return OCAgent(model, task, plan, obs_dim=d, action_offset=np.zeros(4), action_gain=np.ones(4), layout=layout)


def _hop_obs(agent: OCAgent, phase: int, phase_time: float, y: float = 0.0) -> np.ndarray:
    mode = agent.task.phases[phase].mode
    x = np.zeros(10)
    x[1] = y
    feats = [phase, phase_time, 0.0] if agent.layout.phase is not None else [phase_time, 0.0]
    return np.array([*x, mode == 0, mode == 1, *feats], dtype=np.float32)


def test_cyclic_task_runs_the_one_cycle_plan_hop_after_hop():
    agent = _hopper_cycle_agent()
    assert agent.cycle == 2 and agent.plan.n_phases == 2 and agent.task.n_phases == 6
    n1, n = int(agent.plan.phase_starts[1]), agent.plan.n_steps
    gain = np.full(4, 1e-3)
    agent.action_gain = gain  # u1 = k would clip at 1: read the plan index back through a small gain
    cases = [  # (env phase, phase time) -> plan index
        (0, 0.0, 0), (0, 0.2, 200), (1, 0.0, n1), (1, 0.05, n1 + 50),
        (2, 0.0, 0), (2, 0.3, 300), (3, 0.01, n1 + 10), (4, 0.1, 100), (5, 0.076, n - 1),
        (2, 0.45, n1 - 1),  # a flight longer than planned holds the flight's last control and gain
        (5, 0.2, n - 1),  # a stance longer than planned holds the plan's last
    ]  # fmt: skip
    obs = np.stack([_hop_obs(agent, j, t, y=0.5) for j, t, _ in cases])
    a, state = agent.predict(obs)
    np.testing.assert_allclose(a[:, 0] / gain[0], [k for *_, k in cases], atol=0.05)
    np.testing.assert_allclose(a[:, 1] / gain[1], 0.5, rtol=1e-6)  # the gain acts in every hop
    np.testing.assert_array_equal(state, [j for j, *_ in cases])  # the env's phase, not modulo the cycle


def test_cyclic_task_tracks_the_phase_by_mode_across_cycles():
    """Without the phase feature the agent finds the phase from its mode, the previous phase and the task."""
    agent = _hopper_cycle_agent(layout_phase=False)
    agent.action_gain = np.full(4, 1e-3)
    n1 = int(agent.plan.phase_starts[1])
    # stance of hop 1 (phase 1) seen, then a flight: phase 2 (plan phase 0), then its stance: phase 3
    a, state = agent.predict(_hop_obs(agent, 2, 0.1), state=np.array([1]))
    assert state[0] == 2 and a[0] == pytest.approx(1e-3 * 100, abs=1e-6)
    a, state = agent.predict(_hop_obs(agent, 3, 0.02), state=state)
    assert state[0] == 3 and a[0] == pytest.approx(1e-3 * (n1 + 20), abs=1e-6)
    _, state = agent.predict(_hop_obs(agent, 3, 0.02), state=np.array([3]), episode_start=np.array([True]))
    assert state[0] == 1  # a new episode tracks from phase 0


def test_plan_neither_the_task_nor_one_cycle_is_refused():
    agent = _hopper_cycle_agent()
    p = agent.plan
    flight_only = Plan(t=p.t[:411], x=p.x[:411], u=p.u[:410], L=p.L[:410], cost=1.0)
    with pytest.raises(ValueError, match="one cycle"):
        OCAgent(agent.model, agent.task, flight_only, obs_dim=15, action_offset=np.zeros(4),
                action_gain=np.ones(4), layout=agent.layout)  # fmt: skip


class _CyclicEnv:
    """The bits of an env that ``from_env`` and ``load`` read: the hopper on a 4-hop task."""

    def __init__(self):
        from vsa_envs.envs.base import ObservationLayout
        from vsa_envs.envs.hopper import hopper_task
        from vsa_envs.models.hopper import VSAHopper

        self.unwrapped = self
        self.model = VSAHopper()
        self.task = hopper_task(self.model, n_hops=4)
        self.observation_layout = ObservationLayout(tuple(range(10)), (10, 11), phase=12, phase_time=13)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (15,))
        lo, hi = np.array(self.model.params.u_low), np.array(self.model.params.u_high)
        self._mid, self._half = (hi + lo) / 2, (hi - lo) / 2

    def control_to_action(self, u):
        return (np.asarray(u) - self._mid) / self._half


def test_from_env_plans_one_cycle_of_a_repeating_task(tmp_path):
    env = _CyclicEnv()
    n = sum(env.task.phase_steps[:2])
    agent = OCAgent.from_env(env, u_init=np.tile(env.model.params.u_nominal, (n, 1)))
    assert agent.cycle == 2 and agent.plan.n_phases == 2 and agent.plan.n_steps == n == 487
    assert agent.plan.converged and agent.plan.cost == pytest.approx(0.014390, rel=1e-3)  # measured
    assert "cycle=2" in repr(agent) and agent.with_mode("open_loop").cycle == 2
    path = tmp_path / "hop.npz"
    agent.save(path)
    loaded = OCAgent.load(path, env)
    assert loaded.cycle == 2
    x = agent.plan.x[100] + 1e-3
    obs = np.stack([np.r_[x, 1, 0, j, 0.1, 0.0] for j in (0, 2, 6)]).astype(np.float32)
    a, _ = loaded.predict(obs)
    np.testing.assert_array_equal(a, agent.predict(obs)[0])
    np.testing.assert_array_equal(a[1], a[0])  # hop 2 and hop 4 fly the plan of hop 1
    np.testing.assert_array_equal(a[2], a[0])


def test_from_env_without_a_recipe_is_the_planner_alone():
    """``recipe=None``: one solve from zero controls, neither the env's recipe nor its shipped plan (issue 19 item 1):
    on the MACCEPA brachiator the start is the stationary hanging rest, reported as such (item 2)."""
    agent = OCAgent.from_env(gym.make("vsa_envs/BrachiationVSA-v0"), recipe=None)
    assert agent.plan_source == "solve" and agent.plan_key is None
    assert agent.plan.status == "stationary" and not agent.plan.converged
    shipped = OCAgent.from_env(gym.make("vsa_envs/BrachiationVSA-v0"))
    assert shipped.plan_source == "shipped" and shipped.plan.converged
