"""Reproduce paper 1 (Nakanishi, Rawlik, Vijayakumar, IROS 2011), Sec. III-B: the two-link brachiator.

The robot is :class:`vsa_envs.models.brachiation.TorqueBrachiator` (models.md §2: point masses, **3 kg at the
elbow and 1 kg at the gripper**, l = 1 m, d = 0.05), the cost paper 1 eq. (34),
``J = (y(T) - y*)^T P_T (y(T) - y*) + int_0^T R u^2 dt`` on the free gripper ``y = [r, r']``, with the weights
**chosen before the runs** (models.md §2.3, not in the paper): ``P_T = diag(1e3, 1e3, 1e2, 1e2)``, ``R = 0.1``.
iLQR on the RK4 map, initialised with ``u = 0`` (as the paper's ILQG), ``N`` steps kept fixed while ``T`` varies
(``dt = T / N``: the grid of the temporal optimisation, which scales ``dt``).

* Fig. 4, locomotion (bar 1.2 m on, from hanging on two bars, :func:`vsa_envs.envs.brachiation.brachiation_task`):
  ``J*(T)`` at fixed ``T = 1.30 ... 1.55`` s (paper: 50.44 at 1.3, 1.444 at 1.4), and the temporal optimisation
  of ``T`` (:func:`planners.temporal.optimize_times`) from ``T0 = 1.30`` s (and 1.55 s) to ``T*`` (paper: 1.421 s,
  J = 0.00670, torque within [-0.107, 0.425] N m). ``N = 142``.
* Fig. 5, swing-up (from rest, bar 1.2 m on: **assumed**, :func:`vsa_envs.envs.brachiation.brachiation_swingup_task`):
  ``J*(T) + w_T T`` with ``w_T = 10`` at fixed ``T = 3.0 ... 5.0`` s, and the temporal optimisation to ``T*``
  (paper: 4.437 s), started from the best point of the ``T`` grid and from 3.0 (and 4.437, 5.0) s.
  ``N = round(T0 / 0.01)``.
* How ``T*`` moves with the weights (``P_T`` x10, ``R`` x10, and for the swing-up ``w_T`` /10; only the ratios
  ``P_T : R : w_T`` matter, so ``P_T`` /10 is ``R`` x10 and so on); for the swing-up also ``-dJ*/dT`` at the
  paper's 4.437 s, the ``w_T`` that would make that ``T`` stationary (:func:`planners.sweeps.cost_slope`).
* The OC agent (:class:`planners.agent.OCAgent`) closed loop on the event-based envs ``vsa_envs/Brachiation-v0``
  and ``vsa_envs/BrachiationSwingUp-v0`` at our ``T*``: J from the env's rewards and the grasp time.

What reproduces with the stated weights: the locomotion (J at 1.3 and 1.4 s to 0.1 %, T* = 1.4207 s from either
end of the range, J* = 0.00668 against 0.00670, the torque range), and T* barely moves with the weights. What does
not: the swing-up's T* is 2.391 s, not 4.437 s, from every start (the J*(T) it trades against ``w_T T`` falls by
only ~1 per second near 4.4 s, so ``w_T = 10`` pulls T down); with ``R`` x10 (or ``w_T`` /10) T* comes out at the
paper's 4.437 s, but that was found after the runs, and ``R`` x10 would make the locomotion's J* 10x the paper's.

Run ``python scripts/reproduce_paper1_brachiation.py [--fast] [--json PATH] [--out DIR] [--no-figures]``.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from baselines.reporting import (
    figure_dir,
    progress,
    pyplot,
    record,
    reproduction_main,
)
from planners import ILQRResult, task_problem
from planners.sweeps import cost_slope, duration_sweep
from planners.temporal import TemporalOptions, TemporalResult, optimize_times
from vsa_envs.envs.brachiation import PAPER1_BRACHIATION_P_T, brachiation_swingup_task, brachiation_task
from vsa_envs.models.brachiation import TorqueBrachiator, TorqueBrachiatorParams

PAPER = {
    "J_1.3": 50.44,
    "J_1.4": 1.444,
    "T_loco": 1.421,
    "J_loco": 0.00670,
    "tau_min": -0.107,
    "tau_max": 0.425,
    "T_swing": 4.437,
    "w_T": 10.0,
}
MODEL = TorqueBrachiator(TorqueBrachiatorParams(bars=(1.2,)))
P_T = np.asarray(PAPER1_BRACHIATION_P_T, dtype=np.float64)  # diag(1e3, 1e3, 1e2, 1e2), models.md §2.3
R = 0.1
W_T = PAPER["w_T"]
N_LOCO = 142  # dt = 1.421 / 142 = 10 ms at the paper's optimum
DT_SWING = 0.01  # swing-up: N = round(T0 / 0.01)
LOCO_PAPER_T = (1.30, 1.35, 1.40, 1.45, 1.50, 1.55)  # Fig. 4: 1.3 ... 1.55 s every 0.05 s
SWING_PAPER_T = (3.0, 3.5, 4.0, 4.5, 5.0)  # Fig. 5 (text): 3.0 ... 5.0 s every 0.5 s
LOCO_OPT = TemporalOptions()  # max_step 0.1 (|beta - 1| per step)
SWING_OPT = TemporalOptions(time_weights=W_T, max_step=0.3)  # the swing-up moves by seconds: larger steps


def _pt(P):
    return np.diag(P) if np.ndim(P) == 1 else np.asarray(P)


def loco_problem(T: float, P=P_T, R_=R, N: int = N_LOCO):
    """Locomotion over ``T`` s with ``N`` steps (``dt = T / N``)."""
    return task_problem(MODEL, brachiation_task(MODEL, T=T, dt=T / N, P_T=_pt(P), R=R_))


def swing_problem(T: float, P=P_T, R_=R, N: int | None = None, w_T: float = W_T):
    """Swing-up over ``T`` s with ``N`` steps (default ``round(T / 0.01)``); ``w_T`` is in the task (the
    planners add it through ``time_weights``)."""
    N = max(1, round(T / DT_SWING)) if N is None else N
    return task_problem(MODEL, brachiation_swingup_task(MODEL, T=T, w_T=w_T, dt=T / N, P_T=_pt(P), R=R_))


def _fmt_T(T: float) -> str:
    return f"{T:.4f}".rstrip("0").rstrip(".")


def _sweep(make, Ts, w, desc):
    bar = progress(total=len(Ts), desc=desc)
    out = duration_sweep(make, Ts, time_weight=w, callback=lambda *_: bar.update(1))
    bar.close()
    return out


def _tau_range(res: ILQRResult) -> tuple[float, float]:
    return float(res.u.min()), float(res.u.max())


def _elbow_turns(res: ILQRResult) -> float:
    return float(np.ptp(res.x[:, 1]) / (2 * np.pi))


def _episode(env, agent):
    """One closed-loop episode from the nominal start: ``(J, success, grasp time or nan, failure, steps)``."""
    obs, _ = env.reset(seed=0)
    J, done, t_grasp, info, k = 0.0, False, float("nan"), {}, 0
    while not done:
        k += 1
        obs, reward, terminated, truncated, info = env.step(agent.predict(obs)[0])
        J -= float(reward)
        for ev in info.get("events", ()):
            if ev.name.startswith("grasp"):
                t_grasp = float(ev.time)
        done = terminated or truncated
    return J, bool(info.get("success", False)), t_grasp, info.get("failure"), k


def locomotion(fast: bool, recs: list, data: dict) -> TemporalResult:
    """Fig. 4: J*(T) at fixed T and the temporal optimisation."""
    base = f"RK4, N = {N_LOCO} (dt = T/{N_LOCO}), u = 0 start, P_T = diag(1e3,1e3,1e2,1e2), R = 0.1"
    grid = LOCO_PAPER_T if fast else tuple(np.round(np.arange(1.30, 1.5501, 0.01), 2))
    Ts = tuple(sorted(set(grid) | {PAPER["T_loco"]}))
    sw = _sweep(loco_problem, Ts, 0.0, "Fig. 4: J*(T), locomotion")
    data["loco_sweep"] = sw
    for T, J, res in zip(sw.durations, sw.ilqr_cost, sw.results, strict=True):
        paper = {1.3: PAPER["J_1.3"], 1.4: PAPER["J_1.4"], PAPER["T_loco"]: PAPER["J_loco"]}.get(round(T, 3))
        if round(T, 3) in LOCO_PAPER_T or paper is not None:
            lo, hi = _tau_range(res)
            recs.append(
                record("Fig. 4 locomotion, fixed T", f"J at T = {_fmt_T(T)} s", paper, J,
                       f"{base}; tau in [{lo:.3g}, {hi:.3g}] N m")
            )  # fmt: skip
    if not fast:  # the argmin on the regular grid (the paper's 1.421 s left out of it)
        on_grid = np.isin(np.round(sw.durations, 3), np.round(grid, 3)) & sw.converged
        i = int(np.argmin(np.where(on_grid, sw.ilqr_cost, np.inf)))
        recs.append(
            record("Fig. 4 locomotion, fixed T", "argmin of J on the T grid (s)", PAPER["T_loco"], sw.durations[i],
                   f"{base}; grid {grid[0]:.2f}..{grid[-1]:.2f} s every 0.01 s")
        )  # fmt: skip
    starts = (1.30,) if fast else (1.30, 1.55)
    best = None
    for T0 in progress(starts, desc="Fig. 4: temporal optimisation"):
        t = optimize_times(loco_problem(T0), options=LOCO_OPT)
        case = f"Fig. 4 locomotion, time opt from T0 = {T0:.2f} s"
        s = f"{base}; GD on beta, {t.iterations} steps, {t.solves} solves, {t.status}"
        lo, hi = _tau_range(t.result)
        recs += [
            record(case, "T* (s)", PAPER["T_loco"], t.t_final, s),
            record(case, "J at T*", PAPER["J_loco"], t.cost, s),
            record(case, "tau min (N m)", PAPER["tau_min"], lo, s),
            record(case, "tau max (N m)", PAPER["tau_max"], hi, s),
        ]
        data.setdefault("loco_opt", []).append((T0, t))
        best = t if best is None or t.cost < best.cost else best
    return best


def swingup(fast: bool, recs: list, data: dict) -> TemporalResult:
    """Fig. 5: J*(T) + w_T T at fixed T and the temporal optimisation."""
    base = "RK4, N = round(T/0.01), u = 0 start, P_T = diag(1e3,1e3,1e2,1e2), R = 0.1, w_T = 10, bar at 1.2 m (A)"
    grid = SWING_PAPER_T if fast else tuple(np.round(np.arange(2.0, 5.001, 0.1), 1))
    Ts = tuple(sorted(set(grid) | {PAPER["T_swing"]}))
    sw = _sweep(swing_problem, Ts, W_T, "Fig. 5: J*(T) + w_T T, swing-up")
    data["swing_sweep"] = sw
    for T, Jp, J, res in zip(sw.durations, sw.cost, sw.ilqr_cost, sw.results, strict=True):
        if round(T, 3) in SWING_PAPER_T or round(T, 3) == PAPER["T_swing"]:
            lo, hi = _tau_range(res)
            recs.append(
                record("Fig. 5 swing-up, fixed T", f"J + w_T T at T = {_fmt_T(T)} s", None, Jp,
                       f"{base}; iLQR J = {J:.4g}, tau in [{lo:.3g}, {hi:.3g}] N m, "
                       f"elbow range {_elbow_turns(res):.2f} rev")
            )  # fmt: skip
    on_grid = np.isin(np.round(sw.durations, 3), np.round(grid, 3)) & sw.converged
    i = int(np.argmin(np.where(on_grid, sw.cost, np.inf)))  # the regular grid (the paper's 4.437 s left out)
    recs.append(
        record("Fig. 5 swing-up, fixed T", "argmin of J + w_T T on the T grid (s)", PAPER["T_swing"], sw.durations[i],
               f"{base}; grid {grid[0]:.1f}..{grid[-1]:.1f} s ({len(grid)} points)")
    )  # fmt: skip
    T_grid = float(sw.durations[i])
    starts = [T_grid] + [T for T in ((3.0,) if fast else (3.0, PAPER["T_swing"], 5.0)) if abs(T - T_grid) > 1e-9]
    best = None
    for T0 in progress(starts, desc="Fig. 5: temporal optimisation"):
        t = optimize_times(swing_problem(T0), options=SWING_OPT)
        how = "grid argmin" if T0 == T_grid else "given"
        case = f"Fig. 5 swing-up, time opt from T0 = {_fmt_T(T0)} s ({how})"
        s = f"{base}; GD on beta (max_step 0.3), {t.iterations} steps, {t.solves} solves, {t.status}"
        lo, hi = _tau_range(t.result)
        recs += [
            record(case, "T* (s)", PAPER["T_swing"], t.t_final, s),
            record(case, "J + w_T T at T*", None, t.cost,
                   f"{s}; iLQR J = {t.ilqr_cost:.4g}, tau in [{lo:.3g}, {hi:.3g}] N m, "
                   f"elbow range {_elbow_turns(t.result):.2f} rev"),
        ]  # fmt: skip
        data.setdefault("swing_opt", []).append((T0, t))
        best = t if best is None or t.cost < best.cost else best
    # the time weight that would make the paper's T* stationary with our P_T, R
    T = PAPER["T_swing"]
    res = sw.results[int(np.argmin(np.abs(sw.durations - T)))]
    N = res.u.shape[0]
    slope = cost_slope(lambda T_: swing_problem(T_, N=N), T, h=1e-3, result=res)
    recs.append(
        record("Fig. 5 swing-up, diagnosis", "w_T making T = 4.437 s stationary (-dJ*/dT)", W_T, -slope,
               f"{base}; central difference +-1 ms of re-solved J*, warm-started at 4.437 s")
    )  # fmt: skip
    return best


def weights(fast: bool, recs: list, T_loco: float, T_swing: float) -> None:
    """How T* moves with P_T, R (the paper gives neither) and, for the swing-up, w_T."""
    for name, P, R_ in progress((("P_T x10", 10.0 * P_T, R), ("R x10", P_T, 10.0 * R)), desc="weights, locomotion"):
        t = optimize_times(loco_problem(1.30, P, R_), options=LOCO_OPT)
        s = f"time opt from T0 = 1.30 s, N = {N_LOCO}; {t.iterations} steps, {t.status}; stated weights: {T_loco:.4f} s"
        recs += [
            record(f"weights, locomotion, {name}", "T* (s)", PAPER["T_loco"], t.t_final, s),
            record(f"weights, locomotion, {name}", "J at T*", None, t.cost, s),
        ]
    if fast:  # the swing-up variants need a T grid each (J*(T) has several local minima): full run only
        return
    variants = (("P_T x10", 10.0 * P_T, R, W_T), ("R x10", P_T, 10.0 * R, W_T), ("w_T /10", P_T, R, W_T / 10))
    for name, P, R_, w in progress(variants, desc="weights, swing-up"):
        grid = tuple(np.round(np.arange(2.0, 5.001, 0.2), 1))  # start from the grid's best point

        def make(T_, P=P, R_=R_, w=w):
            return swing_problem(T_, P, R_, w_T=w)

        sw = duration_sweep(make, grid, w)
        T0 = float(sw.durations[sw.best()])
        t = optimize_times(make(T0), options=TemporalOptions(time_weights=w, max_step=SWING_OPT.max_step))
        s = (f"w_T = {w:g}, time opt from the argmin of a 0.2 s grid 2..5 s (T0 = {T0:.1f} s); {t.iterations} "
             f"steps, {t.status}; stated weights: {T_swing:.4f} s")  # fmt: skip
        recs += [
            record(f"weights, swing-up, {name}", "T* (s)", PAPER["T_swing"], t.t_final, s),
            record(f"weights, swing-up, {name}", "J + w_T T at T*", None, t.cost, f"{s}; iLQR J = {t.ilqr_cost:.4g}"),
        ]


def agents(fast: bool, recs: list, T_loco: float, T_swing: float, swing_plan: ILQRResult) -> None:
    """The OC agent closed loop on the event-based envs (grasp at the gripper's closest approach)."""
    import gymnasium as gym

    import vsa_envs  # noqa: F401  (registers the ids)
    from planners.agent import OCAgent

    cases = [
        ("locomotion at the paper's T*", "vsa_envs/Brachiation-v0", PAPER["T_loco"], None),
        ("locomotion at our T*", "vsa_envs/Brachiation-v0", T_loco, None),
        ("swing-up at our T*", "vsa_envs/BrachiationSwingUp-v0", T_swing, swing_plan),
    ]
    if not fast:
        cases.append(("swing-up at the paper's T*", "vsa_envs/BrachiationSwingUp-v0", PAPER["T_swing"], None))
    for name, env_id, T, warm in progress(cases, desc="OC agent, event-based envs"):
        T = round(float(T), 4)
        env = gym.make(env_id, T=T)
        u = env.unwrapped
        u_init = None
        if warm is not None:  # our plan at T*, resampled onto the env's grid: the agent's iLQR starts there
            N = round(T / u.task.dt)
            s = np.linspace(0.0, 1.0, N, endpoint=False) * warm.u.shape[0]
            u_init = warm.u[np.minimum(s.astype(int), warm.u.shape[0] - 1)]
        agent = OCAgent.from_env(env, u_init=u_init)
        J, ok, t_grasp, failure, n_steps = _episode(env, agent)
        w = float(u.task.time_weight)
        planned = agent.plan.cost  # w_T T included (the plan counts what the env charges)
        case = f"OC agent closed loop, {name}"
        grid = f"{env_id}, T = {T} s, dt = {u.task.dt:.6f}, event-based grasp (closest approach)"
        start = "agent's iLQR from our T* plan" if warm is not None else "agent's iLQR from u = 0"
        total = " + w_T T" if w else ""
        past = len(agent.plan.u)
        recs += [
            record(case, f"planned J{total} (agent, +-20 N m box)", None, planned,
                   f"{grid}; {start}; elbow range {_elbow_turns(agent.plan):.2f} rev"),
            record(case, f"closed-loop J{total} (env rewards)", None, J,
                   f"{grid}; success {ok}{'' if failure is None else ', failure ' + str(failure)}; "
                   f"{100 * (J - planned) / abs(planned):+.3f}% vs planned; {n_steps} env steps (plan: {past})"),
            record(case, "grasp time (s)", None, t_grasp, f"{grid}; planned T = {T} s"),
        ]  # fmt: skip


def run(fast: bool = False):
    """All rows. Returns ``(records, data for the figures)``."""
    recs: list = []
    data: dict = {}
    with warnings.catch_warnings():  # rejected line-search trials overflow (a swing-up that spins): harmless
        warnings.simplefilter("ignore", RuntimeWarning)
        with np.errstate(all="ignore"):
            loco = locomotion(fast, recs, data)
            swing = swingup(fast, recs, data)
            data["loco_best"], data["swing_best"] = loco, swing
            weights(fast, recs, loco.t_final, swing.t_final)
            agents(fast, recs, loco.t_final, swing.t_final, swing.result)
    return recs, data


FIGURES = """figures written to --out (default outputs/):
  paper1_fig4_brachiation_locomotion.png  paper 1 Fig. 4: stroboscopic robot at the optimised T*, joint angles
                                          and elbow torque at fixed T = 1.30 ... 1.55 s and at T*, and the
                                          torque at T* magnified in a fourth panel
  paper1_fig5_brachiation_swingup.png     paper 1 Fig. 5 (and Fig. 6 right): stroboscopic robot at T*, joint
                                          angles and elbow torque at fixed T = 3.0 ... 5.0 s and at T*
  paper1_brachiation_cost_vs_T.png        J*(T) of the locomotion (log scale) and J*(T) + w_T T of the
                                          swing-up on the T grid, with the temporal optimisation's paths and
                                          the paper's T*
"""


def _robot(ax, res: ILQRResult, frames: int, title: str) -> None:
    arm = MODEL.arm(0).params
    q1, q2 = res.x[:, 0], res.x[:, 1]
    ex, ey = arm.l1 * np.sin(q1), -arm.l1 * np.cos(q1)
    gx, gy = ex + arm.l2 * np.sin(q1 + q2), ey - arm.l2 * np.cos(q1 + q2)
    idx = np.linspace(0, len(q1) - 1, frames).round().astype(int)
    for j, k in enumerate(idx):
        a = 0.25 + 0.75 * j / max(1, frames - 1)
        ax.plot([0, ex[k], gx[k]], [0, ey[k], gy[k]], "-", color="tab:blue", alpha=a, lw=1.5)
        ax.plot([ex[k]], [ey[k]], "o", color="tab:blue", alpha=a, ms=5)
        ax.plot([gx[k]], [gy[k]], "o", color="tab:red", alpha=a, ms=3)
    ax.plot(gx, gy, ":", color="tab:red", lw=0.8)
    bars = [-1.2, 0.0, 1.2]
    ax.plot(bars, [0, 0, 0], "ks", ms=6)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)


def _overlay(axq, axu, sweep, Ts, best: TemporalResult, label_best: str):
    cmap = pyplot().get_cmap("viridis")
    for j, T in enumerate(Ts):
        i = int(np.argmin(np.abs(sweep.durations - T)))
        res = sweep.results[i]
        c = cmap(j / max(1, len(Ts) - 1))
        axq.plot(res.t, res.x[:, 0], color=c, lw=0.9, ls="--")
        axq.plot(res.t, res.x[:, 1], color=c, lw=0.9, label=f"T = {T:g} s")
        axu.step(res.t[:-1], res.u[:, 0], where="post", color=c, lw=0.9, label=f"T = {T:g} s")
    r = best.result
    axq.plot(r.t, r.x[:, 0], "k--", lw=1.8)
    axq.plot(r.t, r.x[:, 1], "k-", lw=1.8, label=label_best)
    axu.step(r.t[:-1], r.u[:, 0], where="post", color="k", lw=1.8, label=label_best)
    axq.set_ylabel("joint angle (rad): q1 dashed, q2 solid")
    axu.set_ylabel("elbow torque tau (N m)")
    for ax in (axq, axu):
        ax.set_xlabel("time t (s)")
        ax.grid(alpha=0.3)


def figures(data, out: Path) -> list[Path]:
    plt = pyplot()
    paths = []
    d = figure_dir(out)

    loco = data["loco_best"]
    fig, axes = plt.subplots(1, 4, figsize=(20, 4.4), gridspec_kw={"width_ratios": (1, 1, 1, 0.8)})
    _robot(axes[0], loco.result, 9, f"Locomotion at T* = {loco.t_final:.4f} s")
    _overlay(axes[1], axes[2], data["loco_sweep"], LOCO_PAPER_T, loco, f"T* = {loco.t_final:.4f} s")
    axes[1].set_title("Joint angles", fontsize=10)
    axes[2].set_title("Elbow torque", fontsize=10)
    # the torque at T* is ~100x smaller than at the fixed T: its own panel (an inset would cover the curves)
    r = loco.result
    axes[3].step(r.t[:-1], r.u[:, 0], where="post", color="k", lw=1.2)
    axes[3].set_title(f"Elbow torque at T* (zoom): tau in [{r.u.min():.3f}, {r.u.max():.3f}] N m", fontsize=10)
    axes[3].set_xlabel("time t (s)")
    axes[3].set_ylabel("elbow torque tau (N m)")
    axes[3].grid(alpha=0.3)
    axes[3].legend(*axes[2].get_legend_handles_labels(), fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                   frameon=False)  # fmt: skip
    fig.tight_layout()
    p = d / "paper1_fig4_brachiation_locomotion.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)

    swing = data["swing_best"]
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.4))
    _robot(axes[0], swing.result, 25, f"Swing-up at T* = {swing.t_final:.3f} s")
    _overlay(axes[1], axes[2], data["swing_sweep"], SWING_PAPER_T, swing, f"T* = {swing.t_final:.3f} s")
    axes[1].set_title("Joint angles", fontsize=10)
    axes[2].set_title("Elbow torque", fontsize=10)
    axes[2].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    p = d / "paper1_fig5_brachiation_swingup.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    for ax, key, opt_key, paper_T, ylab, log in (
        (axes[0], "loco_sweep", "loco_opt", PAPER["T_loco"], "J*(T)", True),
        (axes[1], "swing_sweep", "swing_opt", PAPER["T_swing"], "J*(T) + w_T T", False),
    ):
        sw = data[key]
        ax.plot(sw.durations, sw.cost, "o-", color="tab:blue", ms=3, label="fixed T (u = 0 start)")
        for T0, t in data[opt_key]:
            Tpath = T0 / t.scale_history[:, 0]  # scale = dt_initial / dt
            ax.plot(Tpath, t.cost_history, ".-", lw=0.8, label=f"time opt from {T0:g} s -> {t.t_final:.4g} s")
        ax.axvline(paper_T, color="tab:red", ls=":", label=f"paper T* = {paper_T} s")
        ax.set_xlabel("movement duration T (s)")
        ax.set_ylabel(ylab)
        if log:
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_title("Locomotion (Fig. 4)", fontsize=10)
    axes[1].set_title("Swing-up, w_T = 10 (Fig. 5)", fontsize=10)
    fig.tight_layout()
    p = d / "paper1_brachiation_cost_vs_T.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    paths.append(p)
    return paths


def main(argv=None) -> int:
    fast_help = (
        "the paper's T values only (no fine T grids), one start per temporal optimisation, weight "
        "variations of the locomotion only, no agent at the paper's swing-up T"
    )
    title = "Paper 1, Sec. III-B: torque-driven brachiator (Fig. 4 locomotion, Fig. 5 swing-up)"
    return reproduction_main(__doc__, FIGURES, fast_help, run, figures, title, argv)


if __name__ == "__main__":
    raise SystemExit(main())
