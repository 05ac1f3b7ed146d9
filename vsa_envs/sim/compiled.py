"""The simulator's one step: the event-located RK4 step of :mod:`vsa_envs.sim.simulator` as one call, compiled.

The functions of :data:`TEMPLATE` are the only implementation of the step (RK4 sub-steps with the command held,
the guards watched along the RK4 interpolant of every sub-step, grazing found through the cubic Hermite model of
the guard, Brent's method on the event time to ``event_tol``, the jump, the held command re-based by
``control_jump``, the rest of the sub-step in the new mode; or time-based switching at given instants; see
:mod:`vsa_envs.sim.simulator`), written on a model's :class:`~vsa_envs.models.hybrid.ModelKernels`: the same
functions that numpy runs in :class:`~vsa_envs.models.hybrid.KernelModel`. They also evaluate the quadratic
running cost of the step (paper 1 eq. 8, paper 2 eq. 19; left-point rule) in the same call, and step a batch of
systems (each row with its own constants and phase in the task's phase table) in one call for the envs.
:func:`compile_kernels` compiles them with numba; :func:`interpret_kernels` runs the same source as Python, on a
model's kernels or, for a model without them, on kernels that call its methods (:func:`method_kernels`).

How the functions are made. The functions below, from :data:`TEMPLATE`, call the robot's kernels by the
global names ``model_f``, ``model_disturbance``, ``model_guard``, ``model_guard_gradient``, ``model_jump`` and
``model_control_jump``. :func:`compile_kernels` makes a copy of each of them whose globals bind those names
to one robot's kernels (compiled with ``numba.njit``), named after the robot and a hash of the code that is
compiled (its tag, :func:`_source_hash`), and compiles it with numba's disk cache (``cache=True``): the first
process that steps a robot pays the compilation (7-14 s of CPU time on these 2-core machines, announced once on
stderr and logged at INFO level by the ``vsa_envs`` logger), later processes load it from the cache in well under
a second. The tag hashes the code of the template's functions and of the robot's kernels with the helpers,
constants and arrays they use (found through their globals, recursively), without docstrings, comments or layout:
a change there compiles afresh, an edit elsewhere in their files keeps the cache (numba's cache index is stamped
with the tag, not with a hash of the whole file: :class:`_TaggedLocator`). ``ModelKernels.source`` is not read.

Without numba (or with ``VSA_ENVS_NO_NUMBA=1`` in the environment) the template runs as Python
(:func:`interpret_kernels`): the same code, slowly.

Brent's method is the algorithm of SciPy's ``brentq`` (``scipy/optimize/Zeros/brentq.c``), with its
``xtol = event_tol``, ``rtol = 4 eps`` and ``maxiter = 100``.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import inspect
import linecache
import logging
import math
import os
import sys
import textwrap
import types
from typing import Any

import numpy as np

from vsa_envs.models import hybrid as hybrid_module
from vsa_envs.models.hybrid import Array, HybridModel, ModelKernels
from vsa_envs.sim.events import Event

__all__ = ["HAVE_NUMBA", "compile_kernels", "compiled_available", "interpret_kernels", "method_kernels"]

log = logging.getLogger("vsa_envs")

try:
    if os.environ.get("VSA_ENVS_NO_NUMBA"):
        raise ImportError("disabled by VSA_ENVS_NO_NUMBA")
    import numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised by the tests through VSA_ENVS_NO_NUMBA
    numba = None
    HAVE_NUMBA = False

#: status codes of a step: fine, too many events, the state left the bound, a non-finite state, a non-finite
#: action (nothing was stepped), a scheduled switch whose transition does not leave the mode it meets
OK, ZENO, OUT_OF_RANGE, NON_FINITE, BAD_ACTION, BAD_SCHEDULE = 0, 1, 2, 3, 4, 5
#: the env's failure reason of each status that ends an episode
FAILURES = {ZENO: "zeno", OUT_OF_RANGE: "state_out_of_range", NON_FINITE: "non_finite_state",
            BAD_SCHEDULE: "bad_schedule"}
_EPS = float(np.finfo(np.float64).eps)


def workspace(n: int, m: int, K: int) -> Array:
    """The scratch ``ws`` of :func:`step_one` / :func:`step_batch` for a model of ``n`` states, ``m`` inputs and
    ``K`` transitions, ``(17, max(n, m, 2, 2 K))``."""
    return np.empty((17, max(n, m, 2, 2 * K)))


def compiled_available() -> bool:
    """Whether the compiled steps can be used (numba imports and ``VSA_ENVS_NO_NUMBA`` is not set)."""
    return HAVE_NUMBA


# ================================================================================================
# generic helpers (no robot kernels): compiled once for every robot (:data:`GENERIC`), called from the template and
# from Python (the numpy path and the observations of every path); plain Python without numba
# ================================================================================================
#: the rows of an env step's accounting ``F (9, B)`` (:func:`_account_row`): the running-cost terms per second, the
#: clock at the start and the end of the step, the step's cost parts and its cost, the events' and the failure's
#: charges (zero here; the episode's rules add them)
F_TRACKING, F_CONTROL, F_T0, F_T1, F_COST_TRACKING, F_COST_CONTROL, F_COST, F_COST_EVENTS, F_COST_FAILURE = range(9)
N_ACCOUNT = 9


def _cost_parts(F, b, dt):
    """Row ``b``'s cost parts from its running-cost terms (left-point rule): ``tracking dt``, ``control dt`` and the
    running cost ``(tracking + control) dt`` (the step's cost before the events' and the failure's charges)."""
    tr, co = F[0, b], F[1, b]
    F[4, b] = tr * dt
    F[5, b] = co * dt
    F[6, b] = (tr + co) * dt


def _account_row(steps, b, tracking, control, dt, phase_t0, attend_after, F):
    """The generic accounting of row ``b``'s step from step index ``steps[b]`` (advanced in place): the running-cost
    terms, the clock ``(t, t1)`` and the cost parts into column ``b`` of ``F`` (:data:`N_ACCOUNT` rows), the charges
    zeroed. Returns whether the time rule needs the episode's rules: ``t1 - phase_t0 >= attend_after``."""
    k = steps[b]
    t1 = (k + 1) * dt
    F[0, b] = tracking
    F[1, b] = control
    F[2, b] = k * dt
    F[3, b] = t1
    _cost_parts(F, b, dt)
    F[7, b] = 0.0
    F[8, b] = 0.0
    steps[b] = k + 1
    return t1 - phase_t0 >= attend_after


def account_batch(steps, tracking, control, dt, phase_t0, phases, attend_after, F):
    """:func:`_account_row` for every row (the numpy path's accounting, the compiled step's own): the number of rows
    the time rule flags."""
    late = 0
    for b in range(steps.shape[0]):
        if _account_row(steps, b, tracking[b], control[b], dt, phase_t0[b], attend_after[phases[b]], F):
            late += 1
    return late


def cost_parts_batch(F, dt):
    """:func:`_cost_parts` for every row (after the episode's rules changed a row's running-cost terms)."""
    for b in range(F.shape[1]):
        _cost_parts(F, b, dt)


def _clipped(v, lo, hi):
    """``minimum(maximum(v, lo), hi)`` as numpy computes it (a bound where equal, NaN kept)."""
    if v <= lo:
        v = lo
    if v >= hi:
        v = hi
    return v


def _task_row(k, phase, phase_time, dt, multiphase, ref, low, high, out, b, c):
    """Row ``b``'s task features into ``out[b, c:]`` (clipped): ``[phase, phase_time, k dt]`` for a multi-phase task,
    the periodic reference's tabulated features ``ref[k]`` otherwise."""
    if multiphase:
        out[b, c] = _clipped(float(phase), low[c], high[c])
        out[b, c + 1] = _clipped(phase_time, low[c + 1], high[c + 1])
        out[b, c + 2] = _clipped(k * dt, low[c + 2], high[c + 2])
    else:
        for i in range(ref.shape[1]):
            out[b, c + i] = _clipped(ref[k, i], low[c + i], high[c + i])


def task_features_rows(steps, phases, phase_time, dt, multiphase, ref, out):
    """The task features ``(B, f)`` of :func:`observe_rows` into ``out`` (unclipped); -1 where a step index is beyond
    ``ref``'s rows (nothing written)."""
    if not multiphase:
        for b in range(steps.shape[0]):
            if steps[b] >= ref.shape[0]:
                return -1
    lo = np.full(out.shape[1], -np.inf)
    hi = np.full(out.shape[1], np.inf)
    for b in range(steps.shape[0]):
        _task_row(steps[b], phases[b], phase_time[b], dt, multiphase, ref, lo, hi, out, b, 0)
    return 0


def observe_rows(X, modes, steps, phases, phase_t0, dt, feats, tfeats, n_modes, multiphase, ref, low, high, out):
    """The observations ``out (B, d)`` (float32) of the rows: ``[x, feats, mode one-hot (n_modes), task features]``,
    each clipped to ``[low, high]`` in float64 and then rounded; the state features ``feats (B, e)`` are the robot's
    (computed in Python), the task features ``tfeats (B, f)`` a robot's own where it has columns, else those of
    :func:`_task_row` (the phase time ``steps dt - phase_t0``). Returns -1 where a step index is beyond ``ref``'s
    rows (nothing written), else 0."""
    B, n = X.shape
    e = feats.shape[1]
    given = tfeats.shape[1] > 0
    if not multiphase and not given:
        for b in range(B):
            if steps[b] >= ref.shape[0]:
                return -1
    for b in range(B):
        for i in range(n):
            out[b, i] = _clipped(X[b, i], low[i], high[i])
        for i in range(e):
            out[b, n + i] = _clipped(feats[b, i], low[n + i], high[n + i])
        c = n + e
        for i in range(n_modes):
            out[b, c + i] = _clipped(1.0 if i == modes[b] else 0.0, low[c + i], high[c + i])
        c += n_modes
        if given:
            for i in range(tfeats.shape[1]):
                out[b, c + i] = _clipped(tfeats[b, i], low[c + i], high[c + i])
        else:
            _task_row(steps[b], phases[b], steps[b] * dt - phase_t0[b], dt, multiphase, ref, low, high, out, b, c)
    return 0


#: the generic helpers, compiled where numba is there (module globals replaced by their dispatchers below)
GENERIC = ("_cost_parts", "_account_row", "account_batch", "cost_parts_batch", "_clipped", "_task_row",
           "task_features_rows", "observe_rows")
if HAVE_NUMBA:
    for _name in GENERIC:
        _opts: dict[str, Any] = {"cache": True, "_nrt": _name == "task_features_rows"}
        globals()[_name] = numba.njit(**_opts)(globals()[_name])
    del _name, _opts


# ================================================================================================
# the template: compiled once per robot with the model_* names bound to its kernels
# ================================================================================================
def _add_disturbance(mode, x, w, c, out, tmp):
    """``out += disturbance(x, w)`` (``tmp``: scratch of the same size)."""
    model_disturbance(mode, x, w, c, tmp)  # noqa: F821 - bound by compile_kernels
    for i in range(out.shape[0]):
        out[i] = out[i] + tmp[i]


def _field(mode, x, u, w, has_w, c, out, tmp):
    """``f(x, u)`` (+ ``disturbance(x, w)``) into ``out``; ``tmp`` is scratch of the same size."""
    model_f(mode, x, u, c, out)  # noqa: F821 - bound by compile_kernels
    if has_w:
        _add_disturbance(mode, x, w, c, out, tmp)


def _rk4(mode, x, u, w, has_w, c, h, out, ws):
    """One RK4 step of length ``h`` from ``x`` into ``out`` (``ws``: scratch ``(6, n)``); the arithmetic of
    :func:`vsa_envs.sim.integrators.rk4`. (:func:`_field` written out: a call less per stage.)"""
    n = x.shape[0]
    model_f(mode, x, u, c, ws[0, :n])  # noqa: F821
    if has_w:
        _add_disturbance(mode, x, w, c, ws[0, :n], ws[5, :n])
    _rk4_stages(mode, x, u, w, has_w, c, h, out, ws)


def _rk4_stages(mode, x, u, w, has_w, c, h, out, ws):
    """:func:`_rk4` given its first stage, the field at ``x``, in ``ws[0]`` (a sub-step that starts where the last
    one ended without an event: :func:`_first_event` evaluated that field there, the same arithmetic)."""
    n = x.shape[0]
    k1, k2, k3, k4, y, tmp = ws[0, :n], ws[1, :n], ws[2, :n], ws[3, :n], ws[4, :n], ws[5, :n]
    a = 0.5 * h
    for i in range(n):
        y[i] = x[i] + a * k1[i]
    model_f(mode, y, u, c, k2)  # noqa: F821
    if has_w:
        _add_disturbance(mode, y, w, c, k2, tmp)
    for i in range(n):
        y[i] = x[i] + a * k2[i]
    model_f(mode, y, u, c, k3)  # noqa: F821
    if has_w:
        _add_disturbance(mode, y, w, c, k3, tmp)
    for i in range(n):
        y[i] = x[i] + h * k3[i]
    model_f(mode, y, u, c, k4)  # noqa: F821
    if has_w:
        _add_disturbance(mode, y, w, c, k4, tmp)
    b = h / 6.0
    for i in range(n):
        out[i] = x[i] + b * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


def _guard_at(k, mode, x0, u, w, has_w, c, s, xs, ws):
    """``g_k(rk4(x0, u, s))`` (the state into ``xs``)."""
    _rk4(mode, x0, u, w, has_w, c, s, xs, ws)
    return model_guard(k, xs, c)  # noqa: F821


def _crossed(direction, g0, g1):
    if direction < 0:
        return g0 > 0.0 and g1 <= 0.0
    if direction > 0:
        return g0 < 0.0 and g1 >= 0.0
    return (g0 > 0.0 and g1 <= 0.0) or (g0 < 0.0 and g1 >= 0.0)


def _hermite_extrema(g0, g1, d0, d1, h, out):
    """Interior critical points of the cubic Hermite model of ``g`` on ``[0, h]`` into ``out (2,)``, sorted;
    returns how many (:func:`vsa_envs.sim.simulator._hermite_extrema`)."""
    c = h * d0
    a = 2.0 * (g0 - g1) + h * (d0 + d1)
    b = 3.0 * (g1 - g0) - h * (2.0 * d0 + d1)
    qa, qb = 3.0 * a, 2.0 * b
    r0 = r1 = -1.0
    nr = 0
    if qa == 0.0:
        if qb != 0.0:
            r0 = -c / qb
            nr = 1
    else:
        disc = qb * qb - 4.0 * qa * c
        if not disc >= 0.0:
            return 0
        q = -0.5 * (qb + math.copysign(math.sqrt(disc), qb))
        if q != 0.0:
            r0, r1 = q / qa, c / q
            nr = 2
    m = 0
    if nr >= 1 and 0.0 < r0 < 1.0:
        out[m] = h * r0
        m += 1
    if nr == 2 and 0.0 < r1 < 1.0:
        out[m] = h * r1
        m += 1
    if m == 2 and out[1] < out[0]:
        out[0], out[1] = out[1], out[0]
    return m


def _brentq(k, mode, x0, u, w, has_w, c, xa, xb, fa, fb, xtol, xs, ws):
    """Root of ``g_k(rk4(x0, u, s))`` on ``[xa, xb]`` (values ``fa``, ``fb`` there): SciPy's brentq."""
    rtol = 4.0 * 2.220446049250313e-16
    xpre, xcur = xa, xb
    fpre, fcur = fa, fb
    xblk, fblk, spre, scur = 0.0, 0.0, 0.0, 0.0
    if fpre == 0.0:
        return xpre
    if fcur == 0.0:
        return xcur
    for _ in range(100):
        if fpre != 0.0 and fcur != 0.0 and (math.copysign(1.0, fpre) != math.copysign(1.0, fcur)):
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (xtol + rtol * abs(xcur)) / 2.0
        sbis = (xblk - xcur) / 2.0
        if fcur == 0.0 or abs(sbis) < delta:
            return xcur
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:
                stry = -fcur * (xcur - xpre) / (fcur - fpre)  # interpolate
            else:
                dpre = (fpre - fcur) / (xpre - xcur)  # extrapolate
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            if 2.0 * abs(stry) < min(abs(spre), 3.0 * abs(sbis) - delta):
                spre, scur = scur, stry  # good short step
            else:
                spre, scur = sbis, sbis  # bisect
        else:
            spre, scur = sbis, sbis  # bisect
        xpre, fpre = xcur, fcur
        if abs(scur) > delta:
            xcur += scur
        else:
            xcur += delta if sbis > 0 else -delta
        fcur = _guard_at(k, mode, x0, u, w, has_w, c, xcur, xs, ws)
    return xcur


def _watches(mode, row, tr_source):
    """Whether the phase-table row ``row (K,)`` watches a transition leaving ``mode``."""
    for k in range(tr_source.shape[0]):
        if tr_source[k] == mode and row[k] >= 0:
            return True
    return False


def _first_event(x0, x1, mode, u, w, has_w, c, h, row, tr_source, tr_direction, event_tol, ws, wsg, ext, gd, known):
    """The earliest transition leaving ``mode`` that the phase-table row ``row`` watches (``row[k] >= 0``; in the
    order of :func:`_watch_list`) whose guard crosses on ``(0, h]``: ``(tau, k, ends_known)``, ``k = -1`` if none
    (:meth:`HybridSimulator._first_event`). ``x1 = rk4(x0, h)`` and ``ws[0]`` holds that step's first stage,
    the field at ``x0`` (:func:`_rk4`'s ``k1``, the same arithmetic as :func:`_field`: used, not recomputed).

    ``gd (2 K,)``: each watched guard's value and rate ``(g, dg/dx . f)`` at ``x0`` where ``known`` (the last
    sub-step, in this mode and phase, with this command, ended at ``x0`` without an event: its values at its end,
    the same arithmetic), and on return those at ``x1``, with the field at ``x1`` in ``wsg[1]``, where
    ``ends_known`` (the next sub-step from ``x1`` may use them)."""
    n = x0.shape[0]
    f0, f1, grad, xs = wsg[0, :n], wsg[1, :n], wsg[2, :n], wsg[3, :n]
    best_tau, best_k = 0.0, -1
    if not _watches(mode, row, tr_source):
        return best_tau, best_k, False
    if not known:
        for i in range(n):
            f0[i] = ws[0, i]
    _field(mode, x1, u, w, has_w, c, f1, grad)
    for k in range(tr_source.shape[0]):
        if tr_source[k] != mode or row[k] < 0:
            continue
        direction = tr_direction[k]
        if known:
            g0, d0 = gd[2 * k], gd[2 * k + 1]
        else:
            g0 = model_guard(k, x0, c)  # noqa: F821
            model_guard_gradient(k, x0, c, grad)  # noqa: F821
            d0 = 0.0
            for i in range(n):
                d0 += grad[i] * f0[i]
        g1 = model_guard(k, x1, c)  # noqa: F821
        model_guard_gradient(k, x1, c, grad)  # noqa: F821
        d1 = 0.0
        for i in range(n):
            d1 += grad[i] * f1[i]
        gd[2 * k], gd[2 * k + 1] = g1, d1
        n_ext = _hermite_extrema(g0, g1, d0, d1, h, ext)
        sa, ga = 0.0, g0
        tau = -1.0
        for jj in range(n_ext + 1):
            s = ext[jj] if jj < n_ext else h
            if best_k >= 0 and sa >= best_tau:
                break  # an earlier transition already fires
            gs = g1 if s == h else _guard_at(k, mode, x0, u, w, has_w, c, s, xs, ws)
            if _crossed(direction, ga, gs):
                if gs == 0.0:
                    tau = s
                else:
                    tau = _brentq(k, mode, x0, u, w, has_w, c, sa, s, ga, gs, event_tol, xs, ws)
                break
            sa, ga = s, gs
        if tau >= 0.0 and (best_k < 0 or tau < best_tau):
            best_tau, best_k = tau, k
    return best_tau, best_k, best_k < 0


def _no_event(x0, x1, mode, u, w, has_w, c, h, row, tr_source, tr_direction, event_tol, ws, wsg, ext, gd, known):
    """:func:`_first_event` of a robot whose guard is :func:`~vsa_envs.models.hybrid.no_guard` (it never
    crosses): none, without compiling the event location."""
    return 0.0, -1, False


def _watch_list(mode, row, tr_source, out):
    """The transitions leaving ``mode`` that the phase-table row ``row (K,)`` watches (``row[k] >= 0``) into
    ``out`` (-1 terminated). (The step itself scans the row in :func:`_first_event`, in this order, without the
    list: no allocation per call.)"""
    m = 0
    for k in range(tr_source.shape[0]):
        if tr_source[k] == mode and row[k] >= 0:
            out[m] = k
            m += 1
    if m < out.shape[0]:
        out[m] = -1


def _scheduled_step(x, u_in, w, has_w, c, t, mode, first, fcfg, icfg, sched, ws, x_out, ev):
    """:func:`_step_one` with time-based switching (paper 2 eqs. 3-5): the guards are ignored; the switches
    ``sched[first:]`` (rows ``[time, transition]``, times non-decreasing) with ``t < time <= t + dt`` fire at exactly
    their times (integrate to it, jump, re-base the command, go on in the new mode), in order; a switch at
    ``t + dt`` fires in this step (the end state is post-jump). After a switch the sub-steps restart from it (of
    ``h = dt / substeps``, the last one cut at ``t + dt``). Status ``BAD_SCHEDULE``: a switch whose transition does
    not leave the mode it meets (the state at the switch in ``x_out``)."""
    n = x.shape[0]
    m = u_in.shape[0]
    dt = fcfg[1]
    substeps, max_events, K = icfg[1], icfg[2], icfg[5]
    tr_source = icfg[6 : 6 + K]
    tr_target = icfg[6 + K : 6 + 2 * K]
    xa, x1 = ws[10, :n], ws[11, :n]
    u, u2 = ws[13, :m], ws[14, :m]
    for i in range(m):
        u[i] = u_in[i]
    for i in range(n):
        xa[i] = x[i]
    h = dt / substeps
    t_end = t + dt
    j = first
    while j < sched.shape[0] and sched[j, 0] <= t:
        j += 1
    n_ev = 0
    status = OK
    while (j < sched.shape[0] and sched[j, 0] <= t_end) or t < t_end - 1e-15:
        t_next = min(t + h, t_end)
        if j < sched.shape[0] and sched[j, 0] <= t_next:
            T = sched[j, 0]
            k = int(sched[j, 1])
            tau = T - t
            if tau > 0.0:
                _rk4(mode, xa, u, w, has_w, c, tau, x1, ws)
                for i in range(n):
                    xa[i] = x1[i]
            if tr_source[k] != mode:
                status = BAD_SCHEDULE
                break
            ev[n_ev, 0] = T
            ev[n_ev, 1] = k
            for i in range(n):
                ev[n_ev, 2 + i] = xa[i]
            if n_ev >= max_events:
                status = ZENO
                break
            model_jump(k, xa, c, x1)  # noqa: F821
            for i in range(n):
                xa[i] = x1[i]
                ev[n_ev, 2 + n + i] = x1[i]
            n_ev += 1
            mode = tr_target[k]
            model_control_jump(k, u, u2)  # noqa: F821
            for i in range(m):
                u[i] = u2[i]
            t = T
            j += 1
            continue
        _rk4(mode, xa, u, w, has_w, c, t_next - t, x1, ws)
        for i in range(n):
            xa[i] = x1[i]
        t = t_next
    for i in range(n):
        x_out[i] = xa[i]
    return mode, n_ev, status


def _step_one(x, u_in, w, has_w, c, t, mode, phase, fcfg, icfg, table, sched, ws, x_out, ev):
    """:func:`step_one` with the time ``t``, the mode, the phase-table row ``phase`` and ``has_w`` given (not read
    from ``fcfg`` / ``icfg``): what :func:`step_batch` calls per row. Time-based switching where ``icfg`` says so
    (:func:`_scheduled_step` from the schedule's row ``phase``)."""
    if icfg[7 + 4 * icfg[5]] != 0:
        return _scheduled_step(x, u_in, w, has_w, c, t, mode, phase, fcfg, icfg, sched, ws, x_out, ev)
    n = x.shape[0]
    m = u_in.shape[0]
    dt, event_tol = fcfg[1], fcfg[2]
    substeps, max_events, K = icfg[1], icfg[2], icfg[5]
    tr_source = icfg[6 : 6 + K]
    tr_target = icfg[6 + K : 6 + 2 * K]
    tr_direction = icfg[6 + 2 * K : 6 + 3 * K]
    xa, x1, xm = ws[10, :n], ws[11, :n], ws[12, :n]
    u, u2, ext, gd = ws[13, :m], ws[14, :m], ws[15, :2], ws[16, : 2 * K]
    for i in range(m):
        u[i] = u_in[i]
    for i in range(n):
        xa[i] = x[i]
    h = dt / substeps
    n_ev = 0
    status = OK
    tau = 0.0
    known = False  # the field at xa is in ws[7] and the watched guards' values and rates there in gd
    for s in range(substeps):
        ts = t + s * h
        remaining = h
        while True:
            if known:  # the last sub-step ended here without an event: its end's field is this one's first stage
                for i in range(n):
                    ws[0, i] = ws[7, i]
                _rk4_stages(mode, xa, u, w, has_w, c, remaining, x1, ws)
            else:
                _rk4(mode, xa, u, w, has_w, c, remaining, x1, ws)
            k = -1
            if K > 0:
                tau, k, known = _first_event(xa, x1, mode, u, w, has_w, c, remaining, table[phase], tr_source,
                                             tr_direction, event_tol, ws[:6], ws[6:10], ext, gd, known)  # fmt: skip
            if k < 0:
                for i in range(n):
                    xa[i] = x1[i]
                break
            known = False
            if tau == remaining:
                for i in range(n):
                    xm[i] = x1[i]
            else:
                _rk4(mode, xa, u, w, has_w, c, tau, xm, ws)
            ts = ts + tau
            ev[n_ev, 0] = ts
            ev[n_ev, 1] = k
            for i in range(n):
                ev[n_ev, 2 + i] = xm[i]
            if n_ev >= max_events:  # (its time and state kept in the row past the last: ev has max_events + 1)
                status = ZENO
                break
            model_jump(k, xm, c, xa)  # noqa: F821
            for i in range(n):
                ev[n_ev, 2 + n + i] = xa[i]
            n_ev += 1
            phase = table[phase, k]
            mode = tr_target[k]
            model_control_jump(k, u, u2)  # noqa: F821 - the rest of the step holds the re-based command
            for i in range(m):
                u[i] = u2[i]
            remaining = remaining - tau
            if remaining <= event_tol:
                break
        if status != OK:
            break
    for i in range(n):
        x_out[i] = xa[i]
    return mode, n_ev, status


def step_one(x, u_in, w, c, fcfg, icfg, table, sched, ws, x_out, ev):
    """One control step of one system (:meth:`HybridSimulator.step`).

    ``fcfg = [t, dt, event_tol, bound]``; ``icfg = [mode, substeps, max_events, has_w, phase, K, source (K),
    target (K), direction (K), unused (K), has_ref, timed]`` (:func:`int_config`); event-based switching
    (``timed = 0``): ``table (P, K)`` is the phase table (:class:`~vsa_envs.sim.HybridSimulator`), the step starting
    in row ``phase``; time-based (``timed = 1``): ``sched (S, 2)`` the switches ``[time, transition]``, from row
    ``phase`` (:func:`_scheduled_step`). ``ws``: scratch (:func:`workspace`). The end state goes into ``x_out``, the
    events into the rows of ``ev (E, 2 + 2 n)`` as ``[time, transition, x-, x+]``. Returns ``(mode, n_events,
    status)`` (status ``ZENO`` when more than ``max_events`` events fired: ``n_events`` then counts those kept,
    ``x_out`` is the state at the last, and ``ev``'s next row holds the time, transition and pre-jump state of the
    event past the limit; ``ev`` has ``max_events + 1`` rows).
    """
    return _step_one(x, u_in, w, icfg[3] != 0, c, fcfg[0], icfg[0], icfg[4], fcfg, icfg, table, sched, ws, x_out,
                     ev)


def quadratic_terms(x, x_ref, has_ref, u, Q, R):
    """``(e^T Q e, u^T R u)`` with ``e = x - x_ref`` (``x`` itself without a reference)."""
    n, m = x.shape[0], u.shape[0]
    tracking = 0.0
    for i in range(n):
        ei = x[i] - x_ref[i] if has_ref else x[i]
        row = 0.0
        for j in range(n):
            ej = x[j] - x_ref[j] if has_ref else x[j]
            row += Q[i, j] * ej
        tracking += row * ei
    control = 0.0
    for i in range(m):
        row = 0.0
        for j in range(m):
            row += R[i, j] * u[j]
        control += row * u[i]
    return tracking, control


def _has_w(w):
    """Whether the disturbance ``w`` is not all zeros."""
    for i in range(w.shape[0]):
        if w[i] != 0.0:
            return True
    return False


def _env_step(x, a, w, c, Q, R, x_ref, has_ref, act, lim, t, mode, phase, fcfg, icfg, table, sched, ws, x_out, u_out,
              ev):
    """:func:`env_step` with the time ``t``, the mode, the phase and ``has_ref`` given (not read from ``fcfg`` /
    ``icfg``, which it does not write): what :func:`step_batch` calls per row."""
    n, m = x.shape[0], a.shape[0]
    for i in range(m):
        if not math.isfinite(a[i]):
            return mode, 0, BAD_ACTION, 0.0, 0.0
    for i in range(m):
        ai = a[i]
        ai = -1.0 if ai < -1.0 else (1.0 if ai > 1.0 else ai)
        u_out[i] = ai * act[0, i] + act[1, i]
    tracking, control = quadratic_terms(x, x_ref, has_ref, u_out, Q, R)
    mode_next, n_ev, status = _step_one(x, u_out, w, _has_w(w), c, t, mode, phase, fcfg, icfg, table, sched, ws,
                                        x_out, ev)
    if status == OK:
        sq = 0.0
        finite = True
        for i in range(n):
            v = x_out[i]
            if v < lim[0, i]:
                v = lim[0, i]
            elif v > lim[1, i]:
                v = lim[1, i]
            x_out[i] = v
            sq += v * v
            finite = finite and math.isfinite(v)
        if not sq < fcfg[3]:
            status = OUT_OF_RANGE if finite else NON_FINITE
            for i in range(n):
                x_out[i] = x[i]
            mode_next = mode
    return mode_next, n_ev, status, tracking, control


def env_step(x, a, w, c, Q, R, x_ref, act, lim, fcfg, icfg, table, sched, ws, x_out, u_out, ev):
    """An env's step: the action ``a (m,)`` to the control ``u_out = offset + clip(a, -1, 1) scale``
    (``act = [scale; offset]``, ``(2, m)``), the running-cost terms at the start (``Q``, ``R``, ``x_ref`` with
    ``icfg[6 + 4 K]`` saying whether there is a reference; quadratic costs only), :func:`step_one`, the state
    limits ``lim = [low; high]`` (``(2, n)``) and the state bound ``fcfg[3]`` (squared norm). The disturbance
    ``w`` is applied where it is not all zeros (``icfg[3]`` is set here). Returns ``(mode, n_events, status,
    tracking, control)``; status ``OUT_OF_RANGE`` / ``NON_FINITE``: the state left the bound / is not finite
    (``x_out`` is then ``x``); ``BAD_ACTION``: ``a`` is not finite (nothing was computed)."""
    K = icfg[5]
    mode, n_ev, status, tracking, control = _env_step(x, a, w, c, Q, R, x_ref, icfg[6 + 4 * K] != 0, act, lim,
                                                      fcfg[0], icfg[0], icfg[4], fcfg, icfg, table, sched, ws,
                                                      x_out, u_out, ev)  # fmt: skip
    if status != BAD_ACTION:
        icfg[3] = 1 if _has_w(w) else 0
    return mode, n_ev, status, tracking, control


def step_batch(X, A, W, C, Qs, Rs, X_ref, act, lim, fcfg, icfg, modes, steps, phases, phase_t0, attend_after, table,
               sched, ws, X_out, M_out, U_out, ev, n_ev, status, F):
    """An env's control step of every row ``b`` of a batch: :func:`env_step` with ``A (B, m)``, ``W (B, n_w)``, the
    constants ``C[b]``, the running cost ``Qs[phase[b]]``, ``Rs[phase[b]]`` with the reference ``X_ref[steps[b]]``
    (the task's reference tabulated by step index; read where ``icfg[6 + 4 K]`` is set), the time
    ``steps[b] dt``, the mode ``modes[b]``, the phase table ``table`` from row ``phases[b]``; then the step's generic
    accounting (:func:`_account_row`: the cost terms and the clock into ``F (9, B)``, ``steps`` advanced in place).
    The new state and mode go into ``X_out[b]``, ``M_out[b]`` (those at the start where the step failed), the
    control into ``U_out[b]``, the events into ``ev[b]`` (``(B, E, 2 + 2 n)``), their number into ``n_ev[b]``, the
    status into ``status[b]``. ``fcfg`` and ``icfg`` are read, not written.

    Returns the number of rows that need the episode's rules beyond the accounting (events, a failed step, or the
    time rule ``attend_after[phase] <= t1 - phase_t0``), or, with nothing stepped, -1 where an action is not finite
    and -2 where a step index is beyond ``X_ref``'s rows."""
    K = icfg[5]
    has_ref = icfg[6 + 4 * K] != 0
    B, m = A.shape
    n = X.shape[1]
    for b in range(B):
        for i in range(m):
            if not math.isfinite(A[b, i]):
                return -1
        if has_ref and steps[b] >= X_ref.shape[0]:
            return -2
    dt = fcfg[1]
    attend = 0
    for b in range(B):
        k, j = steps[b], phases[b]
        mode, ne, st, tr, co = _env_step(X[b], A[b], W[b], C[b], Qs[j], Rs[j], X_ref[k if has_ref else 0], has_ref,
                                         act, lim, k * dt, modes[b], j, fcfg, icfg, table, sched, ws, X_out[b],
                                         U_out[b], ev[b])  # fmt: skip
        if st != OK:  # a failed step keeps the state and the mode at its start
            for i in range(n):
                X_out[b, i] = X[b, i]
            mode = modes[b]
        M_out[b] = mode
        n_ev[b] = ne
        status[b] = st
        late = _account_row(steps, b, tr, co, dt, phase_t0[b], attend_after[j], F)
        if ne > 0 or st != OK or late:
            attend += 1
    return attend


def _mat_into(out, P, Q, alpha, R, acc):
    """``out = P (alpha Q) + R`` for ``P (n, n)``, ``Q (n, k)``, ``R (n, k)``, row by row over ``j`` into
    ``acc (k,)`` (``p`` ascending, then ``+ R``), skipping the terms of a zero ``P[i, p]``: they add 0 (the
    mechanical models' ``f_x`` is half zeros), so the sums are bitwise those of the full product for finite ``Q``."""
    n, kk = Q.shape
    for i in range(n):
        for j in range(kk):
            acc[j] = 0.0
        for p in range(n):
            w = P[i, p]
            if w != 0.0:
                for j in range(kk):
                    acc[j] += w * (alpha * Q[p, j])
        for j in range(kk):
            out[i, j] = acc[j] + R[i, j]


def _rk4_jac_row(mode, x, u, c, h, want, xn, A, B, k, y, a, b, dx, du, eye_dx, zeros, acc):
    """One RK4 step of length ``h`` from ``x (n,)`` with ``u (m,)`` held into ``xn``, and when ``want`` the exact
    Jacobians of the discrete map into ``A (n, n)``, ``B (n, m)`` (chain rule through the stages; the arithmetic of
    :func:`vsa_envs.sim.integrators.rk4_with_jacobians`). The one compiled RK4 linearisation: :func:`linearize_rk4`
    runs it on every row of a trajectory, the planner's compiled rollout (:mod:`planners._rollout`) at every node.
    Scratch: ``k (4, n)``, ``y (n,)``, ``a, dx (4, n, n)``, ``b, du (4, n, m)``, ``eye_dx (n, n)``,
    ``zeros (n, max(n, m))`` (zeros), ``acc (max(n, m),)``."""
    n = x.shape[0]
    m = u.shape[0]
    model_f(mode, x, u, c, k[0])  # noqa: F821 - bound by compile_kernels
    if want:
        model_jacobians(mode, x, u, c, a[0], b[0])  # noqa: F821
        for i in range(n):
            for j in range(n):
                dx[0, i, j] = a[0, i, j]
            for j in range(m):
                du[0, i, j] = b[0, i, j]
    for s in range(1, 4):
        w = 0.5 * h if s < 3 else h
        for i in range(n):
            y[i] = x[i] + w * k[s - 1, i]
        model_f(mode, y, u, c, k[s])  # noqa: F821
        if want:
            model_jacobians(mode, y, u, c, a[s], b[s])  # noqa: F821
            # dk_s/dx = a_s (I + w dk_{s-1}/dx), dk_s/du = a_s (w dk_{s-1}/du) + b_s
            for i in range(n):
                for j in range(n):
                    eye_dx[i, j] = w * dx[s - 1, i, j] + (1.0 if i == j else 0.0)
            _mat_into(dx[s], a[s], eye_dx, 1.0, zeros[:, :n], acc)
            _mat_into(du[s], a[s], du[s - 1], w, b[s], acc)
    h6 = h / 6.0
    for i in range(n):
        xn[i] = x[i] + h6 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
    if want:
        for i in range(n):
            for j in range(n):
                A[i, j] = (1.0 if i == j else 0.0) + h6 * (dx[0, i, j] + 2.0 * dx[1, i, j] + 2.0 * dx[2, i, j]
                                                           + dx[3, i, j])  # fmt: skip
            for j in range(m):
                B[i, j] = h6 * (du[0, i, j] + 2.0 * du[1, i, j] + 2.0 * du[2, i, j] + du[3, i, j])


def linearize_rk4(mode, X, U, c, h, Xn, A, B):
    """The RK4 map and its exact Jacobians at every row of ``X (N, n)``, ``U (N, m)`` into ``Xn``, ``A (N, n, n)``,
    ``B (N, n, m)``: :func:`_rk4_jac_row` row by row."""
    N, n = X.shape
    m = U.shape[1]
    k = np.empty((4, n))
    y = np.empty(n)
    a = np.empty((4, n, n))
    b = np.empty((4, n, m))
    dx = np.empty((4, n, n))  # dk_i/dx
    du = np.empty((4, n, m))  # dk_i/du
    eye_dx = np.empty((n, n))
    zeros = np.zeros((n, max(n, m)))
    acc = np.empty(max(n, m))
    for r in range(N):
        _rk4_jac_row(mode, X[r], U[r], c, h, True, Xn[r], A[r], B[r], k, y, a, b, dx, du, eye_dx, zeros, acc)


#: the template's functions, in dependency order
TEMPLATE = (_add_disturbance, _field, _rk4_stages, _rk4, _guard_at, _crossed, _hermite_extrema, _brentq, _watches,
            _first_event, _no_event, _watch_list, _scheduled_step, _step_one, step_one, quadratic_terms, _has_w,
            _env_step, env_step, step_batch, _mat_into, _rk4_jac_row, linearize_rk4)
#: how numba compiles the template's functions (:func:`_jit_options`). Those that allocate nothing (all but
#: linearize_rk4) compile without numba's reference counting (``_nrt=False``): an array view (``ws[0]``, ``X[b]``)
#: or an array passed to a call then costs no atomic reference count (they were most of the step's time), and
#: they compile faster. Numba's IR inlining (``inline="always"``) for a few functions called from one place (each
#: dispatcher compiled on its own costs more than its code); the private ones, called from compiled code only,
#: without the Python and C wrappers numba otherwise generates for every function.
_WITH_NRT = ("linearize_rk4",)
_IR_INLINED = ("_env_step", "_has_w", "quadratic_terms")
_PRIVATE = dict(no_cpython_wrapper=True, no_cfunc_wrapper=True)


def _jit_options(name: str) -> dict[str, Any]:
    """The ``numba.njit`` options of the template's function ``name`` (see :data:`_WITH_NRT`)."""
    opts: dict[str, Any] = {"cache": True}
    if name not in _WITH_NRT:
        opts["_nrt"] = False
    if name in _IR_INLINED:
        opts["inline"] = "always"
    if name.startswith("_"):
        opts.update(_PRIVATE)
    return opts


# ================================================================================================
# compiling a robot's copy
# ================================================================================================
_COMPILED: dict[tuple[Any, ...], types.SimpleNamespace] = {}


#: the kernel slots of :class:`~vsa_envs.models.hybrid.ModelKernels` the template binds, in order
_KERNEL_SLOTS = ("f", "disturbance", "guard", "guard_gradient", "jump", "control_jump", "jacobians")
#: top-level modules whose functions are not hashed into a tag (numba compiles its own implementations of them;
#: numba's cache index holds its version): numba, numpy, scipy and the standard library
_LIBRARY_ROOTS = frozenset({"numba", "numpy", "scipy", "llvmlite"}) | frozenset(sys.stdlib_module_names)
_PLAIN = (int, float, complex, bool, str, bytes, type(None))


def _is_library(module_name: str | None) -> bool:
    return (module_name or "").split(".")[0] in _LIBRARY_ROOTS


def _code_text(code: types.CodeType) -> str:
    """What a code object computes, without its docstring and line numbers (for functions without source)."""
    consts = [(_code_text(c) if isinstance(c, types.CodeType) else repr(c)) for c in code.co_consts]
    if consts and code.co_flags & inspect.CO_NEWLOCALS and isinstance(code.co_consts[0], str):
        consts = consts[1:]  # a function's docstring (its first constant)
    return repr((code.co_code, consts, code.co_names, code.co_varnames, code.co_freevars, code.co_argcount,
                 code.co_kwonlyargcount))


def _function_text(fn: types.FunctionType) -> str:
    """``fn``'s code without docstrings, comments and layout: the dump of its syntax tree (its bytecode where its
    source cannot be read)."""
    code = fn.__code__
    linecache.checkcache(code.co_filename)
    lines = linecache.getlines(code.co_filename)  # (inspect.getsource, less its search of the module)
    try:
        tree = ast.parse(textwrap.dedent("".join(inspect.getblock(lines[code.co_firstlineno - 1 :]))))
    except (IndexError, SyntaxError, TypeError, ValueError):  # (IndentationError is a SyntaxError)
        tree = None
    if tree is None or not tree.body or not isinstance(tree.body[0], (ast.FunctionDef, ast.AsyncFunctionDef)):
        return _code_text(code)  # no source: the bytecode
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and body
                and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)):  # fmt: skip
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree, include_attributes=False)


def _all_names(code: types.CodeType) -> set[str]:
    """The global and attribute names ``code`` (and the code nested in it) refers to."""
    names = set(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            names |= _all_names(c)
    return names


class _Digest:
    """A hash of what compiled code computes: functions (their code, recursively the functions, constants and
    arrays of their globals and closures they use, as numba freezes them) and values."""

    def __init__(self, label: str) -> None:
        self.h = hashlib.sha256(label.encode())
        self.seen: set[int] = set()

    def text(self, *parts: str) -> None:
        for part in parts:
            self.h.update(part.encode())
            self.h.update(b"\0")

    def function(self, fn: Any) -> None:
        fn = getattr(fn, "py_func", fn)  # a numba dispatcher: the Python function it compiles
        if id(fn) in self.seen:
            self.text("seen", getattr(fn, "__qualname__", "?"))
            return
        self.seen.add(id(fn))
        self.text("fn", fn.__qualname__, _function_text(fn))
        code = fn.__code__
        for name, value in zip(code.co_freevars, (cell.cell_contents for cell in fn.__closure__ or ()),
                               strict=False):  # fmt: skip
            self.text("closure", name)
            self.value(value)
        self.text("defaults")
        self.value(fn.__defaults__)
        names = _all_names(code)
        for name in sorted(names):
            if name not in fn.__globals__:
                continue  # a builtin, an attribute, or a name compile_kernels binds
            value = fn.__globals__[name]
            if isinstance(value, types.ModuleType):
                if _is_library(value.__name__):
                    continue
                for attr in sorted(names):  # module.attr: the module's functions the code may call
                    sub = getattr(value, attr, None)
                    if isinstance(getattr(sub, "py_func", sub), types.FunctionType):
                        self.text("attr", name, attr)
                        self.value(sub)
                continue
            self.text("global", name)
            self.value(value)

    def value(self, v: Any) -> None:
        if isinstance(v, _PLAIN):
            self.text(type(v).__name__, repr(v))
        elif isinstance(v, (tuple, list, frozenset)):
            self.text(type(v).__name__, str(len(v)))
            for item in sorted(v, key=repr) if isinstance(v, frozenset) else v:
                self.value(item)
        elif isinstance(v, dict) and v and all(isinstance(x, _PLAIN) for x in (*v, *v.values())):  # (not a memo)
            self.text("dict", str(len(v)))
            for key in sorted(v, key=repr):
                self.value(key)
                self.value(v[key])
        elif isinstance(v, np.ndarray):
            self.text("array", v.dtype.str, repr(v.shape))
            self.h.update(np.ascontiguousarray(v).tobytes())
        elif isinstance(v, np.generic):
            self.text(type(v).__name__, repr(v))
        elif isinstance(getattr(v, "py_func", v), types.FunctionType):
            if _is_library(getattr(getattr(v, "py_func", v), "__module__", None)):
                self.text("library", getattr(v, "__module__", "") or "", getattr(v, "__qualname__", "?"))
            else:
                self.function(v)
        else:  # a class, a dict, ...: numba cannot freeze it; its type is what matters to the typing
            self.text("object", type(v).__module__, type(v).__qualname__)

    def hexdigest(self) -> str:
        return self.h.hexdigest()


@functools.lru_cache(maxsize=1)
def _template_hash() -> str:
    """The hash of :data:`TEMPLATE`'s code and :func:`compile_kernels`' (how the template is compiled)."""
    d = _Digest("vsa_envs.compiled.template")
    for fn in (*TEMPLATE, compile_kernels):
        d.text("template", fn.__name__, repr(sorted(_jit_options(fn.__name__).items())))
        d.function(fn)
    return d.hexdigest()


def _source_hash(kernels: ModelKernels) -> str:
    """10 hex digits of the hash of what a robot's compiled template computes: the code of the template's
    functions, of :func:`compile_kernels` (how they are compiled) and of the robot's kernels with the helpers,
    constants and arrays they use (through their globals and closures, recursively), without docstrings, comments
    or layout. Not whole files: an edit elsewhere in a kernel's module, or of a docstring, keeps the tag (and
    numba's cache, whose stamp is this tag: :class:`_TaggedLocator`)."""
    d = _Digest(f"vsa_envs.compiled/1/{kernels.name}")
    d.text("template", _template_hash())
    for slot in _KERNEL_SLOTS:
        fn = getattr(kernels, slot)
        d.text("slot", slot)
        if fn is None:
            d.text("none")
        else:
            d.function(fn)
    return d.hexdigest()[:10]


#: the attribute of compile_kernels' copies that holds numba's cache stamp for them (their tag)
_STAMP_ATTR = "_vsa_envs_cache_stamp"

if HAVE_NUMBA:
    try:
        from numba.core import caching as _caching

        class _TaggedLocator(_caching._CacheLocator):
            """numba's disk-cache locator for :func:`compile_kernels`' copies: the cache folder numba would pick
            (the locator after this one that takes the function), with the copy's tag as the source stamp and no
            line number in the file names, so that an edit of this file or a kernel's module that leaves the tag
            as it was keeps the cache (numba's own stamp is a hash of the whole file)."""

            def __init__(self, inner: Any, stamp: str) -> None:
                self._inner, self._stamp = inner, stamp

            def ensure_cache_path(self) -> None:
                self._inner.ensure_cache_path()

            def get_cache_path(self) -> str:
                return self._inner.get_cache_path()

            def get_source_stamp(self) -> str:
                return self._stamp

            def get_disambiguator(self) -> str:
                return "tag"

            @classmethod
            def from_function(cls, py_func: Any, py_file: str) -> Any:
                stamp = getattr(py_func, _STAMP_ATTR, None)
                if stamp is None:
                    return None
                for other in _caching.CacheImpl._locator_classes:
                    if other is not cls:
                        inner = other.from_function(py_func, py_file)
                        if inner is not None:
                            return cls(inner, stamp)
                return None

        if not any(c.__name__ == "_TaggedLocator" for c in _caching.CacheImpl._locator_classes):
            _caching.CacheImpl._locator_classes.insert(0, _TaggedLocator)
    except (ImportError, AttributeError, TypeError):  # pragma: no cover - numba internals changed: file stamps
        pass


def announce(msg: str) -> None:
    """Say ``msg`` (a compile starting) once per call: on stderr and at INFO level on the ``vsa_envs`` logger."""
    log.info(msg)
    print(msg, file=sys.stderr, flush=True)


def cached_on_disk(fn: Any) -> bool:
    """Whether numba's disk cache holds a fresh index for ``fn`` (a ``numba`` dispatcher with ``cache=True``)."""
    try:
        return bool(fn._cache._cache_file._load_index())
    except Exception:  # noqa: BLE001 - numba internals changed: assume not cached  # pragma: no cover
        return False


def _tagged_copy(fn: Any, tag: str, globals_: dict[str, Any]) -> types.FunctionType:
    """A copy of ``fn`` named ``<name>__<tag>`` with the globals ``globals_``, stamped for :class:`_TaggedLocator`."""
    name = f"{fn.__name__}__{tag}"
    code = fn.__code__.replace(co_name=name, co_qualname=name)
    copy = types.FunctionType(code, globals_, name, fn.__defaults__, fn.__closure__)
    copy.__qualname__ = name
    copy.__module__ = fn.__module__ if globals_ is fn.__globals__ else __name__
    copy.__doc__ = fn.__doc__
    setattr(copy, _STAMP_ATTR, tag)
    return copy


def compile_kernels(kernels: ModelKernels) -> types.SimpleNamespace:
    """The compiled template for ``kernels`` (one per robot and process): a namespace with ``step_one``,
    ``step_batch``, ``quadratic_terms`` and ``running_terms_batch``, numba dispatchers cached on disk."""
    if not HAVE_NUMBA:
        raise ImportError("numba is not importable (pip install vsa-envs[fast]) or VSA_ENVS_NO_NUMBA is set")
    key = (kernels.name, kernels.f, kernels.disturbance, kernels.guard, kernels.guard_gradient, kernels.jump,
           kernels.control_jump, kernels.jacobians)
    done = _COMPILED.get(key)
    if done is not None:
        return done
    tag = f"{kernels.name}_{_source_hash(kernels)}"
    ns: dict[str, Any] = dict(vars(sys.modules[__name__]))
    # the kernels: copies named after the tag (their cache entries are this robot's), compiled with the reference
    # counting a user's kernel may need (it may allocate)
    kernel = numba.njit(cache=True, **_PRIVATE)
    jac = kernels.jacobians if kernels.jacobians is not None else hybrid_module.no_jacobians
    for slot, fn in (("f", kernels.f), ("disturbance", kernels.disturbance), ("guard", kernels.guard),
                     ("guard_gradient", kernels.guard_gradient), ("jump", kernels.jump),
                     ("control_jump", kernels.control_jump), ("jacobians", jac)):  # fmt: skip
        ns[f"model_{slot}"] = kernel(_tagged_copy(fn, tag, fn.__globals__))
    out = types.SimpleNamespace(tag=tag)
    for fn in TEMPLATE:
        ns[fn.__name__] = compiled = numba.njit(**_jit_options(fn.__name__))(_tagged_copy(fn, tag, ns))
        setattr(out, fn.__name__, compiled)
    if kernels.guard is hybrid_module.no_guard:  # no guard ever crosses: the step compiles no event location
        ns["_first_event"] = out._first_event = out._no_event
    _COMPILED[key] = out
    return out


def interpret_kernels(kernels: ModelKernels) -> types.SimpleNamespace:
    """The template run as Python (not compiled) on ``kernels`` (plain functions of the kernels' signatures, or
    numba dispatchers, whose Python functions are called): a namespace as :func:`compile_kernels`' (``tag`` is
    ``None``). The same code as the compiled step, for a model without kernels (:func:`method_kernels`), without
    numba, or for debugging; one call per control step of a robot costs milliseconds."""
    ns: dict[str, Any] = dict(vars(sys.modules[__name__]))
    jac = kernels.jacobians if kernels.jacobians is not None else hybrid_module.no_jacobians
    for slot, fn in (("f", kernels.f), ("disturbance", kernels.disturbance), ("guard", kernels.guard),
                     ("guard_gradient", kernels.guard_gradient), ("jump", kernels.jump),
                     ("control_jump", kernels.control_jump), ("jacobians", jac)):  # fmt: skip
        ns[f"model_{slot}"] = getattr(fn, "py_func", fn)
    out = types.SimpleNamespace(tag=None)
    for fn in TEMPLATE:
        ns[fn.__name__] = copy = types.FunctionType(fn.__code__, ns, fn.__name__, fn.__defaults__, fn.__closure__)
        setattr(out, fn.__name__, copy)
    if kernels.guard is hybrid_module.no_guard:
        ns["_first_event"] = out._first_event = out._no_event
    return out


def method_kernels(models: list[HybridModel]) -> ModelKernels:
    """Kernels that call the methods of ``models`` (:class:`~vsa_envs.models.hybrid.HybridModel` s of one robot
    with the same transitions, e.g. a plug-in written with plain numpy methods), for :func:`interpret_kernels`: the
    constants ``c`` of a row are ``[i]``, the index of its model in ``models`` (a list the caller may refill). The
    control jump has no constants: it uses the model of the jump just before it (the step calls the two together)."""
    last = [0]

    def model_of(c: Array) -> HybridModel:
        return models[int(c[0])]

    def f(mode, x, u, c, out):
        out[:] = model_of(c).f(mode, x, u)

    def disturbance(mode, x, w, c, out):
        out[:] = model_of(c).disturbance_field(mode, x, w)

    def guard(k, x, c):
        return float(model_of(c).guard(k, x))

    def guard_gradient(k, x, c, out):
        out[:] = model_of(c).guard_gradient(k, x)

    def jump(k, x, c, out):
        last[0] = int(c[0])
        out[:] = model_of(c).jump(k, x)

    def control_jump(k, u, out):
        out[:] = models[last[0]].control_jump(k, u)

    def jacobians(mode, x, u, c, fx, fu):
        fx[:], fu[:] = model_of(c).jacobians(mode, x, u)

    return ModelKernels(name="methods", f=f, disturbance=disturbance, guard=guard, guard_gradient=guard_gradient,
                        jump=jump, control_jump=control_jump, jacobians=jacobians)


def int_config(model: HybridModel, substeps: int, max_events: int) -> np.ndarray:
    """The integer configuration ``icfg`` of :func:`step_one` for ``model``: ``[mode, substeps, max_events, has_w,
    phase, K, source (K), target (K), direction (K), unused (K), has_ref, timed]`` (mode, has_w, phase, has_ref and
    timed 0)."""
    trs = model.transitions
    return np.array([0, int(substeps), int(max_events), 0, 0, len(trs), *(tr.source for tr in trs),
                     *(tr.target for tr in trs), *(tr.direction for tr in trs), *([0] * len(trs)), 0, 0],
                    dtype=np.int64)  # fmt: skip


#: where :func:`int_config` keeps the reference flag and the time-based-switching flag, for ``K`` transitions
def has_ref_index(K: int) -> int:
    return 6 + 4 * K


def timed_index(K: int) -> int:
    return 7 + 4 * K


def events_of(rows: Array, transitions: Any) -> list[Event]:
    """The :class:`~vsa_envs.sim.Event` list of a compiled step's event rows ``[time, transition, x-, x+]``
    (``(E, 2 + 2 n)``) of a model with ``transitions``."""
    n = (rows.shape[1] - 2) // 2
    out = []
    for ev in rows:
        k = int(ev[1])
        tr = transitions[k]
        out.append(Event(float(ev[0]), k, tr.name, ev[2 : 2 + n].copy(), ev[2 + n :].copy(), int(tr.source),
                         int(tr.target)))
    return out
