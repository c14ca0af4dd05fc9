"""The robot service's translation between the sim's plain types and the wire.

Every type round-trips both ways (sim -> wire -> sim and wire -> sim -> wire), the
reports of a real running simulation survive the wire (encode, decode, back to sim), and
each pair of types has the same fields, so a field added on one side only fails here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import msgspec
import numpy as np
import pytest

from protocol import messages as wire
from protocol.errors import ApprenticeError
from services.robot import translate as tr
from sim import types as st
from sim.errors import CommandRejected, SimError
from sim.simulation import Simulation
from sim.worlds import WORLDS, load

# (sim value, its wire twin, sim -> wire, wire -> sim)
VALUES: list[tuple[Any, Any, Callable[[Any], Any], Callable[[Any], Any]]] = [
    (st.Point(1.5, -2.0), wire.Point(1.5, -2.0), tr.wire_point, tr.sim_point),
    (st.Pose(1.0, 2.0, -3.1), wire.Pose2D(1.0, 2.0, -3.1), tr.wire_pose, tr.sim_pose),
    (
        st.Bounds(-1.0, -2.0, 3.0, 4.0),
        wire.Bounds(-1.0, -2.0, 3.0, 4.0),
        tr.wire_bounds,
        tr.sim_bounds,
    ),
    (
        st.Wall(0.0, 0.0, 4.0, 0.0, 0.2),
        wire.Wall(0.0, 0.0, 4.0, 0.0, 0.2),
        tr.wire_wall,
        tr.sim_wall,
    ),
    (st.Obstacle(3.0, 1.0, 0.35), wire.Obstacle(3.0, 1.0, 0.35), tr.wire_obstacle, tr.sim_obstacle),
    (
        st.Box("blue-2", "blue", 7.0, 5.6, 0.22),
        wire.MapObject("blue-2", "blue", 7.0, 5.6, 0.22),
        tr.wire_box,
        tr.sim_box,
    ),
    (
        st.Detection("red-1", "red", -0.4, 2.5),
        wire.Detection("red-1", "red", -0.4, 2.5),
        tr.wire_detection,
        tr.sim_detection,
    ),
    (
        st.GripperStatus(open=False, raised=True, holding="red-1"),
        wire.GripperState(open=False, raised=True, holding="red-1"),
        tr.wire_gripper,
        tr.sim_gripper,
    ),
    (
        st.JobProgress(3, "put", "red-1", "backing-off", "", "blue-1"),
        wire.TaskStatus(3, "put", "red-1", "backing-off", "", "blue-1"),
        tr.wire_job,
        tr.sim_job,
    ),
]

COMMANDS: list[tuple[st.Command, tr.WireCommand]] = [
    (
        st.Waypoints("append", (st.Point(1.0, 2.0), st.Point(3.0, 4.0)), heading=0.5),
        wire.WaypointsCommand("append", [wire.Point(1.0, 2.0), wire.Point(3.0, 4.0)], 0.5),
    ),
    (
        st.Waypoints("replace", (st.Point(1.0, 2.0),)),
        wire.WaypointsCommand("replace", [wire.Point(1.0, 2.0)]),
    ),
    (st.Waypoints("clear"), wire.WaypointsCommand("clear")),
    (st.Stop(), wire.StopCommand()),
    (st.Pause(paused=False), wire.PauseCommand(paused=False)),
    (st.Grip("close", queued=True), wire.GripperCommand("close", queued=True)),
    (st.Grip("lift"), wire.GripperCommand("lift")),
    (st.Wait(2.5), wire.WaitCommand(seconds=2.5)),
]

# Fields a pair names differently, or that only the wire has (whose robot it is).
RENAMED = {"job": "task"}
WIRE_ONLY = {"robot"}


def field_names(kind: type) -> set[str]:
    if issubclass(kind, msgspec.Struct):
        return set(kind.__struct_fields__) - WIRE_ONLY
    if dataclasses.is_dataclass(kind):
        names = {f.name for f in dataclasses.fields(kind)}
    else:
        names = set(kind._fields)  # type: ignore[attr-defined]
    return {RENAMED.get(n, n) for n in names}


PAIRS = [(type(s), type(w)) for s, w, _, _ in VALUES] + [
    (type(s), type(w)) for s, w in COMMANDS
] + [
    (st.RobotStatus, wire.RobotState),
    (st.LaserScan, wire.Scan),
]  # fmt: skip


@pytest.mark.parametrize(("sim_type", "wire_type"), PAIRS, ids=lambda t: t.__name__)
def test_each_sim_type_has_the_fields_of_its_wire_twin(sim_type: type, wire_type: type) -> None:
    assert field_names(sim_type) == field_names(wire_type)


@pytest.mark.parametrize(("value", "message", "to_wire", "to_sim"), VALUES)
def test_every_value_round_trips_both_ways(
    value: Any, message: Any, to_wire: Callable[[Any], Any], to_sim: Callable[[Any], Any]
) -> None:
    assert to_wire(value) == message and type(to_wire(value)) is type(message)
    assert to_sim(message) == value and type(to_sim(message)) is type(value)
    assert to_sim(wire.decode(wire.encode(to_wire(value)), type(message))) == value


@pytest.mark.parametrize(("command", "message"), COMMANDS)
def test_every_command_round_trips_both_ways(command: st.Command, message: tr.WireCommand) -> None:
    assert tr.sim_command(message) == command
    assert tr.wire_command(command) == message
    assert (
        tr.sim_command(wire.decode(wire.encode(tr.wire_command(command)), type(message))) == command
    )


def test_a_command_the_simulation_does_not_take_is_refused_by_name() -> None:
    with pytest.raises(tr.SimulationRefused, match="unknown command TakeCommand: expected"):
        tr.sim_command(wire.TakeCommand(box="red-1"))  # type: ignore[arg-type]


def busy_pick_and_place() -> Simulation:
    """A robot mid-take: a job, queued tasks, a path, boxes in view, paddles open."""
    sim = Simulation(load("pick-and-place"), seed=2)
    from services.robot.tasks import take

    take(sim, wire.TakeCommand(box="blue-2"))
    tr.command(sim, wire.WaypointsCommand("append", [wire.Point(5.0, 4.0)]))
    sim.advance(3.0)
    return sim


def test_a_running_simulation_reports_survive_the_wire() -> None:
    sim = busy_pick_and_place()
    status = sim.status()
    assert status.job is not None and status.path and status.waypoints  # a full status
    state = wire.decode(wire.encode(tr.state_message(sim, "r7")), wire.RobotState)
    assert state.robot == "r7" and tr.sim_status(state) == status
    assert tr.wire_state("r7", tr.sim_status(state)) == state

    seen = sim.detections()
    assert seen, "the camera sees a box from the start of the pick-and-place world"
    detections = wire.decode(wire.encode(tr.detections_message(sim, "r7")), wire.Detections)
    assert detections.t == sim.t and [tr.sim_detection(d) for d in detections.objects] == seen

    scan = sim.laser_scan()
    back = tr.sim_scan(wire.decode(wire.encode(tr.wire_scan("r7", scan)), wire.Scan))
    assert (back.t, back.angle_min, back.angle_increment, back.range_max) == (
        scan.t,
        scan.angle_min,
        scan.angle_increment,
        scan.range_max,
    )
    assert back.ranges.dtype == np.float64 and np.array_equal(back.ranges, scan.ranges)


@pytest.mark.parametrize("name", list(WORLDS))
def test_a_world_map_round_trips(name: str) -> None:
    world = load(name)
    m = wire.decode(wire.encode(tr.wire_map("r1", world)), wire.WorldMap)
    again = tr.sim_world(m)
    assert (again.name, again.walls, again.obstacles, again.objects, again.start) == (
        world.name,
        world.walls,
        world.obstacles,
        world.objects,
        world.start,
    )
    assert again.bounds == world.bounds  # the map's bounds are the walls' own
    assert tr.wire_map("r1", again) == m


def test_the_map_message_has_the_boxes_where_they_are_now() -> None:
    sim = busy_pick_and_place()
    while sim.gripper.holding is None and sim.t < 60.0:
        sim.advance(0.5)
    assert sim.gripper.holding == "blue-2"
    sim.advance(2.0)  # carried a little way
    carried = {o.object_id: o for o in tr.map_message(sim, "r1").objects}["blue-2"]
    start = {o.object_id: o for o in sim.world.objects}["blue-2"]
    x, y, _ = sim.object_positions()["blue-2"]
    assert (carried.x, carried.y) == (x, y) and (carried.x, carried.y) != (start.x, start.y)


def test_places_become_message_points() -> None:
    world = load("single-room")
    places = tr.wire_places(world)
    assert set(places) == set(world.places)
    assert all(type(p) is wire.Point and (p.x, p.y) == world.places[n] for n, p in places.items())


def test_sim_errors_become_the_projects_and_others_pass() -> None:
    with pytest.raises(tr.SimulationRefused, match="hallway_lenght") as caught, tr.sim_errors():
        load("single-room", hallway_lenght=3.0)
    assert isinstance(caught.value, ApprenticeError) and isinstance(
        caught.value.__cause__, SimError
    )
    with pytest.raises(tr.SimulationRefused, match="outside the map"), tr.sim_errors():
        tr.command(
            Simulation(load("single-room")),
            wire.WaypointsCommand("append", [wire.Point(99.0, 0.0)]),
        )
    with pytest.raises(ZeroDivisionError), tr.sim_errors():
        _ = 1 / 0


def test_a_refused_command_raises_the_simulations_error_and_changes_nothing() -> None:
    sim = Simulation(load("single-room"))
    before = sim.status()
    with pytest.raises(CommandRejected, match="needs at least one point"):
        tr.command(sim, wire.WaypointsCommand("append"))
    assert sim.status() == before
