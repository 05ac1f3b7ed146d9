"""The compiled simulator step (:mod:`vsa_envs.sim.compiled`) against the same step run as Python on the model's
numpy methods (``HybridSimulator(..., compiled=False)``, ``env.compiled = False``).

The pendulums here; the robots with events in their own files, with :func:`_twins.compare_step`.
"""

from __future__ import annotations

import numpy as np
import pytest
from _twins import compare_step

from vsa_envs.models import Pendulum, VSAPendulum
from vsa_envs.models.hybrid import component_first
from vsa_envs.sim import HybridSimulator
from vsa_envs.sim.compiled import HAVE_NUMBA

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="numba not importable")


def _pendulum_starts(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(-2.0, 2.0, (n, 2)), rng.uniform(-3.0, 3.0, (n, 1))


def _vsa_starts(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    x = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-3, 3, n), rng.uniform(0, 20, n)])
    return x, rng.uniform(-3.0, 3.0, (n, 2))


#: name -> (model factory, dt, substeps, (rng, count) -> (states (count, n), inputs (count, m)), armed sequence)
CASES = {
    "pendulum": (Pendulum, 0.01, 2, _pendulum_starts, None),
    "vsa_pendulum": (VSAPendulum, 0.01, 2, _vsa_starts, None),
}


@pytest.mark.parametrize("name", list(CASES))
def test_compiled_step_equals_numpy(name):
    make, dt, substeps, starts, armed = CASES[name]
    model = make()
    rng = np.random.default_rng(0)
    xs, us = starts(rng, 40)
    for x, u in zip(xs, us, strict=True):
        compare_step(model, dt, substeps, x, u, armed=armed)


@pytest.mark.parametrize("name", list(CASES))
def test_compiled_step_with_disturbance(name):
    make, dt, substeps, starts, armed = CASES[name]
    model = make()
    rng = np.random.default_rng(1)
    xs, us = starts(rng, 10)
    for x, u in zip(xs, us, strict=True):
        w = rng.normal(size=model.disturbance_dim)
        compare_step(model, dt, substeps, x, u, w=w, armed=armed)


@pytest.mark.parametrize("name", list(CASES))
def test_kernels_numpy_batched_equals_rows(name):
    """The numpy path of the kernels (component first, batched) equals the rows one by one."""
    make, _, _, starts, _ = CASES[name]
    model = make()
    xs, us = starts(np.random.default_rng(2), 7)
    batched = model.f(0, xs, us)
    for b in range(len(xs)):
        np.testing.assert_array_equal(model.f(0, xs[b], us[b]), batched[b])
    assert component_first(xs).shape == (xs.shape[1], xs.shape[0])


def test_compiled_pendulum_long_run_bitwise():
    """Without events the compiled and the Python run of the step agree to round-off over a long run."""
    model = VSAPendulum()
    sims = HybridSimulator(model, 0.01, 2, compiled=False), HybridSimulator(model, 0.01, 2, compiled=True)
    xs = [np.array([0.4, -0.2, 3.0])] * 2
    u = np.array([0.7, -0.5])
    for k in range(500):
        xs = [sim.step(x, 0, u, k * 0.01)[0] for sim, x in zip(sims, xs, strict=True)]
    np.testing.assert_allclose(xs[1], xs[0], rtol=1e-12, atol=1e-12)


def test_compiled_linear_switching_events():
    """The linear switching system's guards fire inside steps: the same event times, jumps and modes."""
    from vsa_envs.models import LinearSwitchingSystem

    model = LinearSwitchingSystem()
    rng = np.random.default_rng(3)
    fired = 0
    for mode, level in ((0, 2.0), (1, 5.0)):
        for _ in range(15):
            x = np.array([level - rng.uniform(0.0, 0.02), rng.uniform(0.5, 3.0)])
            u = rng.uniform(-1.0, 1.0, 1)
            fired += compare_step(model, 0.01, 2, x, u, mode=mode)
            fired += compare_step(model, 0.01, 2, x, u, mode=mode, armed=(mode,),
                                  w=rng.normal(size=1))
    assert fired >= 40  # most of the starts cross their guard inside the step


def _actions(env, rng, steps):
    passive = getattr(env.unwrapped, "passive_action", None)
    base = np.zeros(env.action_space.shape) if passive is None else np.asarray(passive, dtype=np.float64)
    return [np.clip(base + rng.normal(0.0, 0.05 if passive is not None else 0.6, base.shape), -1, 1)
            for _ in range(steps)]


@pytest.mark.parametrize("env_id", __import__("vsa_envs").ENV_IDS)
def test_env_compiled_equals_python_run(env_id):
    """Every env: the compiled step and the same step run as Python on the model's methods (``env.compiled =
    False``) give the same episode."""
    import gymnasium as gym

    envs = [gym.make(env_id).unwrapped for _ in range(2)]
    assert envs[0].compiled, f"{env_id} has no compiled step"
    envs[1].compiled = False
    rng = np.random.default_rng(4)
    actions = _actions(envs[0], rng, 150)
    out = []
    for env in envs:
        obs, _ = env.reset(seed=0)
        env.disturbance = np.full(env.model.disturbance_dim, 0.05)  # the disturbance field too
        rows = [(obs, 0.0, False, [])]
        for a in actions:
            obs, r, term, trunc, info = env.step(a)
            rows.append((obs, r, term, [(e.transition, e.time) for e in info["events"]]))
            if term or trunc:
                break
        out.append(rows)
    assert len(out[0]) == len(out[1])
    for (o1, r1, t1, e1), (o2, r2, t2, e2) in zip(*out, strict=True):
        np.testing.assert_allclose(o1, o2, rtol=1e-6, atol=1e-6)
        assert r1 == pytest.approx(r2, rel=1e-9, abs=1e-12)
        assert t1 == t2
        assert [k for k, _ in e1] == [k for k, _ in e2]
        np.testing.assert_allclose([t for _, t in e1], [t for _, t in e2], rtol=0, atol=1e-9)


@pytest.mark.parametrize("env_id", __import__("vsa_envs").ENV_IDS)
def test_vector_env_compiled_equals_python_run(env_id):
    """Every native vector env: the compiled batch step and its Python run give the same transitions."""
    import gymnasium as gym

    vecs = [gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point") for _ in range(2)]
    vecs[1].compiled = False
    assert vecs[0].compiled and not vecs[1].compiled
    rng = np.random.default_rng(5)
    acts = _actions(vecs[0].template, rng, 60)
    res = []
    for v in vecs:
        obs, _ = v.reset(seed=1)
        rows = [obs]
        for a in acts:
            obs, r, term, trunc, info = v.step(np.tile(a, (3, 1)) + rng.normal(0, 0.01, (3, a.size)))
            rows += [obs, r, term, trunc]
        res.append(rows)
        rng = np.random.default_rng(5)
        _actions(vecs[0].template, rng, 60)  # the same noise stream for the second run
    for a, b in zip(*res, strict=True):
        np.testing.assert_allclose(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64),
                                   rtol=1e-6, atol=1e-6)


def _torque_brachiator():
    from vsa_envs.models import TorqueBrachiator

    return TorqueBrachiator()


@pytest.mark.parametrize("make", [Pendulum, VSAPendulum, _torque_brachiator])
def test_compiled_linearization_equals_numpy(make):
    """The planners' RK4 map and its Jacobians (paper 2 eq. 17) compiled equal the numpy chain rule."""
    from vsa_envs.sim.integrators import rk4_with_jacobians

    model = make()
    rng = np.random.default_rng(6)
    X = rng.normal(size=(50, model.state_dim)) * 2.0
    U = rng.normal(size=(50, model.control_dim))
    compiled = rk4_with_jacobians(model, 0, X, U, 0.01)
    reference = rk4_with_jacobians(model, 0, X, U, 0.01, backend="numpy")
    for c, r in zip(compiled, reference, strict=True):
        np.testing.assert_allclose(c, r, rtol=1e-13, atol=1e-15)


def test_subclass_overriding_the_dynamics_runs_numpy():
    """A model whose ``f`` is overridden below the class that set the kernels is not run by the kernels: the
    linearisation (and an env of it) follows the override."""
    from vsa_envs.models.hybrid import runs_kernels
    from vsa_envs.sim.integrators import rk4_with_jacobians

    class Faster(VSAPendulum):
        def f(self, mode, x, u):
            return super().f(mode, x, u) * 2.0

    assert runs_kernels(VSAPendulum(), jacobians=True) and not runs_kernels(Faster())
    X, U = np.full((20, 3), 0.3), np.full((20, 2), 0.1)
    x_next = rk4_with_jacobians(Faster(), 0, X, U, 0.01)[0]
    np.testing.assert_array_equal(x_next, rk4_with_jacobians(Faster(), 0, X, U, 0.01, backend="numpy")[0])
    assert not np.allclose(x_next, rk4_with_jacobians(VSAPendulum(), 0, X, U, 0.01)[0])
