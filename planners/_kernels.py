"""Model-agnostic array kernels of the hybrid iLQR: backward pass and linear rollouts.

One implementation of each recursion: explicit small loops compiled with ``numba.njit(cache=True)`` (backend
``numba``, used when numba imports); backend ``python`` runs the same functions uncompiled (their ``py_func``; the
fallback without numba, and a debugging aid: ``NUMBA_DISABLE_JIT=1`` runs everything as Python).

Nothing here knows a model: the kernels take the linearised dynamics ``A_k, B_k``, the jump
Jacobians ``Gamma_j``, and the dt-scaled cost derivatives as arrays.

Shapes (``N`` steps, ``K`` jumps, state size ``n``, input size ``m``):

* ``A (N, n, n)``, ``B (N, n, m)``: discrete-map Jacobians (paper 2 eq. 15/17);
* ``jump_k (K,)`` int: step ``k`` whose successor node ``k+1`` is the post-jump state;
  ``G (K, n, n)``: jump Jacobians ``Gamma`` (eq. 16/18);
* ``lx (N, n)``, ``lu (N, m)``, ``lxx (N, n, n)``, ``luu (N, m, m)``, ``lux (N, m, n)``: running-cost
  derivatives times ``dt_j`` (eq. 19); ``px (K, n)``, ``pxx (K, n, n)``: via-point cost derivatives at
  the pre-jump states; ``fx (n,)``, ``fxx (n, n)``: terminal cost derivatives;
* ``du_lo, du_hi (N, m)``: control box relative to the nominal controls (``+-inf`` if unbounded).

First run: numba compiles the kernels on their first call in a process unless its on-disk cache
(``__pycache__`` next to this file, or ``NUMBA_CACHE_DIR``) holds them, which takes tens of seconds
on a small machine. The first :func:`get_backend` that picks numba then logs one line on the
``planners`` logger at WARNING level, which Python prints on stderr when logging is not configured:
``planners: compiling the numba kernels (first run, ...)``. Silence it with
``logging.getLogger("planners").setLevel(logging.ERROR)``; :func:`compile_pending` is the check.
"""

from __future__ import annotations

import logging
import os

import numpy as np

try:  # numba is optional (``pip install vsa-envs[fast]``)
    if os.environ.get("VSA_PLANNERS_NO_NUMBA"):
        raise ImportError("disabled by VSA_PLANNERS_NO_NUMBA")
    from numba import njit

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised by the numpy-backend tests via the env var
    HAVE_NUMBA = False

    def njit(*args, **kwargs):  # type: ignore[no-redef]
        def wrap(fn):
            return fn

        return wrap


__all__ = ["BACKENDS", "HAVE_NUMBA", "compile_pending", "feedback", "get_backend", "policy_row"]

#: regularisation types: LM on Quu (0) or on V_xx (1)
REG_QUU, REG_VXX = 0, 1
QP_MAX_ITER = 100


# ================================================================================================
# numba backend: explicit loops over small matrices
# ================================================================================================
@njit(cache=True)
def _chol(H, out):  # pragma: no cover - compiled
    """Cholesky factor of the SPD matrix H (k, k) into out (lower); False if not positive definite."""
    k = H.shape[0]
    scale = 0.0
    for i in range(k):
        scale = max(scale, abs(H[i, i]))
    for i in range(k):
        for j in range(i + 1):
            s = H[i, j]
            for p in range(j):
                s -= out[i, p] * out[j, p]
            if i == j:
                if not s > 1e-13 * scale or not np.isfinite(s):
                    return False
                out[i, i] = np.sqrt(s)
            else:
                out[i, j] = s / out[j, j]
    return True


@njit(cache=True)
def _chol_solve(Lc, b):  # pragma: no cover - compiled
    """Solve (Lc Lc^T) x = b in place for every column of b (k, c)."""
    k, c = b.shape
    for col in range(c):
        for i in range(k):
            s = b[i, col]
            for p in range(i):
                s -= Lc[i, p] * b[p, col]
            b[i, col] = s / Lc[i, i]
        for i in range(k - 1, -1, -1):
            s = b[i, col]
            for p in range(i + 1, k):
                s -= Lc[p, i] * b[p, col]
            b[i, col] = s / Lc[i, i]


@njit(cache=True)
def _box_qp(H, g, lo, hi, x0, x, free):  # pragma: no cover - compiled
    """Projected-Newton box QP ``min 0.5 x'Hx + g'x, lo <= x <= hi`` (Tassa et al. 2014).

    Writes the solution into ``x`` and the free mask into ``free``; returns False if H is not
    positive definite on the free set.
    """
    m = g.shape[0]
    for i in range(m):
        x[i] = min(max(x0[i], lo[i]), hi[i])
        free[i] = True
    grad = np.empty(m)
    xc = np.empty(m)
    search = np.empty(m)
    old_free = np.ones(m, dtype=np.bool_)
    value = 0.0
    for i in range(m):
        value += g[i] * x[i]
        for j in range(m):
            value += 0.5 * x[i] * H[i, j] * x[j]
    for it in range(QP_MAX_ITER):
        for i in range(m):
            s = g[i]
            for j in range(m):
                s += H[i, j] * x[j]
            grad[i] = s
        nfree = 0
        for i in range(m):
            clamped = (x[i] <= lo[i] and grad[i] > 0.0) or (x[i] >= hi[i] and grad[i] < 0.0)
            free[i] = not clamped
            if free[i]:
                nfree += 1
        if nfree == 0:
            return True
        changed = it == 0
        for i in range(m):
            if free[i] != old_free[i]:
                changed = True
            old_free[i] = free[i]
        gnorm = 0.0
        for i in range(m):
            if free[i]:
                gnorm += grad[i] * grad[i]
        if not changed and np.sqrt(gnorm) < 1e-13:
            return True
        idx = np.empty(nfree, dtype=np.int64)
        c = 0
        for i in range(m):
            if free[i]:
                idx[c] = i
                c += 1
        Hf = np.empty((nfree, nfree))
        rhs = np.empty((nfree, 1))
        for a in range(nfree):
            for b in range(nfree):
                Hf[a, b] = H[idx[a], idx[b]]
            s = g[idx[a]]
            for j in range(m):
                if not free[j]:
                    s += H[idx[a], j] * x[j]
            rhs[a, 0] = -s
        Lc = np.zeros((nfree, nfree))
        if not _chol(Hf, Lc):
            return False
        _chol_solve(Lc, rhs)
        for i in range(m):
            search[i] = 0.0
        for a in range(nfree):
            search[idx[a]] = rhs[a, 0] - x[idx[a]]
        sdotg = 0.0
        for i in range(m):
            sdotg += search[i] * grad[i]
        if sdotg >= 0.0:  # no descent direction left: optimal
            return True
        step = 1.0
        accepted = False
        vc = value
        while step > 1e-20:
            for i in range(m):
                xc[i] = min(max(x[i] + step * search[i], lo[i]), hi[i])
            vc = 0.0
            for i in range(m):
                vc += g[i] * xc[i]
                for j in range(m):
                    vc += 0.5 * xc[i] * H[i, j] * xc[j]
            if (vc - value) / (step * sdotg) > 0.1:
                accepted = True
                break
            step *= 0.6
        if not accepted:
            return True
        for i in range(m):
            x[i] = xc[i]
        if abs(vc - value) <= 1e-15 * (1.0 + abs(value)):
            value = vc
            break
        value = vc
    # final free set at the solution
    for i in range(m):
        s = g[i]
        for j in range(m):
            s += H[i, j] * x[j]
        free[i] = not ((x[i] <= lo[i] and s > 0.0) or (x[i] >= hi[i] and s < 0.0))
    return True


@njit(cache=True)
def _mul_into(out, P, Q, R):  # pragma: no cover - compiled
    """``out[i, j] = R[i, j] + sum_p P[i, p] Q[p, j]`` (``p`` ascending), the innermost loop along ``j``."""
    n, c = out.shape
    for i in range(n):
        for j in range(c):
            out[i, j] = R[i, j]
        for p in range(P.shape[1]):
            w = P[i, p]
            for j in range(c):
                out[i, j] += w * Q[p, j]


@njit(cache=True)
def _tmul_into(out, P, Q, R):  # pragma: no cover - compiled
    """``out[i, j] = R[i, j] + sum_p P[p, i] Q[p, j]`` (``P^T Q + R``, ``p`` ascending), innermost along ``j``."""
    n, c = out.shape
    for i in range(n):
        for j in range(c):
            out[i, j] = R[i, j]
        for p in range(P.shape[0]):
            w = P[p, i]
            for j in range(c):
                out[i, j] += w * Q[p, j]


@njit(cache=True)
def _backward_numba(
    A, B, jump_k, G, lx, lu, lxx, luu, lux, px, pxx, fx, fxx, du_lo, du_hi, l_warm, mu, reg, bounded, vxx_out
):  # pragma: no cover - compiled
    N, n, m = B.shape
    K = jump_k.shape[0]
    l = np.zeros((N, m))
    L = np.zeros((N, m, n))
    dV = np.zeros(2)
    Vx = fx.copy()
    Vxx = fxx.copy()
    Qx = np.empty(n)
    Qu = np.empty(m)
    VA = np.empty((n, n))
    Qxx = np.empty((n, n))
    Qux = np.empty((m, n))
    Quu = np.empty((m, m))
    Quu_r = np.empty((m, m))
    Qux_r = np.empty((m, n))
    tmp_x = np.empty(n)
    tmp_xx = np.empty((n, n))
    zeros_nn = np.zeros((n, n))
    T = np.empty((m, n))
    Lc = np.zeros((m, m))
    rhs = np.empty((m, n + 1))
    lk = np.empty(m)
    free = np.ones(m, dtype=np.bool_)
    jj = K - 1
    for k in range(N - 1, -1, -1):
        if jj >= 0 and jump_k[jj] == k:
            # paper 2 eqs. (23)-(24): s- = psi_x + Gamma^T s+, S- = psi_xx + Gamma^T S+ Gamma
            Gm = G[jj]
            for i in range(n):
                tmp_x[i] = px[jj, i]
            for p in range(n):
                w = Vx[p]
                for i in range(n):
                    tmp_x[i] += Gm[p, i] * w
            for i in range(n):
                Vx[i] = tmp_x[i]
            _mul_into(tmp_xx, Vxx, Gm, zeros_nn)
            _tmul_into(VA, Gm, tmp_xx, pxx[jj])
            for i in range(n):
                for j in range(n):
                    Vxx[i, j] = 0.5 * (VA[i, j] + VA[j, i])
            jj -= 1
        Ak = A[k]
        Bk = B[k]
        # Q-function (Bellman eq. 22 with eqs. 15, 19, 20)
        if n < 6:  # a small state: the plain loops (the loop overhead of the reordered ones costs more)
            for i in range(n):
                s = lx[k, i]
                for p in range(n):
                    s += Ak[p, i] * Vx[p]
                Qx[i] = s
            for i in range(m):
                s = lu[k, i]
                for p in range(n):
                    s += Bk[p, i] * Vx[p]
                Qu[i] = s
            for i in range(n):
                for j in range(n):
                    s = 0.0
                    for p in range(n):
                        s += Vxx[i, p] * Ak[p, j]
                    VA[i, j] = s
            for i in range(n):
                for j in range(n):
                    s = lxx[k, i, j]
                    for p in range(n):
                        s += Ak[p, i] * VA[p, j]
                    Qxx[i, j] = s
            for i in range(m):
                for j in range(n):
                    s = lux[k, i, j]
                    for p in range(n):
                        s += Bk[p, i] * VA[p, j]
                    Qux[i, j] = s
                    Qux_r[i, j] = s
            for i in range(m):
                for j in range(m):
                    s = luu[k, i, j]
                    for p in range(n):
                        for q in range(n):
                            s += Bk[p, i] * Vxx[p, q] * Bk[q, j]
                    Quu[i, j] = s
                    Quu_r[i, j] = s
        else:
            # (each sum in the order of the plain loops ``s = init; for p: s += ...``, the loops reordered so that the
            # innermost runs along rows: the same arithmetic, bitwise)
            for i in range(n):
                Qx[i] = lx[k, i]
            for i in range(m):
                Qu[i] = lu[k, i]
            for p in range(n):
                w = Vx[p]
                for i in range(n):
                    Qx[i] += Ak[p, i] * w
                for i in range(m):
                    Qu[i] += Bk[p, i] * w
            _mul_into(VA, Vxx, Ak, zeros_nn)
            _tmul_into(Qxx, Ak, VA, lxx[k])
            _tmul_into(Qux, Bk, VA, lux[k])
            for i in range(m):
                for j in range(n):
                    Qux_r[i, j] = Qux[i, j]
            for i in range(m):
                for j in range(m):
                    Quu[i, j] = luu[k, i, j]
                for p in range(n):
                    bp = Bk[p, i]
                    for q in range(n):
                        w = bp * Vxx[p, q]
                        for j in range(m):
                            Quu[i, j] += w * Bk[q, j]
                for j in range(m):
                    Quu_r[i, j] = Quu[i, j]
        if mu > 0.0:
            if reg == REG_QUU:
                for i in range(m):
                    Quu_r[i, i] += mu
            else:  # V_xx + mu I
                for i in range(m):
                    for j in range(m):
                        s = 0.0
                        for p in range(n):
                            s += Bk[p, i] * Bk[p, j]
                        Quu_r[i, j] += mu * s
                    for j in range(n):
                        s = 0.0
                        for p in range(n):
                            s += Bk[p, i] * Ak[p, j]
                        Qux_r[i, j] += mu * s
        # control law (eq. 21): l = -Quu^-1 Qu, L = -Quu^-1 Qux (box-QP on the free set if bounded)
        if bounded:
            if not _box_qp(Quu_r, Qu, du_lo[k], du_hi[k], l_warm[k], lk, free):
                return l, L, dV, k
            nf = 0
            for i in range(m):
                if free[i]:
                    nf += 1
            for i in range(m):
                l[k, i] = lk[i]
            if nf > 0:
                idx = np.empty(nf, dtype=np.int64)
                c = 0
                for i in range(m):
                    if free[i]:
                        idx[c] = i
                        c += 1
                Hf = np.empty((nf, nf))
                R = np.empty((nf, n))
                for a in range(nf):
                    for b in range(nf):
                        Hf[a, b] = Quu_r[idx[a], idx[b]]
                    for j in range(n):
                        R[a, j] = -Qux_r[idx[a], j]
                Lf = np.zeros((nf, nf))
                if not _chol(Hf, Lf):
                    return l, L, dV, k
                _chol_solve(Lf, R)
                for a in range(nf):
                    for j in range(n):
                        L[k, idx[a], j] = R[a, j]
        else:
            if not _chol(Quu_r, Lc):
                return l, L, dV, k
            for i in range(m):
                rhs[i, 0] = -Qu[i]
                for j in range(n):
                    rhs[i, j + 1] = -Qux_r[i, j]
            _chol_solve(Lc, rhs)
            for i in range(m):
                l[k, i] = rhs[i, 0]
                for j in range(n):
                    L[k, i, j] = rhs[i, j + 1]
        lk2 = l[k]
        Lk = L[k]
        # expected reduction terms and the cost-to-go update (Tassa et al. 2012, eqs. 11)
        for i in range(m):
            dV[0] += lk2[i] * Qu[i]
            for j in range(m):
                dV[1] += 0.5 * lk2[i] * Quu[i, j] * lk2[j]
        for i in range(m):  # tmp: Quu l + Qu  (m,)
            s = Qu[i]
            for j in range(m):
                s += Quu[i, j] * lk2[j]
            lk[i] = s
        for i in range(n):
            s = Qx[i]
            for a in range(m):
                s += Lk[a, i] * lk[a] + Qux[a, i] * lk2[a]
            Vx[i] = s
        if n < 6:
            for i in range(n):
                for j in range(n):
                    s = Qxx[i, j]
                    for a in range(m):
                        t = Qux[a, j]
                        for b in range(m):
                            t += Quu[a, b] * Lk[b, j]
                        s += Lk[a, i] * t + Qux[a, i] * Lk[a, j]
                    tmp_xx[i, j] = s
        else:
            for a in range(m):  # T = Qux + Quu L (m, n), the inner sums of V_xx's update, once per node
                for j in range(n):
                    t = Qux[a, j]
                    for b in range(m):
                        t += Quu[a, b] * Lk[b, j]
                    T[a, j] = t
            for i in range(n):
                for j in range(n):
                    tmp_xx[i, j] = Qxx[i, j]
                for a in range(m):
                    la, qa = Lk[a, i], Qux[a, i]
                    for j in range(n):
                        tmp_xx[i, j] += la * T[a, j] + qa * Lk[a, j]
        for i in range(n):
            for j in range(n):
                Vxx[i, j] = 0.5 * (tmp_xx[i, j] + tmp_xx[j, i])
    for i in range(vxx_out.shape[0]):  # the value function's Hessian at the first node (an empty array: not asked)
        for j in range(vxx_out.shape[1]):
            vxx_out[i, j] = Vxx[i, j]
    return l, L, dV, -1


@njit(cache=True)
def _predict_numba(A, B, jump_k, G, dx0, l, L, alpha, du_lo, du_hi):  # pragma: no cover - compiled
    """Closed-loop rollout of the linearised hybrid system (first guess of the parallel rollout)."""
    N, n, m = B.shape
    dx = np.zeros((N + 1, n))
    dxm = np.zeros((jump_k.shape[0], n))
    du = np.zeros((N, m))
    for i in range(n):
        dx[0, i] = dx0[i]
    tmp = np.empty(n)
    jj = 0
    for k in range(N):
        for a in range(m):
            s = alpha * l[k, a]
            for j in range(n):
                s += L[k, a, j] * dx[k, j]
            du[k, a] = min(max(s, du_lo[k, a]), du_hi[k, a])
        for i in range(n):
            s = 0.0
            for j in range(n):
                s += A[k, i, j] * dx[k, j]
            for a in range(m):
                s += B[k, i, a] * du[k, a]
            tmp[i] = s
        if jj < jump_k.shape[0] and jump_k[jj] == k:
            for i in range(n):
                dxm[jj, i] = tmp[i]
                s = 0.0
                for j in range(n):
                    s += G[jj, i, j] * tmp[j]
                dx[k + 1, i] = s
            jj += 1
        else:
            for i in range(n):
                dx[k + 1, i] = tmp[i]
    return dx, dxm, du


@njit(cache=True)
def _newton_numba(A, B, jump_k, G, Lfree, r):  # pragma: no cover - compiled
    """Newton correction of a rollout: ``e_0 = 0``, ``e_{k+1} = Gamma? (A + B L) e_k + r_{k+1}``."""
    N, n, m = B.shape
    e = np.zeros((N + 1, n))
    tmp = np.empty(n)
    jj = 0
    for k in range(N):
        for i in range(n):
            s = 0.0
            for j in range(n):
                c = A[k, i, j]
                for a in range(m):
                    c += B[k, i, a] * Lfree[k, a, j]
                s += c * e[k, j]
            tmp[i] = s
        if jj < jump_k.shape[0] and jump_k[jj] == k:
            for i in range(n):
                s = r[k, i]
                for j in range(n):
                    s += G[jj, i, j] * tmp[j]
                e[k + 1, i] = s
            jj += 1
        else:
            for i in range(n):
                e[k + 1, i] = tmp[i] + r[k, i]
    return e


@njit(cache=True)
def policy_row(x, xbar, ubar, l, L, alpha, lo, hi, u, free):  # pragma: no cover - compiled
    """The one feedback law (paper 1 eq. 10, paper 2 eq. 21) at one node: ``u = clip(ubar + alpha l + L (x - xbar),
    lo, hi)`` into ``u (m,)`` and the mask of the inputs off the bounds into ``free (m,)``; ``x, xbar (n,)``,
    ``ubar, l, lo, hi (m,)``, ``L (m, n)``. The iLQR's rollouts (:func:`_policy_numba`, the compiled rollout of
    :mod:`planners._rollout`, the sequential numpy rollout) and the agents' laws (:func:`feedback`) all run it."""
    m = ubar.shape[0]
    n = x.shape[0]
    for a in range(m):
        s = ubar[a] + alpha * l[a]
        for j in range(n):
            s += L[a, j] * (x[j] - xbar[j])
        if s <= lo[a]:
            u[a] = lo[a]
            free[a] = False
        elif s >= hi[a]:
            u[a] = hi[a]
            free[a] = False
        else:
            u[a] = s
            free[a] = True


@njit(cache=True)
def _policy_numba(x, xbar, ubar, l, L, alpha, lo, hi):  # pragma: no cover - compiled
    """:func:`policy_row` at every node ``k < N``: ``(u (N, m), free (N, m))``."""
    N, m = ubar.shape
    u = np.empty((N, m))
    free = np.empty((N, m), dtype=np.bool_)
    for k in range(N):
        policy_row(x[k], xbar[k], ubar[k], l[k], L[k], alpha, lo, hi, u[k], free[k])
    return u, free


def feedback(x, xbar, ubar, L, lo=None, hi=None, l=None, alpha: float = 0.0):
    """:func:`policy_row` on rows from Python (compiled where numba is, else as Python): ``x, xbar (B, n)``,
    ``ubar (B, m)``, ``L (B, m, n)``, optional ``l (B, m)`` with step ``alpha`` and bounds ``lo, hi (m,)`` (default
    none). Returns ``u (B, m)``."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    ubar = np.ascontiguousarray(ubar, dtype=np.float64)
    B, m = ubar.shape
    lo = np.full(m, -np.inf) if lo is None else np.ascontiguousarray(np.broadcast_to(lo, (m,)), dtype=np.float64)
    hi = np.full(m, np.inf) if hi is None else np.ascontiguousarray(np.broadcast_to(hi, (m,)), dtype=np.float64)
    l = np.zeros((B, m)) if l is None else np.ascontiguousarray(l, dtype=np.float64)
    return get_backend().policy(x, np.ascontiguousarray(xbar, dtype=np.float64), ubar, l, np.ascontiguousarray(L, dtype=np.float64),
                                float(alpha), lo, hi)[0]  # fmt: skip


@njit(cache=True)
def _residual_numba(xn, x):  # pragma: no cover - compiled
    """``max_k |xn_k - x_{k+1}| / (1 + |x_{k+1}|)`` per row: (worst, residual rows (N, n), first row over tol)."""
    N, n = xn.shape
    r = np.empty((N, n))
    err = np.empty(N)
    for k in range(N):
        e = 0.0
        for i in range(n):
            d = xn[k, i] - x[k + 1, i]
            r[k, i] = d
            v = abs(d) / (1.0 + abs(x[k + 1, i]))
            if not v <= e:  # also catches NaN
                e = v if v == v else np.inf
        err[k] = e
    return r, err


# ================================================================================================
BACKENDS = ("numba", "python")


class _Backend:
    def __init__(self, name, backward, predict, newton, policy, residual):
        self.name = name
        self.backward = backward
        self.predict = predict
        self.newton = newton
        self.policy = policy
        self.residual = residual


def _python(fn):
    """The kernel's own source run as Python (numba's ``py_func``; the function itself without numba)."""
    return getattr(fn, "py_func", fn)


#: the same kernels uncompiled: one implementation of each recursion, run as Python where numba is off
#: (``VSA_PLANNERS_NO_NUMBA``, or ``NUMBA_DISABLE_JIT=1`` for debugging) or asked for (``backend="python"``)
_PYTHON = _Backend("python", *(_python(f) for f in (_backward_numba, _predict_numba, _newton_numba, _policy_numba,
                                                      _residual_numba)))  # fmt: skip
_NUMBA = (
    _Backend("numba", _backward_numba, _predict_numba, _newton_numba, _policy_numba, _residual_numba)
    if HAVE_NUMBA
    else None
)


_log = logging.getLogger(__name__)
#: the message logged once per process before numba compiles the kernels (see the module docstring)
COMPILE_MESSAGE = "planners: compiling the numba kernels (first run, ~10-30 s; cached on disk for later runs)"
_compile_checked = False


def compile_pending() -> bool:
    """True when the numba kernels are neither compiled in this process nor in numba's on-disk cache (or
    the cache is stale), so that their first call compiles them; False without numba."""
    if _NUMBA is None:
        return False
    dispatchers = [v for v in globals().values() if hasattr(v, "py_func") and hasattr(v, "_cache")]
    try:  # numba's own check of its cache index (a private API: if it moved, say nothing)
        return any(not d.signatures and not d._cache._cache_file._load_index() for d in dispatchers)
    except Exception:  # noqa: BLE001
        return False


def _announce_compile() -> None:
    """Log :data:`COMPILE_MESSAGE` once per process, when :func:`compile_pending`."""
    global _compile_checked
    if not _compile_checked:
        _compile_checked = True
        if compile_pending():
            _log.warning(COMPILE_MESSAGE)


def get_backend(name: str = "auto") -> _Backend:
    """The kernel backend: ``"numba"`` (compiled), ``"python"`` (the same kernels run as Python; ``"numpy"`` is
    accepted for it, the name of the vectorised twin it replaced) or ``"auto"`` (numba when importable). The
    first call that picks numba logs :data:`COMPILE_MESSAGE` when the kernels are about to be compiled."""
    if name == "auto" and _NUMBA is None:
        return _PYTHON
    if name in ("auto", "numba"):
        if _NUMBA is None:
            raise ImportError("numba is not importable: install numba or use backend='python'")
        if not _compile_checked:
            _announce_compile()
        return _NUMBA
    if name in ("python", "numpy"):
        return _PYTHON
    raise ValueError(f"backend must be 'auto', 'numba' or 'python', got {name!r}")
