"""The observation layout of the hybrid envs and the batching of ``info`` as Gymnasium's vector envs do it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from vsa_envs.models.hybrid import Array

__all__ = ["ObservationLayout", "info_array"]


@dataclass(frozen=True)
class ObservationLayout:
    """Where an agent finds what it needs in an observation vector (indices into the last axis).

    Attributes:
        state: index of each state component, length ``n`` (the state appears raw, physical units).
        mode: indices of the mode one-hot, or ``None`` for a one-mode model (mode 0).
        phase: index of the task phase's number (0, 1, ...; a float feature), or ``None``.
        phase_time: index of the time since the current phase started (s), or ``None``.
        periodic_phase: ``(i_sin, i_cos)`` of a periodic reference's phase, or ``None``.
    """

    state: tuple[int, ...]
    mode: tuple[int, ...] | None = None
    phase: int | None = None
    phase_time: int | None = None
    periodic_phase: tuple[int, int] | None = None

    def state_of(self, obs: Array) -> Array:
        """The state ``(..., n)`` of observations ``(..., d)``."""
        return np.asarray(obs, dtype=np.float64)[..., list(self.state)]

    def mode_of(self, obs: Array) -> np.ndarray:
        """The mode index ``(...)`` of observations ``(..., d)``."""
        obs = np.asarray(obs)
        if self.mode is None:
            return np.zeros(obs.shape[:-1], dtype=np.int64)
        return np.argmax(obs[..., list(self.mode)], axis=-1).astype(np.int64)


def info_array(values: Sequence[Any] | np.ndarray, mask: Array) -> Array:
    """Batch one ``info`` key as ``SyncVectorEnv`` does (``VectorEnv._add_info``): ``values[b]`` where ``mask[b]``
    (an array of the first masked value's type, zeros / ``None`` elsewhere)."""
    mask = np.asarray(mask, dtype=bool)
    idx = np.flatnonzero(mask)
    first = values[idx[0]]
    numeric = type(first) in (int, float, bool) or isinstance(first, np.number)
    out = np.zeros(len(mask), dtype=type(first)) if numeric else np.full(len(mask), None, dtype=object)
    if isinstance(values, np.ndarray) and (values.dtype != object or not numeric):
        out[idx] = values[idx]
    else:
        for i in idx:
            out[i] = values[i]
    return out
