"""Reproduce paper 2 (Nakanishi, Radulescu, Vijayakumar, IROS 2013), Sec. IV-C, Fig. 7: the VSA hopper.

The robot (paper 2 eqs. 40-43, 46; models.md §4: every parameter **assumed**, chosen so that an exact passive gait
exists at the paper's lift-off condition x0' = 2 m/s, theta0 = -6 deg with a 0.410 s flight) hops from that
lift-off state; one cycle (flight, touchdown, stance, lift-off) is optimised with the cost of eqs. (44)-(45)
(:func:`vsa_envs.envs.hopper.hopper_task`)::

    J = (x(T_f) - x0)^T Q_Tf (x(T_f) - x0) + Q_T1,1 y_foot(T_1^-)^2 + Q_T1,2 mu(T_1^-)^2 + int_0^T_f u^T R u dt

Cases:

* *passive gait* (models.md §4.8, :func:`vsa_envs.envs.hopper.hopper_gait`, the polished start): its stride, and its
  instability: strides until it fails with the lift-off speed y0' perturbed by +-1e-3 m/s
  (:func:`vsa_envs.models.hopper.run_strides`, DOP853) and on the event-based env (RK4, constant passive command);
* *complete, at the paper's times* (T_1 = 0.410, T_f = 0.487 s): the hybrid iLQR over the cycle from the passive
  command ``u = [0, 0, k_hip, k_leg]``;
* *complete, time opt* (paper: T_1 = 0.410, T_f = 0.487 s, J = 1.624): paper 2 Algorithm 1
  (:func:`planners.temporal.optimize_times`) from that solution. Plain gradient descent on the two time scalings
  is badly conditioned here (the touchdown cost makes J about 5e3 times stiffer in T_1 than in the stance
  duration: a step that T_1 tolerates barely moves T_f), so the descent runs in two stages: the stance duration
  alone (``optimize=(False, True)``), then both times;
* *individual* (paper: 0.410 s flight + 0.080 s stance, J = 1.686): paper 2 eqs. 13-14
  (:func:`planners.individual.solve_individually`): the flight alone with Psi as its terminal cost, then the
  stance alone from the post-impact state with the periodicity term, at the paper's individual times; the full
  run adds the individual optimisation with each phase's duration optimised too (Algorithm 1 per phase);
* *closed loop* on the event-based env ``vsa_envs/HopperVSA-v0`` (touchdown and lift-off located inside the
  step): the OC agent (:class:`planners.agent.OCAgent`, eq. 21's ``u = u_opt + L (x - x_opt)``) runs the
  one-cycle plan hop after hop, restarting each phase of the plan at its detected event, with the
  complete-cycle plan (at the optimised times on the env's 1 ms grid, 0.410 + 0.080 s) and with the individual
  plan at the same times, for 200 hops (100 with ``--fast``) or until a failure;
* *pushes* (paper Fig. 7): +150 N at t = 1 s and -250 N at t = 2 s, 0.05 s each, horizontal at the hip
  (:data:`vsa_envs.envs.hopper.PAPER2_PUSHES`), 6 s with the complete-cycle controller.

Settings not in the paper (assumed, models.md §4.7): the physical parameters, the command box u1 in [-10, 10] N m,
u2 in [-200, 200] N, u3 in [0, 50] N m/rad, u4 in [1e4, 4e4] N/m, and the weights Q_T1 = (1e4, 10),
Q_Tf = diag(0, 100, 100, 100, 0, 10, 10, 10, 10, 0), R = diag(1e-2, 1e-5, 1e-4, 1e-10); dt 1 ms, RK4 (planner and
env; 1 RK4 sub-step per control step on the env with ``--fast``, the env's default 2 otherwise).

What holds (full run, 2 cores, ~5.5 min; ``--fast`` ~2.3 min gives the same figures to 4 digits): the complete
optimisation beats the individual one (J 0.011977 at T_1 = 0.41002, T_f = 0.48993 s vs 0.012049; at the same times
0.011992 vs 0.012049), T_1 stays at 0.410 s, the two cycles' trajectories, commands and stiffness profiles are
alike (paper: "similar"), and on the event-based env the complete-cycle controller runs all hops and survives paper
2's pushes (6 s, 9 hops: Fig. 7) with the agent's gains, designed for the periodic orbit
(:func:`planners.gains.feedback_gains` with the env recipe's R x 3e4; issue 19 item 5); with the solver's gains of
the one-cycle problem (almost deadbeat) it runs all hops at the nominal but survives none of 0.25, 0.5 or 1 times the
pushes. The individual controller fails with the one-cycle gains (after 1 hop: its stance feedback pulls on the
ground, the env's normal-force rule; after 5 by the leg angle without that rule) and runs all hops with the
periodic design: the paper's contrast (its individual controller fails after 25 hops) holds for the solver's own
gains only. The open loop falls after 9 hops (8 before the agent applied the next phase's law from a switch due
inside a step); the passive gait is unstable (31 strides for y0' + 1e-3, 57 for -1e-3). What moves with the assumed
weights: the absolute J (0.012 vs 1.624), the ratio (1.006 vs 1.038), the stance (0.0799 s vs 0.077: our optimum
sits at the passive stance, 0.0804 s) and the individual's failure hop (1-5 vs 25). Plain joint gradient descent
(full run) crawls: 30 steps end at (0.40984, 0.48687), J 0.013424; the individual optimisation with each phase's
duration free runs the flight to 0.48 s (the flight's cost alone prefers a late, steep touchdown) and the stance
then fails (J 289). Run ``python scripts/reproduce_paper2_hopper.py [--fast] [--json PATH] [--out DIR]
[--no-figures]``.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from baselines.reporting import (
    progress,
    pyplot,
    record,
    reproduction_main,
    save_figure,
)
from planners import ILQROptions, solve, task_problem
from planners.agent import OCAgent, Plan
from planners.gains import feedback_gains
from planners.individual import solve_individually
from planners.initial_guess import resample_controls
from planners.recipes import RECIPES
from planners.temporal import TemporalOptions, optimize_times
from vsa_envs.envs.hopper import PAPER2_HOPPER_TIMES, hopper_gait, hopper_task
from vsa_envs.models.hopper import VSAHopper, run_strides

PAPER = {
    "complete": {"T1": 0.410, "Tf": 0.487, "J": 1.624},
    "individual": {"T1": 0.410, "stance": 0.080, "J": 1.686, "hops": 25},
}
ENV_ID = "vsa_envs/HopperVSA-v0"
#: the push experiment's length (paper 2 Fig. 7 (b), (c): t = 0 ... 6 s)
PUSH_SECONDS = 6.0
#: the perturbation of the passive gait's lift-off speed y0' (m/s; models.md §5 item 15)
PERTURBATION = 1e-3


def settings(fast: bool) -> dict:
    if fast:
        return {"hops": 100, "substeps": 1, "stance_iter": 4, "joint_iter": 1, "tol_cost": 1e-5, "inner_tol": 1e-6,
                "passive_strides": 100, "extras": False, "push_scales": (0.25, 0.5)}  # fmt: skip
    return {"hops": 200, "substeps": 2, "stance_iter": 15, "joint_iter": 15, "tol_cost": 1e-7, "inner_tol": 1e-8,
            "passive_strides": 200, "extras": True, "push_scales": (0.1, 0.25, 0.5, 0.75)}  # fmt: skip


def _box(model):
    return np.array(model.params.u_low), np.array(model.params.u_high)


def cycle_problem(model, times):
    """The one-cycle problem (paper 2's) at ``times = (T_1, T_f)`` in the command box."""
    task = hopper_task(model, times=times).first_cycle()
    lo, hi = _box(model)
    return task_problem(model, task, u_min=lo, u_max=hi), task


def individual_plan(ind) -> Plan:
    """The individual optimisation's two one-phase solutions as one feedback law over the cycle (each phase's
    gains are its own problem's: they look only as far as the end of their phase)."""
    r0, r1 = ind.results
    x = np.vstack([r0.x, r1.x[1:]])
    x[len(r0.u)] = r1.x[0]  # a phase start holds the post-jump state (Plan's convention)
    n0 = len(r0.u)
    return Plan(t=np.r_[r0.t, r1.t[1:]], x=x, u=np.vstack([r0.u, r1.u]), L=np.vstack([r0.L, r1.L]),
                cost=float(ind.cost), converged=bool(r0.converged and r1.converged),
                phase_starts=np.array([0, n0, n0 + len(r1.u)]), phase_modes=np.array([0, 1]))  # fmt: skip


def make_env(n_hops: int, times, substeps: int, push: float = 0.0, max_steps: int | None = None, **kw):
    """``HopperVSA-v0`` for ``n_hops`` hops at ``times``; ``push``: paper 2's pushes scaled by this factor (0: none)."""
    import gymnasium as gym

    import vsa_envs  # noqa: F401  (registers the ids)
    from vsa_envs.envs.hopper import PAPER2_PUSHES

    steps = max_steps if max_steps is not None else int(math.ceil(1.2 * n_hops * sum(times) / 0.001)) + 1000
    pushes = tuple((t0, push * f, d) for t0, f, d in PAPER2_PUSHES) if push else ()
    return gym.make(ENV_ID, n_hops=n_hops, times=tuple(times), substeps=substeps, push_schedule=pushes,
                    max_episode_steps=steps, **kw)  # fmt: skip


def episode(env, policy, log: bool = False, state: np.ndarray | None = None) -> dict:
    """One episode of ``policy(obs) -> action`` on ``env``: hops, failure, J; with ``log`` the time series."""
    base = env.unwrapped
    obs, _ = env.reset(seed=0, options=None if state is None else {"state": state})
    J, info, rows = 0.0, {}, []
    t0 = time.perf_counter()
    while True:
        a = policy(obs)
        if log:
            rows.append((base.t, *base.state, *base.action_to_control(a), float(base.push_at(base.t)), base.mode))
        obs, reward, terminated, truncated, info = env.step(a)
        J -= reward
        if terminated or truncated:
            break
    out = {"hops": int(info["hops"]), "failure": info.get("failure"), "success": bool(info.get("success", False)),
           "truncated": bool(truncated), "J": J, "t": float(base.t), "wall": time.perf_counter() - t0}  # fmt: skip
    if log:
        out["log"] = np.array(rows, dtype=np.float64)
    return out


def _agent_policy(agent: OCAgent):
    return lambda obs: agent.predict(obs)[0]


def _end(ep: dict) -> str:
    if ep["success"]:
        return f"all {ep['hops']} hops"
    if ep["truncated"]:
        return f"running at t = {ep['t']:.2f} s (time limit)"
    return f"failed after {ep['hops']} hops at t = {ep['t']:.2f} s: {ep['failure']}"


def run(fast: bool = False):
    """Compute the table. Returns ``(records, data for the figures)``."""
    s = settings(fast)
    model = VSAHopper()
    p = model.params
    gait = hopper_gait(p)
    recs, data = [], {"model": model}
    bar = progress(total=9 + 2 * s["extras"], desc="paper 2 hopper")
    t_start = time.perf_counter()
    weights = (
        "models.md 4.7 weights Q_T1 = (1e4, 10), Q_Tf = diag(0,100,100,100,0,10,10,10,10,0), "
        "R = diag(1e-2,1e-5,1e-4,1e-10)"
    )
    base = f"RK4, dt 1 ms, command box of models.md 4.7; {weights}"

    def step(what):
        bar.update()
        bar.set_postfix_str(what)

    # 1. the passive gait and its instability
    pg = "passive gait (models.md 4.8, polished)"
    gs = f"variant B, Newton-polished; residual {gait.residual:.1e}"
    recs.append(record(pg, "flight (s)", None, gait.t_flight, gs + "; built to paper 2's T_1 = 0.410 s"))
    recs.append(record(pg, "stance (s)", None, gait.t_stance, gs))
    recs.append(record(pg, "stride period (s)", None, gait.period, gs))
    recs.append(record(pg, "stride length (m)", None, gait.stride, gs))
    signs = (1.0, -1.0) if s["extras"] else (1.0,)
    for sgn in signs:
        x = gait.x0.copy()
        x[6] += sgn * PERTURBATION
        n, why = run_strides(gait.params, x, max_strides=s["passive_strides"])
        recs.append(record(pg, f"strides until failure, y0' {sgn * PERTURBATION:+g} m/s", None, n,
                           f"run_strides (DOP853, rtol 1e-11), <= {s['passive_strides']}: {why}; "
                           "paper: 'several steps', then fails"))  # fmt: skip
    step("passive gait")

    # 2. the complete optimisation at the paper's times, from the passive command
    prob_p, task_p = cycle_problem(model, PAPER2_HOPPER_TIMES)
    opt = ILQROptions()
    r_p = solve(prob_p, u_init=np.tile(p.u_nominal, (prob_p.n_steps, 1)), options=opt)
    recs.append(record("complete, at the paper's times (0.410, 0.487)", "J", PAPER["complete"]["J"], r_p.cost,
                       f"{base}; from u = [0, 0, k_hip, k_leg]; {r_p.iterations} it, {r_p.status}"))  # fmt: skip
    step("complete at the paper's times")

    # 3. temporal optimisation (paper 2 Algorithm 1): the stance duration alone, then both times
    inner = ILQROptions(tol_cost=s["inner_tol"])
    t_stance = optimize_times(prob_p, u_init=r_p, options=TemporalOptions(
        max_iter=s["stance_iter"], tol_cost=s["tol_cost"], optimize=(False, True), ilqr=inner))  # fmt: skip
    tr = optimize_times(t_stance.problem, u_init=t_stance.result, options=TemporalOptions(
        max_iter=s["joint_iter"], tol_cost=s["tol_cost"], ilqr=inner))  # fmt: skip
    T1, Tf = float(tr.switch_times[0]), float(tr.t_final)
    t_set = (f"{base}; Algorithm 1 from (0.410, 0.487): stance alone {t_stance.iterations} steps ({t_stance.status}), "
             f"then both {tr.iterations} steps ({tr.status}); GD tol {s['tol_cost']:g}, inner iLQR tol "
             f"{s['inner_tol']:g}")  # fmt: skip
    comp = "complete, time opt"
    recs.append(record(comp, "T1 (s)", PAPER["complete"]["T1"], T1, t_set))
    recs.append(record(comp, "Tf (s)", PAPER["complete"]["Tf"], Tf, t_set))
    recs.append(record(comp, "stance Tf - T1 (s)", PAPER["complete"]["Tf"] - PAPER["complete"]["T1"], Tf - T1, t_set))
    recs.append(record(comp, "J", PAPER["complete"]["J"], tr.cost, t_set))
    data["complete"] = tr.result
    step("temporal optimisation")

    # 4. individual optimisation at the paper's individual times (0.410 s + 0.080 s)
    T_ind = (PAPER["individual"]["T1"], PAPER["individual"]["T1"] + PAPER["individual"]["stance"])
    task_i = hopper_task(model, times=T_ind).first_cycle()
    lo, hi = _box(model)
    ind = solve_individually(model, task_i, u_min=lo, u_max=hi,
                             u_init=[np.tile(p.u_nominal, (n, 1)) for n in task_i.phase_steps])  # fmt: skip
    i_set = (f"{base}; flight alone (Psi terminal) then stance alone (periodicity terminal), each from the passive "
             f"command; flight J {ind.results[0].cost:.5g}, stance J {ind.results[1].cost:.5g}")  # fmt: skip
    recs.append(record("individual, 0.410 + 0.080 s", "J", PAPER["individual"]["J"], ind.cost, i_set))
    recs.append(record("ratio", "J individual / J complete time opt", PAPER["individual"]["J"] / PAPER["complete"]["J"],
                       ind.cost / tr.cost, "the two J above"))  # fmt: skip
    # the complete optimisation at the individual's times: the same cost, only the phases coupled
    prob_e, task_e = cycle_problem(model, T_ind)
    starts_e = np.concatenate([[0], np.cumsum(task_e.phase_steps)])
    r_e = solve(prob_e, u_init=resample_controls(tr.result.u, tr.result.phase_starts, starts_e), options=opt)
    recs.append(record("complete, at the individual's times", "J", None, r_e.cost,
                       f"{base}; from the time-opt solution; {r_e.iterations} it, {r_e.status}"))  # fmt: skip
    recs.append(record("ratio", "J individual / J complete, same times", None, ind.cost / r_e.cost,
                       "0.410 + 0.080 s both"))  # fmt: skip
    data["individual"] = ind
    data["complete_env_grid"] = r_e
    step("individual")

    if s["extras"]:
        # 4b. the plain joint descent from the paper's times (how far Algorithm 1 gets without the stance stage)
        plain = optimize_times(prob_p, u_init=r_p, options=TemporalOptions(max_iter=30, tol_cost=1e-7, ilqr=inner))
        pl_set = f"{base}; both times from (0.410, 0.487), {plain.iterations} steps ({plain.status})"
        recs.append(record("complete, time opt, plain joint descent", "T1 (s)", PAPER["complete"]["T1"],
                           float(plain.switch_times[0]), pl_set))  # fmt: skip
        recs.append(record("complete, time opt, plain joint descent", "Tf (s)", PAPER["complete"]["Tf"],
                           float(plain.t_final), pl_set))  # fmt: skip
        recs.append(record("complete, time opt, plain joint descent", "J", PAPER["complete"]["J"], plain.cost, pl_set))
        step("plain joint descent")
        # 4c. individual optimisation with each phase's duration optimised (Algorithm 1 on each one-phase problem)
        ind_t = solve_individually(model, task_i, u_min=lo, u_max=hi,
                                   u_init=[np.tile(p.u_nominal, (n, 1)) for n in task_i.phase_steps],
                                   temporal=TemporalOptions(max_iter=30, tol_cost=1e-7, ilqr=inner))  # fmt: skip
        it_set = (f"{base}; Algorithm 1 on each phase alone from 0.410 + 0.080 s; flight J {ind_t.results[0].cost:.5g},"
                  f" stance J {ind_t.results[1].cost:.5g}")  # fmt: skip
        recs.append(record("individual, time opt per phase", "T1 (s)", PAPER["individual"]["T1"],
                           float(ind_t.times[0]), it_set))  # fmt: skip
        recs.append(record("individual, time opt per phase", "stance (s)", PAPER["individual"]["stance"],
                           float(ind_t.times[1] - ind_t.times[0]), it_set))  # fmt: skip
        recs.append(record("individual, time opt per phase", "J", PAPER["individual"]["J"], ind_t.cost, it_set))
        step("individual, time opt")

    # 5. closed loop on the event-based env, hop after hop, both controllers at 0.410 + 0.080 s
    hops, sub = s["hops"], s["substeps"]
    env = make_env(hops, T_ind, sub)
    env_base = env.unwrapped
    agent_cycle = OCAgent.from_env(env, u_init=r_e.u, solver_options=opt)  # the solver's (one-cycle) gains

    def law(plan, task=env_base.task, layout=env_base.observation_layout):
        return OCAgent(agent_cycle.model, task, plan, obs_dim=agent_cycle.obs_dim,
                       action_offset=agent_cycle.action_offset, action_gain=agent_cycle.action_gain, layout=layout)

    def periodic(plan):  # the agent's gains (the env's recipe): designed for the periodic orbit, issue 19 item 5
        rec = RECIPES["HopperVSAEnv"]
        problem, _ = cycle_problem(model, T_ind)
        g = feedback_gains(problem, plan.x, plan.u, r_scale=rec.gain_r_scale, closing=env_base.task.final_transition,
                           closing_weight=rec.gain_closing_weight)  # fmt: skip
        return replace(plan, L=g.L)

    agent, agent_ind = law(periodic(agent_cycle.plan)), law(periodic(individual_plan(ind)))
    agent_ind_cycle = law(individual_plan(ind))
    e_set = (f"{ENV_ID}, event switching, times 0.410 + 0.080 s, dt 1 ms, {sub} RK4 substep(s); OC agent closed loop "
             "(eq. 21), the plan restarted at each touchdown / lift-off")  # fmt: skip
    g_set = {"": "gains designed for the periodic orbit (planners.gains, R x 3e4: the env's recipe)",
             ", one-cycle gains": "the solver's gains of the one-cycle problem"}
    eps = {}
    for name, ag, paper, gains in (("complete cycle", agent, hops, ""),
                                   ("individual", agent_ind, PAPER["individual"]["hops"], ""),
                                   ("complete cycle", agent_cycle, hops, ", one-cycle gains"),
                                   ("individual", agent_ind_cycle, PAPER["individual"]["hops"], ", one-cycle gains")):
        ep = episode(env, _agent_policy(ag))
        eps[name + gains] = ep
        recs.append(
            record(
                f"OC agent, {name}{gains}, {ENV_ID}",
                f"hops completed (of {hops})",
                paper,
                ep["hops"],
                f"{e_set}; {g_set[gains]}; {_end(ep)}; plan J {ag.plan.cost:.5g}; J env {ep['J']:.4g}; "
                + ("paper: keeps running" if name == "complete cycle" else "paper: fails after 25 hops"),
            )
        )
        step(f"env, {name}{gains}")
    # the individual controller without the env's unilateral-contact rule (paper 2 states none)
    env_nf = make_env(hops, T_ind, sub, normal_force_tol=1e9)
    ep_nf = episode(env_nf, _agent_policy(law(agent_ind_cycle.plan, env_nf.unwrapped.task,
                                              env_nf.unwrapped.observation_layout)))  # fmt: skip
    env_nf.close()
    recs.append(record(f"OC agent, individual, one-cycle gains, {ENV_ID}, no normal-force rule",
                       f"hops completed (of {hops})", PAPER["individual"]["hops"], ep_nf["hops"],
                       f"{e_set}; normal_force_tol = 1e9 (the ground may pull); {_end(ep_nf)}"))  # fmt: skip
    ep_open = episode(env, _agent_policy(agent.with_mode("open_loop")))
    recs.append(record(f"OC agent, complete cycle, open loop, {ENV_ID}", f"hops completed (of {hops})", None,
                       ep_open["hops"], f"{e_set}; feedforward only; {_end(ep_open)}"))  # fmt: skip
    ep_pass = episode(env, lambda obs: env_base.passive_action, state=_perturbed(gait.x0))
    recs.append(
        record(
            f"passive command, {ENV_ID}",
            f"hops completed (of {hops}), y0' +1e-3 m/s",
            None,
            ep_pass["hops"],
            f"{ENV_ID}, {sub} substep(s); u = [0, 0, k_hip, k_leg]; {_end(ep_pass)}",
        )
    )
    env.close()
    data["episodes"] = eps

    # 6. pushes (paper Fig. 7) with the complete-cycle controller, then the same pushes scaled down
    n_push = int(math.ceil(PUSH_SECONDS / sum(T_ind))) + 2

    def pushed(scale, plan=agent.plan):
        penv = make_env(n_push, T_ind, sub, push=scale, max_steps=int(round(PUSH_SECONDS / 0.001)))
        pbase = penv.unwrapped
        out = episode(penv, _agent_policy(law(plan, pbase.task, pbase.observation_layout)), log=True)
        penv.close()
        return out

    ep = pushed(1.0)
    log = ep["log"]
    t, xd = log[:, 0], log[:, 6]
    ps = f"{ENV_ID}, +150 N at 1 s, -250 N at 2 s (0.05 s, at the hip), {sub} substep(s); complete cycle; {_end(ep)}"
    fig7 = "pushes (Fig. 7), complete cycle"
    recs.append(record(fig7, f"survived {PUSH_SECONDS:g} s (1 = yes)", 1, float(ep["truncated"] or ep["success"]), ps))
    recs.append(record(fig7, f"hops in {PUSH_SECONDS:g} s", None, ep["hops"], ps))
    for a, b in ((0.0, 1.0), (1.0, 2.0), (2.0, 3.0), (3.0, 4.0), (4.0, 6.0)):
        w = (t >= a) & (t < b)
        if w.any():
            recs.append(record(fig7, f"mean x' over {a:g}-{b:g} s (m/s)", None, float(xd[w].mean()), ps))
    data["push"] = ep
    survived = [sc for sc in s["push_scales"] if (lambda e: e["truncated"] or e["success"])(pushed(sc))]
    survived += [1.0] if ep["truncated"] or ep["success"] else []
    best = max(survived, default=0.0)
    recs.append(record(fig7, "largest push scale survived", 1.0, best,
                       f"paper 2's two pushes times each of {list(s['push_scales'])} (and 1): 6 s survived at "
                       f"{survived or 'none'}"))  # fmt: skip
    scales = (*s["push_scales"], 1.0)
    survived = [sc for sc in scales if (lambda e: e["truncated"] or e["success"])(pushed(sc, agent_cycle.plan))]
    recs.append(record("pushes (Fig. 7), complete cycle, one-cycle gains", "largest push scale survived", 1.0,
                       max(survived, default=0.0), f"the solver's gains; paper 2's two pushes times each of "
                       f"{list(scales)}: 6 s survived at {survived or 'none'}"))  # fmt: skip
    step("pushes")
    bar.close()
    data["settings"] = s
    data["wall"] = time.perf_counter() - t_start
    return recs, data


def _perturbed(x0: np.ndarray) -> np.ndarray:
    x = np.array(x0, dtype=np.float64)
    x[6] += PERTURBATION
    return x


FIGURES = """figures written to --out (default outputs/):
  paper2_fig7a_hopper_robot.png     paper 2 Fig. 7 (a): stroboscopic robot, t = 0.7 ... 3.9 s (or to the fall,
                                    which the title gives), pushes marked
  paper2_fig7b_hopper_states.png    paper 2 Fig. 7 (b): forward speed x', body height y, leg and hip angles
                                    theta, phi over 6 s or to the fall, with the pushes (complete-cycle
                                    controller, event env)
  paper2_fig7c_hopper_controls.png  paper 2 Fig. 7 (c): u1 and u2, hip stiffness u3, leg stiffness u4
  paper2_hopper_cycle.png           the optimised cycle: complete + time opt vs individual (states, commands)
"""


def figures(data, out: Path) -> list[Path]:
    plt = pyplot()
    model = data["model"]
    log = data["push"]["log"]
    t = log[:, 0]
    x = log[:, 1:11]
    u = log[:, 11:15]
    push = log[:, 15]
    paths = []
    ep = data["push"]
    # a run that ends before its 6 s says so where it ends (the fall), in every Fig. 7 panel's title
    fell = not (ep["truncated"] or ep["success"])
    t_end = min(3.9, float(ep["t"])) if fell else 3.9
    ends = f"; the run ends at the fall, t = {ep['t']:.2f} s ({ep['failure']})" if fell else ""
    ends_line = ends.replace("; ", "\n", 1)  # the same on a line of its own

    def shade(ax):
        on = push != 0
        if on.any():
            edges = np.flatnonzero(np.diff(np.r_[0, on.astype(int), 0]))
            for a, b in zip(edges[::2], edges[1::2], strict=True):
                ax.axvspan(t[a], t[min(b, len(t) - 1)], color="tab:red", alpha=0.25, lw=0)

    # Fig. 7 (a): stroboscopic robot
    fig, ax = plt.subplots(figsize=(11, 3.2))
    r0 = model.params.r0
    w = (t >= 0.7) & (t <= t_end)
    for k in np.flatnonzero(w)[::40]:
        hx, hy, th, ph, r = x[k, :5]
        fx, fy = hx + r * math.sin(th), hy - r * math.cos(th)
        col = "tab:red" if push[k] else ("0.2" if log[k, 16] else "tab:blue")
        ax.plot([hx, fx], [hy, fy], "-", color=col, lw=1.0, alpha=0.7)
        ax.plot([hx, hx - 0.3 * math.sin(ph)], [hy, hy + 0.3 * math.cos(ph)], "-", color=col, lw=2.0, alpha=0.7)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"Complete-cycle controller, t = 0.7-{t_end:.2f} s{ends}\nleg (r0 = {r0} m) and body axis; blue "
                 "flight, black stance, red pushed", fontsize=10)  # fmt: skip
    fig.tight_layout()
    paths.append(save_figure(fig, out, "paper2_fig7a_hopper_robot.png"))

    # Fig. 7 (b): states
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    axes[0].plot(t, x[:, 5], color="tab:blue")
    axes[0].set_ylabel("forward speed x' (m/s)")
    axes[1].plot(t, x[:, 1], color="tab:blue")
    axes[1].set_ylabel("body height y (m)")
    axes[2].plot(t, x[:, 2], label="leg angle theta")
    axes[2].plot(t, x[:, 3], label="hip (body) angle phi")
    axes[2].set_ylabel("angle (rad)")
    axes[2].legend(fontsize=8)
    axes[2].set_xlabel("time t (s)")
    axes[0].set_title(f"Pushes +150 N at 1 s, -250 N at 2 s (0.05 s, shaded), event-based env{ends_line}", fontsize=10)
    for ax in axes:
        shade(ax)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(save_figure(fig, out, "paper2_fig7b_hopper_states.png"))

    # Fig. 7 (c): commands
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    axes[0].plot(t, u[:, 0], label="u1 hip torque (N m)")
    axes[0].plot(t, u[:, 1] / 20.0, label="u2 leg force / 20 (N)")
    axes[0].legend(fontsize=8)
    axes[0].set_ylabel("u1, u2 / 20")
    axes[1].plot(t, u[:, 2], color="tab:green")
    axes[1].set_ylabel("hip stiffness u3 (N m/rad)")
    axes[2].plot(t, u[:, 3], color="tab:purple")
    axes[2].set_ylabel("leg stiffness u4 (N/m)")
    axes[2].set_xlabel("time t (s)")
    axes[0].set_title(f"Commands of the complete-cycle controller under the pushes (shaded){ends_line}", fontsize=10)
    for ax in axes:
        shade(ax)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(save_figure(fig, out, "paper2_fig7c_hopper_controls.png"))

    # the optimised cycle: complete + time opt vs individual
    fig, axes = plt.subplots(4, 2, figsize=(10, 9), sharex=True)
    comp = data["complete"]
    ind = data["individual"]
    series = [(comp.t, comp.x, comp.u, {"color": "tab:blue", "lw": 2.0}, "complete, time opt")]
    series.append(
        (
            np.r_[ind.results[0].t, ind.results[1].t[1:]],
            np.vstack([ind.results[0].x, ind.results[1].x[1:]]),
            np.vstack([ind.results[0].u, ind.results[1].u]),
            {"color": "0.5", "lw": 1.0},
            "individual",
        )
    )
    labels = [("y (m)", 1), ("theta (rad)", 2), ("phi (rad)", 3), ("r (m)", 4)]
    for tt, xx, uu, style, lab in series:
        for i, (name, col) in enumerate(labels):
            axes[i, 0].plot(tt, xx[:, col], label=lab, **style)
            axes[i, 0].set_ylabel(name)
        for i, name in enumerate(("u1 (N m)", "u2 (N)", "u3 (N m/rad)", "u4 (N/m)")):
            axes[i, 1].plot(tt[:-1], uu[:, i], **style)
            axes[i, 1].set_ylabel(name)
    axes[0, 0].legend(fontsize=8)
    axes[3, 0].set_xlabel("time t (s)")
    axes[3, 1].set_xlabel("time t (s)")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    fig.suptitle("One hopping cycle (flight, touchdown, stance): complete + time opt vs individual", fontsize=10)
    fig.tight_layout()
    paths.append(save_figure(fig, out, "paper2_hopper_cycle.png"))
    return paths


def main(argv=None) -> int:
    fast_help = (
        "100 hops instead of 200, 1 RK4 substep on the env, fewer and looser temporal steps, no plain "
        "joint descent and no per-phase time optimisation of the individual case"
    )
    title = lambda data: f"Paper 2, Sec. IV-C: the VSA hopper ({data['wall']:.0f} s)"
    return reproduction_main(__doc__, FIGURES, fast_help, run, figures, title, argv)


if __name__ == "__main__":
    raise SystemExit(main())
