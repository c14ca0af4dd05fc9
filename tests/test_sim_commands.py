"""The task queue: append/replace/clear/stop, queued gripper actions, and every refusal.

A refused command raises CommandRejected saying why, and changes nothing: the robot
keeps running its current plan.
"""

from __future__ import annotations

import math

import pytest

from sim.errors import CommandRejected
from sim.robot import grasp_point
from sim.simulation import Simulation
from sim.types import Grip, Pause, Point, Pose, Stop, Waypoints
from sim.worlds import load
from sim.worlds.base import World, rect_room


def append(*points: tuple[float, float]) -> Waypoints:
    return Waypoints("append", tuple(Point(x, y) for x, y in points))


@pytest.fixture
def sim() -> Simulation:
    return Simulation(load("single-room"), seed=0)


def test_waypoints_are_driven_in_order_through_the_queue(sim: Simulation) -> None:
    sim.command(append((2.0, 1.8), (3.0, 2.0)))
    sim.command(append((3.5, 1.6)))
    state = sim.status()
    assert [(p.x, p.y) for p in state.waypoints] == [(2.0, 1.8), (3.0, 2.0), (3.5, 1.6)]
    assert state.tasks_pending == 3
    sim.step()
    assert sim.status().nav == "driving" and len(sim.status().path) >= 2
    assert sim.run_until_idle(60.0)
    state = sim.status()
    assert state.tasks_done == 3 and state.tasks_pending == 0 and state.waypoints == []
    assert math.hypot(state.pose.x - 3.5, state.pose.y - 1.6) < 0.05


def test_replace_clear_and_stop(sim: Simulation) -> None:
    sim.command(append((4.0, 1.8)))
    sim.advance(2.0)
    sim.command(Waypoints("replace", (Point(1.5, 1.8),)))
    assert [(p.x, p.y) for p in sim.status().waypoints] == [(1.5, 1.8)]
    assert sim.run_until_idle(30.0)
    assert abs(sim.pose().x - 1.5) < 0.05
    sim.command(append((4.0, 1.8)))
    sim.advance(2.0)
    sim.command(Waypoints("clear"))
    assert sim.status().tasks_pending == 0
    assert sim.run_until_idle(5.0)  # brakes to a standstill short of the goal
    assert sim.pose().x < 3.5 and abs(sim.velocity()[0]) < 0.02
    sim.command(append((4.0, 1.8)))
    sim.advance(2.0)
    sim.command(Stop())
    assert sim.status().tasks_pending == 0
    assert sim.run_until_idle(5.0)


def test_queued_gripper_action_runs_after_the_waypoints_before_it() -> None:
    world = load("pick-and-place")
    sim = Simulation(world)
    box = world.places["red-1"]
    pre = (box.x + 1.0, box.y)
    sim.command(append(pre, grasp_point(box.x, box.y, *pre)))
    sim.command(Grip(action="close", queued=True))
    sim.command(append((5.0, 3.0)))
    assert sim.status().tasks_pending == 4
    while sim.status().tasks_done < 2:  # still driving: the paddles stay open
        assert sim.status().gripper.open
        sim.step()
    assert sim.run_until_idle(60.0)
    state = sim.status()
    assert state.tasks_done == 4 and state.gripper.holding == "red-1"
    assert math.hypot(state.pose.x - 5.0, state.pose.y - 3.0) < 0.05


def test_a_short_leg_behind_is_driven_backwards_then_the_route_goes_on(sim: Simulation) -> None:
    sim.command(append((3.0, 1.8)))
    assert sim.run_until_idle(30.0)
    sim.command(append((2.4, 1.8), (3.5, 2.0)))  # back off 0.6 m, then forwards again
    headings, speeds = [], []
    while sim.status().tasks_done < 2:
        sim.step()
        headings.append(sim.pose_tuple()[2])
        speeds.append(sim.velocity()[0])
    assert abs(sim.pose().x - 2.4) < 0.06 and abs(sim.pose().y - 1.8) < 0.06
    assert min(speeds) < -0.2 and max(abs(h) for h in headings) < 0.05  # reversed, no turn
    assert sim.run_until_idle(30.0)
    assert abs(sim.pose().x - 3.5) < 0.05  # and the next waypoint is driven as usual


def test_an_immediate_gripper_action_runs_while_driving(sim: Simulation) -> None:
    sim.command(append((4.0, 1.8)))
    sim.advance(1.0)
    sim.command(Grip(action="lift"))
    assert sim.status().gripper.raised and sim.status().nav == "driving"


def assert_refused_and_unchanged(sim: Simulation, command: object, match: str) -> None:
    before = sim.status()
    with pytest.raises(CommandRejected, match=match):
        sim.command(command)  # type: ignore[arg-type]
    after = sim.status()
    assert after.waypoints == before.waypoints and after.tasks_pending == before.tasks_pending
    assert after.gripper == before.gripper


def test_bad_waypoints_are_refused_and_the_plan_keeps_running(sim: Simulation) -> None:
    sim.command(append((4.0, 1.8)))
    sim.advance(1.0)
    ob = sim.world.places["obstacle"]
    cases = [
        (append((30.0, 1.0)), r"outside the map: expected x in \[-0.05, 12.55\]"),
        (append((2.0, -3.0)), "outside the map"),
        (append((2.0, 1.0)), "inside a wall or obstacle"),
        (append((ob.x, ob.y)), "inside a wall or obstacle"),
        (append((ob.x + 0.55, ob.y)), "0.20 m from a wall or obstacle.*0.45 m of clearance"),
        (
            append((5.0, 5.0), (float("nan"), 1.0)),
            "waypoint 2 has a coordinate that is not a finite",
        ),
        (Waypoints("append"), "needs at least one point"),
        (Waypoints("replace"), "needs at least one point.*clear"),
    ]
    for command, match in cases:
        assert_refused_and_unchanged(sim, command, match)
    # A refused replace keeps the old plan too.
    assert_refused_and_unchanged(sim, Waypoints("replace", (Point(99.0, 0.0),)), "outside the map")
    assert sim.run_until_idle(30.0)
    assert abs(sim.pose().x - 4.0) < 0.05 and sim.status().tasks_done == 1


def test_an_unreachable_goal_is_refused() -> None:
    # A closed 2 x 2 m room inside a 10 x 10 m one: its inside is free but walled off.
    walls = (*rect_room(0.0, 0.0, 10.0, 10.0), *rect_room(6.0, 6.0, 8.0, 8.0))
    world = World(name="test-closed", walls=tuple(walls), start=Pose(2.0, 2.0, 0.0))
    sim = Simulation(world)
    assert_refused_and_unchanged(sim, append((7.0, 7.0)), "no path to waypoint 1.*walled off")
    # The second point of a command is planned from the first.
    assert_refused_and_unchanged(sim, append((4.0, 4.0), (7.0, 7.0)), "waypoint 2")
    sim.command(append((4.0, 4.0)))  # a reachable one still works


def test_gripper_refusals(sim: Simulation) -> None:
    world = load("pick-and-place")
    psim = Simulation(world)
    box = world.places["red-1"]
    pre = (box.x + 1.0, box.y)
    psim.command(append(pre, grasp_point(box.x, box.y, *pre)))
    psim.command(Grip(action="close", queued=True))
    assert_refused_and_unchanged(
        psim, Grip(action="close", queued=True), "will still be closed.*open first"
    )
    assert psim.run_until_idle(60.0)
    assert psim.status().gripper.holding == "red-1"
    assert_refused_and_unchanged(psim, Grip(action="close"), "already holding red-1")
    assert_refused_and_unchanged(psim, Grip(action="close", queued=True), "holding red-1")
    psim.command(Grip(action="open", queued=True))
    psim.command(Grip(action="close", queued=True))  # fine after an open


def test_a_paused_robot_holds_still_and_has_no_work_until_resumed(sim: Simulation) -> None:
    start = sim.pose()
    sim.command(Pause(paused=True))
    sim.command(append((2.0, 1.8)))
    sim.command(Grip(action="close", queued=True))
    assert not sim.busy  # queued work waits: under --max-speed sim time stands still
    sim.advance(2.0)
    state = sim.status()
    assert state.paused and state.tasks_pending == 2 and state.tasks_done == 0
    assert math.hypot(state.pose.x - start.x, state.pose.y - start.y) < 0.01
    sim.command(Pause(paused=False))
    assert sim.busy
    assert sim.run_until_idle(60.0)
    state = sim.status()
    assert not state.paused and state.tasks_done == 2
    assert math.hypot(state.pose.x - 2.0, state.pose.y - 1.8) < 0.05
    assert not state.gripper.open


def test_pausing_mid_drive_brakes_and_resuming_goes_on(sim: Simulation) -> None:
    sim.command(append((3.5, 1.6)))
    sim.advance(1.5)
    sim.command(Pause(paused=True))
    sim.advance(1.0)  # time to brake
    held = sim.pose()
    sim.advance(1.0)
    assert math.hypot(sim.pose().x - held.x, sim.pose().y - held.y) < 0.01
    assert not sim.busy
    sim.command(Pause(paused=False))
    assert sim.run_until_idle(60.0)
    assert math.hypot(sim.pose().x - 3.5, sim.pose().y - 1.6) < 0.05
