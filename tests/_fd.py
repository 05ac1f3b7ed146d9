"""Central finite differences, the independent reference for every analytic Jacobian."""

from __future__ import annotations

import numpy as np


def fd_jacobian(fn, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """d fn / d x at x by central differences; fn: (n,) -> (p,) or scalar. Returns (p, n)."""
    x = np.asarray(x, dtype=np.float64)
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = eps
        cols.append((np.asarray(fn(x + e)) - np.asarray(fn(x - e))) / (2 * eps))
    return np.stack(cols, axis=-1)
