"""A world: walls, round obstacles and colored boxes, as a map and as MJCF with the robot.

Walls are segments (centre lines) with a thickness; each wall's solid extends
``thickness / 2`` past both ends (square caps), so walls that share an end point meet
without a gap. Heights are fixed per world and tall enough for the laser plane.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import mujoco

from sim.errors import SimError
from sim.robot import GROUP_FLOOR, GROUP_OBJECTS, GROUP_WORLD, include_robot
from sim.types import Bounds, Box, Obstacle, Point, Pose, Wall

COLORS = {"red": "0.85 0.1 0.1 1", "blue": "0.1 0.25 0.9 1"}


@dataclass(frozen=True)
class World:
    """One world: its geometry, where the robot starts, and named places for scripts."""

    name: str
    walls: tuple[Wall, ...]
    obstacles: tuple[Obstacle, ...] = ()
    objects: tuple[Box, ...] = ()
    start: Pose = field(default_factory=lambda: Pose(0.0, 0.0, 0.0))
    places: dict[str, Point] = field(default_factory=dict)
    wall_height: float = 0.6
    box_mass: float = 0.3
    timestep: float = 0.005

    @property
    def bounds(self) -> Bounds:
        """The rectangle holding every wall's solid: nothing drivable lies outside."""
        xs: list[float] = []
        ys: list[float] = []
        for wall in self.walls:
            for x, y in wall_corners(wall):
                xs.append(x)
                ys.append(y)
        for ob in self.obstacles:
            xs += [ob.x - ob.radius, ob.x + ob.radius]
            ys += [ob.y - ob.radius, ob.y + ob.radius]
        return Bounds(min(xs), min(ys), max(xs), max(ys))

    def mjcf(self) -> str:
        """The world's MJCF with the robot included, as one self-contained string."""
        return include_robot(self._world_xml())

    def model(self) -> mujoco.MjModel:
        """Compile :meth:`mjcf` into a MuJoCo model."""
        try:
            return mujoco.MjModel.from_xml_string(self.mjcf())
        except ValueError as exc:
            raise SimError(f"world {self.name!r} does not compile: {exc}") from None

    def _world_xml(self) -> str:
        b = self.bounds
        cx, cy = (b.xmin + b.xmax) / 2, (b.ymin + b.ymax) / 2
        size = max(b.xmax - b.xmin, b.ymax - b.ymin) / 2 + 2
        h = self.wall_height / 2
        body: list[str] = [
            f'<geom name="floor" type="plane" size="{size:.3f} {size:.3f} 0.1" '
            f'pos="{cx:.3f} {cy:.3f} 0" group="{GROUP_FLOOR}" rgba="0.8 0.8 0.78 1"/>'
        ]
        for i, wall in enumerate(self.walls):
            length = math.hypot(wall.x2 - wall.x1, wall.y2 - wall.y1) + wall.thickness
            yaw = math.degrees(math.atan2(wall.y2 - wall.y1, wall.x2 - wall.x1))
            body.append(
                f'<geom name="wall-{i}" class="wall" type="box" '
                f'size="{length / 2:.4f} {wall.thickness / 2:.4f} {h:.3f}" '
                f'pos="{(wall.x1 + wall.x2) / 2:.4f} {(wall.y1 + wall.y2) / 2:.4f} {h:.3f}" '
                f'euler="0 0 {yaw:.4f}"/>'
            )
        for i, ob in enumerate(self.obstacles):
            body.append(
                f'<geom name="obstacle-{i}" class="wall" type="cylinder" '
                f'size="{ob.radius:.4f} {h:.3f}" pos="{ob.x:.4f} {ob.y:.4f} {h:.3f}" '
                'rgba="0.55 0.5 0.45 1"/>'
            )
        welds: list[str] = []
        for obj in self.objects:
            s = obj.size / 2
            body.append(
                f'<body name="{obj.object_id}" pos="{obj.x:.4f} {obj.y:.4f} {s:.4f}">'
                f'<freejoint name="{obj.object_id}"/>'
                f'<geom name="{obj.object_id}" type="box" size="{s:.4f} {s:.4f} {s:.4f}" '
                f'mass="{self.box_mass}" group="{GROUP_OBJECTS}" friction="1 0.01 0.001" '
                f'rgba="{COLORS.get(obj.color, "0.5 0.5 0.5 1")}"/></body>'
            )
            # The grasp: engaged only when both closed paddles touch this box (sim.gripper).
            welds.append(
                f'<weld name="grasp-{obj.object_id}" body1="lift" body2="{obj.object_id}" '
                'active="false" solref="0.02 1"/>'
            )
        return (
            f'<mujoco model="{self.name}">'
            f'<option timestep="{self.timestep}" integrator="implicitfast" cone="pyramidal"/>'
            '<default><default class="wall">'
            f'<geom group="{GROUP_WORLD}" rgba="0.9 0.88 0.8 1" friction="0.6 0.005 0.0001"/>'
            "</default></default>"
            f"<worldbody>{''.join(body)}</worldbody>"
            f"<equality>{''.join(welds)}</equality>"
            "</mujoco>"
        )


def wall_corners(wall: Wall) -> list[tuple[float, float]]:
    """The four corners of a wall's solid (its segment with square caps)."""
    dx, dy = wall.x2 - wall.x1, wall.y2 - wall.y1
    norm = math.hypot(dx, dy) or 1.0
    ux, uy = dx / norm, dy / norm
    h = wall.thickness / 2
    ax, ay = wall.x1 - ux * h, wall.y1 - uy * h
    bx, by = wall.x2 + ux * h, wall.y2 + uy * h
    nx, ny = -uy * h, ux * h
    return [(ax + nx, ay + ny), (bx + nx, by + ny), (bx - nx, by - ny), (ax - nx, ay - ny)]


def wall_with_gaps(
    start: tuple[float, float],
    end: tuple[float, float],
    gaps: Sequence[tuple[float, float]] = (),
    thickness: float = 0.1,
) -> list[Wall]:
    """The walls of the segment ``start``-``end`` with openings at ``gaps``.

    Each gap is ``(a, b)``: distances from ``start`` along the segment, centre line to
    centre line; the clear opening is ``b - a - thickness`` because of the square caps.
    """
    (x1, y1), (x2, y2) = start, end
    length = math.hypot(x2 - x1, y2 - y1)
    ux, uy = (x2 - x1) / length, (y2 - y1) / length
    cuts = [0.0]
    for a, b in sorted(gaps):
        if not 0.0 <= a < b <= length or a < cuts[-1]:
            raise SimError(
                f"gap ({a}, {b}) does not fit a wall of length {length:.2f} m "
                "(gaps must be ordered, not overlap, and lie within the wall)"
            )
        cuts += [a, b]
    cuts.append(length)
    walls = []
    for a, b in zip(cuts[::2], cuts[1::2], strict=True):
        if b - a > 1e-9:
            walls.append(Wall(x1 + ux * a, y1 + uy * a, x1 + ux * b, y1 + uy * b, thickness))
    return walls


def rect_room(
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    *,
    doors: dict[str, Sequence[tuple[float, float]]] | None = None,
    skip: Iterable[str] = (),
    thickness: float = 0.1,
) -> list[Wall]:
    """The four walls of the rectangle (x0, y0)-(x1, y1), centre lines.

    ``doors`` maps a side (``south``, ``east``, ``north``, ``west``) to gaps given as
    absolute x (south/north) or y (east/west) ranges; ``skip`` leaves sides out (shared
    with a neighbour that already has them).
    """
    doors = doors or {}
    unknown = set(doors) | set(skip)
    unknown -= {"south", "east", "north", "west"}
    if unknown:
        raise SimError(f"unknown room side(s) {sorted(unknown)}: expected south, east, north, west")
    sides = {
        "south": ((x0, y0), (x1, y0), x0),
        "east": ((x1, y0), (x1, y1), y0),
        "north": ((x0, y1), (x1, y1), x0),
        "west": ((x0, y0), (x0, y1), y0),
    }
    walls: list[Wall] = []
    for side, (a, b, origin) in sides.items():
        if side in skip:
            continue
        gaps = [(lo - origin, hi - origin) for lo, hi in doors.get(side, ())]
        walls += wall_with_gaps(a, b, gaps, thickness)
    return walls


def box(object_id: str, x: float, y: float, size: float) -> Box:
    """A colored box; its color is the part of the id before the dash (``red-1`` is red)."""
    color = object_id.split("-", 1)[0]
    if color not in COLORS:
        raise SimError(f"box id {object_id!r}: expected '<color>-<n>' with color in {list(COLORS)}")
    return Box(object_id=object_id, color=color, x=x, y=y, size=size)
