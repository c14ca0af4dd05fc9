"""Take, put, and a close answered once the paddles have closed: the robot service's part.

:func:`handle` takes the commands this module owns off the robot service's queue:

- ``TakeCommand`` / ``PutCommand``: name the box (``object.blue.2``, ``blue.2`` or
  ``blue-2``), plan the approach in :mod:`sim.handling`, and answer at once: accepted
  with what the robot will do, or refused with why. How it goes follows in
  ``RobotState.task`` (driving, turning, approaching, gripping, ... done or failed).
- An immediate ``GripperCommand(close)`` is answered only when the paddles have closed:
  accepted with the box caught, or refused with "caught nothing", so a close that misses
  is never answered "accepted".

Called on the simulation thread only (like the rest of the service loop).
"""

from __future__ import annotations

import logging
import weakref
from typing import Any

from protocol.boxes import box_name, find_box
from protocol.bus import Throttle
from protocol.messages import CommandReply, GripperCommand, MapObject, PutCommand, TakeCommand
from services.robot import translate
from services.robot.bus import Request, reply
from sim.errors import CommandRejected
from sim.handling import put_tasks, take_tasks
from sim.simulation import Simulation

log = logging.getLogger("apprentice.robot")

#: The commands this module adds to the robot's queryables, by name.
COMMAND_TYPES: dict[str, type] = {"take": TakeCommand, "put": PutCommand}

#: Refusals are logged once per kind, then at most every 10 s with a count (a flood of
#: 10,000 takes once logged 10,000 lines).
REFUSALS = Throttle(log)

# Immediate closes waiting for their paddles, per simulation.
_closing: weakref.WeakKeyDictionary[Simulation, list[Request]] = weakref.WeakKeyDictionary()


def handle(sim: Simulation, request: Request) -> bool:
    """Carry out ``request`` if it is one of this module's; True when it was."""
    command = request.command
    if isinstance(command, GripperCommand) and command.action == "close" and not command.queued:
        try:
            translate.command(sim, command)
        except translate.REFUSALS as exc:
            reply(request, CommandReply(accepted=False, reason=str(exc)))
            return True
        _closing.setdefault(sim, []).append(request)
        return True
    if not isinstance(command, TakeCommand | PutCommand):
        return False
    try:
        answer = take(sim, command) if isinstance(command, TakeCommand) else put(sim, command)
        log.info("accepted %s: %s", type(command).__name__, answer.reason)
    except translate.REFUSALS as exc:
        answer = CommandReply(accepted=False, reason=str(exc))
        name = type(command).__name__
        REFUSALS.warn(f"refused/{name}", f"refused {name}: {exc}", level=logging.INFO)
    reply(request, answer)
    return True


def settle(sim: Simulation) -> None:
    """Answer the closes whose paddles have stopped moving: what they caught, or nothing."""
    waiting = _closing.get(sim)
    if not waiting or sim.gripper.busy:
        return
    held = sim.gripper.holding
    for request in waiting:
        if held is not None:
            reply(request, CommandReply(accepted=True, reason=f"holding {box_name(held)}"))
        else:
            reason = (
                "the gripper closed on nothing: no box was between the paddles (a box must "
                "stand 0.34 m ahead of the axle; 'take' drives there for you)"
            )
            reply(request, CommandReply(accepted=False, reason=reason))
    waiting.clear()


def abandon(sim: Simulation) -> None:
    """Answer every close still waiting (the service is stopping)."""
    for request in _closing.pop(sim, []):
        reply(request, CommandReply(accepted=False, reason="the robot service is stopping"))


def _boxes(sim: Simulation) -> dict[str, tuple[float, float]]:
    return {name: (x, y) for name, (x, y, _) in sim.object_positions().items()}


def _map_objects(sim: Simulation) -> list[MapObject]:
    """The world's boxes as the map names them (a box is looked up by its map name)."""
    return [translate.wire_box(b) for b in sim.world.objects]


def take(sim: Simulation, command: TakeCommand) -> CommandReply:
    """Plan and queue a take of ``command.box``; raise CommandRejected saying why not."""
    boxes = _boxes(sim)
    box = find_box(command.box, _map_objects(sim)).object_id
    name = box_name(box)
    held = sim.gripper.holding
    if held == box:
        raise CommandRejected(f"already holding {name}")
    if held is not None:
        raise CommandRejected(f"already holding {box_name(held)}: put it down first")
    x, y, _ = sim.pose_tuple()
    gripper = sim.gripper.status()
    others = [xy for other, xy in boxes.items() if other != box]
    tasks = take_tasks(
        sim.planner,
        (x, y),
        box,
        boxes[box],
        paddles_open=gripper.open,
        raised=gripper.raised,
        avoid=others,
    )
    sim.navigator.start_job("take", box, tasks)
    return CommandReply(accepted=True, reason=f"taking {name}")


def put(sim: Simulation, command: PutCommand) -> CommandReply:
    """Plan and queue a put of the held box; raise CommandRejected saying why not."""
    held = sim.gripper.holding
    if held is None:
        raise CommandRejected("not holding a box: take one first")
    boxes = _boxes(sim)
    x, y, _ = sim.pose_tuple()
    target: str | None = None
    beside: Any = None
    if command.beside is not None:
        target = find_box(command.beside, _map_objects(sim)).object_id
        if target == held:
            raise CommandRejected(f"{box_name(held)} is the box being carried: name another")
        beside, label = boxes[target], box_name(target)
    elif command.at is not None:
        label = f"({command.at.x:.2f}, {command.at.y:.2f})"
    else:
        raise CommandRejected("put needs 'beside' (a box's name) or 'at' (a map point)")
    others = [xy for other, xy in boxes.items() if other not in (held, target)]
    at = (command.at.x, command.at.y) if command.at is not None else None
    tasks, spot = put_tasks(sim.planner, (x, y), beside=beside, at=at, avoid=others, label=label)
    sim.navigator.start_job("put", held, tasks, target=target)
    where = f"beside {label}" if target else f"at {label}"
    return CommandReply(
        accepted=True, reason=f"putting {box_name(held)} {where} ({spot[0]:.2f}, {spot[1]:.2f})"
    )
