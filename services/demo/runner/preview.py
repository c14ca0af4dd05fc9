"""A scenario driven in-process (no bus): what the camera sees along it, and its truth.

:func:`visibility` drives the script in :class:`services.robot.scripted.ScriptedRobot`
and records, at the 10 Hz sensor ticks, which boxes the camera reports: what a route
designer checks a pick-and-place script against (which boxes are in view when, and the
moments with two in view). :func:`dry_run` fires the scenario's truth triggers on the
20 Hz states, as the teacher does live.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

from protocol.errors import ApprenticeError
from protocol.messages import Point, Pose2D
from services.demo.runner.script import scenario_places, script_commands
from services.demo.scenario.model import Scenario
from services.demo.truth import Truth, TruthEvent
from services.robot.scripted import Camera, ScriptedRobot, Setup

#: Sensor ticks of the robot service, s (state, detections and scan at each).
TICK = 0.1
#: State ticks of the robot service, s.
STATE_TICK = 0.05


def setup(scenario: Scenario, seed: int) -> Setup:
    """The in-process robot of ``scenario``: its world, start, speed and sensors."""
    s = scenario.sensors
    return Setup(
        world=scenario.world,
        params=scenario.world_params,
        start=Pose2D(*scenario.start) if scenario.start is not None else None,
        seed=seed,
        cruise=scenario.speed,
        laser_noise=s.laser_noise,
        camera=Camera(s.camera_noise, s.camera_miss, s.camera_dropout, s.camera_dropout_ticks),
    )


def _scripted(scenario: Scenario, seed: int, places: dict[str, Point]) -> ScriptedRobot:
    """The scenario's robot with its whole script queued."""
    return ScriptedRobot(setup(scenario, seed), script_commands(scenario, places))


@dataclass(frozen=True)
class View:
    """From sim time ``t`` on, the camera reports exactly the boxes ``objects``."""

    t: float
    objects: tuple[str, ...]


def visibility(scenario: Scenario, seed: int = 0, timeout: float = 300.0) -> list[View]:
    """Drive ``scenario`` in-process and return each change of the set of boxes in view.

    The first entry is the view at the first tick; the last is a view ending the run
    (``objects`` as at the end, ``t`` the last tick), so spans are consecutive entries.
    """
    sim = _scripted(scenario, seed, scenario_places(scenario))
    views: list[View] = []
    end = timeout
    while True:
        sim.step(TICK)
        seen = sim.in_view()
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
    """Drive ``scenario`` in-process (no bus) and fire its truth triggers.

    The same rule as the teacher (:class:`services.demo.truth.Truth`) on the 20 Hz
    states: what a route designer checks a new scenario file with before recording it.
    """
    scenario.check()
    places = scenario_places(scenario)
    truth = Truth(scenario, 0, places)
    sim = _scripted(scenario, seed, places)
    path: list[tuple[float, float, float, float]] = []
    warnings: list[str] = []
    while sim.busy:
        sim.step(STATE_TICK)
        state = sim.state()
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
    if sim.tasks_done < scenario.task_count():
        warnings.append(f"only {sim.tasks_done} of {scenario.task_count()} tasks were done")
    if truth.next < len(scenario.parts):
        warnings.append(f"part {scenario.parts[truth.next].label!r} never began")
    return DryRun(truth.events, path, sim.t, warnings)


def double_views(views: list[View]) -> list[tuple[float, float, tuple[str, ...]]]:
    """The spans ``(start, end, objects)`` during which two or more boxes are in view."""
    return [(a.t, b.t, a.objects) for a, b in pairwise(views) if len(a.objects) > 1]
