"""Shared checks of a compiled path against its numpy twin."""

from __future__ import annotations

import numpy as np
import pytest

from vsa_envs.sim import HybridSimulator, ZenoError
from vsa_envs.sim.compiled import CompiledStepper


def compare_step(model, dt, substeps, x, u, w=None, armed=None, t=0.3, mode=0):
    """One step of ``model`` from ``(x, mode)`` with ``u`` by :class:`HybridSimulator` and by
    :class:`CompiledStepper`: the same events (times to 1e-9 s, states to 1e-8), end state (1e-12) and mode.
    Returns the number of events."""
    sim = HybridSimulator(model, dt, substeps)
    cs = CompiledStepper(model, dt, substeps)
    try:
        x_np, mode_np, ev_np = sim.step(x, mode, u, t, w=w, armed=armed)
        zeno_np = False
    except ZenoError as e:
        x_np, mode_np, ev_np, zeno_np = None, None, e.events, True
    x_c, mode_c, (ev_t, ev_k, ev_xb, ev_xa), zeno_c = cs.step(x, mode, u, t, w=w, armed=armed)
    assert zeno_c == zeno_np
    assert len(ev_t) == len(ev_np)
    for j, ev in enumerate(ev_np):
        assert ev_k[j] == ev.transition
        assert ev_t[j] == pytest.approx(ev.time, abs=1e-9)
        np.testing.assert_allclose(ev_xb[j], ev.state_before, rtol=0, atol=1e-8)
        np.testing.assert_allclose(ev_xa[j], ev.state_after, rtol=0, atol=1e-8)
    if not zeno_np:
        assert mode_c == mode_np
        np.testing.assert_allclose(x_c, x_np, rtol=1e-12, atol=1e-12)
    return len(ev_np)
