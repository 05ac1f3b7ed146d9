"""Parameter handling of the envs: checked numbers, parameter dataclasses from dicts, randomised ranges."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["check_param_ranges", "make_params", "positive"]


def positive(value: float, name: str) -> float:
    """``value`` as a positive finite float, else a ``ValueError`` naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}") from e
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


def non_negative(value: float, name: str) -> float:
    """``value`` as a finite float ``>= 0``, else a ``ValueError`` naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} must be a non-negative finite number, got {value!r}") from e
    if not (math.isfinite(v) and v >= 0):
        raise ValueError(f"{name} must be a non-negative finite number, got {value!r}")
    return v


def _json_value(v: Any) -> Any:
    """A parameter value from JSON (numbers, lists) as the dataclass stores it (floats, tuples)."""
    if isinstance(v, (list, tuple, np.ndarray)):
        return tuple(_json_value(e) for e in v)
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)) and not isinstance(v, bool):
        return int(v) if isinstance(v, np.integer) else v
    return float(v)


def make_params(default: Any, params: Any, name: str = "params") -> Any:
    """``params`` (a dataclass instance of ``type(default)``, a ``{field: value}`` dict, or ``None``) as a
    parameter dataclass; a dict replaces those fields of ``default`` (a nested parameter dataclass takes a
    nested dict, a tuple of them a list of dicts or ``None``s). Errors name the valid fields."""
    if params is None:
        return default
    if isinstance(params, type(default)):
        return params
    if not isinstance(params, Mapping):
        raise TypeError(f"{name} must be a {type(default).__name__} or a dict of its fields, got {params!r}")
    names = [f.name for f in dataclasses.fields(default)]
    unknown = sorted(set(params) - set(names))
    if unknown:
        raise ValueError(f"unknown parameter(s) {unknown}; {type(default).__name__} has {names}")
    values = {}
    for k, v in params.items():
        current = getattr(default, k)
        if dataclasses.is_dataclass(current) and isinstance(v, Mapping):  # a nested parameter dataclass
            values[k] = make_params(current, v, f"{name}[{k!r}]")
        elif (isinstance(current, tuple) and current and all(dataclasses.is_dataclass(c) for c in current)
              and isinstance(v, (list, tuple)) and len(v) == len(current)):  # fmt: skip
            pairs = zip(current, v, strict=True)
            values[k] = tuple(c if e is None else make_params(c, e, f"{name}[{k!r}]") for c, e in pairs)
        else:
            try:
                values[k] = _json_value(v)
            except (TypeError, ValueError) as e:
                raise ValueError(f"{name}[{k!r}] must be a number or a list of numbers, got {v!r}") from e
    try:
        return dataclasses.replace(default, **values)  # the dataclass validates the values
    except ArithmeticError as e:  # a value the dataclass's derived quantities overflow on (e.g. a length of 1e300)
        raise ValueError(f"{name}: {sorted(values)} out of range for {type(default).__name__} ({e})") from e


def check_param_ranges(default: Any, ranges: Mapping[str, Sequence[float]] | None) -> dict[str, tuple[float, float]]:
    """``ranges`` (``{field: (low, high)}`` of the parameter dataclass ``default``) checked: finite bounds, low <=
    high, both accepted by the dataclass. ``{}`` for ``None``."""
    if not ranges:
        return {}
    names = [f.name for f in dataclasses.fields(default)]
    out = {}
    for k, v in ranges.items():
        if k not in names:
            raise ValueError(f"param_ranges: unknown parameter {k!r}; {type(default).__name__} has {names}")
        lo, hi = (float(e) for e in v)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ValueError(f"param_ranges[{k!r}] must be finite (low, high) with low <= high, got {v!r}")
        out[k] = (lo, hi)
    make_params(default, {k: lo for k, (lo, _) in out.items()})  # the dataclass accepts the bounds
    make_params(default, {k: hi for k, (_, hi) in out.items()})
    return out
