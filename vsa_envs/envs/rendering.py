"""Pygame drawing of a pendulum for the envs' ``render()``: ``"rgb_array"`` frames and ``"human"`` windows.

The renderer knows nothing of tasks or models: it draws what it is given (angles, a normalised control,
a stiffness fraction). pygame is imported when a renderer is made, so the envs run without it. An
``"rgb_array"`` frame is drawn on an off-screen ``pygame.Surface``: no display is opened and no global
pygame state is touched; only ``"human"`` initialises the display module and opens a window.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium.error import DependencyNotInstalled

__all__ = ["BrachiationRenderer", "HopperRenderer", "LinearSwitchingRenderer", "PendulumRenderer"]

WHITE = (255, 255, 255)
ROD = (204, 77, 77)
GHOST = (190, 190, 190)
PIVOT = (30, 30, 30)
CONTROL = (60, 110, 200)
SOFT, STIFF = (90, 180, 90), (220, 120, 30)


def _import_pygame() -> Any:
    try:
        import pygame
    except ImportError as e:  # pragma: no cover - pygame is a test dependency
        raise DependencyNotInstalled(
            'pygame is needed to render, run `pip install pygame` (or `pip install "vsa-envs[render]"`)'
        ) from e
    return pygame


def control_bar(pg: Any, surf: Any, control: float) -> None:
    """The normalised control in [-1, 1] as a bar from the centre of the bottom edge (right = positive)."""
    s = surf.get_width()
    u = min(max(float(control), -1.0), 1.0)
    width = round(abs(u) * 0.4 * s)
    if width > 0:
        left = s // 2 if u > 0 else s // 2 - width
        pg.draw.rect(surf, CONTROL, pg.Rect(left, round(0.93 * s), width, round(0.03 * s)))


class _Canvas:
    """An off-screen square canvas shown as an ``rgb_array`` frame or in a ``"human"`` window."""

    caption = "vsa_envs"

    def __init__(self, render_mode: str, fps: float, size: int = 500) -> None:
        if render_mode not in ("rgb_array", "human"):
            raise ValueError(f"render_mode must be 'rgb_array' or 'human', got {render_mode!r}")
        self._pg = _import_pygame()
        self.render_mode = render_mode
        self.fps = float(fps)
        self.size = int(size)
        self._window = None
        self._clock = None

    def _show(self, surf: Any) -> np.ndarray | None:
        if self.render_mode == "rgb_array":
            return np.ascontiguousarray(np.transpose(self._pg.surfarray.array3d(surf), (1, 0, 2)))
        pg = self._pg
        if self._window is None:
            pg.display.init()
            self._window = pg.display.set_mode((self.size, self.size))
            pg.display.set_caption(self.caption)
            self._clock = pg.time.Clock()
        self._window.blit(surf, (0, 0))
        pg.event.pump()
        pg.display.flip()
        self._clock.tick(self.fps)
        return None

    def close(self) -> None:
        """Close the window, if one is open."""
        if self._window is not None:
            self._pg.display.quit()
            self._window = None
            self._clock = None


class BrachiationRenderer(_Canvas):
    """Draws a two-link brachiator under a row of bars: the bars (circles on a ceiling line), link 1 from the
    handhold, link 2 to the free gripper, the elbow spring (MACCEPA: thicker and more orange with more tension),
    and the elbow command as a bar at the bottom. World units (m) are scaled to fit the bars."""

    caption = "vsa_envs brachiation"

    def render(
        self,
        origin: float,
        q: tuple[float, float],
        lengths: tuple[float, float],
        bars: Any,
        control: float = 0.0,
        spring: float | None = None,
    ) -> np.ndarray | None:
        """Draw one frame: handhold at world x ``origin`` (m, height 0), angles ``q`` (rad, from the downward
        vertical, the second relative), link ``lengths`` (m), bar positions ``bars`` (m), the first command in
        [-1, 1], the spring tension as a fraction of its maximum (``None``: no spring)."""
        pg, s = self._pg, self.size
        surf = pg.Surface((s, s))
        surf.fill(WHITE)
        bars = np.asarray(bars, dtype=float)
        reach = lengths[0] + lengths[1]
        lo, hi = min(bars.min(), origin - reach) - 0.1 * reach, max(bars.max(), origin + reach) + 0.1 * reach
        scale = 0.9 * s / (hi - lo)
        top = round(0.15 * s)

        def px(x: float, y: float) -> tuple[int, int]:
            return round(0.05 * s + (x - lo) * scale), round(top - y * scale)

        pg.draw.line(surf, GHOST, px(lo, 0.0), px(hi, 0.0), 1)
        for b in bars:
            pg.draw.circle(surf, PIVOT, px(float(b), 0.0), max(3, s // 80))
        elbow = (origin + lengths[0] * math.sin(q[0]), -lengths[0] * math.cos(q[0]))
        tip = (elbow[0] + lengths[1] * math.sin(q[0] + q[1]), elbow[1] - lengths[1] * math.cos(q[0] + q[1]))
        width = max(3, s // 60)
        pg.draw.line(surf, ROD, px(origin, 0.0), px(*elbow), width)
        pg.draw.line(surf, CONTROL, px(*elbow), px(*tip), width)
        if spring is not None:
            frac = min(max(float(spring), 0.0), 1.0)
            colour = tuple(round(a + (b - a) * frac) for a, b in zip(SOFT, STIFF, strict=True))
            pg.draw.circle(surf, colour, px(*elbow), max(4, s // 40), 1 + round(5 * frac))
        for p in (px(origin, 0.0), px(*elbow), px(*tip)):
            pg.draw.circle(surf, PIVOT, p, max(3, s // 90))
        control_bar(pg, surf, control)
        return self._show(surf)


class LinearSwitchingRenderer(_Canvas):
    """Draws the linear switching system: a block on a horizontal track, tied to a wall by a spring
    whose coils tighten with the mode's stiffness, the targets as ticks (reached ones filled), the force
    as a bar at the bottom."""

    caption = "vsa_envs linear switching"

    def render(
        self, x1: float, mode: int, n_modes: int, control: float, targets: list[float], reached: int
    ) -> np.ndarray | None:
        """Draw one frame: position ``x1`` (m), ``mode`` of ``n_modes``, ``control`` in [-1, 1], the target
        positions in order, ``reached`` of them passed."""
        pg, s = self._pg, self.size
        surf = pg.Surface((s, s))
        surf.fill(WHITE)
        span = 7.0  # metres shown each side of 0

        def px(v: float) -> int:
            return round(s / 2 + (min(max(v, -span), span) / span) * 0.45 * s)

        y = round(0.5 * s)
        pg.draw.line(surf, PIVOT, (px(-span), y + s // 25), (px(span), y + s // 25), 2)
        for i, tgt in enumerate(targets):
            colour = SOFT if i < reached else GHOST
            pg.draw.circle(surf, colour, (px(tgt), y + s // 25), s // 60, 0 if i < reached else 2)
        wall = px(-span)
        pg.draw.line(surf, PIVOT, (wall, y - s // 10), (wall, y + s // 25), 4)
        coils = 4 + 4 * int(mode)
        frac = mode / max(1, n_modes - 1)
        colour = tuple(round(a + (b - a) * frac) for a, b in zip(SOFT, STIFF, strict=True))
        x_end = px(x1) - s // 30
        pts = [(wall + (x_end - wall) * i / (2 * coils), y - (s // 40 if i % 2 else -s // 40) * (0 < i < 2 * coils))
               for i in range(2 * coils + 1)]
        pg.draw.lines(surf, colour, False, pts, 2)
        pg.draw.rect(surf, ROD, pg.Rect(px(x1) - s // 30, y - s // 30, s // 15, s // 15))
        control_bar(pg, surf, control)
        return self._show(surf)


class PendulumRenderer(_Canvas):
    """Draws a pendulum hanging from the centre of a square canvas.

    Angles are measured from the downward vertical, counter-clockwise positive (the papers' ``q``).
    The frame shows the rod at ``q``, a grey ghost rod at the reference angle, a horizontal bar at the
    bottom for the normalised control (right = positive), and, when a stiffness is given, a spiral
    spring around the pivot (thicker and more orange when stiffer) with a gauge on the right.

    Args:
        render_mode: ``"rgb_array"`` (``render`` returns a ``uint8 (H, W, 3)`` array) or ``"human"``
            (``render`` shows the frame in a window, paced at ``fps``, and returns ``None``).
        fps: frames per second of a ``"human"`` window.
        size: side of the square frame (pixels).
    """

    caption = "vsa_envs pendulum"

    def render(
        self, q: float, q_ref: float, control: float = 0.0, stiffness: float | None = None
    ) -> np.ndarray | None:
        """Draw one frame.

        Args:
            q: pendulum angle (rad).
            q_ref: reference angle (rad), drawn as a ghost.
            control: first control component in action units, [-1, 1].
            stiffness: stiffness as a fraction of its range, [0, 1]; ``None`` draws no spring.
        """
        return self._show(self._draw(float(q), float(q_ref), float(control), stiffness))

    # ------------------------------------------------------------------------------------------
    def _draw(self, q: float, q_ref: float, control: float, stiffness: float | None) -> Any:
        pg, s = self._pg, self.size
        surf = pg.Surface((s, s))
        surf.fill(WHITE)
        c = (s // 2, s // 2)
        rod = 0.34 * s

        def tip(angle: float) -> tuple[int, int]:
            return round(c[0] + rod * math.sin(angle)), round(c[1] + rod * math.cos(angle))

        # the reference, a ghost
        pg.draw.line(surf, GHOST, c, tip(q_ref), max(2, s // 60))
        pg.draw.circle(surf, GHOST, tip(q_ref), s // 22, max(2, s // 120))
        # the spring of a variable stiffness actuator
        if stiffness is not None:
            frac = min(max(float(stiffness), 0.0), 1.0)
            colour = tuple(round(a + (b - a) * frac) for a, b in zip(SOFT, STIFF, strict=True))
            turns, r_max = 3.0, 0.09 * s
            pts = [
                (c[0] + r * math.cos(a), c[1] + r * math.sin(a))
                for a, r in ((2 * math.pi * turns * i / 90, r_max * (0.15 + 0.85 * i / 90)) for i in range(91))
            ]
            pg.draw.lines(surf, colour, False, pts, 1 + round(5 * frac))
            gauge = pg.Rect(round(0.92 * s), round(0.1 * s), round(0.03 * s), round(0.6 * s))
            filled = gauge.copy()
            filled.height = round(gauge.height * frac)
            filled.bottom = gauge.bottom
            pg.draw.rect(surf, colour, filled)
            pg.draw.rect(surf, PIVOT, gauge, 1)
        # the pendulum
        pg.draw.line(surf, ROD, c, tip(q), max(3, s // 40))
        pg.draw.circle(surf, ROD, tip(q), s // 22)
        pg.draw.circle(surf, PIVOT, c, max(3, s // 70))
        # the control, a bar from the centre of the bottom edge
        control_bar(pg, surf, control)
        pg.draw.line(surf, PIVOT, (c[0], round(0.92 * s)), (c[0], round(0.97 * s)), 1)
        return surf


class HopperRenderer(_Canvas):
    """Draws the one-legged hopper side on, the camera following the hip forward: the ground (with a tick every
    0.5 m, so the travel shows), the leg from the hip to the foot (its spring as a zigzag, compressed in stance,
    more orange when stiffer), the body as a bar through the hip at its angle, the foot (filled on the ground), two
    gauges on the right for the hip and leg stiffness commands as fractions of their ranges, and the hip torque
    command as a bar at the bottom."""

    caption = "vsa_envs hopper"

    def render(
        self,
        hip: tuple[float, float],
        theta: float,
        phi: float,
        r: float,
        r0: float,
        stance: bool,
        hip_stiffness: float = 0.0,
        leg_stiffness: float = 0.0,
        control: float = 0.0,
    ) -> np.ndarray | None:
        """Draw one frame: the hip ``(x, y)`` (m), the leg and body angles from the downward vertical (rad, CCW
        positive), the leg length ``r`` and rest length ``r0`` (m), whether the foot is on the ground, the
        stiffness commands as fractions of their ranges, the hip torque command in [-1, 1]."""
        pg, s = self._pg, self.size
        surf = pg.Surface((s, s))
        surf.fill(WHITE)
        span = 2.2 * r0  # metres across the frame
        scale = s / span
        cx = float(hip[0])  # the camera follows the hip
        ground = round(0.8 * s)

        def px(x: float, y: float) -> tuple[int, int]:
            return round(0.5 * s + (x - cx) * scale), round(ground - y * scale)

        pg.draw.line(surf, PIVOT, (0, ground), (s, ground), 2)
        first = math.floor((cx - span) / 0.5)
        for i in range(first, first + int(4 * span) + 3):  # ticks every 0.5 m
            tx = px(0.5 * i, 0.0)[0]
            if 0 <= tx < s:
                pg.draw.line(surf, GHOST, (tx, ground), (tx, ground + s // 40), 1)
        hx, hy = float(hip[0]), float(hip[1])
        sn, cs = math.sin(theta), math.cos(theta)
        foot = (hx + r * sn, hy - r * cs)
        # the leg: a rigid upper part, then the spring (a zigzag) to the foot
        upper = 0.35 * r0
        knee = (hx + upper * sn, hy - upper * cs)
        frac_l = min(max(float(leg_stiffness), 0.0), 1.0)
        colour = tuple(round(a + (b - a) * frac_l) for a, b in zip(SOFT, STIFF, strict=True))
        pg.draw.line(surf, ROD, px(hx, hy), px(*knee), max(3, s // 70))
        n, amp = 10, 0.04 * r0
        pts = []
        for i in range(n + 1):
            f = i / n
            off = 0.0 if i in (0, n) else (amp if i % 2 else -amp)
            pts.append(px(knee[0] + (foot[0] - knee[0]) * f + off * cs, knee[1] + (foot[1] - knee[1]) * f + off * sn))
        pg.draw.lines(surf, colour, False, pts, 1 + round(3 * frac_l))
        pg.draw.circle(surf, PIVOT, px(*foot), max(3, s // 80), 0 if stance else 1)
        # the body: a bar through the hip, perpendicular to its down-axis
        half = 0.3 * r0
        a = (hx - half * math.cos(phi), hy - half * math.sin(phi))
        b = (hx + half * math.cos(phi), hy + half * math.sin(phi))
        pg.draw.line(surf, CONTROL, px(*a), px(*b), max(5, s // 40))
        frac_h = min(max(float(hip_stiffness), 0.0), 1.0)
        hip_colour = tuple(round(a_ + (b_ - a_) * frac_h) for a_, b_ in zip(SOFT, STIFF, strict=True))
        pg.draw.circle(surf, hip_colour, px(hx, hy), max(4, s // 45), 1 + round(4 * frac_h))
        pg.draw.circle(surf, PIVOT, px(hx, hy), max(3, s // 90))
        # the stiffness gauges (hip, leg)
        for k, (frac, col) in enumerate(((frac_h, hip_colour), (frac_l, colour))):
            gauge = pg.Rect(round((0.88 + 0.05 * k) * s), round(0.08 * s), round(0.03 * s), round(0.4 * s))
            filled = gauge.copy()
            filled.height = round(gauge.height * frac)
            filled.bottom = gauge.bottom
            pg.draw.rect(surf, col, filled)
            pg.draw.rect(surf, PIVOT, gauge, 1)
        control_bar(pg, surf, control)
        return self._show(surf)
