"""The camera model: field of view, range, occlusion, the held box."""

from __future__ import annotations

import math

from sim.follower import wrap
from sim.robot import grasp_point
from sim.simulation import Simulation
from sim.types import Grip, Point, Waypoints
from sim.worlds import load


def seen(sim: Simulation) -> dict[str, tuple[float, float]]:
    return {d.object_id: (d.bearing, d.distance) for d in sim.detections()}


def test_camera_reports_boxes_in_view_with_bearing_and_distance() -> None:
    sim = Simulation(load("pick-and-place"), seed=0)  # starts facing red-1 and blue-2
    view = seen(sim)
    assert set(view) == {"red-1", "blue-2"}
    x, y, theta = sim.pose_tuple()
    box = sim.world.places["red-1"]
    bearing, distance = view["red-1"]
    assert abs(distance - math.hypot(box.x - x, box.y - y)) < 1e-6
    assert abs(bearing - wrap(math.atan2(box.y - y, box.x - x) - theta)) < 1e-6
    assert bearing > 0  # red-1 lies south of a robot facing west: on its left


def test_boxes_outside_the_field_of_view_or_range_are_not_seen() -> None:
    facing_north = Simulation(load("pick-and-place", start=(5.0, 4.0, math.pi / 2)))
    assert seen(facing_north) == {}  # every box is more than 30 degrees off the heading
    far = Simulation(load("pick-and-place", start=(9.5, 2.4, math.pi)))
    assert "blue-1" in seen(far)
    assert "red-1" not in seen(far)  # straight ahead but 7.5 m away (range 4 m)


def test_an_occluded_box_is_not_seen() -> None:
    # red-1 straight ahead at 2.2 m hides blue-2 right behind it.
    world = load("pick-and-place", red_1=(3.0, 4.0), blue_2=(2.0, 4.0))
    view = seen(Simulation(world))
    assert "red-1" in view and "blue-2" not in view
    # Moved aside, blue-2 shows again.
    aside = load("pick-and-place", red_1=(3.0, 4.0), blue_2=(2.0, 4.8))
    assert "blue-2" in seen(Simulation(aside))


def test_the_held_box_is_not_reported_and_hides_nothing() -> None:
    # blue-2 stands 0.6 m behind red-1: the raised box would block the view of it.
    world = load("pick-and-place", blue_2=(1.4, 2.4))
    sim = Simulation(world)
    box = world.places["red-1"]
    pre = (box.x + 1.0, box.y)
    sim.command(Waypoints("append", (Point(*pre), Point(*grasp_point(box.x, box.y, *pre)))))
    assert sim.run_until_idle(30.0)
    assert "red-1" in seen(sim)  # between the open paddles, still in view
    assert "blue-2" in seen(sim)  # seen over red-1 on the floor
    sim.command(Grip(action="close"))
    sim.command(Grip(action="lift"))
    assert sim.run_until_idle(5.0)
    assert sim.status().gripper.holding == "red-1"
    assert set(seen(sim)) == {"blue-2"}  # the camera looks over the box it carries
