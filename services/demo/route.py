"""A scenario's script as robot commands, and what the camera sees along it, in-process.

:func:`script_commands` turns a script into the commands the teacher queues (the same
list goes over Zenoh and, translated by :mod:`services.robot.translate`, into
:class:`sim.simulation.Simulation`). :func:`visibility`
drives the script in a ``Simulation`` (no bus) and records, at the 10 Hz sensor ticks,
which boxes the camera reports: what a route designer checks a pick-and-place script
against (which boxes are in view when, and the moments with two in view).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from itertools import pairwise
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from services.demo.teacher import TruthEvent
    from sim.sensors import CameraNoise
    from sim.simulation import Simulation

from protocol.errors import ApprenticeError
from protocol.messages import GripperCommand, Point, WaitCommand, WaypointsCommand
from services.demo.scenarios import Goto, Grip, Scenario, Toward, Wait, Where

#: Sensor ticks of the robot service, s (state, detections and scan at each).
TICK = 0.1

Command = WaypointsCommand | GripperCommand | WaitCommand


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


def script_commands(scenario: Scenario, places: Mapping[str, Point]) -> list[Command]:
    """The commands that queue ``scenario``'s whole script (consecutive Gotos merged)."""
    batches: list[Command] = []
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
    from services.robot.translate import sim_errors, wire_places
    from sim.worlds import load

    with sim_errors():
        world = load(scenario.world, **dict(scenario.world_params))
    extra = {name: Point(x=x, y=y) for name, (x, y) in scenario.places.items()}
    return {**wire_places(world), **extra}


def camera_noise(scenario: Scenario) -> CameraNoise:
    """The scenario's camera noise model."""
    from sim.sensors import CameraNoise

    s = scenario.sensors
    return CameraNoise(s.camera_noise, s.camera_miss, s.camera_dropout, s.camera_dropout_ticks)


@dataclass(frozen=True)
class View:
    """From sim time ``t`` on, the camera reports exactly the boxes ``objects``."""

    t: float
    objects: tuple[str, ...]


def _scripted(scenario: Scenario, seed: int, places: dict[str, Point]) -> Simulation:
    """A ``Simulation`` of the scenario's world, start and sensors with its whole script
    queued (paused, queued, resumed, as the scripted teacher does)."""
    from services.robot.translate import sim_command, sim_errors
    from sim.simulation import Simulation
    from sim.types import Pause, Pose
    from sim.worlds import load

    with sim_errors():  # a bad world parameter or a refused command, as the project's error
        world = load(scenario.world, **dict(scenario.world_params))
        if scenario.start is not None:
            world = dataclasses.replace(world, start=Pose(*scenario.start))
        sim = Simulation(
            world,
            seed=seed,
            cruise=scenario.speed,
            laser_noise=scenario.sensors.laser_noise,
            camera_noise=camera_noise(scenario),
        )
        sim.command(Pause(paused=True))
        for command in script_commands(scenario, places):
            sim.command(sim_command(command))
        sim.command(Pause(paused=False))
    return sim


def visibility(scenario: Scenario, seed: int = 0, timeout: float = 300.0) -> list[View]:
    """Drive ``scenario`` in-process and return each change of the set of boxes in view.

    The first entry is the view at the first tick; the last is a view ending the run
    (``objects`` as at the end, ``t`` the last tick), so spans are consecutive entries.
    """
    sim = _scripted(scenario, seed, scenario_places(scenario))
    periods = round(TICK / 0.025)
    views: list[View] = []
    end = timeout
    while True:
        sim.step(periods)
        seen = tuple(sorted(d.object_id for d in sim.detections()))
        if not views or views[-1].objects != seen:
            views.append(View(sim.t, seen))
        if not sim.busy:
            break
        if sim.t > end:
            raise ApprenticeError(
                f"scenario {scenario.name!r} still busy after {timeout:g} s of sim time"
            )
    views.append(View(sim.t, views[-1].objects))
    return views


@dataclass
class DryRun:
    """What driving a scenario in-process gave: truth events, path, the end, warnings."""

    truth: list[TruthEvent]
    path: list[tuple[float, float, float, float]]
    t_end: float
    warnings: list[str]


def dry_run(scenario: Scenario, seed: int = 0, timeout: float = 900.0) -> DryRun:
    """Drive ``scenario`` in a ``Simulation`` (no bus) and fire its truth triggers.

    The same rule as the teacher (:class:`services.demo.teacher._Truth`) on the 20 Hz
    states: what a route designer checks a new scenario file with before recording it.
    """
    from services.demo.teacher import _Truth
    from services.robot.translate import state_message

    scenario.check()
    places = scenario_places(scenario)
    truth = _Truth(scenario, 0, places)
    sim = _scripted(scenario, seed, places)
    path: list[tuple[float, float, float, float]] = []
    warnings: list[str] = []
    periods = round(0.05 / 0.025)
    while sim.busy:
        sim.step(periods)
        state = state_message(sim, "r1")
        path.append((state.t, state.pose.x, state.pose.y, state.pose.theta))
        truth.feed(state)
        if state.nav == "blocked":
            warnings.append(
                f"blocked at t={state.t:.1f} at ({state.pose.x:.2f}, {state.pose.y:.2f})"
            )
            break
        if sim.t > timeout:
            warnings.append(f"still busy after {timeout:g} s of sim time")
            break
    if sim.navigator.tasks_done < scenario.task_count():
        warnings.append(
            f"only {sim.navigator.tasks_done} of {scenario.task_count()} tasks were done"
        )
    if truth.next < len(scenario.parts):
        warnings.append(f"part {scenario.parts[truth.next].label!r} never began")
    return DryRun(truth.events, path, sim.t, warnings)


def double_views(views: list[View]) -> list[tuple[float, float, tuple[str, ...]]]:
    """The spans ``(start, end, objects)`` during which two or more boxes are in view."""
    return [(a.t, b.t, a.objects) for a, b in pairwise(views) if len(a.objects) > 1]
