"""What each teacher action sends, or why it is refused before anything is sent.

Pure logic, no Textual and no Zenoh: the app asks :class:`Teaching` for a
:class:`Send` (command name, message, a label for the teacher) or a :class:`Refuse`
(a reason to show), so the rules are tested without a screen.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection
from dataclasses import dataclass
from typing import Any

from protocol.boxes import box_name
from protocol.messages import (
    DemoCommand,
    FeaturesCommand,
    GripperAction,
    GripperCommand,
    Point,
    PutCommand,
    StopCommand,
    TakeCommand,
    WaypointAction,
    WaypointsCommand,
)


@dataclass(frozen=True)
class Send:
    """Send ``command`` to ``cmd/<name>``; ``label`` names it in the teacher's words."""

    name: str
    command: Any
    label: str


@dataclass(frozen=True)
class Refuse:
    """Nothing is sent; ``reason`` says why and what to do."""

    reason: str


Outcome = Send | Refuse


class Teaching:
    """Builds commands for one robot; ``alive()`` gives the services currently up."""

    def __init__(
        self,
        robot: str,
        alive: Callable[[], Collection[str]],
        hint: Callable[[str], str] | None = None,
    ) -> None:
        self.robot = robot
        self.alive = alive
        # How to start a missing service: by default the bare command; the app passes
        # one with the flags of the bus it joined (tui.hints).
        self.hint = hint or (lambda service: f"apprentice {service} --robot {robot}")

    def _need(self, service: str) -> Refuse | None:
        if service in self.alive():
            return None
        return Refuse(
            f"the {service} service for '{self.robot}' is not running: "
            f"start it with '{self.hint(service)}'"
        )

    def missing(self, service: str) -> str | None:
        """Why nothing can be asked of ``service`` now (it is not running), or ``None``."""
        refused = self._need(service)
        return refused.reason if refused is not None else None

    def _robot_missing(self) -> Refuse | None:
        return self._need("robot")

    def waypoint(
        self, point: Point, *, replace: bool = False, heading: float | None = None
    ) -> Outcome:
        """Go to ``point``: after the queued waypoints, or instead of them (``replace``);
        ``heading`` (radians) is the way to face once there."""
        if refused := self._robot_missing():
            return refused
        action: WaypointAction = "replace" if replace else "append"
        command = WaypointsCommand(action=action, points=[point], heading=heading)
        verb = "go to" if replace else "waypoint"
        facing = "" if heading is None else f" facing {math.degrees(heading):.0f}°"
        return Send("waypoints", command, f"{verb} ({point.x:.1f}, {point.y:.1f}){facing}")

    def take(self, object_id: str) -> Outcome:
        """Drive to the box, face it, approach, close on it and lift it."""
        if refused := self._robot_missing():
            return refused
        name = box_name(object_id)
        return Send("take", TakeCommand(box=name), f"take {name}")

    def put(self, beside: str | None = None, at: Point | None = None) -> Outcome:
        """Put the held box down beside box ``beside`` (an object id) or at ``at``."""
        if refused := self._robot_missing():
            return refused
        if beside is not None:
            name = box_name(beside)
            return Send("put", PutCommand(beside=name), f"put beside {name}")
        if at is None:
            return Refuse("put needs a box to put beside or a point 'x y'")
        return Send("put", PutCommand(at=at), f"put at ({at.x:.1f}, {at.y:.1f})")

    def clear(self) -> Outcome:
        """Drop the pending waypoints (the robot finishes nothing more)."""
        if refused := self._robot_missing():
            return refused
        return Send("waypoints", WaypointsCommand(action="clear"), "clear waypoints")

    def stop(self) -> Outcome:
        """Stop now and drop every pending waypoint."""
        if refused := self._robot_missing():
            return refused
        return Send("stop", StopCommand(), "stop")

    def gripper(self, action: GripperAction) -> Outcome:
        """Open, close, lift or lower the gripper now."""
        if refused := self._robot_missing():
            return refused
        return Send("gripper", GripperCommand(action=action), f"gripper {action}")

    def demo(self, recording: str | None, chosen: list[str]) -> Outcome:
        """Stop the demonstration being recorded, or start one recording ``chosen``."""
        if refused := self._need("features"):
            return refused
        if recording is not None:
            return Send("demo", DemoCommand(action="stop"), f"stop demonstration {recording}")
        if not chosen:
            return Refuse("tick at least one salient feature before starting a demonstration")
        command = DemoCommand(action="start", features=list(chosen))
        return Send("demo", command, "start demonstration")

    def features(self, chosen: list[str]) -> Outcome:
        """Make ``chosen`` the features the service computes (shown in the meters)."""
        if not chosen:
            return Refuse("no feature ticked: tick at least one to see its meter")
        if refused := self._need("features"):
            return refused
        return Send("features", FeaturesCommand(select=list(chosen)), "feature selection")
