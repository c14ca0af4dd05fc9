"""What the robot service publishes (state, scan, detections) and its world map."""

from __future__ import annotations

from typing import Annotated, Final, Literal

from msgspec import Meta, Struct

from protocol.messages.base import (
    MAX_BEAMS,
    MAX_LIST,
    MAX_MAP_ITEMS,
    MAX_OBJECTS,
    MAX_POINTS,
    Count,
    Finite,
    Message,
    Name,
    NonNegative,
    Point,
    Pose2D,
    Text,
)
from protocol.messages.commands import TaskStatus

# --- robot service ----------------------------------------------------------------------


class GripperState(Struct, frozen=True):
    """Paddles open or closed, lift raised or lowered, and the box held (object id) if any."""

    open: bool = True
    raised: bool = False
    holding: Name | None = None


NavStatus = Literal["idle", "driving", "blocked"]


class RobotState(Message, tag="state"):
    """Pose, velocity, gripper and navigation state of one robot (20 Hz).

    ``waypoints`` are the pending map locations, ``path`` the planned trajectory still
    to drive; ``tasks_done`` counts queued tasks (waypoints, queued gripper actions)
    completed since the service started, ``tasks_pending`` those still queued.
    """

    robot: Name
    t: NonNegative
    pose: Pose2D
    v: Finite
    omega: Finite
    gripper: GripperState
    nav: NavStatus = "idle"
    waypoints: Annotated[list[Point], Meta(max_length=MAX_POINTS)] = []
    path: Annotated[list[Point], Meta(max_length=MAX_LIST)] = []
    tasks_done: Count = 0
    tasks_pending: Count = 0
    paused: bool = False
    #: The take or put being carried out, or the last one (console engineer, issue 14).
    task: TaskStatus | None = None


class Scan(Message, tag="scan"):
    """Laser ranges from ``angle_min`` (radians, robot frame) in steps of ``angle_increment``.

    A beam that hits nothing within ``range_max`` reads exactly ``range_max``.
    """

    robot: Name
    t: NonNegative
    angle_min: Finite
    angle_increment: Finite
    range_max: NonNegative
    ranges: Annotated[list[NonNegative], Meta(max_length=MAX_BEAMS)]


class Detection(Struct, frozen=True):
    """One colored object the camera model sees: bearing in radians (robot frame), metres."""

    object_id: Name
    color: Name
    bearing: Finite
    distance: NonNegative


class Detections(Message, tag="detections"):
    """Every object in view and not occluded at time ``t`` (10 Hz)."""

    robot: Name
    t: NonNegative
    objects: Annotated[list[Detection], Meta(max_length=MAX_OBJECTS)] = []


class BoxMoved(Message, tag="box-moved"):
    """A box the robot does not hold moved by contact (pushed or dragged) by ``distance`` m.

    Published by the robot service on ``box_moved_key`` once the box came to rest (at
    most once a second while a push goes on): from ``start`` to ``end`` (world frame),
    at sim time ``t``. ``object_id`` is the wire id (``red-1``); ``message`` a line for
    the teacher naming the box as its feature does (``object.red.1``).
    """

    robot: Name
    t: NonNegative
    object_id: Name
    start: Point
    end: Point
    distance: NonNegative
    message: Text = ""


# --- world map (queryable) -------------------------------------------------------------------


class Bounds(Struct, frozen=True):
    """Axis-aligned rectangle the robot may drive in, metres."""

    xmin: Finite
    ymin: Finite
    xmax: Finite
    ymax: Finite


class Wall(Struct, frozen=True):
    """A wall as a segment from (x1, y1) to (x2, y2) with a thickness, metres."""

    x1: Finite
    y1: Finite
    x2: Finite
    y2: Finite
    thickness: NonNegative = 0.1


class Obstacle(Struct, frozen=True):
    """A round obstacle (a column), metres."""

    x: Finite
    y: Finite
    radius: NonNegative


class MapObject(Struct, frozen=True):
    """A colored box that can be seen and carried; its position when the map was made."""

    object_id: Name
    color: Name
    x: Finite
    y: Finite
    size: NonNegative


class WorldMap(Message, tag="map"):
    """Everything the console, mirror and planner need to know about a world."""

    robot: Name
    world: Name
    bounds: Bounds
    start: Pose2D
    walls: Annotated[list[Wall], Meta(max_length=MAX_MAP_ITEMS)] = []
    obstacles: Annotated[list[Obstacle], Meta(max_length=MAX_MAP_ITEMS)] = []
    objects: Annotated[list[MapObject], Meta(max_length=MAX_OBJECTS)] = []


# --- a world as other rooms see it (not on the wire) --------------------------------------

#: How far ahead of the axle a held box sits, m (between the paddles): where a box that is
#: let go stands. The robot's geometry (``sim.robot.GRASP_OFFSET``, held equal by a test),
#: here so the mirror and the console need not load the simulator for one number.
GRASP_OFFSET: Final = 0.34


class WorldLayout(Struct, frozen=True):
    """A world as the rooms above the robot need it: its name, start and named places.

    Built by :func:`services.robot.worlds.layout` (the one door to the simulator's worlds);
    a scenario resolves its waypoints against ``places`` and checks its features against
    ``objects``.
    """

    world: Name
    start: Pose2D
    places: dict[str, Point] = {}
    objects: list[MapObject] = []
