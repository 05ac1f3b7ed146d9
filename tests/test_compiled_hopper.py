"""The hopper's compiled env step (:mod:`vsa_envs.sim.compiled` on :data:`vsa_envs.models.hopper.HOPPER_KERNELS`)
against the same step run as Python on the model's numpy methods, with :func:`_twins.compare_step`.

At the env's grid (``dt`` = 1 ms, 2 RK4 sub-steps): steps with a touchdown and with a lift-off inside them (starts
taken just before the events of the passive gait, and random perturbations of those), in both modes, with a push
``w``, with the env's armed sequences (``(touchdown, liftoff, ...)`` from a flight phase, ``(liftoff, touchdown,
...)`` from a stance phase), a grazing touchdown found only through the Hermite model of the guard, every step of
one hop, and a hop chained in both paths. Also the kernels on their own: the numpy path batched equals it row by
row, and numba's compilation of each kernel equals numpy's.
"""

from __future__ import annotations

import numpy as np
import pytest
from _twins import compare_step

from vsa_envs.models import HopperParams, VSAHopper, passive_gait
from vsa_envs.models.hopper import FLIGHT, HOPPER_KERNELS, LIFTOFF, STANCE, TOUCHDOWN
from vsa_envs.sim import HybridSimulator
from vsa_envs.sim.compiled import HAVE_NUMBA

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="numba not importable")

#: the env's grid (vsa_envs.envs.hopper.HopperVSAEnv: dt = 1 ms, substeps = 2)
DT, SUBSTEPS = 1e-3, 2


def _armed(mode: int, hops: int = 3) -> tuple[int, ...]:
    """The transitions ahead as the env arms them (``HybridTaskEnv._armed``): the rest of ``hops`` hops from a
    flight (touchdown first) or a stance phase (lift-off first)."""
    seq = (TOUCHDOWN, LIFTOFF) * hops
    return seq if mode == FLIGHT else seq[1:]


@pytest.fixture(scope="module")
def gait():
    return passive_gait(polish=False, multipliers=False)  # the recipe's gait: fast, the same events as the env's


@pytest.fixture(scope="module")
def hop(gait):
    """One hop and the next touchdown of the passive gait on the simulator, as the env steps it:
    ``(model, u, starts)`` with ``starts`` the ``(t, x, mode, n_events)`` of every step."""
    model = VSAHopper(gait.params)
    u = gait.params.u_nominal
    sim = HybridSimulator(model, DT, SUBSTEPS)
    x, mode, t, seq = gait.x0.copy(), FLIGHT, 0.0, list(_armed(FLIGHT))
    starts = []
    while len(seq) > 3:  # touchdown, lift-off, touchdown
        x1, mode1, events = sim.step(x, mode, u, t, armed=tuple(seq))
        starts.append((t, x, mode, len(events)))
        del seq[: len(events)]
        x, mode, t = x1, mode1, t + DT
    return model, u, starts


def _before(starts, mode):
    """The starts of the steps of ``mode`` with an event inside."""
    return [(t, x) for t, x, m, n in starts if m == mode and n]


# ------------------------------------------------------------------------------------------------
# single steps, compiled against the Python run on the model's methods
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("mode", [FLIGHT, STANCE])
@pytest.mark.parametrize("armed", [False, True], ids=["all_guards", "armed"])
def test_gait_event_steps(hop, mode, armed) -> None:
    """The steps of the passive gait with a touchdown (flight) / a lift-off (stance) inside."""
    model, u, starts = hop
    steps = _before(starts, mode)
    assert len(steps) == (2 if mode == FLIGHT else 1)
    for t, x in steps:
        assert compare_step(model, DT, SUBSTEPS, x, u, t=t, mode=mode, armed=_armed(mode) if armed else None) == 1


@pytest.mark.parametrize("name", ["d0", "d012"])
@pytest.mark.parametrize("mode", [FLIGHT, STANCE])
def test_random_steps_across_the_events(hop, name, mode) -> None:
    """Perturbed starts just before the gait's touchdown / lift-off, random commands and pushes: events inside
    the first or the second sub-step, or none."""
    _, _, starts = hop
    model = VSAHopper() if name == "d0" else VSAHopper(HopperParams(d=0.12))
    p = model.params
    t0, x0 = _before(starts, mode)[0]
    rng = np.random.default_rng(3 + mode)
    n_events = []
    for i in range(40):
        x = x0 + rng.normal(size=10) * [1e-3, 2e-4, 1e-2, 1e-2, 0.0, 1e-2, 5e-2, 5e-2, 5e-2, 0.0]
        if mode == STANCE:
            x[4] = p.r0 - rng.uniform(0.0, 2e-3)  # up to 2 mm from lift-off, r' ~ 1 m/s
            x[9] = x0[9] * rng.uniform(0.5, 1.5)
        u = rng.uniform(p.u_low, p.u_high)
        w = None if i % 2 else rng.normal(scale=200.0, size=1)
        armed = _armed(mode) if i % 3 else None
        n_events.append(compare_step(model, DT, SUBSTEPS, x, u, w=w, armed=armed, t=t0, mode=mode))
    assert 10 <= sum(n_events) < 40 and max(n_events) == 1


@pytest.mark.parametrize("mode", [FLIGHT, STANCE])
def test_pushed_event_steps(hop, mode) -> None:
    """Paper 2's pushes (+150 N, -250 N, models.md §4.6) held over the step of an event."""
    model, u, starts = hop
    for t, x in _before(starts, mode):
        for push in (150.0, -250.0):
            n = compare_step(model, DT, SUBSTEPS, x, u, w=np.array([push]), armed=_armed(mode), t=t, mode=mode)
            assert n == 1


def test_grazing_touchdown() -> None:
    """The foot dips below the ground and is back above it by the end of the sub-step (the leg swings fast, the
    foot's height is convex): the guard's sign is the same at both ends, the Hermite model finds the crossing."""
    model = VSAHopper()
    p = model.params
    u = p.u_nominal
    x = np.zeros(10)
    x[4], x[1] = p.r0, p.r0 + 3e-7  # theta = 0: the foot 0.3 um above the ground
    x[6], x[7] = -0.01, 10.0  # falling at 1 cm/s, r0 theta'^2 = 75 m/s^2 > g
    sim = HybridSimulator(model, DT, SUBSTEPS)
    assert model.guard(TOUCHDOWN, sim.step(x, FLIGHT, u, 0.0, schedule=[])[0]) > 0  # no event without looking
    for armed in (None, _armed(FLIGHT)):
        assert compare_step(model, DT, SUBSTEPS, x, u, armed=armed, t=0.0, mode=FLIGHT) == 1


@pytest.mark.parametrize("mode", [FLIGHT, STANCE])
def test_unarmed_transition_does_not_fire(hop, mode) -> None:
    """An armed sequence whose next transition does not leave the mode watches nothing (both paths)."""
    model, u, starts = hop
    t, x = _before(starts, mode)[0]
    other = LIFTOFF if mode == FLIGHT else TOUCHDOWN
    assert compare_step(model, DT, SUBSTEPS, x, u, armed=(other,), t=t, mode=mode) == 0
    assert compare_step(model, DT, SUBSTEPS, x, u, armed=(), t=t, mode=mode) == 0


def test_every_step_of_a_hop(hop) -> None:
    """Every step of one hop (flight, touchdown, stance, lift-off, the next flight and touchdown), armed as the
    env arms it, from the numpy trajectory's states."""
    model, u, starts = hop
    total, seq = 0, list(_armed(FLIGHT))
    for t, x, mode, n in starts:
        assert compare_step(model, DT, SUBSTEPS, x, u, armed=tuple(seq), t=t, mode=mode) == n
        del seq[:n]
        total += n
    assert total == 3


def test_chained_hop_agrees(hop) -> None:
    """The hop chained step after step compiled and run as Python on the model's methods (each from its own
    state): the same event times and modes, the states to round-off."""
    model, u, starts = hop
    sims = HybridSimulator(model, DT, SUBSTEPS, compiled=False), HybridSimulator(model, DT, SUBSTEPS, compiled=True)
    xs, modes = [starts[0][1]] * 2, [FLIGHT] * 2
    seqs = [list(_armed(FLIGHT)), list(_armed(FLIGHT))]
    times: list[list[float]] = [[], []]
    for k in range(len(starts)):
        for i, sim in enumerate(sims):
            xs[i], modes[i], ev = sim.step(xs[i], modes[i], u, k * DT, armed=tuple(seqs[i]))
            del seqs[i][: len(ev)]
            times[i] += [e.time for e in ev]
        assert modes[0] == modes[1]
    assert len(times[0]) == 3
    # measured: event times to 1e-15 s, the end state to 1e-13
    np.testing.assert_allclose(times[1], times[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(xs[1], xs[0], rtol=0, atol=1e-10)


# ------------------------------------------------------------------------------------------------
# the kernels on their own
# ------------------------------------------------------------------------------------------------
def _states(rng: np.random.Generator, mode: int, count: int, r0: float = 0.75) -> np.ndarray:
    x = rng.normal(size=(count, 10)) * [1, 0.1, 0.5, 0.5, 0, 2, 2, 3, 3, 1] + [0, 0.8, 0, 0, r0, 0, 0, 0, 0, 0]
    if mode == STANCE:
        x[:, 4] -= rng.uniform(0, 0.05, count)
    else:
        x[:, 9] = 0.0
    return x


@pytest.mark.parametrize("mode", [FLIGHT, STANCE])
def test_kernels_numpy_batched_equals_rows(mode) -> None:
    """``f``, ``disturbance_field``, the guards, their gradients and the jumps batched (component first) equal
    them row by row, bitwise."""
    model = VSAHopper(HopperParams(d=0.05))
    rng = np.random.default_rng(5)
    X = _states(rng, mode, 9)
    U = rng.uniform(model.params.u_low, model.params.u_high, (9, 4))
    W = rng.normal(scale=100.0, size=(9, 1))
    F, D = model.f(mode, X, U), model.disturbance_field(mode, X, W)
    assert F.shape == D.shape == (9, 10)
    for b in range(9):
        np.testing.assert_array_equal(F[b], model.f(mode, X[b], U[b]))
        np.testing.assert_array_equal(D[b], model.disturbance_field(mode, X[b], W[b]))
    for k in (TOUCHDOWN, LIFTOFF):
        g, G, J = model.guard(k, X), model.guard_gradient(k, X), model.jump(k, X)
        assert g.shape == (9,) and G.shape == J.shape == (9, 10)
        for b in range(9):
            assert g[b] == model.guard(k, X[b])
            np.testing.assert_array_equal(G[b], model.guard_gradient(k, X[b]))
            np.testing.assert_array_equal(J[b], model.jump(k, X[b]))
    # (2, 3, 10) states with one command: the leading dimensions broadcast
    np.testing.assert_array_equal(model.f(mode, X[:6].reshape(2, 3, 10), U[0])[1, 2], model.f(mode, X[5], U[0]))


def test_compiled_kernels_equal_numpy() -> None:
    """Each kernel compiled by numba (scalar components) equals numpy's evaluation of it, to round-off."""
    import numba

    k = HOPPER_KERNELS
    f, dist = numba.njit(k.f), numba.njit(k.disturbance)
    guard, grad, jump = numba.njit(k.guard), numba.njit(k.guard_gradient), numba.njit(k.jump)
    model = VSAHopper(HopperParams(d=0.12))
    c = model.constants
    rng = np.random.default_rng(6)
    out = np.empty(10)
    for mode in (FLIGHT, STANCE):
        X = _states(rng, mode, 20)
        U = rng.uniform(model.params.u_low, model.params.u_high, (20, 4))
        W = rng.normal(scale=100.0, size=(20, 1))
        F, D = model.f(mode, X, U), model.disturbance_field(mode, X, W)
        for b in range(20):
            f(mode, X[b], U[b], c, out)
            np.testing.assert_allclose(out, F[b], rtol=1e-14, atol=1e-12)
            dist(mode, X[b], W[b], c, out)
            np.testing.assert_allclose(out, D[b], rtol=1e-14, atol=1e-12)
        for tr in (TOUCHDOWN, LIFTOFF):
            g, G, J = model.guard(tr, X), model.guard_gradient(tr, X), model.jump(tr, X)
            for b in range(20):
                assert guard(tr, X[b], c) == pytest.approx(g[b], rel=1e-14, abs=1e-15)
                grad(tr, X[b], c, out)
                np.testing.assert_allclose(out, G[b], rtol=1e-14, atol=1e-15)
                jump(tr, X[b], c, out)
                np.testing.assert_allclose(out, J[b], rtol=1e-14, atol=1e-12)
