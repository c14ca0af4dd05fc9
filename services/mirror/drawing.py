"""Rerun archetypes for Apprentice messages: the pure geometry of the mirror, no state.

Everything is in the world frame, metres: laser hits and detections are turned from the
robot frame with the pose at the same simulation time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import rerun as rr

from protocol.boxes import box_name
from protocol.messages import Detection, MapObject, Point, Pose2D, Scan, WorldMap

Rgb = tuple[int, int, int]

#: Colors of the objects' color names; anything else is drawn gray.
NAMED_COLORS: dict[str, Rgb] = {
    "red": (220, 40, 40),
    "blue": (40, 90, 220),
    "green": (40, 160, 60),
    "yellow": (230, 190, 20),
    "orange": (240, 130, 20),
    "purple": (140, 60, 180),
    "black": (0, 0, 0),
    "white": (250, 250, 250),
}
UNKNOWN_COLOR: Rgb = (128, 128, 128)

WALL_COLOR: Rgb = (60, 60, 60)
OBSTACLE_COLOR: Rgb = (90, 90, 90)
BOUNDS_COLOR: Rgb = (170, 170, 170)
ROBOT_COLOR: Rgb = (0, 150, 136)
PATH_COLOR: Rgb = (30, 110, 200)
PLAN_COLOR: Rgb = (80, 180, 80)
WAYPOINT_COLOR: Rgb = (40, 140, 40)
SCAN_COLOR: Rgb = (240, 120, 30)
BOUNDARY_COLOR: Rgb = (0, 0, 0)

#: Half the side of a boundary square on the map, metres.
BOUNDARY_HALF_SIZE = 0.15
#: Length of the robot's heading arrow, metres.
ROBOT_ARROW = 0.35


def y_up() -> rr.Transform3D:
    """The world frame y-up in a 2-D view: Rerun draws 2-D views y-down (image rows) and
    cannot be told otherwise (rerun-io/rerun#1387), so each map entity mirrors its y.

    Logged once, static, on each of :attr:`RobotPaths.spatial`; the geometry stays in
    world metres (hovering shows them), and a counter-clockwise route shows
    counter-clockwise, as in the console and ``path.png``.
    """
    return rr.Transform3D(scale=(1.0, -1.0, 1.0))


def color_of(name: str) -> Rgb:
    """The RGB color of an object's color name (gray when unknown)."""
    return NAMED_COLORS.get(name.lower(), UNKNOWN_COLOR)


def walls(world: WorldMap) -> rr.LineStrips2D:
    """Each wall as a two-point strip as thick as the wall."""
    return rr.LineStrips2D(
        [[[w.x1, w.y1], [w.x2, w.y2]] for w in world.walls],
        radii=[max(w.thickness, 0.01) / 2 for w in world.walls],
        colors=WALL_COLOR,
    )


def obstacles(world: WorldMap) -> rr.Ellipses2D:
    """Round obstacles as circles."""
    return rr.Ellipses2D(
        centers=[[o.x, o.y] for o in world.obstacles],
        half_sizes=[[o.radius, o.radius] for o in world.obstacles],
        colors=OBSTACLE_COLOR,
        line_radii=0.03,
    )


def objects(world: WorldMap) -> rr.Boxes2D:
    """Boxes where the map placed them, in their color, labelled with their feature's name."""
    return boxes(world.objects)


def boxes(placed: Sequence[MapObject]) -> rr.Boxes2D:
    """Boxes where they stand now (the one carried left out), in their color, labelled."""
    return rr.Boxes2D(
        centers=[[o.x, o.y] for o in placed],
        half_sizes=[[o.size / 2, o.size / 2] for o in placed],
        colors=[color_of(o.color) for o in placed],
        labels=[box_name(o.object_id) for o in placed],
        radii=0.02,
    )


def bounds(world: WorldMap) -> rr.LineStrips2D:
    """The drivable rectangle as a closed strip."""
    b = world.bounds
    corners = [[b.xmin, b.ymin], [b.xmax, b.ymin], [b.xmax, b.ymax], [b.xmin, b.ymax]]
    return rr.LineStrips2D([[*corners, corners[0]]], radii=0.01, colors=BOUNDS_COLOR)


def robot_style(label: str) -> rr.Arrows2D:
    """The robot arrow's color, width and label, logged once (static) for every pose."""
    return rr.Arrows2D.from_fields(colors=ROBOT_COLOR, labels=[label], radii=0.04)


def robot(pose: Pose2D) -> rr.Arrows2D:
    """The robot as an arrow from its position along its heading (style: robot_style)."""
    # Only the changing fields, as float32 arrays: this runs for every state (20 Hz).
    return rr.Arrows2D.from_fields(
        origins=np.array([[pose.x, pose.y]], dtype=np.float32),
        vectors=np.array(
            [[ROBOT_ARROW * math.cos(pose.theta), ROBOT_ARROW * math.sin(pose.theta)]],
            dtype=np.float32,
        ),
    )


def path_style() -> rr.LineStrips2D:
    """The driven path's color and width, logged once (static)."""
    return rr.LineStrips2D.from_fields(radii=0.02, colors=PATH_COLOR)


def path_segment(start: tuple[float, float], end: tuple[float, float]) -> rr.LineStrips2D:
    """One piece of the driven path (style: path_style)."""
    return rr.LineStrips2D.from_fields(strips=[np.array([start, end], dtype=np.float32)])


def plan(points: Sequence[Point]) -> rr.LineStrips2D:
    """The planned path still to drive (no strip when there is none)."""
    strips = [[[p.x, p.y] for p in points]] if len(points) >= 2 else []
    return rr.LineStrips2D(strips, radii=0.015, colors=PLAN_COLOR)


def waypoints(points: Sequence[Point]) -> rr.Points2D:
    """Pending waypoints numbered in the order they will be driven to."""
    return rr.Points2D(
        [[p.x, p.y] for p in points],
        labels=[str(i) for i in range(1, len(points) + 1)],
        colors=WAYPOINT_COLOR,
        radii=0.06,
    )


def scan_style() -> rr.Points2D:
    """The laser hits' color and size, logged once (static)."""
    return rr.Points2D.from_fields(colors=SCAN_COLOR, radii=0.025)


def scan_points(scan: Scan, pose: Pose2D) -> rr.Points2D:
    """Laser hits in the world frame; beams that hit nothing (``range_max``) are left out."""
    ranges = np.asarray(scan.ranges, dtype=np.float64)
    angles = scan.angle_min + scan.angle_increment * np.arange(ranges.size) + pose.theta
    hit = ranges < scan.range_max
    xs = pose.x + ranges[hit] * np.cos(angles[hit])
    ys = pose.y + ranges[hit] * np.sin(angles[hit])
    return rr.Points2D.from_fields(positions=np.column_stack((xs, ys)).astype(np.float32))


def detections(seen: Sequence[Detection], pose: Pose2D) -> rr.Points2D:
    """Objects the camera sees, placed from their bearing and distance, in their color."""
    positions = [
        [
            pose.x + d.distance * math.cos(pose.theta + d.bearing),
            pose.y + d.distance * math.sin(pose.theta + d.bearing),
        ]
        for d in seen
    ]
    return rr.Points2D(
        positions,
        colors=[color_of(d.color) for d in seen],
        radii=0.08,  # unlabelled: the box it sits on carries the name (one label per box)
    )


def boundary_squares(placed: Sequence[tuple[int, float, float, str]]) -> rr.Boxes2D:
    """Numbered black hollow squares, one per ``(index, x, y, behavior)`` (the paper's
    Figure 1); a square whose closed segment has a behavior label carries it: ``3 carry``."""
    return rr.Boxes2D(
        centers=[[x, y] for _, x, y, _ in placed],
        half_sizes=[[BOUNDARY_HALF_SIZE, BOUNDARY_HALF_SIZE]] * len(placed),
        labels=[f"{index} {name}" if name else str(index) for index, _, _, name in placed],
        colors=BOUNDARY_COLOR,
        radii=0.025,
        show_labels=True,
    )
