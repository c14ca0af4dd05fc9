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

from protocol.boxes import box_tag
from protocol.messages import Point, RobotState, WorldMap
from tui.geometry import CellFrame, heading_glyph

#: Drawing layers, bottom to top.
LAYERS = (
    "outside",
    "floor",
    "wall",
    "obstacle",
    "driven",
    "planned",
    "waypoint",
    "box-red",
    "box-blue",
    "box",
    "boundary",
    "label",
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
    """Draw the boxes of the map, except those in ``hidden`` (the one being carried),
    each as ``■`` with its tag after it (``■B2`` is ``object.blue.2``).

    Boxes side by side (one put down beside another) keep every ``■``: a tag goes right
    of its box, else left of it, else is left out, never over another box or tag.
    """
    skip = set(hidden)
    shown = [box for box in world.objects if box.object_id not in skip]
    taken: set[tuple[int, int]] = set()
    for box in shown:
        cell = frame.cell(box.x, box.y)
        canvas.put(*cell, "■", _box_layer(box.color))
        taken.add(cell)
    for box in shown:
        col, row = frame.cell(box.x, box.y)
        tag = box_tag(box.object_id)
        for first in (col + 1, col - len(tag)):
            cells = [(first + i, row) for i in range(len(tag))]
            if not taken.intersection(cells):
                for (c, r), letter in zip(cells, tag, strict=True):
                    canvas.put(c, r, letter, _box_layer(box.color))
                taken.update(cells)
                break


def _box_layer(color: str) -> str:
    return f"box-{color}" if f"box-{color}" in LAYERS else "box"


def box_at(
    frame: CellFrame, world: WorldMap, col: int, row: int, *, hidden: Iterable[str] = ()
) -> str | None:
    """The object id of the box drawn at cell (col, row): its ``■``, its tag, or the cell
    either side on that row (a click need not hit one cell exactly); the nearest wins."""
    skip = set(hidden)
    best: tuple[float, str] | None = None
    for box in world.objects:
        if box.object_id in skip:
            continue
        bc, br = frame.cell(box.x, box.y)
        width = 1 + len(box_tag(box.object_id))
        dx = 0 if bc <= col < bc + width else min(abs(col - bc), abs(col - (bc + width - 1)))
        if dx <= 1 and row == br:
            distance = abs(col - bc)
            if best is None or distance < best[0]:
                best = (distance, box.object_id)
    return None if best is None else best[1]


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


def paint_boundaries(
    canvas: Canvas,
    frame: CellFrame,
    marks: Sequence[BoundaryMark],
    labels: dict[int, str] | None = None,
) -> None:
    """Write each boundary's number where it happened (like the paper's Figure 1), and
    with ``labels`` (index -> behavior of the segment it closed) that name after it.

    Marks never cover each other: one that falls where an earlier one is written moves
    to the nearest free place on its row (then the rows above and below). A label runs
    right of its number into free cells only, cut short before another mark's.
    """
    taken: set[tuple[int, int]] = set()
    placed: list[tuple[int, int, int]] = []
    for mark in marks:
        col, row = frame.cell(mark.x, mark.y)
        digits = str(mark.index)
        for dc, dr in _NEARBY:
            cells = [(col + dc + i, row + dr) for i in range(len(digits))]
            if not taken.intersection(cells) and all(frame.contains_cell(*c) for c in cells):
                break
        else:
            cells = [(col + i, row) for i in range(len(digits))]
        for (c, r), digit in zip(cells, digits, strict=True):
            canvas.put(c, r, digit, "boundary")
        taken.update(cells)
        # A gap either side, so marks 3 and 4 side by side never read "34".
        taken.update({(cells[0][0] - 1, cells[0][1]), (cells[-1][0] + 1, cells[-1][1])})
        placed.append((mark.index, cells[-1][0] + 1, cells[-1][1]))
    for index, col, row in placed if labels else []:
        _paint_label(canvas, frame, taken, col, row, (labels or {}).get(index, ""))


#: Longest label written beside a boundary's number on the map.
LABEL_CELLS = 14


def _paint_label(
    canvas: Canvas, frame: CellFrame, taken: set[tuple[int, int]], col: int, row: int, name: str
) -> None:
    cells: list[tuple[int, int]] = []
    for i in range(min(len(name), LABEL_CELLS) + 1):  # +1: the space after the number
        cell = (col + i, row)
        if (i and cell in taken) or not frame.contains_cell(*cell):
            break
        cells.append(cell)
    if len(cells) < 4:
        return  # no room for a readable label here
    text = name if len(cells) > len(name) else name[: len(cells) - 2] + "…"
    for (c, r), glyph in zip(cells[1:], text, strict=False):
        canvas.put(c, r, glyph, "label")
    taken.update(cells)


#: Where a boundary mark may move to when its cell is taken: right, left, then a row off.
_NEARBY = [(0, 0), (1, 0), (2, 0), (-2, 0), (3, 0), (-3, 0)] + [
    (dc, dr) for dr in (-1, 1) for dc in (0, 1, -1, 2, -2)
]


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
