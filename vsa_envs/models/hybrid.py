"""A small hybrid-system abstraction shared by the simulator, the envs and the planners.

A :class:`HybridModel` is paper 2's eqs. (1)-(2): a finite set of named *modes* ``i``, each with a
vector field ``x' = f_i(x, u)`` and its analytic Jacobians, and a set of *transitions*
``i -> j``, each with a jump map ``x+ = Delta(x-)``, its Jacobian ``Gamma = dDelta/dx`` and a guard
function whose zero crossing (in a given direction) is the event that fires it, and its gradient
(:meth:`HybridModel.guard_gradient`, for grazing detection and the saltation matrix).

External disturbances are *generalised forces* ``w`` in the model's own coordinates (not in control
space): :meth:`HybridModel.disturbance_field` gives their contribution to ``x'``, so the disturbed
dynamics are ``x' = f_i(x, u) + disturbance_field(i, x, w)`` (for a mechanical model
``x' = f(x, u) + [0; M(q)^-1 w]``).

Every robot has one fixed-size state vector in every mode (paper 2 uses one state for flight and
stance of the hopper), so trajectories of any mode sequence are arrays of one shape.

All functions are batched: ``x`` has shape ``(..., n)``, ``u`` has shape ``(..., m)``, and the leading
dimensions broadcast. Jacobians have shapes ``(..., n, n)`` and ``(..., n, m)``. The same code
therefore serves one env (shape ``(n,)``), a vector env (``(B, n)``) and a planner linearising a
whole trajectory at once (``(N, n)``).

Kernels: one definition for numpy and numba. A model may write the equations a simulator steps (the
vector field, the disturbance field, the guards and their gradients, the jumps, the held-command jump) once,
as plain functions in the subset of Python that numba compiles, and list them in :class:`ModelKernels`. The
functions read and write arrays *component first*: ``x[i]`` is the i-th state component, a float inside a
compiled step and an array over the batch in numpy (:func:`component_first` gives that view of an
``(..., n)`` array), and the model's parameters come as one float vector ``c`` (:meth:`HybridModel.kernel_constants`).
:class:`KernelModel` implements :meth:`~HybridModel.f`, :meth:`~HybridModel.disturbance_field`,
:meth:`~HybridModel.guard`, :meth:`~HybridModel.guard_gradient`, :meth:`~HybridModel.jump` and
:meth:`~HybridModel.control_jump` by calling them on numpy arrays (what the planners use), and
:mod:`vsa_envs.sim.compiled` compiles the same functions into the simulator's step.
"""

from __future__ import annotations

import abc
import math
import os
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

try:  # kernel helpers must be callable from compiled kernels; without numba they are plain functions
    if os.environ.get("VSA_ENVS_NO_NUMBA"):
        raise ImportError("disabled by VSA_ENVS_NO_NUMBA")
    from numba.extending import register_jitable as _register_jitable
except ImportError:  # pragma: no cover - numba is optional
    _register_jitable = None

Array = NDArray[np.float64]

__all__ = [
    "Array", "HybridModel", "KernelModel", "ModelKernels", "Transition", "component_first", "kernel_helper",
    "runs_kernels",
]


@dataclass(frozen=True)
class Transition:
    """A discrete transition between two modes (paper 2 eq. 2).

    Attributes:
        name: event name, e.g. ``"grasp"``, ``"touchdown"``, ``"liftoff"``.
        source: index of the mode the transition leaves.
        target: index of the mode it enters.
        direction: the guard's crossing direction that fires the event: ``-1`` when the guard goes
            from positive to non-positive, ``+1`` from negative to non-negative, ``0`` either way.
    """

    name: str
    source: int
    target: int
    direction: int = -1

    def __post_init__(self) -> None:
        if self.direction not in (-1, 0, 1):
            raise ValueError(f"direction must be -1, 0 or +1, got {self.direction}")


def _out_shape(x: Array, u: Array, n: int) -> tuple[int, ...]:
    """Batch shape of ``x (..., n_x)`` and ``u (..., m)`` broadcast together, plus ``(n,)`` if n > 0."""
    batch = x.shape[:-1] if x.shape[:-1] == u.shape[:-1] else np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    return batch + (n,) if n else batch


class HybridModel(abc.ABC):
    """Pure dynamics of one robot as a hybrid system. No Gymnasium, no costs.

    Subclasses set the class attributes and implement :meth:`f` and :meth:`jacobians`; models with
    transitions implement :meth:`guard`, :meth:`jump` and :meth:`jump_jacobian`; models with an
    energy implement :meth:`energy`.
    """

    #: names of the state components, length ``n``
    state_names: tuple[str, ...] = ()
    #: names of the inputs, length ``m``
    control_names: tuple[str, ...] = ()
    #: names of the modes (subsystems ``i`` of paper 2 eq. 1)
    mode_names: tuple[str, ...] = ("default",)
    #: units of the state components, length ``n`` (``""``: dimensionless); figures and tables label with them
    state_units: tuple[str, ...] = ()
    #: units of the inputs, length ``m`` (``""``: dimensionless)
    control_units: tuple[str, ...] = ()
    #: the discrete transitions between modes
    transitions: tuple[Transition, ...] = ()
    #: names of the external generalised forces ``w`` of :meth:`disturbance_field`, length ``n_w``
    disturbance_names: tuple[str, ...] = ()

    @property
    def state_dim(self) -> int:
        return len(self.state_names)

    @property
    def control_dim(self) -> int:
        return len(self.control_names)

    @property
    def n_modes(self) -> int:
        return len(self.mode_names)

    @property
    def disturbance_dim(self) -> int:
        """``n_w``, the number of external generalised forces."""
        return len(self.disturbance_names)

    def transitions_from(self, mode: int) -> tuple[int, ...]:
        """Indices of the transitions that leave ``mode``."""
        return tuple(k for k, tr in enumerate(self.transitions) if tr.source == mode)

    def transition_index(self, name: str) -> int:
        """Index of the transition called ``name``."""
        for k, tr in enumerate(self.transitions):
            if tr.name == name:
                return k
        raise KeyError(f"{type(self).__name__} has no transition {name!r}")

    # --- continuous dynamics -------------------------------------------------------------------
    @abc.abstractmethod
    def f(self, mode: int, x: Array, u: Array) -> Array:
        """Vector field ``f_i(x, u)``: ``(..., n), (..., m) -> (..., n)``."""

    @abc.abstractmethod
    def jacobians(self, mode: int, x: Array, u: Array) -> tuple[Array, Array]:
        """Analytic Jacobians ``(f_x, f_u)`` with shapes ``(..., n, n)`` and ``(..., n, m)``."""

    def f_x(self, mode: int, x: Array, u: Array) -> Array:
        """``df/dx``, shape ``(..., n, n)``."""
        return self.jacobians(mode, x, u)[0]

    def f_u(self, mode: int, x: Array, u: Array) -> Array:
        """``df/du``, shape ``(..., n, m)``."""
        return self.jacobians(mode, x, u)[1]

    def disturbance_field(self, mode: int, x: Array, w: Array) -> Array:
        """State-derivative contribution of the external generalised force ``w``.

        ``(..., n), (..., n_w) -> (..., n)``, batched like :meth:`f`; the disturbed dynamics are
        ``x' = f(x, u) + disturbance_field(x, w)``. For a mechanical model with configuration ``q``
        and mass matrix ``M(q)`` this is ``[0; M(q)^-1 w]``.
        """
        raise NotImplementedError(f"{type(self).__name__} defines no disturbance inputs")

    # --- discrete transitions ------------------------------------------------------------------
    def guard(self, transition: int, x: Array) -> Array:
        """Guard function of ``transition``: ``(..., n) -> (...)``; its zero crossing is the event."""
        raise NotImplementedError(f"{type(self).__name__} has no transitions")

    def guard_gradient(self, transition: int, x: Array) -> Array:
        """Gradient ``g_x = dg/dx`` of the guard of ``transition``: ``(..., n) -> (..., n)``.

        The default is a central difference of :meth:`guard` (step ``eps^(1/3) max(1, |x_i|)``);
        models override it with the analytic gradient.
        """
        x = np.asarray(x, dtype=np.float64)
        out = np.empty(x.shape)
        for i in range(x.shape[-1]):
            e = np.zeros(x.shape)
            step = np.cbrt(np.finfo(np.float64).eps) * np.maximum(1.0, np.abs(x[..., i]))
            e[..., i] = step
            out[..., i] = (self.guard(transition, x + e) - self.guard(transition, x - e)) / (2.0 * step)
        return out

    def jump(self, transition: int, x: Array) -> Array:
        """Jump map ``Delta(x-) -> x+`` of ``transition``: ``(..., n) -> (..., n)``."""
        raise NotImplementedError(f"{type(self).__name__} has no transitions")

    def jump_jacobian(self, transition: int, x: Array) -> Array:
        """``Gamma = dDelta/dx`` at ``x`` (paper 2 eq. 18), shape ``(..., n, n)``."""
        raise NotImplementedError(f"{type(self).__name__} has no transitions")

    def control_jump(self, transition: int, u: Array) -> Array:
        """The held input ``u (..., m)`` in the target mode's coordinates, after ``transition``'s jump: what a
        command held across a switch inside a control step means afterwards. Identity unless the jump re-bases
        coordinates the inputs refer to (the MACCEPA brachiator's flipped servo 1). The simulators apply it
        when an event falls inside a step; a plan switches at step boundaries and never needs it."""
        return u

    # --- energy --------------------------------------------------------------------------------
    def energy(self, mode: int, x: Array) -> Array:
        """Total mechanical energy in ``mode`` (J), ``(..., n) -> (...)``, where defined."""
        raise NotImplementedError(f"{type(self).__name__} defines no energy")

    # --- helpers -------------------------------------------------------------------------------
    def check_mode(self, mode: int) -> int:
        if not 0 <= int(mode) < self.n_modes:
            raise ValueError(f"mode {mode} out of range for {type(self).__name__} ({self.n_modes} modes)")
        return int(mode)

    def __repr__(self) -> str:
        params = getattr(self, "params", None)
        return f"{type(self).__name__}({params!r})" if params is not None else f"{type(self).__name__}()"

    # --- kernels (one definition for numpy and the compiled step) ------------------------------
    #: the model's kernels (:class:`ModelKernels`), or ``None``: a model without them runs the simulator's step as
    #: Python on its methods (:func:`vsa_envs.sim.compiled.method_kernels`)
    kernels: ModelKernels | None = None

    def kernel_constants(self) -> Array:
        """The float vector ``c`` the kernels read the parameters from, shape ``(n_c,)`` (models with kernels)."""
        raise NotImplementedError(f"{type(self).__name__} has no kernels")


# ================================================================================================
# kernels: the equations written once, run by numpy (batched) and by numba (compiled, scalar)
# ================================================================================================
def kernel_helper(fn: Callable) -> Callable:
    """Mark ``fn``, a function the kernels call, as callable from compiled code too (numba's
    ``register_jitable``); without numba it is returned unchanged."""
    return fn if _register_jitable is None else _register_jitable(fn)


def component_first(a: Array) -> Array:
    """``a (..., n)`` as the view ``(n, ...)`` the kernels index: ``component_first(a)[i]`` is ``a[..., i]``."""
    return np.moveaxis(a, -1, 0) if a.ndim > 1 else a


def no_guard(k, x, c):  # pragma: no cover - trivial
    """The guard of a model without transitions (never crosses)."""
    return 1.0


def no_guard_gradient(k, x, c, out):  # pragma: no cover - trivial
    for i in range(out.shape[0]):
        out[i] = 0.0


def identity_jump(k, x, c, out):  # pragma: no cover - trivial
    for i in range(out.shape[0]):
        out[i] = x[i]


def identity_control_jump(k, u, out):
    """The held command is unchanged by every transition (the default :meth:`HybridModel.control_jump`)."""
    for i in range(out.shape[0]):
        out[i] = u[i]


def no_disturbance(mode, x, w, c, out):  # pragma: no cover - trivial
    for i in range(out.shape[0]):
        out[i] = 0.0


def no_jacobians(mode, x, u, c, fx, fu):  # pragma: no cover - never called (ModelKernels.jacobians is None)
    fx[0, 0] = math.nan


@dataclass(frozen=True)
class ModelKernels:
    """A model's simulation equations as plain functions that numpy and numba both run (module docstring).

    Every array argument is component first (``x[i]`` a float in a compiled step, an array over the batch in
    numpy); ``c`` is :meth:`HybridModel.kernel_constants`; outputs are written into ``out`` (all of it), which
    never shares memory with the inputs (a kernel may read ``x`` after writing ``out``).

    Attributes:
        name: a short identifier of the kernels (part of the compiled functions' cache names).
        f: ``f(mode, x, u, c, out)``: the vector field ``x' = f_i(x, u)`` into ``out (n,)`` (paper 2 eq. 1).
        disturbance: ``disturbance(mode, x, w, c, out)``: the field of the external generalised force ``w``
            into ``out (n,)``.
        guard: ``guard(k, x, c) -> float``: transition ``k``'s guard.
        guard_gradient: ``guard_gradient(k, x, c, out)``: its gradient ``dg/dx`` into ``out (n,)``.
        jump: ``jump(k, x, c, out)``: the jump map ``Delta_k(x-)`` into ``out (n,)`` (paper 2 eq. 2).
        control_jump: ``control_jump(k, u, out)``: the held input after the jump into ``out (m,)``
            (:meth:`HybridModel.control_jump`).
        source: the files the kernels are written in (for readers; the compiled step's cache key hashes the
            kernels' code itself, :func:`vsa_envs.sim.compiled.compile_kernels`).
        jacobians: ``jacobians(mode, x, u, c, fx, fu)``: every entry of ``f_x`` into ``fx (n, n)`` and of ``f_u``
            into ``fu (n, m)``, or ``None`` (the model then implements :meth:`HybridModel.jacobians` in numpy). With
            it, :meth:`KernelModel.jacobians` calls it, and the planners' linearisation of the discrete map
            (:func:`vsa_envs.sim.integrators.rk4_with_jacobians`) runs compiled.
    """

    name: str
    f: Callable
    disturbance: Callable = no_disturbance
    guard: Callable = no_guard
    guard_gradient: Callable = no_guard_gradient
    jump: Callable = identity_jump
    control_jump: Callable = identity_control_jump
    source: tuple[str, ...] = ()
    jacobians: Callable | None = None


#: the methods :class:`KernelModel` implements with the kernels (and ``jacobians`` where the kernels have it)
KERNEL_METHODS = ("f", "disturbance_field", "guard", "guard_gradient", "jump", "control_jump")


def runs_kernels(model: HybridModel, jacobians: bool = False) -> bool:
    """Whether ``model``'s simulation methods are its kernels, so a compiled path computes what its numpy methods
    do: it has :attr:`HybridModel.kernels` and neither a subclass of the class that set them nor the instance
    overrides :data:`KERNEL_METHODS` (nor ``jacobians``, if asked; e.g. a test's model with a broken ``f``)."""
    kernels = getattr(model, "kernels", None)
    if kernels is None or (jacobians and kernels.jacobians is None):
        return False
    mro = type(model).__mro__
    owner = next((i for i, cls in enumerate(mro) if "kernels" in cls.__dict__), None)
    if owner is None:  # kernels set on the instance
        return False
    names = KERNEL_METHODS + (("jacobians",) if jacobians else ())
    own = getattr(model, "__dict__", {})
    return not any(name in own or any(name in cls.__dict__ for cls in mro[:owner]) for name in names)


class KernelModel(HybridModel):
    """A :class:`HybridModel` whose simulation equations are its :attr:`kernels`: :meth:`f`,
    :meth:`disturbance_field`, :meth:`guard`, :meth:`guard_gradient`, :meth:`jump` and :meth:`control_jump`
    call them on numpy arrays (batched over leading dimensions), so the numpy and the compiled paths run one
    definition. Subclasses set ``kernels`` and implement :meth:`kernel_constants` (cached in ``_c``: call
    :meth:`_set_constants` when the parameters change) and :meth:`jacobians`."""

    kernels: ModelKernels

    def _set_constants(self) -> None:
        c = np.ascontiguousarray(self.kernel_constants(), dtype=np.float64)
        c.flags.writeable = False
        self._c = c

    @property
    def constants(self) -> Array:
        """The cached :meth:`kernel_constants`, read-only, shape ``(n_c,)``."""
        return self._c

    def f(self, mode: int, x: Array, u: Array) -> Array:
        x = np.asarray(x, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        out = np.empty(_out_shape(x, u, self.state_dim))
        self.kernels.f(mode, component_first(x), component_first(u), self._c, component_first(out))
        return out

    def disturbance_field(self, mode: int, x: Array, w: Array) -> Array:
        if not self.disturbance_names:
            return super().disturbance_field(mode, x, w)
        x = np.asarray(x, dtype=np.float64)
        w = np.asarray(w, dtype=np.float64)
        out = np.empty(_out_shape(x, w, self.state_dim))
        self.kernels.disturbance(mode, component_first(x), component_first(w), self._c, component_first(out))
        return out

    def guard(self, transition: int, x: Array) -> Array:
        if not self.transitions:
            return super().guard(transition, x)
        x = np.asarray(x, dtype=np.float64)
        return np.asarray(self.kernels.guard(transition, component_first(x), self._c), dtype=np.float64)

    def guard_gradient(self, transition: int, x: Array) -> Array:
        if not self.transitions:
            return super().guard_gradient(transition, x)
        x = np.asarray(x, dtype=np.float64)
        out = np.empty(x.shape)
        self.kernels.guard_gradient(transition, component_first(x), self._c, component_first(out))
        return out

    def jump(self, transition: int, x: Array) -> Array:
        if not self.transitions:
            return super().jump(transition, x)
        x = np.asarray(x, dtype=np.float64)
        out = np.empty(x.shape)
        self.kernels.jump(transition, component_first(x), self._c, component_first(out))
        return out

    def control_jump(self, transition: int, u: Array) -> Array:
        u = np.asarray(u, dtype=np.float64)
        out = np.empty(u.shape)
        self.kernels.control_jump(transition, component_first(u), component_first(out))
        return out

    def jacobians(self, mode: int, x: Array, u: Array) -> tuple[Array, Array]:
        """``(f_x (..., n, n), f_u (..., n, m))`` from the kernels' ``jacobians`` (models without it override)."""
        if self.kernels.jacobians is None:
            raise NotImplementedError(f"{type(self).__name__} defines no jacobians")
        x = np.asarray(x, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        batch = _out_shape(x, u, 0)
        n, m = self.state_dim, self.control_dim
        fx, fu = np.empty(batch + (n, n)), np.empty(batch + (n, m))
        cf = (lambda a: np.moveaxis(a, (-2, -1), (0, 1))) if batch else (lambda a: a)
        self.kernels.jacobians(mode, component_first(x), component_first(u), self._c, cf(fx), cf(fu))
        return fx, fu
