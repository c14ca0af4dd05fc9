"""Headless, seeded physics: driving, planning around walls, pick-carry-place, the laser."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sim.robot import GRASP_OFFSET, HALF_WIDTH, grasp_point
from sim.simulation import Simulation
from sim.types import Grip, Point, Waypoints
from sim.worlds import load


def drive(sim: Simulation, *points: tuple[float, float], timeout: float = 60.0) -> list:
    """Queue ``points``, step until idle, return the poses seen at every control period."""
    sim.command(Waypoints("append", tuple(Point(x, y) for x, y in points)))
    poses = []
    end = sim.t + timeout
    while sim.busy:
        assert sim.t < end, f"robot still busy after {timeout} s: {sim.status()}"
        sim.step()
        poses.append(sim.pose_tuple())
    return poses


def test_driving_straight_2m_ends_within_5cm_and_takes_real_time() -> None:
    sim = Simulation(load("single-room"), seed=0)
    x0, y0, _ = sim.pose_tuple()
    goal = (x0 + 2.0, y0)
    poses = drive(sim, goal)
    x, y, _ = sim.pose_tuple()
    assert math.hypot(x - goal[0], y - goal[1]) < 0.05
    # A driven robot, not a jump: it needs at least distance / cruise speed, never exceeds it.
    assert sim.t >= 2.0 / 0.5
    steps = np.diff(np.array(poses)[:, :2], axis=0)
    assert np.max(np.hypot(*steps.T)) / 0.025 < 0.5 * 1.1
    assert sim.status().tasks_done == 1 and sim.status().nav == "idle"


def test_goal_behind_a_wall_is_reached_without_entering_a_wall() -> None:
    world = load("multi-room")
    sim = Simulation(world, seed=0)
    start = sim.pose_tuple()[:2]
    goal = (world.places["b-center"].x, world.places["b-center"].y)
    clearance = sim.planner.clearance
    # The straight line crosses walls: the goal really is behind them.
    assert clearance.segment(start, goal, 0.02) == 0.0
    sim.command(Waypoints("append", (Point(*goal),)))
    sim.step()
    planned = sim.navigator.remaining_path()
    assert len(planned) > 2
    for a, b in itertools.pairwise(planned):
        assert clearance.segment(a, b, 0.02) >= sim.planner.inflation - 1e-6
    poses = [sim.pose_tuple()]
    while sim.busy:
        assert sim.t < 120
        sim.step()
        poses.append(sim.pose_tuple())
    xy = np.array(poses)[:, :2]
    # The driven trajectory keeps the chassis off every wall.
    assert float(np.min(clearance(xy[:, 0], xy[:, 1]))) > HALF_WIDTH
    assert math.hypot(xy[-1, 0] - goal[0], xy[-1, 1] - goal[1]) < 0.05


def test_pick_a_red_box_carry_it_3m_and_place_it() -> None:
    world = load("pick-and-place")
    sim = Simulation(world, seed=0)
    box = world.places["red-1"]
    pre = (box.x + 1.0, box.y)
    drive(sim, pre, grasp_point(box.x, box.y, *pre))
    sim.command(Grip(action="close", queued=True))
    sim.command(Grip(action="lift", queued=True))
    assert sim.run_until_idle(10.0)
    state = sim.status()
    assert state.gripper.holding == "red-1" and state.gripper.raised and not state.gripper.open
    assert sim.object_positions()["red-1"][2] > 0.11 + 0.04  # off the floor

    # Carry it 3 m north, along a straight leg, and put it down.
    x, y, _ = sim.pose_tuple()
    target = (x, y + 3.0)
    drive(sim, target)
    lifted_on_arrival = sim.object_positions()["red-1"][2]
    sim.command(Grip(action="lower", queued=True))
    sim.command(Grip(action="open", queued=True))
    assert sim.run_until_idle(10.0)
    assert lifted_on_arrival > 0.15
    x, y, theta = sim.pose_tuple()
    drop = (x + GRASP_OFFSET * math.cos(theta), y + GRASP_OFFSET * math.sin(theta))
    assert math.hypot(drop[0] - target[0], drop[1] - (target[1] + GRASP_OFFSET)) < 0.08
    bx, by, _ = sim.object_positions()["red-1"]
    assert math.hypot(bx - box.x, by - box.y) > 3.0  # it really was carried
    assert math.hypot(bx - drop[0], by - drop[1]) < 0.10
    assert sim.status().gripper.holding is None

    # Back away; the box stays where it was put.
    drive(sim, (x - 0.6 * math.cos(theta), y - 0.6 * math.sin(theta)))
    sim.advance(3.0)
    after = sim.object_positions()["red-1"]
    assert math.hypot(after[0] - bx, after[1] - by) < 0.01
    assert abs(after[2] - 0.11) < 0.01  # resting on the floor


def test_closing_on_air_holds_nothing() -> None:
    sim = Simulation(load("pick-and-place"), seed=0)
    sim.command(Grip(action="close"))
    assert sim.run_until_idle(5.0)
    assert sim.status().gripper.holding is None
    assert not sim.status().gripper.open


def test_laser_reads_known_wall_distances_within_noise() -> None:
    # Hallway centre line at y = 1.8 between wall faces at y = 1.05 and y = 2.55.
    sim = Simulation(load("single-room"), seed=3)
    scans = np.array([sim.scan() for _ in range(30)])
    assert scans.shape == (30, 181)
    right, left, ahead = scans[:, 0], scans[:, 180], scans[:, 90]
    for side in (right, left):
        assert abs(side.mean() - 0.75) < 0.01
        assert np.all(np.abs(side - 0.75) < 4 * 0.01)
        assert 0.003 < side.std() < 0.02  # real noise, sigma about 1 cm
    assert np.all(ahead == 8.0)  # down the hallway and through the room: nothing in range
    # Facing a wall: the pick-and-place start looks west at the wall face x = 0.05.
    wall = Simulation(load("pick-and-place"), seed=0).scan()[90]
    assert wall == pytest.approx(5.2 - 0.05, abs=0.04)


def test_laser_noise_is_seeded() -> None:
    a = Simulation(load("single-room"), seed=7).scan()
    b = Simulation(load("single-room"), seed=7).scan()
    c = Simulation(load("single-room"), seed=8).scan()
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
