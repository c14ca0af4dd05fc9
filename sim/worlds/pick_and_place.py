"""``pick-and-place``: an open area with two red and two blue boxes.

The task of the paper's fourth demonstration: put like-colored boxes together. The
boxes sit at the corners of a 6 x 3.2 m rectangle, red on one diagonal and blue on the
other, so the route red-1 -> red-2 -> blue-1 -> blue-2 has stretches where the camera
(60 degrees, 4 m) sees no box; the robot starts facing red-1 and blue-2 at once, and
from the middle of the area, facing east (or west), two boxes are in view again.
``drop-*`` places are beside the box of the same color, where the carried box can be put
down.
"""

from __future__ import annotations

import math

from sim.errors import SimError
from sim.types import Point, Pose
from sim.worlds.base import World, box, rect_room

Position = tuple[float, float]


def build(
    *,
    width: float = 10.0,
    depth: float = 8.0,
    box_size: float = 0.22,
    red_1: Position = (2.0, 2.4),
    red_2: Position = (8.0, 5.6),
    blue_1: Position = (8.0, 2.4),
    blue_2: Position = (2.0, 5.6),
    start: tuple[float, float, float] = (5.2, 4.0, math.pi),
    drop_gap: float = 0.45,
    thickness: float = 0.1,
) -> World:
    """The pick-and-place world; keyword arguments move the boxes and the start (metres)."""
    if not 0.1 <= box_size <= 0.3:
        raise SimError(
            f"box_size {box_size} m does not fit the gripper: expected 0.1 to 0.3 m "
            "(the open paddles are 0.34 m apart)"
        )
    positions = {"red-1": red_1, "red-2": red_2, "blue-1": blue_1, "blue-2": blue_2}
    margin = 0.5
    for name, (x, y) in positions.items():
        if not (margin <= x <= width - margin and margin <= y <= depth - margin):
            raise SimError(
                f"{name} at ({x}, {y}) must lie at least {margin} m inside the "
                f"{width} x {depth} m area"
            )
    objects = tuple(box(name, x, y, box_size) for name, (x, y) in positions.items())
    center = Point(width / 2, depth / 2)
    places: dict[str, Point] = {"center": center}
    places.update({name: Point(x, y) for name, (x, y) in positions.items()})
    # Put the carried box down on the side of its partner that faces the area's centre.
    for color in ("red", "blue"):
        px, py = positions[f"{color}-2"]
        dx, dy = center.x - px, center.y - py
        norm = math.hypot(dx, dy)
        places[f"drop-{color}"] = Point(px + drop_gap * dx / norm, py + drop_gap * dy / norm)
    return World(
        name="pick-and-place",
        walls=tuple(rect_room(0.0, 0.0, width, depth, thickness=thickness)),
        objects=objects,
        start=Pose(*start),
        places=places,
    )
