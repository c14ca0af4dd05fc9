"""World metres to terminal cells and back, and the robot's recorded track.

A terminal cell is about twice as tall as it is wide, so one row spans
:data:`CELL_ASPECT` times the metres of one column; the map keeps its true shape.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections.abc import Iterator
from dataclasses import dataclass

from protocol.messages import Bounds, Point

#: Height of a terminal cell over its width (typical monospace fonts: ~2).
CELL_ASPECT = 2.0

#: Heading glyphs, counter-clockwise from east in 45-degree steps.
ARROWS = "→↗↑↖←↙↓↘"


@dataclass(frozen=True)
class CellFrame:
    """The affine map between world metres and the cells of a ``width`` x ``height`` area.

    ``scale`` is metres per column; rows span ``scale * CELL_ASPECT`` metres. The world
    ``bounds`` are centred in the area, so margins may lie outside the map.
    """

    bounds: Bounds
    width: int
    height: int
    scale: float
    col0: float
    row0: float

    @classmethod
    def fit(cls, bounds: Bounds, width: int, height: int) -> CellFrame:
        """The largest frame showing all of ``bounds`` inside ``width`` x ``height`` cells."""
        width, height = max(width, 1), max(height, 1)
        dx = max(bounds.xmax - bounds.xmin, 1e-6)
        dy = max(bounds.ymax - bounds.ymin, 1e-6)
        # One cell fewer than the area, so xmax and ymin land on the last column/row.
        scale = max(dx / max(width - 1, 1), dy / (max(height - 1, 1) * CELL_ASPECT))
        col0 = (width - dx / scale) / 2.0
        row0 = (height - dy / (scale * CELL_ASPECT)) / 2.0
        return cls(bounds, width, height, scale, col0, row0)

    def cell(self, x: float, y: float) -> tuple[int, int]:
        """``(column, row)`` of the cell holding world point (x, y); may lie outside the area."""
        col = math.floor(self.col0 + (x - self.bounds.xmin) / self.scale)
        row = math.floor(self.row0 + (self.bounds.ymax - y) / (self.scale * CELL_ASPECT))
        return col, row

    def contains_cell(self, col: int, row: int) -> bool:
        """Whether the cell lies inside the drawing area."""
        return 0 <= col < self.width and 0 <= row < self.height

    def point(self, col: int, row: int) -> Point:
        """World point at the centre of a cell (it may lie outside the map's bounds)."""
        x = self.bounds.xmin + (col + 0.5 - self.col0) * self.scale
        y = self.bounds.ymax - (row + 0.5 - self.row0) * self.scale * CELL_ASPECT
        return Point(x=round(x, 3), y=round(y, 3))

    def in_bounds(self, point: Point) -> bool:
        """Whether a world point lies inside the map's bounds."""
        b = self.bounds
        return b.xmin <= point.x <= b.xmax and b.ymin <= point.y <= b.ymax

    def segment_cells(
        self, x1: float, y1: float, x2: float, y2: float
    ) -> Iterator[tuple[int, int]]:
        """Cells a world segment passes through (sampled at a third of a column)."""
        length = math.hypot(x2 - x1, y2 - y1)
        steps = max(1, math.ceil(length / (self.scale / 3.0)))
        last: tuple[int, int] | None = None
        for i in range(steps + 1):
            f = i / steps
            cell = self.cell(x1 + (x2 - x1) * f, y1 + (y2 - y1) * f)
            if cell != last:
                last = cell
                yield cell


def heading_glyph(theta: float) -> str:
    """The arrow closest to heading ``theta`` (radians, counter-clockwise from +x)."""
    sector = round(theta / (math.pi / 4.0)) % len(ARROWS)
    return ARROWS[sector]


class Track:
    """The robot's positions over sim time, thinned to moves of at least ``min_step`` metres.

    Used to draw the path driven so far and to place a boundary where the robot was at
    the boundary's time. Older points are dropped beyond ``max_points``.
    """

    def __init__(self, *, min_step: float = 0.02, max_points: int = 50_000) -> None:
        self.min_step = min_step
        self.max_points = max_points
        self.t: list[float] = []
        self.xy: list[tuple[float, float]] = []

    def add(self, t: float, x: float, y: float) -> None:
        """Record a pose; a time earlier than the last one means the robot restarted."""
        if self.t and t < self.t[-1]:
            self.clear()
        if self.xy:
            lx, ly = self.xy[-1]
            if math.hypot(x - lx, y - ly) < self.min_step:
                return
        self.t.append(t)
        self.xy.append((x, y))
        if len(self.t) > self.max_points:
            del self.t[: len(self.t) - self.max_points]
            del self.xy[: len(self.xy) - self.max_points]

    def clear(self) -> None:
        """Forget every point."""
        self.t.clear()
        self.xy.clear()

    def at(self, t: float) -> tuple[float, float] | None:
        """Where the robot was at sim time ``t`` (the last recorded point not after it)."""
        if not self.t or t < self.t[0] - 0.5:
            return None  # before the console joined: unknown
        i = bisect_left(self.t, t)
        if i < len(self.t) and self.t[i] == t:
            return self.xy[i]
        return self.xy[max(i - 1, 0)]

    def since(self, t: float) -> list[tuple[float, float]]:
        """Points recorded at or after sim time ``t``."""
        return self.xy[bisect_left(self.t, t) :]
