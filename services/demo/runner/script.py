"""A scenario's script as robot commands, and the named places they are resolved against.

:func:`script_commands` turns a script into the commands the teacher queues over Zenoh
(the same list drives :mod:`services.robot.scripted` in a preview, see
:mod:`services.demo.runner.preview`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from protocol.errors import ApprenticeError
from protocol.messages import GripperCommand, Point, ScriptCommand, WaitCommand, WaypointsCommand
from services.demo.scenario.model import Goto, Grip, Scenario, Toward, Wait, Where


def resolve(where: Where, places: Mapping[str, Point]) -> Point:
    """A map point for a place name or an ``(x, y)`` pair; unknown names list the valid ones."""
    if isinstance(where, Toward):
        a, b = resolve(where.origin, places), resolve(where.target, places)
        norm = math.hypot(b.x - a.x, b.y - a.y)
        if norm == 0:
            raise ApprenticeError(f"places {where.origin!r} and {where.target!r} coincide")
        f = where.distance / norm
        return Point(x=a.x + f * (b.x - a.x), y=a.y + f * (b.y - a.y))
    if isinstance(where, str):
        if where not in places:
            raise ApprenticeError(
                f"unknown place {where!r}: expected one of {', '.join(sorted(places))}"
            )
        return places[where]
    return Point(x=float(where[0]), y=float(where[1]))


def script_commands(scenario: Scenario, places: Mapping[str, Point]) -> list[ScriptCommand]:
    """The commands that queue ``scenario``'s whole script (consecutive Gotos merged)."""
    batches: list[ScriptCommand] = []
    for step in scenario.script:
        if isinstance(step, Goto):
            points = [resolve(where, places) for where in step.points]
            last = batches[-1] if batches else None
            if isinstance(last, WaypointsCommand):
                last.points.extend(points)
            else:
                batches.append(WaypointsCommand(action="append", points=points))
        elif isinstance(step, Grip):
            batches.append(GripperCommand(action=step.action, queued=True))
        elif isinstance(step, Wait):
            batches.append(wait_command(step.seconds))
    return batches


def wait_command(seconds: float) -> WaitCommand:
    """The queued command that holds the robot still for ``seconds`` of sim time."""
    return WaitCommand(seconds=seconds)


def scenario_places(scenario: Scenario) -> dict[str, Point]:
    """The named places of the scenario's world (with its parameters) and of its file."""
    # Imported here: the robot's door to the worlds loads MuJoCo, which the teacher and
    # the skills service only need once a scenario's places are asked for.
    from services.robot.worlds import layout

    extra = {name: Point(x=x, y=y) for name, (x, y) in scenario.places.items()}
    return {**layout(scenario.world, scenario.world_params).places, **extra}
