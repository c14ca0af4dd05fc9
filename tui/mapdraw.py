"""Paint a world map, the robot and its paths into a grid of terminal cells.

Pure drawing, no Textual: :func:`paint` returns rows of ``(glyph, layer)`` cells; the
map widget turns layers into colors. Later layers cover earlier ones, in the order of
:data:`LAYERS`, so the robot is never hidden by its own path.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from protocol.messages import Point, RobotState, WorldMap
from tui.geometry import CellFrame, heading_glyph

#: Drawing layers, bottom to top.
LAYERS = (
    "outside",
    "floor",
    "wall",
    "obstacle",
    "box-red",
    "box-blue",
    "box",
    "driven",
    "planned",
    "waypoint",
    "boundary",
    "cursor",
    "robot",
)

Cell = tuple[str, str]


@dataclass(frozen=True)
class BoundaryMark:
    """A boundary to draw: its number and where the robot was when it happened."""

    index: int
    x: float
    y: float


class Canvas:
    """A ``width`` x ``height`` grid of cells; writes outside it are ignored."""

    def __init__(self, width: int, height: int, fill: Cell) -> None:
        self.width, self.height = width, height
        self.rows: list[list[Cell]] = [[fill] * width for _ in range(height)]

    def put(self, col: int, row: int, glyph: str, layer: str) -> None:
        """Set one cell, if it is on the canvas."""
        if 0 <= col < self.width and 0 <= row < self.height:
            self.rows[row][col] = (glyph, layer)

    def text(self) -> list[str]:
        """The glyphs only, one string per row (for tests and plain captures)."""
        return ["".join(glyph for glyph, _ in row) for row in self.rows]


def paint_world(frame: CellFrame, world: WorldMap) -> Canvas:
    """The static part: floor inside the bounds, walls, round obstacles, boxes."""
    canvas = Canvas(frame.width, frame.height, (" ", "outside"))
    b = world.bounds
    c0, r0 = frame.cell(b.xmin, b.ymax)
    c1, r1 = frame.cell(b.xmax, b.ymin)
    for row in range(max(r0, 0), min(r1, frame.height - 1) + 1):
        for col in range(max(c0, 0), min(c1, frame.width - 1) + 1):
            canvas.put(col, row, " ", "floor")
    for wall in world.walls:
        for col, row in _thick_segment(frame, wall.x1, wall.y1, wall.x2, wall.y2, wall.thickness):
            canvas.put(col, row, "█", "wall")
    for obstacle in world.obstacles:
        for col, row in _disc(frame, obstacle.x, obstacle.y, obstacle.radius):
            canvas.put(col, row, "O", "obstacle")
    return canvas


def paint_boxes(
    canvas: Canvas, frame: CellFrame, world: WorldMap, *, hidden: Iterable[str] = ()
) -> None:
    """Draw the boxes of the map, except those in ``hidden`` (the one being carried)."""
    skip = set(hidden)
    for box in world.objects:
        if box.object_id in skip:
            continue
        layer = f"box-{box.color}" if f"box-{box.color}" in LAYERS else "box"
        col, row = frame.cell(box.x, box.y)
        canvas.put(col, row, "■", layer)


def paint_path(
    canvas: Canvas, frame: CellFrame, points: Sequence[tuple[float, float]], glyph: str, layer: str
) -> None:
    """Draw a polyline through world points, one glyph per cell it crosses."""
    for (x1, y1), (x2, y2) in itertools.pairwise(points):
        for col, row in frame.segment_cells(x1, y1, x2, y2):
            canvas.put(col, row, glyph, layer)
    if len(points) == 1:
        canvas.put(*frame.cell(*points[0]), glyph, layer)


def paint_waypoints(canvas: Canvas, frame: CellFrame, waypoints: Sequence[Point]) -> None:
    """Mark each pending waypoint with a ``+``."""
    for point in waypoints:
        canvas.put(*frame.cell(point.x, point.y), "+", "waypoint")


def paint_boundaries(canvas: Canvas, frame: CellFrame, marks: Sequence[BoundaryMark]) -> None:
    """Write each boundary's number where it happened (like the paper's Figure 1)."""
    for mark in marks:
        col, row = frame.cell(mark.x, mark.y)
        for i, digit in enumerate(str(mark.index)):
            canvas.put(col + i, row, digit, "boundary")


def paint_robot(canvas: Canvas, frame: CellFrame, state: RobotState) -> None:
    """The robot as an arrow pointing where it heads."""
    col, row = frame.cell(state.pose.x, state.pose.y)
    canvas.put(col, row, heading_glyph(state.pose.theta), "robot")


def _thick_segment(
    frame: CellFrame, x1: float, y1: float, x2: float, y2: float, thickness: float
) -> set[tuple[int, int]]:
    """Cells covered by a segment of some thickness (at least one cell wide)."""
    cells = set(frame.segment_cells(x1, y1, x2, y2))
    half = thickness / 2.0
    if half > frame.scale / 2.0:
        length = math.hypot(x2 - x1, y2 - y1) or 1.0
        nx, ny = -(y2 - y1) / length, (x2 - x1) / length
        steps = math.ceil(half / (frame.scale / 3.0))
        for i in range(-steps, steps + 1):
            off = half * i / steps
            cells.update(
                frame.segment_cells(x1 + nx * off, y1 + ny * off, x2 + nx * off, y2 + ny * off)
            )
    return cells


def _disc(frame: CellFrame, x: float, y: float, radius: float) -> set[tuple[int, int]]:
    """Cells whose centre lies within ``radius`` of (x, y), and always the centre cell."""
    cells = {frame.cell(x, y)}
    c0, r0 = frame.cell(x - radius, y + radius)
    c1, r1 = frame.cell(x + radius, y - radius)
    for row in range(r0, r1 + 1):
        for col in range(c0, c1 + 1):
            p = frame.point(col, row)
            if math.hypot(p.x - x, p.y - y) <= radius:
                cells.add((col, row))
    return cells
