"""What a hybrid simulator step reports: its events (:class:`Event`), too many of them (:class:`ZenoError`), and
the phase table of a known sequence of transitions (:func:`armed_table`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vsa_envs.models.hybrid import Array

__all__ = ["Event", "ZenoError", "armed_table"]


def armed_table(armed: Sequence[int], n_transitions: int) -> np.ndarray:
    """The phase table (:meth:`HybridSimulator.step`'s ``table``) of a known sequence of transitions ``armed``:
    row ``p`` watches ``armed[p]`` only and moves on to row ``p + 1`` when it fires; the last row watches
    nothing. Shape ``(len(armed) + 1, n_transitions)``, int64."""
    table = np.full((len(armed) + 1, n_transitions), -1, dtype=np.int64)
    for p, k in enumerate(armed):
        if not 0 <= int(k) < n_transitions:
            raise ValueError(f"armed: transition {k} out of range")
        table[p, int(k)] = p + 1
    return table


@dataclass(frozen=True)
class Event:
    """A fired transition.

    Attributes:
        time: event time (s), absolute.
        transition: index into ``model.transitions``.
        name: the transition's name.
        state_before: ``x(T-)``, shape (n,).
        state_after: ``x(T+) = Delta(x(T-))``, shape (n,).
        mode_before: the mode the transition left.
        mode_after: the mode it entered.
    """

    time: float
    transition: int
    name: str
    state_before: Array
    state_after: Array
    mode_before: int
    mode_after: int


class ZenoError(RuntimeError):
    """More than ``max_events_per_step`` events in one control step (Zeno behaviour).

    Attributes:
        events: the step's events fired before the limit, in order (a list of :class:`Event`).
        time: time of the event that exceeded the limit (s).
        state: the state there, before its jump, shape (n,) (``None`` if unknown).
        mode: the mode there.
        index: the system's row in :meth:`HybridSimulator.step_batch` (``None`` for ``step``).
    """

    def __init__(
        self,
        message: str,
        events: Sequence[Event] = (),
        time: float = float("nan"),
        state: Array | None = None,
        mode: int = -1,
        index: int | None = None,
    ) -> None:
        super().__init__(message)
        self.events = list(events)
        self.time = float(time)
        self.state = state
        self.mode = int(mode)
        self.index = index
