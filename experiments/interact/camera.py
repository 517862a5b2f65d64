"""The window's view of the world: a box that pans in steps to keep the swimmer in sight."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Camera:
    """The visible world box: centre ``(2,)`` and half extents (m).

    :meth:`follow` pans when the given points leave the box shrunk by ``margin`` (a fraction
    of each half extent), by the shift that brings them back rounded up to a multiple of
    ``pan_step`` (a fraction of each half extent): the view moves in a few jumps only when
    the swimmer nears an edge (each pan redraws the whole background), and the world under
    a dragging mouse stays put otherwise.
    """

    centre: np.ndarray
    half_width: float = 8.0
    half_height: float = 6.0
    margin: float = 0.25
    pan_step: float = 0.25

    @classmethod
    def between(cls, a, b, **kw) -> Camera:
        """A camera centred midway between the points ``a (2,)`` and ``b (2,)``."""
        return cls(centre=0.5 * (np.asarray(a, dtype=float) + np.asarray(b, dtype=float)),
                   **kw)

    def follow(self, points: np.ndarray) -> None:
        """Pan so that all ``points (K, 2)`` lie in the inner box (when they fit in it)."""
        if not np.isfinite(points).all():
            return
        extent = np.array([self.half_width, self.half_height])
        half = extent * (1.0 - self.margin)
        lo, hi = points.min(0), points.max(0)
        below = np.minimum(lo - (self.centre - half), 0.0)  # <= 0: past the low edge
        above = np.maximum(hi - (self.centre + half), 0.0)  # >= 0: past the high edge
        step = extent * self.pan_step
        shift = np.sign(below + above) * np.ceil(np.abs(below + above) / step) * step
        fits = hi - lo <= 2 * half
        self.centre = np.where(fits, self.centre + shift, 0.5 * (lo + hi))

    @property
    def limits(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """``((x_min, x_max), (y_min, y_max))``."""
        cx, cy = (float(c) for c in self.centre)
        return ((cx - self.half_width, cx + self.half_width),
                (cy - self.half_height, cy + self.half_height))
