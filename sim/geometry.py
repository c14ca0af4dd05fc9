"""Distances from points to the map's solids (walls as capped boxes, round obstacles).

Vectorised over many points: the planner fills its clearance grid with it and checks
straight path segments against it, so both use the exact geometry, not a raster.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from sim.types import Obstacle, Wall

Array = npt.NDArray[np.float64]


class Clearance:
    """Distance from any point to the nearest wall or obstacle surface (0 inside a solid)."""

    def __init__(self, walls: Sequence[Wall], obstacles: Sequence[Obstacle]) -> None:
        rows = []
        for wall in walls:
            length = math.hypot(wall.x2 - wall.x1, wall.y2 - wall.y1)
            angle = math.atan2(wall.y2 - wall.y1, wall.x2 - wall.x1)
            rows.append(
                (
                    (wall.x1 + wall.x2) / 2,
                    (wall.y1 + wall.y2) / 2,
                    math.cos(angle),
                    math.sin(angle),
                    (length + wall.thickness) / 2,  # square caps
                    wall.thickness / 2,
                )
            )
        self._walls = np.array(rows, dtype=float).reshape(-1, 6)
        self._circles = np.array([(o.x, o.y, o.radius) for o in obstacles], dtype=float).reshape(
            -1, 3
        )

    def __call__(self, x: Array | float, y: Array | float) -> Array:
        """Clearance at the points ``(x, y)`` (arrays of one shape, or scalars)."""
        px = np.asarray(x, dtype=float)
        py = np.asarray(y, dtype=float)
        best = np.full(np.broadcast(px, py).shape, np.inf)
        for cx, cy, c, s, hu, hv in self._walls:
            # The point in the wall's own frame, then the box distance (0 inside).
            dx, dy = px - cx, py - cy
            u = np.abs(dx * c + dy * s) - hu
            v = np.abs(-dx * s + dy * c) - hv
            best = np.minimum(best, np.hypot(np.maximum(u, 0.0), np.maximum(v, 0.0)))
        for cx, cy, r in self._circles:
            best = np.minimum(best, np.maximum(np.hypot(px - cx, py - cy) - r, 0.0))
        return best

    def at(self, x: float, y: float) -> float:
        """Clearance at one point."""
        return float(self(x, y))

    def segment(self, a: tuple[float, float], b: tuple[float, float], step: float) -> float:
        """The smallest clearance along the segment ``a``-``b``, sampled every ``step`` metres."""
        n = max(2, math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / step) + 1)
        s = np.linspace(0.0, 1.0, n, dtype=np.float64)
        return float(np.min(self(a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]))))
