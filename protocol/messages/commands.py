"""The teacher's commands (queryables under ``<robot>/cmd/<name>``) and their reply."""

from __future__ import annotations

from typing import Annotated, Literal

from msgspec import Meta, Struct

from protocol.messages.base import MAX_FEATURES, MAX_POINTS, Finite, Message, Name, Point, Text

# --- teacher commands (queryables under <robot>/cmd/<name>) -------------------------------

WaypointAction = Literal["append", "replace", "clear"]
GripperAction = Literal["open", "close", "lift", "lower"]
DemoAction = Literal["start", "stop"]


class WaypointsCommand(Message, tag="waypoints"):
    """Append to, replace or clear the robot's waypoint queue."""

    action: WaypointAction
    points: Annotated[list[Point], Meta(max_length=MAX_POINTS)] = []
    #: Final heading at the last point, radians counter-clockwise from +x (None: any).
    heading: Finite | None = None


class StopCommand(Message, tag="stop"):
    """Stop now and drop every pending waypoint."""


class PauseCommand(Message, tag="pause"):
    """Pause (``paused=True``) or resume the robot's task queue.

    A paused robot brakes and starts no queued task; commands are still accepted and
    queued. Under ``--max-speed`` a paused, stopped robot has no work, so simulation
    time stands still: a scripted teacher pauses, queues its whole script, then resumes,
    and the script's timing no longer depends on how fast its commands cross the bus.
    """

    paused: bool = True


class GripperCommand(Message, tag="gripper"):
    """Open, close, lift or lower the gripper.

    ``queued`` runs the action after the waypoints already queued, in order, instead of
    now: a scripted teacher can send a whole pick-and-place up front and its timing in
    simulation time no longer depends on how fast commands cross the network.
    """

    action: GripperAction
    queued: bool = False


class WaitCommand(Message, tag="wait"):
    """Queue a wait: once the tasks before it are done, hold still for ``seconds`` (sim time).

    One task, like a queued gripper action: a scripted teacher pausing mid-demonstration.
    """

    seconds: Annotated[float, Meta(gt=0.0, le=3600.0)]


class DemoCommand(Message, tag="demo"):
    """Start or stop a demonstration; ``start`` may name the salient features to record."""

    action: DemoAction
    features: Annotated[list[Name], Meta(max_length=MAX_FEATURES)] | None = None
    name: Annotated[str, Meta(max_length=64)] = ""


class FeaturesCommand(Message, tag="features"):
    """Choose the salient features (only between demonstrations)."""

    select: Annotated[list[Name], Meta(min_length=1, max_length=MAX_FEATURES)]


# --- take and put (console engineer, issue 14) -------------------------------------------------
# A box is named as its feature is (``object.blue.2``); the robot also accepts the world's
# object id (``blue-2``) and the short form (``blue.2``): see :mod:`protocol.boxes`.

TaskKind = Literal["take", "put"]
TaskPhase = Literal[
    "driving", "turning", "approaching", "gripping", "backing-off", "done", "failed", "cancelled"
]


class TakeCommand(Message, tag="take"):
    """Take box ``box``: drive to a pre-grasp pose facing it, approach, close and lift.

    Accepted once the route is planned; how it went follows in ``RobotState.task``.
    """

    box: Name


class PutCommand(Message, tag="put"):
    """Put the held box down beside box ``beside``, or with its centre at ``at``.

    The robot drives to a pose facing the spot, approaches, lowers, opens and backs off.
    """

    beside: Name | None = None
    at: Point | None = None


class TaskStatus(Struct, frozen=True):
    """Where a take or put stands; ``reason`` says why one failed or was cancelled."""

    id: Annotated[int, Meta(ge=1)]
    kind: TaskKind
    box: Name
    phase: TaskPhase
    reason: Text = ""
    target: Name | None = None


# --- end of take and put ----------------------------------------------------------------------


class CommandReply(Message, tag="reply"):
    """Answer to every command: ``accepted`` or the ``reason`` it was refused.

    ``retryable`` says a refusal is about now, not about the command (a full queue, a rate
    limit, nobody serving the key yet): the same command may succeed later. Callers test
    it instead of matching on the reason's text.
    """

    accepted: bool
    reason: Text = ""
    demo: Name | None = None
    retryable: bool = False


class VelocityCommand(Message, tag="velocity"):
    """Drive at forward speed ``v`` (m/s) and turn rate ``omega`` (rad/s) for ``duration`` s.

    For reactive controllers (``apprentice perform``): each command holds for at most
    ``duration`` seconds of simulation time (the watchdog), after which the robot brakes
    unless a newer command came. Refused while waypoints or queued gripper actions are
    pending, and outside the robot's limits (|v| <= 1.2 m/s, |omega| <= 3 rad/s,
    0 < duration <= 2 s). Served on ``velocity_cmd_key``.
    """

    v: Annotated[float, Meta(ge=-1.2, le=1.2)]
    omega: Annotated[float, Meta(ge=-3.0, le=3.0)]
    duration: Annotated[float, Meta(gt=0.0, le=2.0)] = 0.25


#: Tagged unions accepted on keys that carry more than one message type.
AnyCommand = (
    WaypointsCommand
    | StopCommand
    | PauseCommand
    | GripperCommand
    | WaitCommand
    | DemoCommand
    | FeaturesCommand
    | TakeCommand
    | PutCommand
)

#: The commands a teacher queues up front as a script: waypoints, gripper actions, waits.
ScriptCommand = WaypointsCommand | GripperCommand | WaitCommand
