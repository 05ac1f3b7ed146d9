"""The brachiators' compiled simulator step (:mod:`vsa_envs.sim.compiled`) against the same step run as Python on
the models' numpy methods.

Both robots (paper 1's torque-driven arm, paper 2's MACCEPA arm) and both grasp rules (``"disc"``, and the envs'
``"closest"``), at the envs' ``dt = 0.01`` s with 2 sub-steps: steps without a grasp, steps with a grasp inside them
(start states just before the capture disc moving into it, or inside it just before the closest approach, so the
event fires mid-step; the MACCEPA's held command is re-based by ``control_jump`` after it), with an external
generalised force ``w``, and with an ``armed`` sequence of grasps (as the envs arm ``grasp_j`` in order). Also the
numpy path of the kernels: batched equals row by row.
"""

from __future__ import annotations

import numpy as np
import pytest
from _twins import compare_step

from vsa_envs.models import MACCEPABrachiator, MACCEPABrachiatorParams, TorqueBrachiator, TorqueBrachiatorParams
from vsa_envs.sim import HybridSimulator
from vsa_envs.sim.compiled import HAVE_NUMBA

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="numba not importable")

DT, SUBSTEPS = 0.01, 2  # the brachiation envs' step (vsa_envs/envs/brachiation.py)
RULES = ("disc", "closest")


def _torque(rule: str) -> TorqueBrachiator:
    """A ladder of three different bars (so an armed sequence picks a bar the others would not)."""
    return TorqueBrachiator(TorqueBrachiatorParams(bars=(1.2, 1.0, 1.1), bar_heights=(0.0, 0.1, -0.1),
                                                   grasp_rule=rule))  # fmt: skip


def _maccepa(rule: str) -> MACCEPABrachiator:
    return MACCEPABrachiator(MACCEPABrachiatorParams(bar_heights=(0.0, 0.01, -0.01, 0.0), grasp_rule=rule))


MODELS = {"torque": _torque, "maccepa": _maccepa}


def _controls(model, rng: np.random.Generator) -> np.ndarray:
    if model.control_dim == 1:
        return rng.uniform(-5.0, 5.0, 1)  # elbow torque (N m)
    return rng.uniform([-1.2, 0.0], [1.2, 1.2])  # servo commands (rad): u1 != 0, so the grasp's re-basing shows


def _free_state(model, rng: np.random.Generator) -> np.ndarray:
    """A random state (the servo states in their range for the MACCEPA)."""
    x = rng.normal(size=model.state_dim) * 1.5
    if model.state_dim == 8:
        x[4:6] = rng.uniform([-1.2, 0.0], [1.2, 1.2])
    return x


def _near_bar(model, k: int, rng: np.random.Generator) -> np.ndarray:
    """A state of grasp ``k``'s source mode whose gripper reaches its grasp a few ms later (inside a step of
    :data:`DT`): ``"disc"``: just outside the capture disc, moving into it; ``"closest"``: inside the disc, moving
    past the bar with its closest approach a few ms ahead."""
    mode = model.transitions[k].source
    arm = model.arm(mode)
    p = model.bar_position(k)
    rho = model.params.capture_radius
    a = rng.uniform(-0.9 * np.pi, -0.6 * np.pi)  # the gripper below and behind the bar
    e_dir = np.array([np.cos(a), np.sin(a)])
    t_dir = np.array([-e_dir[1], e_dir[0]]) * rng.choice([-1.0, 1.0])
    speed = rng.uniform(0.3, 0.8)
    if model.params.grasp_rule == "disc":
        dist = rho + speed * rng.uniform(0.001, 0.008)  # enters the disc after 1-8 ms
        v = speed * (-np.cos(0.3) * e_dir + np.sin(0.3) * t_dir)
    else:
        dist = rho * rng.uniform(0.3, 0.7)
        t_closest = rng.uniform(0.002, 0.007)  # -e.v / |v|^2 for a straight line
        v_r = t_closest * speed**2 / dist
        v = -v_r * e_dir + np.sqrt(speed**2 - v_r**2) * t_dir
    q = arm.inverse_kinematics(p + dist * e_dir)
    assert np.all(np.isfinite(q))
    x = _free_state(model, rng)
    x[:2] = q
    x[2:4] = np.linalg.solve(arm.gripper_jacobian(q), v)
    if model.state_dim == 8:  # servo 1 near the elbow angle, slow servos: a small spring torque over the few ms
        x[4:8] = [q[1] + rng.uniform(-0.05, 0.05), rng.uniform(0.0, 0.3), *rng.uniform(-0.5, 0.5, 2)]
    return x


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("robot", list(MODELS))
def test_compiled_step_without_grasp(robot, rule):
    """Random states: the compiled step equals the numpy one (the few that reach a bar included)."""
    model = MODELS[robot](rule)
    rng = np.random.default_rng(0)
    for j in range(24):
        mode = j % model.n_modes
        compare_step(model, DT, SUBSTEPS, _free_state(model, rng), _controls(model, rng), mode=mode)


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("robot", list(MODELS))
def test_compiled_step_with_grasp_inside(robot, rule):
    """A grasp inside the step, of every bar (both link sets of the MACCEPA), with and without a disturbance:
    the same event (time, transition, states before and after), end state and mode."""
    model = MODELS[robot](rule)
    rng = np.random.default_rng(1)
    for k in range(len(model.transitions)):
        for j in range(6):
            x = _near_bar(model, k, rng)
            w = rng.normal(scale=0.2, size=2) if j % 2 else None
            n_events = compare_step(model, DT, SUBSTEPS, x, _controls(model, rng), w=w, armed=(k,),
                                    mode=model.transitions[k].source)  # fmt: skip
            assert n_events == 1


def test_maccepa_grasp_rebases_the_held_command():
    """After a mid-step grasp the rest of the step holds ``[-u1, u2]`` in both paths (compare_step), and that
    matters: holding ``u`` unchanged ends elsewhere."""
    model = _maccepa("closest")
    rng = np.random.default_rng(2)
    x = _near_bar(model, 0, rng)
    u = np.array([0.9, 0.4])
    assert compare_step(model, DT, SUBSTEPS, x, u, armed=(0,)) == 1
    x_rebased, _, _ = HybridSimulator(model, DT, SUBSTEPS).step(x, 0, u, armed=(0,))
    model.control_jump = lambda k, u: u  # an instance without the re-basing
    x_held, _, _ = HybridSimulator(model, DT, SUBSTEPS).step(x, 0, u, armed=(0,))
    assert abs(x_held[6] - x_rebased[6]) > 1e-3  # servo 1's rate


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("robot", list(MODELS))
def test_compiled_step_with_disturbance(robot, rule):
    model = MODELS[robot](rule)
    rng = np.random.default_rng(3)
    for j in range(12):
        x = _free_state(model, rng)
        w = rng.normal(size=model.disturbance_dim)
        compare_step(model, DT, SUBSTEPS, x, _controls(model, rng), w=w, mode=j % model.n_modes)


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("robot", list(MODELS))
def test_compiled_step_with_armed_sequence(robot, rule):
    """The envs' arming: phase ``j`` watches ``grasp_{j+1}`` only (``armed = (j, j+1, ...)``). Near bar ``j`` it
    fires; near another bar (of the same mode) nothing fires while it is not armed; an armed grasp that does not
    leave the current mode watches nothing."""
    model = MODELS[robot](rule)
    rng = np.random.default_rng(4)
    K = len(model.transitions)
    for j in range(K):
        armed = tuple(range(j, K))
        mode = model.transitions[j].source
        x = _near_bar(model, j, rng)
        assert compare_step(model, DT, SUBSTEPS, x, _controls(model, rng), armed=armed, mode=mode) == 1
        for other in range(K):
            if other != j and model.transitions[other].source == mode:
                x = _near_bar(model, other, rng)
                assert compare_step(model, DT, SUBSTEPS, x, _controls(model, rng), armed=armed, mode=mode) == 0
        if model.n_modes > 1:  # armed[0] leaves the other mode: nothing is watched
            x = _near_bar(model, j, rng)
            compare_step(model, DT, SUBSTEPS, x, _controls(model, rng), armed=armed, mode=1 - mode)
    # unarmed, near bar 1: the grasp of bar 1 (the others are watched too, and far)
    assert compare_step(model, DT, SUBSTEPS, _near_bar(model, 0, rng), _controls(model, rng), mode=0) == 1


def test_torque_ladder_of_equal_bars_fires_the_armed_grasp():
    """Brachiation-v0's ladder: equal spacings, so every grasp's guard is the same; unarmed the first fires, armed
    the armed one (both paths)."""
    model = TorqueBrachiator(TorqueBrachiatorParams(bars=(1.2,) * 3, grasp_rule="closest"))
    rng = np.random.default_rng(5)
    x, u = _near_bar(model, 0, rng), _controls(model, rng)
    assert compare_step(model, DT, SUBSTEPS, x, u) == 1
    assert HybridSimulator(model, DT, SUBSTEPS).step(x, 0, u)[2][0].transition == 0
    assert compare_step(model, DT, SUBSTEPS, x, u, armed=(2,)) == 1
    assert HybridSimulator(model, DT, SUBSTEPS).step(x, 0, u, armed=(2,))[2][0].transition == 2


@pytest.mark.parametrize("rule", RULES)
@pytest.mark.parametrize("robot", list(MODELS))
def test_kernels_numpy_batched_equals_rows(robot, rule):
    """The numpy path of the kernels (component first, batched) equals the rows one by one: f, the disturbance
    field, the guards and their gradients, the jumps and the held-command jump."""
    model = MODELS[robot](rule)
    rng = np.random.default_rng(6)
    xs = np.array([_near_bar(model, j % len(model.transitions), rng) if j % 2 else _free_state(model, rng)
                   for j in range(9)])  # fmt: skip
    us = np.array([_controls(model, rng) for _ in range(9)])
    ws = rng.normal(size=(9, 2))
    for mode in range(model.n_modes):
        f, d = model.f(mode, xs, us), model.disturbance_field(mode, xs, ws)
        assert f.shape == xs.shape and d.shape == xs.shape
        for b in range(len(xs)):
            np.testing.assert_array_equal(model.f(mode, xs[b], us[b]), f[b])
            np.testing.assert_array_equal(model.disturbance_field(mode, xs[b], ws[b]), d[b])
        # broadcasting: one input for the whole batch, one state for a batch of inputs
        np.testing.assert_array_equal(model.f(mode, xs, us[0]), [model.f(mode, x, us[0]) for x in xs])
        np.testing.assert_array_equal(model.f(mode, xs[0], us), [model.f(mode, xs[0], u) for u in us])
    for k in range(len(model.transitions)):
        g, gx, xj, uj = model.guard(k, xs), model.guard_gradient(k, xs), model.jump(k, xs), model.control_jump(k, us)
        assert g.shape == xs.shape[:1] and gx.shape == xs.shape and xj.shape == xs.shape and uj.shape == us.shape
        for b in range(len(xs)):
            assert model.guard(k, xs[b]) == g[b]
            np.testing.assert_array_equal(model.guard_gradient(k, xs[b]), gx[b])
            np.testing.assert_array_equal(model.jump(k, xs[b]), xj[b])
            np.testing.assert_array_equal(model.control_jump(k, us[b]), uj[b])
    # (N, B, n) batches too (a planner's trajectory of a vector env)
    f3 = model.f(0, xs.reshape(3, 3, -1), us.reshape(3, 3, -1))
    np.testing.assert_array_equal(f3.reshape(9, -1), model.f(0, xs, us))


@pytest.mark.parametrize("robot", list(MODELS))
def test_compiled_kernels_equal_numpy(robot):
    """Each kernel compiled on its own (numba, scalar) equals its numpy path to round-off: f, the disturbance
    field, both grasp rules' guards and gradients (near the bars and at random states), the jumps, the held-command
    jump."""
    import numba

    k = MODELS[robot]("disc").kernels
    f, dist = numba.njit(k.f), numba.njit(k.disturbance)
    guard, grad, jump, cjump = (numba.njit(fn) for fn in (k.guard, k.guard_gradient, k.jump, k.control_jump))
    for rule in RULES:
        model = MODELS[robot](rule)
        c = model.constants
        rng = np.random.default_rng(7)
        n, m = model.state_dim, model.control_dim
        for j in range(12):
            tr = j % len(model.transitions)
            x = _near_bar(model, tr, rng) if j % 2 else _free_state(model, rng)
            u, w = _controls(model, rng), rng.normal(size=2)
            out, out_u = np.empty(n), np.empty(m)
            for mode in range(model.n_modes):
                f(mode, x, u, c, out)
                np.testing.assert_allclose(out, model.f(mode, x, u), rtol=1e-13, atol=1e-12)
                dist(mode, x, w, c, out)
                np.testing.assert_allclose(out, model.disturbance_field(mode, x, w), rtol=1e-13, atol=1e-12)
            assert guard(tr, x, c) == pytest.approx(float(model.guard(tr, x)), rel=1e-13, abs=1e-13)
            grad(tr, x, c, out)
            np.testing.assert_allclose(out, model.guard_gradient(tr, x), rtol=1e-13, atol=1e-12)
            jump(tr, x, c, out)
            np.testing.assert_allclose(out, model.jump(tr, x), rtol=1e-13, atol=1e-13)
            cjump(tr, u, out_u)
            np.testing.assert_array_equal(out_u, model.control_jump(tr, u))
