"""Benchmark the hybrid iLQR: time per iteration and per solve against Crocoddyl, the receding-horizon agent's
real-time factor, and the first call; issue 11's goals printed with met / not met.

Problems:

* ``pendulum``: paper 1's tracking task at ``omega = 2 pi / 2.04`` (one period of 2.04 s in N = 204
  steps of 0.01 s, ``y = 0.5 sin(omega t)``, ``Q = diag(1000, 1000)``, ``R = 0.1``, ``x0 = x_ref(0)``,
  ``u_init = 0``): the anchor problem;
* ``table1``: paper 2's complete linear switching problem (3 phases, jumps, via-points,
  T = (1, 2, 3), 100 steps per phase);
* ``brachiation 4 swings``: paper 2's complete MACCEPA brachiation problem (``BrachiationVSA-v0``'s task:
  swing-up and three swings, grasp jumps, via-points, at the paper's times, dt = 0.01 s, N = 423) from the
  pumping start of :func:`planners.initial_guess.pumping_controls` (the reproduction's and vsa-compare's),
  with the servo command box; the solve is ``ILQROptions()``'s (200 iterations at most), as vsa-compare
  plans it (``--fast``: 10 iterations, per iteration only);
* ``hopper cycle``: paper 2's one hopping cycle (flight, touchdown impact, stance; ``hopper_task``, dt = 1 ms,
  N = 487) from the passive gait's command, with the command box.

Per solve: the median (and best) time of ``planners.solve`` over repeats; per iteration: that divided by
the iterations, and the steady-state iteration alone (quadratize + backward pass + line-search rollout at
alpha = 1 + cost, from the solve's initial guess, without the initial rollout).

Crocoddyl (the anchor, measured in this run when ``crocoddyl`` is installed, ``pip install -e ".[bench]"``):
the same pendulum problem built from Crocoddyl's own C++ pieces, so that nothing of it runs in Python: a
pinocchio model of the pendulum (one revolute joint, a point mass ``m`` at ``l``, gravity ``g``: the
package's ``PendulumParams``), ``DifferentialActionModelFreeFwdDynamics`` (pinocchio's ABA) with
``ActuationModelFull``, per node a ``CostModelSum`` of ``ResidualModelState`` (reference ``x_ref(k dt)``,
weights ``2 Q``) and ``ResidualModelControl`` (weights ``2 R``; Crocoddyl's quadratic activation is ``0.5 r' W
r``), ``IntegratedActionModelEuler`` (``dt = 0.01``; the running cost times dt, as ours) and a cost-free
terminal node (``P_T = 0``), solved by ``SolverFDDP`` on one thread (``ShootingProblem.nthreads = 1``,
``OMP_NUM_THREADS=1`` unless set) from the rollout of ``u = 0`` (a feasible start, like ours), up to 200
iterations. Two differences, both stated in the output: pinocchio's ABA has no joint friction, so Crocoddyl's
pendulum has ``d = 0`` (ours ``d = 0.01``: one multiply-add per step, the same work), and Crocoddyl's Euler is
semi-implicit (``v' = v + a dt, q' = q + v' dt``; ours explicit), so the optimal J differ slightly (both are
printed). Before timing, Crocoddyl's accelerations are checked against the package's model at a few states
(a Crocoddyl wheel built against another pinocchio computes garbage; then no Crocoddyl figure is given, with
the reason). The same problem with ``IntegratedActionModelRK`` (RK4) is timed too, for reference (its cost is
integrated over the RK stages with the node's reference, so its J is not ours).

Receding horizon: the OC agent as ``vsa-compare`` runs it (``baselines.compare.make_agents``, ``oc_rh``: a
re-plan every 20 steps from the measured state, 10 warm-started iterations) over one nominal episode of
each env (``reset(seed=0)``); the re-plan time per control step is the agent's ``predict`` time (re-plans
included) over the steps, and the real-time factor is the control dt over it. The agent re-plans periodic
tasks only: on the multi-phase envs the row says "not applicable".

First call: ``scripts/bench_first_call.py``'s planner target: a fresh interpreter with an empty numba cache
(compile), then one with that cache filled (load).

Clock: this process's CPU time (``--clock wall`` for wall-clock time), so that other work sharing the cores
counts less; the first call is timed on the child interpreters' CPU clocks. Best-of-repeats figures are the
least disturbed; the goals compare best with best.

Goals (issue 20, which tightened issue 11's): ``planners.solve`` per iteration on the N = 204 pendulum at most
0.7x Crocoddyl's FDDP with the same integrator (Euler and RK4); the brachiation and the hopper per iteration and per
solve reported; the receding-horizon agent at least 20x real time on the pendulums and 1x on the others; the first
solve in a fresh interpreter (import + solve) under 10 s with an empty numba cache and under 1 s with it filled.

Issue 20's robot rows: each robot solved with the Newton rollout (``ILQROptions(rollout="parallel")``) and with the
compiled one (the default, :mod:`planners._rollout`), the process time per iteration against the goals
(four swings <= 20 ms, hopper cycle <= 10 ms); ``--robots`` runs only these (``--robots --fast``: a few minutes).

Run ``python scripts/bench_planners.py [--fast] [--robots] [--clock process|wall] [--json PATH] [--out DIR]
[--no-figures]``:
about 10 CPU minutes in full (3 of them the brachiation's 200-iteration solve; 15 min wall-clock on 2 shared cores),
about 1.5 min with ``--fast``; a first run also compiles the numba kernels, in this process and in the first-call
child (about 20 s each; the planners say so on stderr).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from baselines.reporting import figure_dir, figures_or_note, parser, print_table, progress, pyplot, record, write_json
from planners import ILQROptions, _kernels, multiphase_problem, solve, tracking_problem
from planners import core as ilqr_core
from planners._kernels import HAVE_NUMBA
from vsa_envs.envs.linear_switching import linear_switching_task
from vsa_envs.models import LinearSwitchingSystem, Pendulum, PendulumParams
from vsa_envs.primitives import PeriodicPrimitive
from vsa_envs.tasks import PeriodicTrackingTask

RH_GOAL_PENDULUM, RH_GOAL_OTHER = 20.0, 1.0  # issue 20 (pendulums; issue 11's 10x before): real-time factors
CROCODDYL_GOAL = 0.7  # issue 20: ours per iteration over Crocoddyl's FDDP, the same integrator
#: issue 20: process time per iLQR iteration (ms), the four-swing brachiation and the hopper cycle
ROBOT_GOALS_MS = {"brachiation 4 swings, RK4": 20.0, "hopper cycle, RK4": 10.0}
FIRST_CALL_COLD_S, FIRST_CALL_WARM_S = 10.0, 1.0  # issue 11: first solve, empty / filled numba cache
PENDULUM_IDS = ("vsa_envs/PendulumTrack-v0", "vsa_envs/PendulumVSA-v0")
CROCODDYL_MAX_ITER = 200
ANCHORS = (
    "anchor column: Crocoddyl FDDP with the same integrator on the same pendulum problem, measured in this run (same "
    "quantity, best with best, median with median)"
)
FIGURES = """figures written to --out (default outputs/bench):
  bench_planners.png    milliseconds per iLQR iteration (solve / iterations and the steady-state
                        iteration, best of the repeats) per case, Crocoddyl's FDDP (measured) among them
"""

#: the clock of every in-process timing: this process's CPU time or wall-clock time; set by ``--clock``
CLOCK = time.process_time


def _table1(integrator: str):
    """Paper 2's Table I problem at (1, 2, 3), 100 steps per phase."""
    task = linear_switching_task()
    return multiphase_problem(LinearSwitchingSystem(), task, integrator=integrator, steps_per_phase=100)


def pendulum_task() -> PeriodicTrackingTask:
    """Paper 1's tracking task at omega = 2 pi / 2.04: N = 204 steps of 0.01 s."""
    return PeriodicTrackingTask(
        PeriodicPrimitive.sine(0.5, 2 * np.pi / 2.04), Q=np.diag([1000.0, 1000.0]), R=np.array([[0.1]]), state_dim=2,
        dt=0.01,
    )  # fmt: skip


def pendulum_problem(integrator: str = "euler", params: PendulumParams | None = None):
    return tracking_problem(Pendulum(params), pendulum_task(), integrator=integrator)


def _times(fn, repeats: int) -> np.ndarray:
    out = np.empty(repeats)
    for i in range(repeats):
        t = CLOCK()
        fn()
        out[i] = CLOCK() - t
    return out


def steady_iteration(problem, options: ILQROptions, repeats: int, u_init=None) -> np.ndarray:
    """Time of one iLQR iteration (quadratize, backward pass, rollout at alpha = 1, cost) at ``u_init``
    (default zeros, clipped into the control box)."""
    fast = ilqr_core.with_cached_references(problem)
    u0 = np.zeros((problem.n_steps, problem.control_dim)) if u_init is None else np.asarray(u_init, dtype=np.float64)
    if problem.u_min is not None or problem.u_max is not None:  # inside the box (the hopper's stiffness)
        u0 = np.clip(u0, problem.u_min, problem.u_max)
    traj = ilqr_core.rollout(fast, u0, backend=options.backend)

    def one():
        d = ilqr_core.quadratize(fast, traj)
        l, L, dV, _ = ilqr_core.backward_pass(fast, traj, d, 0.0, options.regularization, None, options.backend)
        trial, _ = ilqr_core.rollout_policy(fast, traj, l, L, 1.0, method=options.rollout, backend=options.backend)
        ilqr_core.trajectory_cost(fast, trial.x, trial.x_minus, trial.u)

    one()
    return _times(one, repeats)


def brachiation_problem():
    """Paper 2's four-swing MACCEPA brachiation (the env's model and task) and its pumping start."""
    from planners.initial_guess import pumping_controls
    from vsa_envs.envs.brachiation import BrachiationVSAEnv

    env = BrachiationVSAEnv()
    model, task = env.nominal_model, env.task
    lo, hi = np.array(model.params.u_low), np.array(model.params.u_high)
    problem = multiphase_problem(model, task, integrator="rk4", u_min=lo, u_max=hi)
    u0 = pumping_controls(problem.times()[:-1], amplitude=1.0, pretension=np.pi / 2, u_min=lo, u_max=hi)
    return problem, u0


def hopper_problem():
    """Paper 2's one hopping cycle at the paper's times and the passive gait's command."""
    from vsa_envs.envs.hopper import hopper_task
    from vsa_envs.models import VSAHopper

    model = VSAHopper()
    p = model.params
    problem = multiphase_problem(model, hopper_task(model), integrator="rk4", u_min=np.array(p.u_low),
                                 u_max=np.array(p.u_high))  # fmt: skip
    return problem, np.tile(p.u_nominal, (problem.n_steps, 1))


def bench_solve(name: str, problem, options: ILQROptions, repeats: int, anchors=None, u_init=None, warmup=None):
    """Records of one case; ``anchors``: ``{quantity: anchor}``; ``warmup``: options of the untimed first
    solve (default ``options``; it compiles what the case needs)."""
    res = solve(problem, u_init, options=warmup or options)
    ts = _times(lambda: solve(problem, u_init, options=options), repeats)
    if warmup is not None:
        res = solve(problem, u_init, options=options)  # the timed solve's result (iterations, J)
    it = max(res.iterations, 1)
    st = steady_iteration(problem, options, repeats, u_init)
    s = (
        f"{problem.integrator}, N = {problem.n_steps}, backend {res.backend}, {options.rollout} rollout, "
        f"{res.iterations} iterations ({res.status}), J = {res.cost:.6g}, {repeats} repeats"
    )
    a = anchors or {}
    values = {
        "solve, median (ms)": 1e3 * np.median(ts),
        "solve, best (ms)": 1e3 * ts.min(),
        "solve / iterations, median (ms)": 1e3 * np.median(ts) / it,
        "solve / iterations, best (ms)": 1e3 * ts.min() / it,
        "steady iteration, median (ms)": 1e3 * np.median(st),
        "steady iteration, best (ms)": 1e3 * st.min(),
    }
    recs = [record(name, q, a.get(q), v, s) for q, v in values.items()]
    for r in recs:
        r.update(iterations=res.iterations, converged=bool(res.converged))
    return recs


# ---------------------------------------------------------------------------------------------- Crocoddyl
def crocoddyl_pendulum(integrator: str, repeats: int):
    """Crocoddyl's FDDP on the pendulum problem (see the module docstring): ``(records, None)``, or
    ``(None, reason)`` when it cannot be measured."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # read when Crocoddyl's OpenMP runtime loads, if it has one
    try:
        import crocoddyl
        import pinocchio
    except ImportError as exc:
        return None, f"{exc.name or 'crocoddyl'} is not installed (pip install -e \".[bench]\")"
    params = PendulumParams(damping=0.0)  # pinocchio's ABA has no joint friction
    task = pendulum_task()
    Q, R = task.running_cost.Q, np.asarray(task.R, dtype=np.float64)
    if np.count_nonzero(Q - np.diag(np.diag(Q))) or np.count_nonzero(R - np.diag(np.diag(R))):
        return None, "the task's Q or R is not diagonal (Crocoddyl's weighted quadratic activation is)"
    model = pinocchio.Model()
    joint = model.addJoint(0, pinocchio.JointModelRY(), pinocchio.SE3.Identity(), "q")
    bob = pinocchio.Inertia(params.mass, np.array([0.0, 0.0, -params.length]), np.zeros((3, 3)))  # a point mass at l
    model.appendBodyToJoint(joint, bob, pinocchio.SE3.Identity())
    gravity = model.gravity
    gravity.linear = np.array([0.0, 0.0, -params.gravity])
    model.gravity = gravity
    state = crocoddyl.StateMultibody(model)
    actuation = crocoddyl.ActuationModelFull(state)
    nu, dt, N = actuation.nu, task.dt, task.n_steps

    def dynamics(costs):
        return crocoddyl.DifferentialActionModelFreeFwdDynamics(state, actuation, costs)

    def integrated(dam, step):
        if integrator == "euler":
            return crocoddyl.IntegratedActionModelEuler(dam, step)
        return crocoddyl.IntegratedActionModelRK(dam, crocoddyl.RKType.four, step)

    running = []
    for k in range(N):
        costs = crocoddyl.CostModelSum(state, nu)
        track = crocoddyl.ResidualModelState(state, task.x_ref_full(k * dt), nu)
        costs.addCost("tracking", crocoddyl.CostModelResidual(
            state, crocoddyl.ActivationModelWeightedQuad(2.0 * np.diag(Q)), track), 1.0)  # fmt: skip
        costs.addCost("control", crocoddyl.CostModelResidual(
            state, crocoddyl.ActivationModelWeightedQuad(2.0 * np.diag(R)), crocoddyl.ResidualModelControl(state, nu)),
            1.0)  # fmt: skip
        running.append(integrated(dynamics(costs), dt))
    terminal = integrated(dynamics(crocoddyl.CostModelSum(state, nu)), 0.0)
    problem = crocoddyl.ShootingProblem(task.initial_state(), running, terminal)
    problem.nthreads = 1

    # the dynamics against the package's model (with d = 0), at a few states and inputs
    ours, dam = Pendulum(params), running[0].differential
    data = dam.createData()
    rng = np.random.default_rng(0)
    err = 0.0
    for _ in range(5):
        x, u = rng.uniform(-2.0, 2.0, 2), rng.uniform(-2.0, 2.0, 1)
        dam.calc(data, x, u)
        want = ours.f(0, x, u)[1]
        err = max(err, abs(float(data.xout[0]) - want) / (1.0 + abs(want)))
    if not err < 1e-9:
        return None, (f"Crocoddyl's pendulum accelerations differ from the package's (relative error {err:.2g}): "
                      "its wheel and the installed pinocchio do not match (the bench extra pins libpinocchio 4.0.0 "
                      "for crocoddyl 3.2.1)")  # fmt: skip

    class _Count(crocoddyl.CallbackAbstract):
        def __init__(self):
            crocoddyl.CallbackAbstract.__init__(self)
            self.n = 0

        def __call__(self, solver):
            self.n += 1

    us0 = [np.zeros(nu) for _ in range(N)]
    xs0 = problem.rollout(us0)
    solver = crocoddyl.SolverFDDP(problem)
    count = _Count()
    solver.setCallbacks([count])
    converged = solver.solve(xs0, us0, CROCODDYL_MAX_ITER, True)  # untimed: counts the iterations
    iterations, cost = count.n, float(solver.cost)
    solver.setCallbacks([])
    ts = _times(lambda: solver.solve(xs0, us0, CROCODDYL_MAX_ITER, True), repeats)

    def one():  # a steady iteration, as ours: derivatives + backward pass, then the rollout at alpha = 1 and cost
        solver.computeDirection(True)
        solver.tryStep(1.0)

    solver.setCandidate(xs0, us0, True)
    problem.calc(xs0, us0)
    one()
    st = _times(one, repeats)
    ours_j = solve(pendulum_problem(integrator, params)).cost
    kind = "Euler (semi-implicit)" if integrator == "euler" else "RK4 (cost over the RK stages)"
    s = (f"C++ {crocoddyl.__version__}, pinocchio {pinocchio.__version__}, 1 thread, {kind}, N = {N}, d = 0, "
         f"{iterations} iterations ({'converged' if converged else 'not converged'}), J = {cost:.6g} (ours on this "
         f"d = 0 problem: J = {ours_j:.6g}), {repeats} repeats")  # fmt: skip
    it = max(iterations, 1)
    values = {
        "solve, median (ms)": 1e3 * np.median(ts),
        "solve, best (ms)": 1e3 * ts.min(),
        "solve / iterations, median (ms)": 1e3 * np.median(ts) / it,
        "solve / iterations, best (ms)": 1e3 * ts.min() / it,
        "steady iteration, median (ms)": 1e3 * np.median(st),
        "steady iteration, best (ms)": 1e3 * st.min(),
    }
    name = f"Crocoddyl FDDP pendulum, {'Euler' if integrator == 'euler' else 'RK4'}"
    recs = [record(name, q, None, v, s) for q, v in values.items()]
    for r in recs:
        r.update(iterations=iterations, converged=bool(converged))
    return recs, None


# ---------------------------------------------------------------------------------------------- receding horizon
def receding_horizon(env_id: str) -> dict:
    """The receding-horizon agent of vsa-compare over one nominal episode of ``env_id``: its ``predict`` time per
    control step and the real-time factor; ``{"applicable": False, "reason"}`` where it does not apply."""
    import gymnasium as gym

    from baselines.compare import ENV_KWARGS, make_agents

    env = gym.make(env_id, **ENV_KWARGS.get(env_id, {}))
    base = env.unwrapped
    if not hasattr(base.task, "reference"):  # vsa-compare's own test
        env.close()
        return {"env": env_id, "applicable": False,
                "reason": "a multi-phase task: the OC agent re-plans periodic tasks only (vsa-compare skips oc_rh)"}
    agents, notes = make_agents(env, env_id, ["oc_rh"])
    if "oc_rh" not in agents:
        env.close()
        return {"env": env_id, "applicable": False, "reason": "; ".join(notes) or "no receding-horizon agent"}
    agent = agents["oc_rh"]
    replan, spent = agent.replan, [0.0]

    def timed_replan(*args, **kwargs):
        t = CLOCK()
        try:
            return replan(*args, **kwargs)
        finally:
            spent[0] += CLOCK() - t

    agent.replan = timed_replan
    obs, _ = env.reset(seed=0)
    state, start = None, np.ones(1, dtype=bool)
    total, steps, done = 0.0, 0, False
    while not done:
        t = CLOCK()
        action, state = agent.predict(obs[None], state=state, episode_start=start, deterministic=True)
        total += CLOCK() - t
        start = np.zeros(1, dtype=bool)
        obs, _, terminated, truncated, _ = env.step(action[0])
        steps += 1
        done = terminated or truncated
    env.close()
    per_step = total / steps
    return {"env": env_id, "applicable": True, "dt": float(base.dt), "steps": steps, "replans": agent.n_replans,
            "replan_every": agent.replan_every, "max_iter": getattr(agent.replan_options, "max_iter", None),
            "ms_per_step": 1e3 * per_step, "ms_per_replan": 1e3 * spent[0] / max(agent.n_replans, 1),
            "rtf": float(base.dt) / per_step}  # fmt: skip


# ---------------------------------------------------------------------------------------------- run
def robot_cases(fast: bool = False) -> list:
    """``(name, (problem, u_init), options, repeats)`` of the robots: the solve with the Newton rollout
    (``ILQROptions(rollout="parallel")``) from the pumping start / the passive command (--fast: the brachiation at 10
    iterations), and the same with the compiled rollout (the default since issue 20 item 1)."""
    out = []
    for rollout in ("parallel", "compiled"):
        brach = ILQROptions(max_iter=10, rollout=rollout) if fast else ILQROptions(rollout=rollout)
        out += [
            ("brachiation 4 swings, RK4", brachiation_problem(), brach, 1),
            ("hopper cycle, RK4", hopper_problem(), ILQROptions(rollout=rollout), 3 if fast else 20),
        ]
    return out


def run_robots(recs: list, fast: bool, bar=None) -> None:
    for name, (problem, u0), options, reps in robot_cases(fast):
        if bar is not None:
            bar.set_postfix_str(f"{name}, {options.rollout}", refresh=False)
        recs += bench_solve(name, problem, options, reps, None, u_init=u0,
                            warmup=ILQROptions(max_iter=2, rollout=options.rollout))  # fmt: skip
        if bar is not None:
            bar.update(1)


def run(fast: bool = False):
    """``(records, crocoddyl_note, receding-horizon rows, first-call row)``."""
    import vsa_envs

    repeats = 20 if fast else 200
    recs = []
    croc, croc_note = {}, None
    bar_total = 2 + 4 + 4 + len(vsa_envs.ENV_IDS) + (0 if fast else 1) + (1 if HAVE_NUMBA else 0)
    if HAVE_NUMBA:
        _kernels.get_backend()  # says so now, before the progress bar, if the kernels are about to be compiled
    bar = progress(total=bar_total, desc="benchmarks")
    for integrator in ("euler", "rk4"):
        bar.set_postfix_str(f"Crocoddyl, {integrator}", refresh=False)
        out, note = crocoddyl_pendulum(integrator, repeats)
        if out is None:
            croc_note = note
        else:
            recs += out
            croc[integrator] = {r["quantity"]: r["ours"] for r in out}
        bar.update(1)
    anchor = croc.get("euler")
    cases = [
        ("pendulum, Euler", pendulum_problem("euler"), ILQROptions(), anchor),
        ("pendulum, RK4", pendulum_problem("rk4"), ILQROptions(), croc.get("rk4")),
        ("table1 complete, RK4", _table1("rk4"), ILQROptions(), None),
        ("table1 complete, Euler", _table1("euler"), ILQROptions(), None),
    ]
    if not fast:  # the step-by-step numpy rollout (the definition the compiled rollout is tested against)
        cases += [("pendulum, Euler", pendulum_problem("euler"), ILQROptions(rollout="sequential"), anchor)]
    for name, problem, options, anchors in cases:
        bar.set_postfix_str(name, refresh=False)
        recs += bench_solve(name, problem, options, repeats, anchors)
        bar.update(1)
    run_robots(recs, fast, bar)  # solves of seconds, a few repeats
    rh = []
    for env_id in vsa_envs.ENV_IDS:
        bar.set_postfix_str(f"receding horizon, {env_id}", refresh=False)
        rh.append(receding_horizon(env_id))
        bar.update(1)
    first = None
    if HAVE_NUMBA:
        from bench_first_call import PLANNER, measure  # the sibling script (scripts/ is on sys.path)

        bar.set_postfix_str("first call, fresh interpreters", refresh=False)
        first = measure(PLANNER)
        bar.update(1)
        for name in ("cold", "warm"):
            run_ = first[name]
            if "error" in run_:
                continue
            what = "empty numba cache" if name == "cold" else "numba cache filled"
            wall = run_["call"]["wall_s"]
            s = f"fresh interpreter, pendulum RK4 solve, {what}; the child's CPU time (solve wall time {wall:.3g} s)"
            recs += [
                record("first call", f"import planners, {what} (s)", None, run_["import"]["cpu_s"], s),
                record("first call", f"first solve, {what} (s)", None, run_["call"]["cpu_s"], s),
                record("first call", f"second solve, {what} (s)", None, run_["again"]["cpu_s"], s),
            ]
    bar.close()
    return recs, croc_note, rh, first


def _find(recs, case: str, quantity: str, settings_has: str = "compiled rollout, ", backend: str = "numba"):
    for r in recs:
        if r["case"] == case and r["quantity"] == quantity and settings_has in r["settings"] \
                and (case.startswith("Crocoddyl") or f"backend {backend}" in r["settings"]):  # fmt: skip
            return r
    return None


def goals(recs, croc_note, rh, first) -> list[dict]:
    """Issue 11's goals (parts 2 and 3) from this run's records: ``{"goal", "value", "met"}`` with ``met`` one of
    True, False, ``"reported"``, ``"not applicable"``."""
    out = []
    for name in ("Euler", "RK4"):  # issue 20: ours <= 0.7x Crocoddyl, same integrator
        ours = _find(recs, f"pendulum, {name}", "solve / iterations, best (ms)")
        ours_st = _find(recs, f"pendulum, {name}", "steady iteration, best (ms)")
        croc = _find(recs, f"Crocoddyl FDDP pendulum, {name}", "solve / iterations, best (ms)", "")
        croc_st = _find(recs, f"Crocoddyl FDDP pendulum, {name}", "steady iteration, best (ms)", "")
        what = (f"issue 20: planner per iteration, pendulum N = 204, {name}: planners.solve <= {CROCODDYL_GOAL:g}x "
                f"Crocoddyl FDDP {name} (best of the repeats)")
        if ours is None:
            out.append({"goal": what, "value": "not measured (no numba)", "met": False})
        elif croc is None:
            out.append({"goal": what, "value": f"ours {ours['ours']:.3g} ms; Crocoddyl not measured: {croc_note}",
                        "met": False})  # fmt: skip
        else:
            ratio = ours["ours"] / croc["ours"]
            value = (f"{ours['ours']:.3g} ms vs {croc['ours']:.3g} ms: {ratio:.2f}x (steady iteration alone: "
                     f"{ours_st['ours']:.3g} vs {croc_st['ours']:.3g} ms, {ours_st['ours'] / croc_st['ours']:.2f}x)")
            out.append({"goal": what, "value": value, "met": ratio <= CROCODDYL_GOAL, "ratio": ratio})
    for case in ("brachiation 4 swings, RK4", "hopper cycle, RK4"):
        it = _find(recs, case, "solve / iterations, best (ms)")
        sv = _find(recs, case, "solve, best (ms)")
        st = _find(recs, case, "steady iteration, best (ms)")
        if it is None:
            continue
        status = "converged" if it["converged"] else "not converged"
        value = (f"{it['ours']:.4g} ms per iteration (steady {st['ours']:.4g} ms), {sv['ours'] / 1e3:.3g} s per solve "
                 f"({it['iterations']} iterations, {status})")
        out.append({"goal": f"{case.split(',')[0]}: per iteration and per solve reported", "value": value,
                    "met": "reported"})  # fmt: skip
    out += robot_goals(recs)
    for r in rh:
        goal = RH_GOAL_PENDULUM if r["env"] in PENDULUM_IDS else RH_GOAL_OTHER
        what = f"receding horizon, {r['env']}: >= {goal:g}x real time"
        if not r["applicable"]:
            out.append({"goal": what, "value": r["reason"], "met": "not applicable"})
            continue
        value = (f"{r['rtf']:.3g}x ({r['ms_per_step']:.3g} ms per {1e3 * r['dt']:.3g} ms step over {r['steps']} steps; "
                 f"{r['replans']} re-plans of {r['ms_per_replan']:.3g} ms, every {r['replan_every']} steps, "
                 f"{r['max_iter']} iterations at most)")
        out.append({"goal": what, "value": value, "met": r["rtf"] >= goal, "rtf": r["rtf"]})
    if first is not None:
        for name, limit in (("cold", FIRST_CALL_COLD_S), ("warm", FIRST_CALL_WARM_S)):
            run_ = first[name]
            what = f"first planners.solve, fresh interpreter, {'empty' if name == 'cold' else 'filled'} numba cache: " \
                   f"import + solve < {limit:g} s"  # fmt: skip
            if "error" in run_:
                out.append({"goal": what, "value": f"failed: {run_['error']}", "met": False})
                continue
            total = run_["import"]["cpu_s"] + run_["call"]["cpu_s"]
            told = "; said it was compiling" if name == "cold" and first["told"] else ""
            imp, call = run_["import"]["cpu_s"], run_["call"]["cpu_s"]
            value = (f"{total:.3g} s CPU (import {imp:.3g} s + solve {call:.3g} s; the solve alone "
                     f"{'meets' if call < limit else 'misses'} it){told}")  # fmt: skip
            out.append({"goal": what, "value": value, "met": total < limit})
    return out


def robot_goals(recs) -> list[dict]:
    """Issue 20's robot rows: process time per iteration (solve / iterations, best) against the goal, per rollout."""
    out = []
    for case, goal in ROBOT_GOALS_MS.items():
        for rollout in ("parallel", "compiled"):
            it = _find(recs, case, "solve / iterations, best (ms)", f"{rollout} rollout, ")
            if it is None:
                continue
            st = _find(recs, case, "steady iteration, best (ms)", f"{rollout} rollout, ")
            what = f"issue 20: {case.split(',')[0]}, {rollout} rollout: <= {goal:g} ms per iteration"
            value = f"{it['ours']:.4g} ms per iteration (steady {st['ours']:.4g} ms; {it['iterations']} iterations)"
            out.append({"goal": what, "value": value, "met": it["ours"] <= goal, "ms": it["ours"]})
    return out


def print_goals(gs: list[dict]) -> None:
    print("goals (issues 11 and 20), from this run:")
    for g in gs:
        m = g["met"]
        verdict = m if isinstance(m, str) else ("met" if m else "NOT met")
        print(f"  {g['goal']}: {g['value']}: {verdict}")
    print()


def figures(recs, out: Path) -> list[Path]:
    """``bench_planners.png``: ms per iteration per case (best of the repeats), Crocoddyl among them."""
    plt = pyplot()
    rows = [r for r in recs if r["quantity"] in ("solve / iterations, best (ms)", "steady iteration, best (ms)")]

    def label(r):
        parts = r["settings"].split(", ")
        return r["case"] if r["case"].startswith("Crocoddyl") else f"{r['case']} [{parts[2]}, {parts[3]}]"

    labels = list(dict.fromkeys(label(r) for r in rows))
    fig, ax = plt.subplots(figsize=(10, 0.5 * len(labels) + 1.8))
    y = np.arange(len(labels))
    for j, (quantity, color, name) in enumerate((
        ("solve / iterations, best (ms)", "tab:blue", "whole solve / iterations"),
        ("steady iteration, best (ms)", "tab:green", "one steady-state iteration"),
    )):
        vals = [next(r["ours"] for r in rows if r["quantity"] == quantity and label(r) == lab) for lab in labels]
        ax.barh(y + (j - 0.5) * 0.38, vals, height=0.38, color=color, label=name)
    croc = next((r["ours"] for r in rows if r["case"] == "Crocoddyl FDDP pendulum, Euler"
                 and r["quantity"] == "solve / iterations, best (ms)"), None)  # fmt: skip
    if croc is not None:
        ax.axvline(croc, color="tab:red", ls="--", lw=1.2, label=f"Crocoddyl FDDP, Euler: {croc:.3g} ms (this run)")
    ax.set_yticks(y, labels, fontsize=8)
    ax.invert_yaxis()
    ax.set_xscale("log")
    ax.set_xlabel("time per iLQR iteration (ms, best of the repeats, log scale)")
    ax.set_title("Hybrid iLQR: time per iteration (lower is better)")
    ax.grid(axis="x", alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    path = figure_dir(out) / "bench_planners.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


def main(argv=None) -> int:
    p = parser(__doc__.splitlines()[0], epilog=FIGURES, out_default="outputs/bench",
               fast_help="20 repeats instead of 200, the brachiation capped at 10 iterations, no sequential-rollout "
                         "case")  # fmt: skip
    p.add_argument("--clock", choices=("process", "wall"), default="process",
                   help="time this process's CPU time (robust to other load) or wall-clock time")  # fmt: skip
    p.add_argument("--robots", action="store_true",
                   help="only the robot rows (the four-swing brachiation and the hopper cycle, Newton and compiled "
                        "rollouts) and their goals (issue 20)")  # fmt: skip
    args = p.parse_args(argv)
    global CLOCK
    CLOCK = time.process_time if args.clock == "process" else time.perf_counter
    if args.robots:
        recs = []
        run_robots(recs, args.fast)
        print_table(recs, f"Hybrid iLQR, robots ({args.clock} time; {os.cpu_count()} CPUs, load average "
                          f"{os.getloadavg()[0]:.1f})", paper_column="anchor")  # fmt: skip
        gs = robot_goals(recs)
        print_goals(gs)
        write_json({"records": recs, "goals": gs}, args.json)
        return 0
    recs, croc_note, rh, first = run(fast=args.fast)
    print_table(recs, f"Hybrid iLQR timings ({args.clock} time; {os.cpu_count()} CPUs, load average "
                      f"{os.getloadavg()[0]:.1f})", paper_column="anchor")  # fmt: skip
    print(ANCHORS)
    if croc_note:
        print(f"Crocoddyl not measured: {croc_note}")
    print()
    gs = goals(recs, croc_note, rh, first)
    print_goals(gs)
    write_json({"records": recs, "goals": gs, "receding_horizon": rh, "first_call": first}, args.json)
    if not args.no_figures:
        figures_or_note(lambda: figures(recs, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
