"""Ground-truth triggers (region, task, box in view), waits and a route that doubles back."""

from __future__ import annotations

import math

from protocol.messages import GripperState, Point, Pose2D, RobotState
from services.demo.runner import preview
from services.demo.scenario.model import Done, Enters, Goto, Part, Scenario, Sees, Wait
from services.demo.truth import Truth
from sim import types as st
from sim.navigation import PASS_RADIUS
from sim.simulation import Simulation
from sim.worlds import load


def _state(t: float, x: float, y: float, theta: float, done: int) -> RobotState:
    return RobotState(
        robot="r1",
        t=t,
        pose=Pose2D(x, y, theta),
        v=0.0,
        omega=0.0,
        gripper=GripperState(),
        tasks_done=done,
    )


def _scenario(parts: tuple[Part, ...], script: tuple[Goto | Wait, ...] = ()) -> Scenario:
    return Scenario(
        name="t",
        world="pick-and-place",
        features=("object.red.1",),
        script=script or (Goto(((1.0, 1.0),), name="a"), Goto(((2.0, 1.0),), name="b")),
        parts=parts,
        description="",
        expected="",
    )


def test_sees_fires_when_the_box_enters_range_and_field_of_view() -> None:
    box = Point(5.0, 0.0)
    scenario = _scenario((Part("search"), Part("approach", Sees("red-1", after="a"))))
    truth = Truth(scenario, base_tasks=0, places={"red-1": box})
    feed = [
        (1.0, 0.0, 0.0, 0.0, 1),  # 5 m away, straight ahead: out of range
        (2.0, 1.5, 0.0, math.pi / 2, 1),  # 3.5 m but facing north: out of view
        (3.0, 1.5, 0.0, math.radians(29.0), 0),  # in view, but step "a" not done yet
        (4.0, 1.5, 0.0, math.radians(29.0), 1),  # in view (29 < 30 degrees), after "a"
    ]
    for t, x, y, theta, done in feed:
        truth.feed(_state(t, x, y, theta, done))
    assert [(e.t, e.after, e.trigger, e.dont_care) for e in truth.events] == [
        (4.0, "approach", "red-1 in view", False)
    ]


def test_region_task_and_dont_care_events_in_order() -> None:
    scenario = _scenario(
        (Part("corridor"), Part("wall", Enters(xmin=1.5)), Part("wall", Done("b")))
    )
    truth = Truth(scenario, base_tasks=5)
    for t, x, done in [(0.0, 0.0, 5), (1.0, 1.0, 6), (2.0, 1.6, 6), (3.0, 2.0, 7)]:
        truth.feed(_state(t, x, 1.0, 0.0, done))
    assert [(e.t, e.before, e.after, e.dont_care) for e in truth.events] == [
        (2.0, "corridor", "wall", False),
        (3.0, "wall", "wall", True),
    ]


def test_dry_run_fires_every_builtin_trigger_kind_in_the_simulation() -> None:
    scenario = Scenario(
        name="see-red",
        world="pick-and-place",
        features=("object.red.1",),
        # Start facing north (no box in view), turn west towards red-1 (2, 2.4), wait.
        script=(Goto(((4.2, 4.6),), name="north"), Goto(((3.2, 3.4),), name="west"), Wait(5.0)),
        parts=(
            Part("search"),
            Part("approach", Sees("red-1", after="north")),
            Part("approach", Done("west")),
        ),
        description="",
        expected="",
        start=(4.2, 4.0, math.pi / 2),
    )
    run = preview.dry_run(scenario)
    assert not run.warnings, run.warnings
    seen, corner = run.truth
    assert seen.after == "approach" and not seen.dont_care
    assert corner.dont_care and corner.t > seen.t
    # The wait held the robot still for 5 s of sim time after the last waypoint.
    assert run.t_end >= corner.t + 5.0
    x, y = run.path[-1][1:3]
    assert math.hypot(x - 3.2, y - 3.4) < 0.1


def test_a_waypoint_where_the_route_doubles_back_is_reached_and_counted_done() -> None:
    sim = Simulation(load("single-room"), seed=0)  # in the hallway at (0.7, 1.8), facing east
    sim.command(st.Waypoints("append", (st.Point(3.8, 1.8), st.Point(1.0, 1.8))))
    closest, done_at = math.inf, None
    while sim.busy and sim.t < 60.0:
        sim.step()
        x, y, _ = sim.pose_tuple()
        closest = min(closest, math.hypot(x - 3.8, y - 1.8))
        if done_at is None and sim.navigator.tasks_done >= 1:
            done_at = (sim.t, x)
    # It drives up to the turning point (it used to turn 0.37 m short, outside the pass
    # radius, and the waypoint only counted done when the whole route ended).
    assert closest < 0.05 < PASS_RADIUS
    assert done_at is not None and done_at[1] > 3.5, done_at
    assert sim.navigator.tasks_done == 2 and not sim.busy


def test_a_queued_wait_holds_still_then_the_queue_goes_on() -> None:
    sim = Simulation(load("single-room"), seed=0)
    sim.command(st.Waypoints("append", (st.Point(2.0, 1.8),)))
    sim.command(st.Wait(seconds=10.0))
    sim.command(st.Waypoints("append", (st.Point(3.0, 1.8),)))
    while sim.navigator.tasks_done < 1:
        sim.step()
    arrived = sim.t
    while sim.navigator.tasks_done < 2:
        sim.step()
        assert abs(sim.pose_tuple()[0] - 2.0) < 0.05  # standing still, and busy
        assert sim.busy
    assert sim.t >= arrived + 10.0
    assert sim.run_until_idle(30.0) and abs(sim.pose_tuple()[0] - 3.0) < 0.05
