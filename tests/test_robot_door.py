"""The robot service is the one door to the simulator: its worlds and in-process driving.

Nothing outside ``services/robot/`` (and ``sim/`` itself) imports ``sim``; what the other
rooms need of a world comes back as protocol types, and the robot geometry the mirror
needs travels as a protocol constant that equals the simulator's.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from test_sim_wire_free import forbidden_imports

from protocol.errors import ApprenticeError
from protocol.messages import GRASP_OFFSET, Point, Pose2D, WaypointsCommand, WorldLayout
from services.robot.scripted import ScriptedRobot, Setup
from services.robot.worlds import layout, world_names
from sim.robot import GRASP_OFFSET as SIM_GRASP_OFFSET

ROOT = Path(__file__).resolve().parents[1]


def sim_imports(source: str, filename: str) -> list[tuple[int, str]]:
    """``(line, module)`` of every import of ``sim`` in ``source`` (every form, as for the wire)."""
    return forbidden_imports(source, filename, ("sim",))


def test_only_the_robot_service_imports_the_simulator() -> None:
    rooms = [ROOT / "protocol", ROOT / "services", ROOT / "tui"]
    sources = [p for room in rooms for p in sorted(room.rglob("*.py"))]
    assert len(sources) > 100, "expected the project's modules"
    offences = [
        f"{path.relative_to(ROOT)}:{line}: imports {module}"
        for path in sources
        if ROOT / "services" / "robot" not in path.parents
        for line, module in sim_imports(path.read_text(), str(path))
    ]
    assert not offences, "only services/robot/ may import sim:\n" + "\n".join(offences)


def test_the_check_sees_a_sim_import_in_the_mirror() -> None:
    source = (ROOT / "services" / "mirror" / "scene.py").read_text()
    assert not sim_imports(source, "scene.py")
    assert sim_imports(source + "\nfrom sim.robot import GRASP_OFFSET\n", "scene.py")


def test_the_grasp_offset_on_the_protocol_side_is_the_robots() -> None:
    assert GRASP_OFFSET == SIM_GRASP_OFFSET


def test_a_world_layout_names_its_places_start_and_boxes() -> None:
    assert {"single-room", "multi-room", "pick-and-place"} <= set(world_names())
    world = layout("pick-and-place")
    assert isinstance(world, WorldLayout) and world.world == "pick-and-place"
    assert {o.object_id for o in world.objects} == {"red-1", "red-2", "blue-1", "blue-2"}
    assert all(isinstance(p, Point) for p in world.places.values())
    assert {"red-1", "blue-1"} <= set(world.places)


def test_an_unknown_world_or_parameter_is_the_projects_error() -> None:
    with pytest.raises(ApprenticeError, match="expected one of"):
        layout("nowhere")
    with pytest.raises(ApprenticeError, match="nope"):
        layout("single-room", {"nope": 1})


def test_a_scripted_robot_drives_its_commands_and_reports_states() -> None:
    world = layout("single-room")
    start = Pose2D(world.start.x, world.start.y, 0.0)
    goal = world.places["hallway-end"]
    robot = ScriptedRobot(
        Setup(world="single-room", start=start, seed=0),
        [WaypointsCommand(action="append", points=[goal])],
    )
    first = robot.state()
    assert (first.pose.x, first.pose.y) == pytest.approx((start.x, start.y), abs=1e-6)
    while robot.busy and robot.t < 60.0:
        robot.step(0.05)
    end = robot.state()
    assert robot.tasks_done == 1 and not robot.busy
    assert abs(end.pose.x - goal.x) < 0.3 and abs(end.pose.y - goal.y) < 0.3
    assert end.t == pytest.approx(robot.t)
