"""The simulation's own plain types: what it takes and what it reports, with no wire in them.

``sim`` knows nothing of the bus: the robot service (``services/robot/translate.py``)
turns these into protocol messages and back, at the service boundary.

:class:`Point` and :class:`Pose` are ``NamedTuple``: they go wherever the planner and
the follower take an ``(x, y)`` or ``(x, y, theta)`` tuple, at the cost of a tuple.
Everything else is a frozen dataclass with slots, so that two records of different
types never compare equal (two tuples of the same values would).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
import numpy.typing as npt

#: A point as the planner and the follower pass it around.
XY = tuple[float, float]
NavMode = Literal["idle", "driving", "blocked"]
WaypointAction = Literal["append", "replace", "clear"]
GripperAction = Literal["open", "close", "lift", "lower"]
JobKind = Literal["take", "put"]
JobPhase = Literal[
    "driving", "turning", "approaching", "gripping", "backing-off", "done", "failed", "cancelled"
]


class Point(NamedTuple):
    """A point on the floor, metres."""

    x: float
    y: float


class Pose(NamedTuple):
    """A planar pose: position in metres, heading in radians (counter-clockwise from +x)."""

    x: float
    y: float
    theta: float


@dataclass(frozen=True, slots=True)
class Bounds:
    """An axis-aligned rectangle of the floor, metres."""

    xmin: float
    ymin: float
    xmax: float
    ymax: float


@dataclass(frozen=True, slots=True)
class Wall:
    """A wall: its centre line from ``(x1, y1)`` to ``(x2, y2)`` and its thickness, metres."""

    x1: float
    y1: float
    x2: float
    y2: float
    thickness: float = 0.1


@dataclass(frozen=True, slots=True)
class Obstacle:
    """A round obstacle (a pillar): centre and radius, metres."""

    x: float
    y: float
    radius: float


@dataclass(frozen=True, slots=True)
class Box:
    """A colored box the robot can take: its id (``red-1``), color, centre and edge length."""

    object_id: str
    color: str
    x: float
    y: float
    size: float


@dataclass(frozen=True, slots=True)
class Detection:
    """A box the camera sees: bearing (robot frame, rad) and horizontal distance (m)."""

    object_id: str
    color: str
    bearing: float
    distance: float


@dataclass(frozen=True, slots=True)
class GripperStatus:
    """The gripper: paddles open, lift raised, the box held (``None``: nothing)."""

    open: bool = True
    raised: bool = False
    holding: str | None = None


@dataclass(frozen=True, slots=True)
class JobProgress:
    """How the latest take or put goes: which box, its phase, why it failed."""

    id: int
    kind: JobKind
    box: str
    phase: JobPhase
    reason: str = ""
    target: str | None = None


@dataclass(frozen=True, slots=True)
class RobotStatus:
    """Everything the robot reports about itself at sim time ``t``.

    ``waypoints`` and ``path`` are the ``(x, y)`` tuples the navigator keeps: copying up
    to 200 of them into :class:`Point` for every state would cost more than the rest.
    """

    t: float
    pose: Pose
    v: float
    omega: float
    gripper: GripperStatus
    nav: NavMode
    waypoints: list[XY]
    path: list[XY]
    tasks_done: int
    tasks_pending: int
    paused: bool
    job: JobProgress | None


@dataclass(frozen=True, slots=True, eq=False)
class LaserScan:
    """One laser scan at sim time ``t``: ranges in metres, beam ``i`` at
    ``angle_min + i * angle_increment`` (robot frame). Compared by identity: its ranges
    are an array."""

    t: float
    angle_min: float
    angle_increment: float
    range_max: float
    ranges: npt.NDArray[np.float64]


# --- commands: what a teacher asks the simulated robot to do --------------------------


@dataclass(frozen=True, slots=True)
class Waypoints:
    """Append waypoints to the queue, replace the queued ones, or clear the queue.

    ``heading``: turn to face it (radians) after the last point.
    """

    action: WaypointAction
    points: tuple[Point, ...] = ()
    heading: float | None = None


@dataclass(frozen=True, slots=True)
class Stop:
    """Drop every queued task and brake (a velocity override ends too)."""


@dataclass(frozen=True, slots=True)
class Pause:
    """Hold still with the queue kept (``paused=False`` resumes)."""

    paused: bool = True


@dataclass(frozen=True, slots=True)
class Grip:
    """A gripper action, now or ``queued`` behind the tasks before it."""

    action: GripperAction
    queued: bool = False


@dataclass(frozen=True, slots=True)
class Wait:
    """A queued pause of ``seconds`` of sim time, counted once the robot is at rest."""

    seconds: float


Command = Waypoints | Stop | Pause | Grip | Wait
