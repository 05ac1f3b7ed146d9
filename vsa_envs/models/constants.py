"""Physical constants shared by the models."""

from __future__ import annotations

__all__ = ["GRAVITY"]

#: standard gravitational acceleration, used throughout the papers (m/s^2)
GRAVITY = 9.80665
