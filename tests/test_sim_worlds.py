"""The worlds: load by name, their maps, the geometry the demonstrations rely on."""

from __future__ import annotations

import math

import mujoco
import pytest

from protocol.messages import WorldMap, decode, encode
from services.robot.translate import wire_map
from sim.errors import SimError
from sim.geometry import Clearance
from sim.robot import include_robot
from sim.worlds import WORLDS, load


@pytest.mark.parametrize("name", list(WORLDS))
def test_every_world_compiles_with_the_robot_and_exports_its_map(name: str) -> None:
    world = load(name)
    model = world.model()
    assert model.body("chassis").id > 0 and model.actuator("wheel_left").id >= 0
    m = wire_map("r7", world)
    again = decode(encode(m), WorldMap)  # the map is a valid protocol message
    assert again.robot == "r7" and again.world == name and again.walls
    b = m.bounds
    assert b.xmin <= m.start.x <= b.xmax and b.ymin <= m.start.y <= b.ymax
    clearance = Clearance(m.walls, m.obstacles)
    assert clearance.at(m.start.x, m.start.y) > 0.45  # the robot starts in free space
    for place in world.places.values():
        assert b.xmin <= place.x <= b.xmax and b.ymin <= place.y <= b.ymax


def test_unknown_world_or_parameter_lists_what_is_valid() -> None:
    with pytest.raises(SimError, match=r"unknown world 'moon'.*single-room.*multi-room"):
        load("moon")
    with pytest.raises(SimError, match="hallway_lenght"):
        load("single-room", hallway_lenght=3.0)
    with pytest.raises(SimError, match="box_size"):
        load("pick-and-place", box_size=0.5)


def test_single_room_hallway_room_and_obstacle_sizes() -> None:
    world = load("single-room")
    clearance = Clearance(world.walls, world.obstacles)
    start, end = world.places["hallway-start"], world.places["hallway-end"]
    # Hallway: 1.5 m clear, 4-5 m long, ending in the room.
    width = 2 * clearance.at((start.x + end.x) / 2, end.y)
    assert 1.4 <= width <= 1.6
    assert 4.0 <= end.x <= 5.0  # the closed end is at x = 0
    # Room at least 7 x 6 m.
    sw, ne = world.places["room-sw"], world.places["room-ne"]
    assert ne.x - sw.x >= 7.0 and ne.y - sw.y >= 6.0
    # Leaving the hallway the left wall is beyond the 2.5 m a side wall is sensed.
    assert ne.y - end.y > 2.5
    # Following the east wall at 0.7 m, the robot passes the obstacle on its left at 0.5-1 m.
    (ob,) = world.obstacles
    assert 0.3 <= ob.radius <= 0.4
    follow_x = world.places["room-se"].x - 0.7
    gap = follow_x - ob.x - ob.radius
    assert 0.5 <= gap <= 1.0


def test_multi_room_has_rooms_of_different_sizes_and_doorways() -> None:
    world = load("multi-room")
    p = world.places
    areas = {
        "a": (p["a-ne"].x - p["a-sw"].x) * (p["a-ne"].y - p["a-sw"].y),
        "b": (p["b-ne"].x - p["a-se"].x) * (p["b-ne"].y - p["b-se"].y),
        "c": (p["c-ne"].x - p["c-nw"].x) * (p["c-nw"].y - p["corridor-north"].y),
    }
    small, mid, big = sorted(areas.values())
    assert big > 1.5 * mid and mid > 1.3 * small
    clearance = Clearance(world.walls, world.obstacles)
    door = p["door-ab"]
    assert 1.1 <= 2 * clearance.at(door.x, door.y) <= 1.3  # a 1.2 m doorway


def test_pick_and_place_boxes_ids_and_sizes() -> None:
    world = load("pick-and-place")
    ids = [o.object_id for o in world.objects]
    assert ids == ["red-1", "red-2", "blue-1", "blue-2"]
    assert {o.color for o in world.objects} == {"red", "blue"}
    assert all(0.2 <= o.size <= 0.25 for o in world.objects)
    b = world.bounds
    assert b.xmax - b.xmin >= 10.0 and b.ymax - b.ymin >= 8.0
    red2, drop = world.places["red-2"], world.places["drop-red"]
    assert 0.3 < math.hypot(drop.x - red2.x, drop.y - red2.y) < 0.6


def test_world_parameters_change_the_layout() -> None:
    wide = load("single-room", room_width=10.0)
    assert wide.bounds.xmax == pytest.approx(load("single-room").bounds.xmax + 2.0)
    moved = load("pick-and-place", red_1=(3.0, 3.0))
    assert moved.places["red-1"].x == 3.0


def test_robot_is_included_into_a_minimal_world() -> None:
    xml = include_robot(
        '<mujoco model="t"><worldbody><geom type="plane" size="5 5 .1"/></worldbody></mujoco>'
    )
    model = mujoco.MjModel.from_xml_string(xml)
    assert model.nu == 5  # two wheels, lift, two paddles
