"""``multi-room``: three rooms of clearly different sizes, two doorways and a corridor.

Room A (large, ``a_width`` x ``a_depth``) has its south-west corner at the origin; room
B (medium) adjoins A's east wall through a doorway; a short corridor leaves A's north
wall and opens into room C (small), north of A. The robot starts in C, the upper left,
as in the paper's Figure 3. Lengths are wall centre lines; a doorway's clear width is
``door`` minus the wall thickness.
"""

from __future__ import annotations

import math

from sim.errors import SimError
from sim.types import Point, Pose
from sim.worlds.base import World, rect_room, wall_with_gaps


def build(
    *,
    a_width: float = 8.0,
    a_depth: float = 6.0,
    b_width: float = 4.5,
    b_depth: float = 4.5,
    c_width: float = 4.0,
    c_depth: float = 3.0,
    corridor_x: float = 1.0,
    corridor_width: float = 1.6,
    corridor_length: float = 2.0,
    door_y: float = 1.5,
    door: float = 1.3,
    thickness: float = 0.1,
) -> World:
    """The multi-room world; keyword arguments change its layout (metres)."""
    if door_y + door > min(a_depth, b_depth):
        raise SimError(f"the A-B doorway (door_y + door = {door_y + door} m) must fit both rooms")
    if corridor_x + corridor_width > min(a_width, c_width):
        raise SimError(
            f"the corridor (corridor_x + corridor_width = {corridor_x + corridor_width} m) "
            "must fit rooms A and C"
        )
    t = thickness
    cx0, cx1 = corridor_x, corridor_x + corridor_width
    c_y0 = a_depth + corridor_length
    walls = [
        # Room A: doorway to B in its east wall, corridor opening in its north wall.
        *rect_room(
            0.0,
            0.0,
            a_width,
            a_depth,
            doors={"east": [(door_y, door_y + door)], "north": [(cx0, cx1)]},
            thickness=t,
        ),
        # Room B shares A's east wall.
        *rect_room(a_width, 0.0, a_width + b_width, b_depth, skip=("west",), thickness=t),
        # The corridor's two side walls.
        *wall_with_gaps((cx0, a_depth), (cx0, c_y0), thickness=t),
        *wall_with_gaps((cx1, a_depth), (cx1, c_y0), thickness=t),
        # Room C, opening onto the corridor.
        *rect_room(0.0, c_y0, c_width, c_y0 + c_depth, doors={"south": [(cx0, cx1)]}, thickness=t),
    ]
    if b_depth > a_depth:
        # B is deeper than A: close the part of B's west side that A's wall does not cover.
        walls += wall_with_gaps((a_width, a_depth), (a_width, b_depth), thickness=t)
    mid_corridor = (cx0 + cx1) / 2
    places = {
        "a-center": Point(a_width / 2, a_depth / 2),
        "b-center": Point(a_width + b_width / 2, b_depth / 2),
        "c-center": Point(c_width / 2, c_y0 + c_depth / 2),
        "door-ab": Point(a_width, door_y + door / 2),
        "corridor-south": Point(mid_corridor, a_depth),
        "corridor-north": Point(mid_corridor, c_y0),
        "a-sw": Point(t / 2, t / 2),
        "a-se": Point(a_width - t / 2, t / 2),
        "a-ne": Point(a_width - t / 2, a_depth - t / 2),
        "a-nw": Point(t / 2, a_depth - t / 2),
        "b-se": Point(a_width + b_width - t / 2, t / 2),
        "b-ne": Point(a_width + b_width - t / 2, b_depth - t / 2),
        "c-nw": Point(t / 2, c_y0 + c_depth - t / 2),
        "c-ne": Point(c_width - t / 2, c_y0 + c_depth - t / 2),
    }
    start = Pose(mid_corridor, c_y0 + c_depth - 0.8, -math.pi / 2)
    return World(name="multi-room", walls=tuple(walls), start=start, places=places)
