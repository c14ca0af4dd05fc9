"""Teaching without surprises: no waypoint onto a box, no route that would push one.

Boxes are not in the planner's grid (they move), so a plain waypoint route used to
drive straight through a box the robot does not hold and drag it along. Before a
:class:`~sim.types.Waypoints` command is queued, :func:`guard_legs` checks each planned
leg against the boxes on the robot's map that it does not hold:

- a waypoint nearer a box's centre than the robot's half width plus half the box
  (:func:`contact_distance`) would stand on it: refused, naming the box;
- a leg that passes that near a box would push it: re-planned around the boxes in the
  way (each a round obstacle of the box's half diagonal) or, when there is no way
  around, refused naming the box.

A grasp stays possible: the robot stops :data:`~sim.robot.GRASP_OFFSET` (0.34 m) short
of a box's centre, straight on, which keeps the 0.30 m a 0.22 m box needs.
"""

from __future__ import annotations

import contextlib
import itertools
import math
from collections.abc import Sequence
from typing import Protocol

from sim.errors import CommandRejected
from sim.planner import GridPlanner
from sim.robot import HALF_WIDTH
from sim.types import Box, Obstacle

XY = tuple[float, float]


def box_label(object_id: str) -> str:
    """The box's name as the teacher sees it (``red-1`` -> ``object.red.1``)."""
    color, _, number = object_id.rpartition("-")
    return f"object.{color}.{number}" if color and number.isdigit() else f"object.{object_id}"


def contact_distance(box: Box) -> float:
    """Centre distance below which the robot's body touches ``box`` (side on, box square)."""
    return HALF_WIDTH + box.size / 2


def _point_segment(p: XY, a: XY, b: XY) -> float:
    dx, dy = b[0] - a[0], b[1] - a[1]
    n = dx * dx + dy * dy
    f = 0.0 if n == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / n))
    return math.hypot(a[0] + f * dx - p[0], a[1] + f * dy - p[1])


def path_distance(path: Sequence[XY], p: XY) -> float:
    """Shortest distance from ``p`` to the polyline ``path``."""
    if len(path) == 1:
        return math.hypot(path[0][0] - p[0], path[0][1] - p[1])
    return min(_point_segment(p, a, b) for a, b in itertools.pairwise(path))


def check_goal(goal: XY, boxes: Sequence[Box], label: str) -> None:
    """Raise :class:`CommandRejected` naming the box when ``goal`` stands on one."""
    for box in boxes:
        d = math.hypot(goal[0] - box.x, goal[1] - box.y)
        need = contact_distance(box)
        if d < need:
            raise CommandRejected(
                f"{label} ({goal[0]:.2f}, {goal[1]:.2f}) is on {box_label(box.object_id)} "
                f"(its centre at ({box.x:.2f}, {box.y:.2f}), {d:.2f} m away): the robot would "
                f"push it; stop at least {need:.2f} m from the centre (a grasp stops 0.34 m "
                "short, straight on) or use take"
            )


def in_the_way(path: Sequence[XY], boxes: Sequence[Box]) -> list[Box]:
    """The boxes the robot's body would touch driving ``path``."""
    return [b for b in boxes if path_distance(path, (b.x, b.y)) < contact_distance(b) - 1e-9]


def planner_around(planner: GridPlanner, boxes: Sequence[Box]) -> GridPlanner:
    """A planner of ``planner``'s map with ``boxes`` as obstacles too."""
    p = planner
    obstacles = [*p.obstacles, *box_obstacles(boxes)]
    return GridPlanner(
        p.bounds, p.walls, obstacles, radius=p.radius, margin=p.margin, resolution=p.resolution
    )


def guard_leg(
    path: list[XY], boxes: Sequence[Box], label: str, planner: GridPlanner
) -> tuple[list[XY], bool]:
    """``(path, re-planned)``: ``path`` if it touches no box, else one around the boxes.

    Re-planned with ``planner``'s map plus the boxes in the way as obstacles. Raises
    :class:`CommandRejected` naming the box when the goal is on one or no way around it
    is found.
    """
    start, goal = path[0], path[-1]
    check_goal(goal, boxes, label)
    hit = in_the_way(path, boxes)
    if not hit:
        return path, False
    avoid = list(hit)
    for _ in range(len(boxes)):
        try:
            detour = planner_around(planner, avoid).plan(start, goal, label=label)
        except CommandRejected as exc:
            raise CommandRejected(_pushes(label, goal, hit[0], path, str(exc))) from None
        more = [b for b in in_the_way(detour, boxes) if b not in avoid]
        if not more:
            return detour, True
        avoid.extend(more)
    raise CommandRejected(_pushes(label, goal, hit[0], path, "boxes all around"))


def box_obstacles(boxes: Sequence[Box]) -> list[Obstacle]:
    """Each box as a round obstacle: its centre, radius its half diagonal."""
    return [Obstacle(b.x, b.y, b.size / math.sqrt(2)) for b in boxes]


def _pushes(label: str, goal: XY, box: Box, path: Sequence[XY], why: str) -> str:
    d = path_distance(path, (box.x, box.y))
    return (
        f"the route to {label} ({goal[0]:.2f}, {goal[1]:.2f}) would push "
        f"{box_label(box.object_id)} at ({box.x:.2f}, {box.y:.2f}): it passes {d:.2f} m from "
        f"the box's centre (the robot needs {contact_distance(box):.2f} m) and there is no "
        f"way around it ({why}); add a waypoint beside the box or take it"
    )


class Leg(Protocol):
    """A queued leg (:class:`sim.navigation.WaypointTask`): its goal and planned path."""

    goal: XY
    path: list[XY]
    detour: bool


def clear_route(legs: Sequence[Leg], start: XY, boxes: Sequence[Box], planner: GridPlanner) -> None:
    """Re-plan, in place and around ``boxes``, each leg about to be driven that would push one.

    For legs that were not checked when queued (after a gripper action, a take or a put).
    A leg with no way around stays as planned: the push it makes is reported
    (:mod:`sim.contact`).
    """
    for leg in legs:
        path = [start, *leg.path[1:]]
        if boxes and not leg.detour and in_the_way(path, boxes):
            with contextlib.suppress(CommandRejected):
                leg.path, leg.detour = guard_leg(path, boxes, "waypoint", planner)
        start = leg.goal


def loose_boxes(boxes: Sequence[Box], holding: str | None, *, later: bool) -> list[Box]:
    """The boxes new waypoints must keep clear of: every box the robot does not hold.

    None when they are ``later``, driven after a queued gripper action or take/put:
    where the boxes will be by then is not known now.
    """
    return [] if later else [b for b in boxes if b.object_id != holding]
