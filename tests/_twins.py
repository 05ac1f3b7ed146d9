"""Shared checks of the compiled simulator step against the same step run as Python on the model's methods."""

from __future__ import annotations

import numpy as np
import pytest

from vsa_envs.sim import HybridSimulator, ZenoError


def _run(sim, x, mode, u, t, w, armed):
    try:
        x_next, mode_next, events = sim.step(x, mode, u, t, w=w, armed=armed)
        return x_next, mode_next, events, False
    except ZenoError as e:
        return None, None, e.events, True


def compare_step(model, dt, substeps, x, u, w=None, armed=None, t=0.3, mode=0):
    """One step of ``model`` from ``(x, mode)`` with ``u`` by the compiled :class:`HybridSimulator` (numba on the
    model's kernels) and by the same step run as Python on the model's numpy methods (``compiled=False``): the
    same events (times to 1e-9 s, states to 1e-8), end state (1e-12) and mode. Returns the number of events."""
    compiled = HybridSimulator(model, dt, substeps, compiled=True)
    methods = HybridSimulator(model, dt, substeps, compiled=False)
    x_py, mode_py, ev_py, zeno_py = _run(methods, x, mode, u, t, w, armed)
    x_c, mode_c, ev_c, zeno_c = _run(compiled, x, mode, u, t, w, armed)
    assert zeno_c == zeno_py
    assert len(ev_c) == len(ev_py)
    for a, b in zip(ev_c, ev_py, strict=True):
        assert a.transition == b.transition and (a.mode_before, a.mode_after) == (b.mode_before, b.mode_after)
        assert a.time == pytest.approx(b.time, abs=1e-9)
        np.testing.assert_allclose(a.state_before, b.state_before, rtol=0, atol=1e-8)
        np.testing.assert_allclose(a.state_after, b.state_after, rtol=0, atol=1e-8)
    if not zeno_py:
        assert mode_c == mode_py
        np.testing.assert_allclose(x_c, x_py, rtol=1e-12, atol=1e-12)
    return len(ev_py)
