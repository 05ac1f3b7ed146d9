"""What the envs' renderers share: a pygame canvas (``"rgb_array"`` frames, ``"human"`` windows), the colours and
the control bar. Each robot's renderer is in its env module (``PendulumRenderer`` in :mod:`vsa_envs.envs.pendulum`,
``LinearSwitchingRenderer``, ``BrachiationRenderer``, ``HopperRenderer`` likewise) and draws on a :class:`Canvas`.

A renderer knows nothing of tasks or models: it draws what it is given (angles, a normalised control, a
stiffness fraction). This module is imported, and pygame with it, when a renderer is made, so the envs run without
them. An ``"rgb_array"`` frame is drawn on an off-screen ``pygame.Surface``: no display is opened and no global
pygame state is touched; only ``"human"`` initialises the display module and opens a window.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.error import DependencyNotInstalled

__all__ = ["CONTROL", "GHOST", "PIVOT", "ROD", "SOFT", "STIFF", "WHITE", "Canvas", "control_bar"]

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


class Canvas:
    """An off-screen square canvas of ``size`` pixels shown as an ``rgb_array`` frame or in a ``"human"`` window
    titled ``caption`` (paced at ``fps``): what each robot's renderer draws on (``pg``: the pygame module)."""

    def __init__(self, render_mode: str, fps: float, size: int = 500, caption: str = "vsa_envs") -> None:
        if render_mode not in ("rgb_array", "human"):
            raise ValueError(f"render_mode must be 'rgb_array' or 'human', got {render_mode!r}")
        self.pg = _import_pygame()
        self.caption = str(caption)
        self.render_mode = render_mode
        self.fps = float(fps)
        self.size = int(size)
        self._window = None
        self._clock = None

    def show(self, surf: Any) -> np.ndarray | None:
        """The frame ``surf``: an ``(H, W, 3)`` uint8 array (``rgb_array``), or shown in the window (``None``)."""
        if self.render_mode == "rgb_array":
            return np.ascontiguousarray(np.transpose(self.pg.surfarray.array3d(surf), (1, 0, 2)))
        pg = self.pg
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
            self.pg.display.quit()
            self._window = None
            self._clock = None
