"""Periodic movement primitive of paper 1, eqs. (1)-(4): Fourier basis driven by a phase oscillator.

``y = r psi(phi)^T theta + y_off`` with ``phi' = omega`` (eq. 2), the basis
``psi(phi) = [1, cos phi, ..., cos N phi, sin phi, ..., sin N phi]`` (eq. 3) and the coefficients
``theta = [a_0, a_1..a_N, b_1..b_N]`` (eq. 4). Amplitude ``r``, frequency ``omega`` and offset
``y_off`` modulate the movement without refitting.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from vsa_envs.models.hybrid import Array

__all__ = ["PeriodicPrimitive", "fourier_basis", "fourier_basis_derivative"]


def fourier_basis(phi: Array | float, n_harmonics: int) -> Array:
    """``psi(phi)`` of eq. (3): shape ``(..., 2N+1)``."""
    phi = np.asarray(phi, dtype=np.float64)[..., None]
    n = np.arange(1, n_harmonics + 1)
    return np.concatenate([np.ones_like(phi), np.cos(n * phi), np.sin(n * phi)], axis=-1)


def fourier_basis_derivative(phi: Array | float, n_harmonics: int, order: int = 1) -> Array:
    """``d^order psi / dphi^order``, shape ``(..., 2N+1)``."""
    phi = np.asarray(phi, dtype=np.float64)[..., None]
    n = np.arange(1, n_harmonics + 1)
    # d^k/dphi^k cos(n phi) = n^k cos(n phi + k pi/2); same for sin
    shift = order * np.pi / 2
    return np.concatenate(
        [np.zeros_like(phi), n**order * np.cos(n * phi + shift), n**order * np.sin(n * phi + shift)], axis=-1
    )


@dataclass(frozen=True)
class PeriodicPrimitive:
    """Fourier-basis periodic reference with phase oscillator (paper 1 eqs. 2-4).

    Attributes:
        theta: Fourier coefficients ``[a_0, a_1..a_N, b_1..b_N]`` (eq. 4), shape (2N+1,).
        omega: angular frequency (rad/s), > 0.
        amplitude: amplitude scale ``r``.
        offset: offset ``y_off``.
        phase0: phase at t = 0 (rad).
    """

    theta: tuple[float, ...]
    omega: float
    amplitude: float = 1.0
    offset: float = 0.0
    phase0: float = 0.0

    def __post_init__(self) -> None:
        th = np.asarray(self.theta, dtype=np.float64)
        if th.ndim != 1 or th.size % 2 != 1 or not np.all(np.isfinite(th)):
            raise ValueError("theta must be a finite vector of odd length 2N+1")
        if not (np.isfinite(self.omega) and self.omega > 0):
            raise ValueError(f"omega must be positive, got {self.omega}")
        object.__setattr__(self, "theta", tuple(float(v) for v in th))
        # cached arrays for the hot path (env steps evaluate the reference every step)
        n = np.arange(1, (th.size - 1) // 2 + 1, dtype=np.float64)
        a, b = th[1 : n.size + 1], th[n.size + 1 :]
        object.__setattr__(self, "_n", n)
        object.__setattr__(self, "_ab", np.concatenate([a, b]))
        object.__setattr__(self, "_dab", np.concatenate([n * b, -n * a]))  # d/dphi of [cos, sin] . [a, b]

    @classmethod
    def sine(cls, amplitude: float, omega: float, offset: float = 0.0) -> PeriodicPrimitive:
        """``y = amplitude sin(omega t) + offset`` (the references of paper 1 Sec. III-A)."""
        return cls(theta=(0.0, 0.0, 1.0), omega=omega, amplitude=amplitude, offset=offset)

    @classmethod
    def fit(
        cls, t: Array, y: Array, n_harmonics: int, period: float | None = None, phase0: float = 0.0
    ) -> PeriodicPrimitive:
        """Least-squares fit of ``theta`` to a sampled periodic trajectory (eq. 1).

        Args:
            t: sample times (s), shape (K,).
            y: samples, shape (K,).
            n_harmonics: number of harmonics N.
            period: period T (s); default: the span of ``t`` (samples cover one period, end excluded).
        """
        t = np.asarray(t, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if t.shape != y.shape or t.ndim != 1:
            raise ValueError("t and y must be 1-D arrays of equal length")
        if t.size < 2 * n_harmonics + 1:
            raise ValueError("need at least 2N+1 samples to fit N harmonics")
        if period is None:
            period = (t[-1] - t[0]) * t.size / (t.size - 1)
        omega = 2 * np.pi / period
        psi = fourier_basis(phase0 + omega * t, n_harmonics)
        theta, *_ = np.linalg.lstsq(psi, y, rcond=None)
        return cls(theta=tuple(theta), omega=omega, phase0=phase0)

    @property
    def n_harmonics(self) -> int:
        return (len(self.theta) - 1) // 2

    @property
    def period(self) -> float:
        return 2 * np.pi / self.omega

    def phase(self, t: Array | float) -> Array:
        """``phi(t) = phase0 + omega t`` (integral of eq. 2's oscillator)."""
        return self.phase0 + self.omega * np.asarray(t, dtype=np.float64)

    def _cos_sin(self, t: Array | float) -> Array:
        """``[cos(n phi), sin(n phi)]`` for n = 1..N, shape ``(..., 2N)``."""
        nphi = self.phase(t)[..., None] * self._n
        return np.concatenate([np.cos(nphi), np.sin(nphi)], axis=-1)

    def y(self, t: Array | float) -> Array:
        """Reference ``y(t)`` (eq. 2), shape of ``t``."""
        return self.amplitude * (self.theta[0] + self._cos_sin(t) @ self._ab) + self.offset

    def ydot(self, t: Array | float) -> Array:
        """Analytic ``dy/dt = r omega psi'(phi)^T theta``."""
        d = fourier_basis_derivative(self.phase(t), self.n_harmonics, 1)
        return self.amplitude * self.omega * (d @ np.asarray(self.theta))

    def yddot(self, t: Array | float) -> Array:
        """Analytic ``d^2y/dt^2 = r omega^2 psi''(phi)^T theta``."""
        d = fourier_basis_derivative(self.phase(t), self.n_harmonics, 2)
        return self.amplitude * self.omega**2 * (d @ np.asarray(self.theta))

    def x_ref(self, t: Array | float) -> Array:
        """``x_ref = [y, y']`` of paper 1 eq. (6), shape ``(..., 2)``; one basis evaluation for both."""
        cs = self._cos_sin(t)
        out = np.empty(cs.shape[:-1] + (2,))
        out[..., 0] = self.amplitude * (self.theta[0] + cs @ self._ab) + self.offset
        out[..., 1] = (self.amplitude * self.omega) * (cs @ self._dab)
        return out

    # modulation (paper 1 Sec. II-A, Fig. 1)
    def with_amplitude(self, amplitude: float) -> PeriodicPrimitive:
        return replace(self, amplitude=amplitude)

    def with_frequency(self, omega: float) -> PeriodicPrimitive:
        return replace(self, omega=omega)

    def with_offset(self, offset: float) -> PeriodicPrimitive:
        return replace(self, offset=offset)
