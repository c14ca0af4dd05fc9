"""Teaching without surprises, in the real simulation: boxes are kept clear of, pushes told.

A waypoint on a box is refused naming the box; a route through one is re-planned around
it (the box stays where it was: ground truth from MuJoCo); a box the robot drags without
holding it is reported, and a take (the box held) is not.
"""

from __future__ import annotations

import math

import pytest

from protocol.messages import BoxMoved, TakeCommand
from services.robot.contact import pushes
from services.robot.tasks import take
from sim.contact import ContactWatch
from sim.errors import CommandRejected
from sim.navigation import WaypointTask
from sim.simulation import CONTROL_PERIOD, Simulation
from sim.types import Grip, Point, Waypoints
from sim.worlds import load
from sim.worlds.base import World


@pytest.fixture(scope="module")
def world() -> World:
    return load("pick-and-place")  # red-1 at (2.0, 2.4); the robot starts at (5.2, 4.0)


def _run(
    sim: Simulation, watch: ContactWatch, seconds: float, *, until_idle: bool
) -> list[BoxMoved]:
    """Step ``sim`` (until idle, or for ``seconds``), the pushes seen on 10 Hz ticks."""
    reports: list[BoxMoved] = []
    for _ in range(int(seconds / CONTROL_PERIOD)):
        if until_idle and not sim.busy:
            break
        sim.step()
        if sim.ticks % 4 == 0:
            reports += pushes(sim, watch, "r1")
    return reports


def _box(sim: Simulation, name: str) -> tuple[float, float]:
    x, y, _ = sim.object_positions()[name]
    return x, y


def test_a_waypoint_on_a_box_is_refused_naming_the_box(world: World) -> None:
    sim = Simulation(world, seed=0)
    with pytest.raises(CommandRejected, match=r"waypoint 1 \(2\.05, 2\.40\) is on object\.red\.1"):
        sim.command(Waypoints("append", (Point(2.05, 2.4),)))
    assert not sim.navigator.queue  # refused as a whole: nothing queued
    # Where a grasp stops (0.34 m short of the centre, straight on) is allowed.
    sim.command(Waypoints("append", (Point(2.9, 2.4), Point(2.34, 2.4))))
    assert sim.navigator.pending_waypoints == 2


def test_a_route_through_a_box_is_planned_around_it(world: World) -> None:
    sim = Simulation(world, seed=0)
    before = _box(sim, "red-1")
    sim.command(Waypoints("append", (Point(3.2, 2.4), Point(0.9, 2.4))))
    leg = sim.navigator.queue[1]
    assert isinstance(leg, WaypointTask) and leg.detour  # straight, it would run over red-1
    reports = _run(sim, ContactWatch(), 120, until_idle=True)
    assert not sim.busy
    x, y, _ = sim.pose_tuple()
    assert math.dist((x, y), (0.9, 2.4)) < 0.15
    assert math.dist(_box(sim, "red-1"), before) < 0.02  # untouched
    assert reports == []


def test_a_route_queued_after_a_gripper_action_is_cleared_when_it_starts(world: World) -> None:
    sim = Simulation(world, seed=0)
    before = _box(sim, "red-1")
    sim.command(Waypoints("append", (Point(3.2, 2.4),)))
    sim.command(Grip("lower", queued=True))  # the boxes may move before what follows
    sim.command(Waypoints("append", (Point(0.9, 2.4),)))  # not checked now: straight through
    leg = sim.navigator.queue[-1]
    assert isinstance(leg, WaypointTask) and not leg.detour
    reports = _run(sim, ContactWatch(), 120, until_idle=True)
    assert leg.detour  # re-planned around red-1 when its route started
    x, y, _ = sim.pose_tuple()
    assert math.dist((x, y), (0.9, 2.4)) < 0.15
    assert math.dist(_box(sim, "red-1"), before) < 0.02 and reports == []


def test_dragging_a_box_by_contact_is_reported_and_a_take_is_not(world: World) -> None:
    sim = Simulation(world, seed=0)
    watch = ContactWatch()
    sim.command(Waypoints("append", (Point(2.9, 2.4),), heading=math.pi))
    assert sim.run_until_idle(60.0)
    start = _box(sim, "red-1")
    assert pushes(sim, watch, "r1") == []
    # Drive west, straight through red-1 (the velocity command's way in, which no
    # planner checks), for 4 s at 0.4 m/s; then stand still.
    sim.override = lambda t, t0=sim.t: (0.4, 0.0) if t < t0 + 4.0 else None
    reports = _run(sim, watch, 6.0, until_idle=False)
    moved = math.dist(_box(sim, "red-1"), start)
    assert moved > 0.5  # ground truth: MuJoCo moved the box
    assert reports and {r.object_id for r in reports} == {"red-1"}
    assert sum(r.distance for r in reports) == pytest.approx(moved, abs=0.05)
    assert reports[-1].end.x == pytest.approx(_box(sim, "red-1")[0], abs=0.02)
    assert "object.red.1 pushed" in reports[0].message and "not held" in reports[0].message
    # A take holds its box: carrying it is no push.
    sim = Simulation(world, seed=0)
    assert take(sim, TakeCommand(box="object.blue.2")).accepted
    taken = _run(sim, ContactWatch(), 120, until_idle=True)
    assert sim.gripper.holding == "blue-2" and taken == []


def test_contact_watch_tells_pushes_from_jitter_and_carrying() -> None:
    watch = ContactWatch()
    t = 0.0

    def at(x: float, holding: str | None = None) -> list[float]:
        nonlocal t
        t += 0.1
        return [p.distance for p in watch.update(t, {"red-1": (x, 2.0)}, holding)]

    assert at(1.0) == [] and at(1.003) == [] and at(1.05) == []  # jitter, a nudge
    assert [at(1.0 + 0.1 * k, holding="red-1") for k in range(10)] == [[]] * 10  # carried
    assert at(1.9) == []  # put down there: its new rest
    pushed = [d for k in range(1, 23) for d in at(1.9 - 0.02 * k)]  # 0.44 m in 2.2 s
    rest = [d for _ in range(10) for d in at(1.46)]
    assert len(pushed) == 1  # one a second while it goes on (1.7 s past the 0.10 m)
    assert sum(pushed + rest) == pytest.approx(0.44, abs=1e-6) and len(rest) == 1
    assert [d for _ in range(10) for d in at(1.46)] == []  # at rest: told once
