"""The Pioneer-like robot: its MJCF file, its dimensions, and how a world includes it.

The robot lives in ``sim/models/pioneer.xml``, separate from every world. A world's MJCF
has the usual sections; :func:`include_robot` merges the robot's sections into it (the
same result as MJCF ``<include>``, but the composed model is one self-contained string
that can be printed, saved or loaded without asset files).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

#: Wheel radius and distance between the wheel contact points, metres.
WHEEL_RADIUS = 0.0975
WHEEL_BASE = 0.33
#: Top linear speed of the base (wheel servo limit), m/s.
MAX_SPEED = 1.2
#: Wheel speed limit, rad/s (the actuators' ctrlrange).
MAX_WHEEL_SPEED = 12.5
#: Chassis half length and half width (0.44 x 0.34 m; the wheels make it 0.38 m wide).
HALF_LENGTH = 0.22
HALF_WIDTH = 0.19
#: Radius of the circle around the axle centre that holds the body, gripper and a carried box.
RADIUS = 0.40
#: Distance from the axle centre to the centre of a box held in the gripper, metres.
GRASP_OFFSET = 0.34
#: Height of the laser plane above the floor, metres (above the boxes, below the walls).
LASER_HEIGHT = 0.32
#: Gripper joint travel: paddles close from 0 (open) to PADDLE_CLOSED; lift to LIFT_RAISED.
PADDLE_CLOSED = 0.165
LIFT_RAISED = 0.07

#: Geom groups shared with the worlds; the sensors look only at the world's groups.
GROUP_WORLD = 0
GROUP_OBJECTS = 1
GROUP_ROBOT_VISUAL = 2
GROUP_ROBOT_COLLISION = 3
GROUP_FLOOR = 4

# Top-level MJCF sections merged from the robot into a world, in MuJoCo's order.
_SECTIONS = ("default", "asset", "worldbody", "contact", "equality", "actuator", "sensor")


def robot_xml() -> str:
    """The robot's MJCF text, read from the package data."""
    return (Path(__file__).parent / "models" / "pioneer.xml").read_text(encoding="utf-8")


def include_robot(world_xml: str) -> str:
    """Return ``world_xml`` with the robot's sections merged in (one self-contained MJCF)."""
    world = ET.fromstring(world_xml)
    robot = ET.fromstring(robot_xml())
    for name in _SECTIONS:
        source = robot.find(name)
        if source is None:
            continue
        target = world.find(name)
        if target is None:
            target = ET.SubElement(world, name)
        target.extend(list(source))
    return ET.tostring(world, encoding="unicode")


def grasp_point(box_x: float, box_y: float, from_x: float, from_y: float) -> tuple[float, float]:
    """Where the robot's axle centre must stop to hold the box at ``box`` when coming from ``from``.

    The robot approaches along the line from ``from`` to the box and stops
    :data:`GRASP_OFFSET` short of the box centre, so the box sits between the paddles.
    """
    dx, dy = box_x - from_x, box_y - from_y
    norm = math.hypot(dx, dy)
    if norm < 1e-9:
        raise ValueError("the approach start must differ from the box position")
    return box_x - GRASP_OFFSET * dx / norm, box_y - GRASP_OFFSET * dy / norm
