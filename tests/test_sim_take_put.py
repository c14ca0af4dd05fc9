"""Take, put, a waypoint's final heading and a close that misses, in the simulation.

Each runs the real MuJoCo robot in-process (no Zenoh) through ``services.robot.tasks``,
the code the robot service calls; the bus side is in test_robot_take_put.py.
"""

from __future__ import annotations

import math

import pytest

from protocol import messages as wire
from protocol.errors import ApprenticeError
from protocol.messages import PutCommand, TakeCommand
from services.robot.tasks import put, take
from sim.errors import CommandRejected
from sim.handling import PUT_GAP
from sim.simulation import Simulation
from sim.types import Grip, Point, Stop, Waypoints
from sim.worlds import load


@pytest.fixture(scope="module")
def world():  # type: ignore[no-untyped-def]
    return load("pick-and-place")


def test_take_then_put_beside_the_other_box_of_its_color(world) -> None:  # type: ignore[no-untyped-def]
    sim = Simulation(world, seed=0)
    answer = take(sim, TakeCommand(box="object.blue.2"))
    assert answer.accepted and "object.blue.2" in answer.reason
    assert sim.status().job.phase == "driving"  # type: ignore[union-attr]
    assert sim.run_until_idle(120.0)
    status = sim.status().job
    assert status is not None and (status.kind, status.box, status.phase) == (
        "take",
        "blue-2",
        "done",
    )
    assert sim.gripper.holding == "blue-2" and sim.gripper.status().raised
    answer = put(sim, PutCommand(beside="blue-1"))  # the object id works too
    assert answer.accepted
    assert sim.run_until_idle(120.0)
    status = sim.status().job
    assert status is not None and status.phase == "done" and status.target == "blue-1"
    assert sim.gripper.holding is None
    positions = sim.object_positions()
    gap = math.dist(positions["blue-2"][:2], positions["blue-1"][:2])
    assert gap == pytest.approx(PUT_GAP, abs=0.08)  # beside it, not on it, not far
    x, y, _ = sim.pose_tuple()  # backed out: the robot no longer has the box in its paddles
    assert math.dist((x, y), positions["blue-2"][:2]) > 0.7


def test_take_from_any_side_faces_the_box_before_the_straight_approach(world) -> None:  # type: ignore[no-untyped-def]
    sim = Simulation(world, seed=1)
    sim.command(Waypoints("append", (Point(x=2.0, y=4.0),)))
    assert sim.run_until_idle(60.0)
    take(sim, TakeCommand(box="red.1"))  # the box is south of the robot now
    phases: list[str] = []
    while sim.busy:
        sim.step()
        status = sim.status().job
        assert status is not None
        if not phases or phases[-1] != status.phase:
            phases.append(status.phase)
            if status.phase == "approaching":  # facing the box when the approach starts
                x, y, theta = sim.pose_tuple()
                bearing = math.atan2(2.4 - y, 2.0 - x)
                assert abs(math.remainder(bearing - theta, 2 * math.pi)) < math.radians(3)
    assert phases == ["driving", "turning", "approaching", "gripping", "done"]
    assert sim.gripper.holding == "red-1"


def test_bad_takes_and_puts_are_refused_with_the_reason(world) -> None:  # type: ignore[no-untyped-def]
    sim = Simulation(world, seed=0)
    with pytest.raises(CommandRejected, match="not holding a box"):
        put(sim, PutCommand(beside="red-2"))
    with pytest.raises(ApprenticeError, match=r"expected one of object\.red\.1, object\.red\.2"):
        take(sim, TakeCommand(box="green.1"))
    take(sim, TakeCommand(box="red-1"))
    assert sim.run_until_idle(120.0)
    with pytest.raises(CommandRejected, match=r"already holding object\.red\.1"):
        take(sim, TakeCommand(box="blue-1"))
    with pytest.raises(CommandRejected, match="being carried"):
        put(sim, PutCommand(beside="object.red.1"))
    with pytest.raises(CommandRejected, match="needs 'beside'"):
        put(sim, PutCommand())


def test_a_close_that_misses_fails_the_take_and_says_so(world) -> None:  # type: ignore[no-untyped-def]
    sim = Simulation(world, seed=0)
    take(sim, TakeCommand(box="red-1"))
    while sim.status().job.phase != "approaching":  # type: ignore[union-attr]
        sim.step()
    # The box is moved away while the robot drives in: the paddles close on air.
    qpos = sim.model.jnt_qposadr[sim.model.body("red-1").jntadr[0]]
    sim.data.qpos[qpos + 1] -= 1.5  # 1.5 m south, off the approach line
    assert sim.run_until_idle(60.0)
    status = sim.status().job
    assert status is not None and status.phase == "failed"
    assert "caught nothing" in status.reason and "red-1" in status.reason
    assert sim.gripper.holding is None and not sim.gripper.status().raised  # no lift after


def test_stop_cancels_a_take(world) -> None:  # type: ignore[no-untyped-def]
    sim = Simulation(world, seed=0)
    take(sim, TakeCommand(box="red-1"))
    sim.advance(1.0)
    sim.command(Stop())
    status = sim.status().job
    assert status is not None and status.phase == "cancelled" and "stopped" in status.reason
    assert sim.run_until_idle(10.0) and sim.gripper.holding is None


def test_a_waypoint_with_a_final_heading_ends_facing_it(world) -> None:  # type: ignore[no-untyped-def]
    sim = Simulation(world, seed=0)
    sim.command(Waypoints("append", (Point(x=5.0, y=6.0),), heading=-1.2))
    assert sim.run_until_idle(60.0)
    x, y, theta = sim.pose_tuple()
    assert math.hypot(x - 5.0, y - 6.0) < 0.06
    assert abs(math.remainder(theta + 1.2, 2 * math.pi)) < math.radians(2)
    with pytest.raises(CommandRejected, match="finite"):
        sim.command(Waypoints("append", (Point(x=5.0, y=5.0),), heading=math.nan))


def test_put_at_a_point(world) -> None:  # type: ignore[no-untyped-def]
    sim = Simulation(world, seed=0)
    take(sim, TakeCommand(box="blue-1"))
    assert sim.run_until_idle(120.0)
    answer = put(sim, PutCommand(at=wire.Point(x=5.0, y=2.0)))
    assert answer.accepted and "(5.00, 2.00)" in answer.reason
    assert sim.run_until_idle(120.0)
    assert math.dist(sim.object_positions()["blue-1"][:2], (5.0, 2.0)) < 0.08


def test_gripper_close_command_still_closes(world) -> None:  # type: ignore[no-untyped-def]
    sim = Simulation(world, seed=0)
    sim.command(Grip(action="close"))
    assert sim.run_until_idle(5.0) and not sim.gripper.status().open
