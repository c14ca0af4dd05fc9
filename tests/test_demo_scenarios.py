"""The scenarios as data: consistent, drivable in their worlds, and the teacher's truth rule."""

from __future__ import annotations

import pytest

from protocol.errors import ApprenticeError
from protocol.messages import GripperState, Point, Pose2D, RobotState
from services.demo.runner.script import resolve
from services.demo.scenario import builtin
from services.demo.scenario.model import Done, Enters, Goto, Grip, Part, Scenario
from services.demo.truth import Truth
from sim.geometry import Clearance
from sim.planner import MARGIN
from sim.robot import RADIUS
from sim.worlds import load


@pytest.mark.parametrize("name", list(builtin.SCENARIOS))
def test_every_waypoint_is_drivable(name: str) -> None:
    scenario = builtin.get(name)
    scenario.check()
    world = load(scenario.world)
    clearance = Clearance(world.walls, world.obstacles)
    for step in scenario.script:
        if isinstance(step, Goto):
            for where in step.points:
                p = resolve(where, world.places)
                assert clearance.at(p.x, p.y) >= RADIUS + MARGIN, (name, where)
    assert set(scenario.features) and len(scenario.parts) >= 2


def test_unknown_scenario_lists_the_valid_ones() -> None:
    with pytest.raises(ApprenticeError, match="expected one of clockwise"):
        builtin.get("nope")


def test_check_refuses_a_trigger_naming_no_step() -> None:
    bad = Scenario(
        name="bad",
        world="single-room",
        features=("wall.left",),
        script=(Goto(((1.0, 1.8),), name="a"),),
        parts=(Part("x"), Part("y", Done("missing"))),
        description="",
        expected="",
    )
    with pytest.raises(ApprenticeError, match="waits for step 'missing'"):
        bad.check()


def _state(t: float, x: float, done: int) -> RobotState:
    return RobotState(
        robot="r1",
        t=t,
        pose=Pose2D(x, 0.0, 0.0),
        v=0.0,
        omega=0.0,
        gripper=GripperState(),
        tasks_done=done,
    )


def test_truth_fires_triggers_in_order_from_states() -> None:
    scenario = Scenario(
        name="t",
        world="single-room",
        features=("wall.left",),
        script=(Goto(((1.0, 0.0), (2.0, 0.0)), name="drive"), Grip("close", name="grab")),
        parts=(Part("a"), Part("b", Enters(xmin=1.5)), Part("c", Done("grab"))),
        description="",
        expected="",
    )
    assert scenario.step_task_ends() == {"drive": 2, "grab": 3} and scenario.task_count() == 3
    truth = Truth(scenario, base_tasks=10)
    # The grab completes (task 13) only after x passes 1.5; a later trigger never fires early.
    for t, x, done in [
        (0.0, 0.0, 10),
        (1.0, 1.4, 11),
        (1.5, 1.6, 11),
        (2.0, 2.0, 12),
        (3.0, 2.0, 13),
    ]:
        truth.feed(_state(t, x, done))
    assert [(e.t, e.before, e.after) for e in truth.events] == [(1.5, "a", "b"), (3.0, "b", "c")]


def test_resolve_names_and_coordinates() -> None:
    places = {"door": Point(1.0, 2.0)}
    assert resolve("door", places) == Point(1.0, 2.0)
    assert resolve((3, 4), places) == Point(3.0, 4.0)
    with pytest.raises(ApprenticeError, match="expected one of door"):
        resolve("window", places)
