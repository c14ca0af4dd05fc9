"""``single-room``: a straight hallway opening into one room with one round obstacle.

The world of the paper's clockwise and zigzag demonstrations. The hallway runs along +x
from a closed end at x = 0 into the middle of the room's west wall; its south wall sits
``hallway_offset`` north of the room's south wall, so on leaving the hallway the right
wall steps away and the left wall vanishes (the room is wider than the 2.5 m a side wall
is sensed). The obstacle stands near the east wall where a robot following the room's
walls on its right (counter-clockwise) at ``follow`` metres passes it on its left.
All lengths are centre lines of walls; clear widths are ``thickness`` less.
"""

from __future__ import annotations

from sim.errors import SimError
from sim.types import Obstacle, Point, Pose
from sim.worlds.base import World, rect_room, wall_with_gaps


def build(
    *,
    hallway_length: float = 4.5,
    hallway_width: float = 1.6,
    hallway_offset: float = 1.0,
    room_width: float = 8.0,
    room_depth: float = 7.0,
    obstacle_radius: float = 0.35,
    obstacle_clearance: float = 0.75,
    follow: float = 0.7,
    obstacle_y: float | None = None,
    thickness: float = 0.1,
) -> World:
    """The single-room world; keyword arguments change its layout (metres)."""
    if hallway_offset + hallway_width > room_depth:
        raise SimError(
            f"hallway_offset + hallway_width ({hallway_offset + hallway_width} m) must fit in "
            f"room_depth ({room_depth} m)"
        )
    if min(hallway_length, hallway_width, room_width, room_depth, obstacle_radius) <= 0:
        raise SimError("every length of the single-room world must be positive")
    x0 = hallway_length  # the room's west wall
    x1 = x0 + room_width
    y_lo, y_hi = hallway_offset, hallway_offset + hallway_width
    walls = [
        *wall_with_gaps((0.0, y_lo), (x0, y_lo), thickness=thickness),
        *wall_with_gaps((0.0, y_hi), (x0, y_hi), thickness=thickness),
        *wall_with_gaps((0.0, y_lo), (0.0, y_hi), thickness=thickness),
        *rect_room(x0, 0.0, x1, room_depth, doors={"west": [(y_lo, y_hi)]}, thickness=thickness),
    ]
    # The follower drives at `follow` from the east wall's inner face; the obstacle's
    # surface is `obstacle_clearance` further in, on the follower's left.
    inner = thickness / 2
    ox = x1 - inner - follow - obstacle_clearance - obstacle_radius
    oy = room_depth / 2 if obstacle_y is None else obstacle_y
    mid = (y_lo + y_hi) / 2
    places = {
        "hallway-start": Point(0.7, mid),
        "hallway-end": Point(x0, mid),
        "room-center": Point(x0 + room_width / 2, room_depth / 2),
        "room-sw": Point(x0 + inner, inner),
        "room-se": Point(x1 - inner, inner),
        "room-ne": Point(x1 - inner, room_depth - inner),
        "room-nw": Point(x0 + inner, room_depth - inner),
        "obstacle": Point(ox, oy),
    }
    return World(
        name="single-room",
        walls=tuple(walls),
        obstacles=(Obstacle(ox, oy, obstacle_radius),),
        start=Pose(0.7, mid, 0.0),
        places=places,
    )
