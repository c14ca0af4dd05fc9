"""Boxes and the teacher over real Zenoh: a waypoint on a box is refused naming it, and a
box dragged by contact (not held) is reported on ``box_moved_key``.

The robot service (pick-and-place, max speed) on one in-process peer, a client on another;
where the box ended up is read from the robot's map (the simulation's own positions).
"""

from __future__ import annotations

import math
import time
from typing import Any

import pytest
from test_robot_take_put import robot as robot_service  # noqa: F401 - the fixture
from test_robot_take_put import send

from protocol import keys
from protocol.bus import wait_for_map
from protocol.messages import (
    BoxMoved,
    Point,
    StopCommand,
    VelocityCommand,
    WaypointsCommand,
    decode,
)


def test_a_waypoint_on_a_box_is_refused_and_a_dragged_box_is_reported(
    robot_service: Any,  # noqa: F811 - the fixture imported above
) -> None:
    client, states = robot_service
    moved: list[BoxMoved] = []
    sub = client.declare_subscriber(
        keys.box_moved_key("r1"), lambda s: moved.append(decode(s.payload.to_bytes(), BoxMoved))
    )
    try:
        refused = send(client, "waypoints", WaypointsCommand("append", [Point(2.0, 2.4)]))
        assert not refused.accepted
        assert "waypoint 1 (2.00, 2.40) is on object.red.1" in refused.reason
        placed = WaypointsCommand("append", [Point(2.9, 2.4)], heading=math.pi)
        assert send(client, "waypoints", placed).accepted
        states.wait_for(
            lambda s: s.nav == "idle" and abs(s.pose.x - 2.9) < 0.1 and abs(s.pose.theta) > 3.1,
            timeout=60,
        )
        assert send(client, "stop", StopCommand()).accepted  # the last degrees of the turn
        # Straight on into red-1 by velocity (what no planner checks), 3 s at 0.4 m/s.
        for _ in range(6):
            answer = send(client, "velocity", VelocityCommand(v=0.4, omega=0.0, duration=0.5))
            assert answer.accepted, answer.reason
            time.sleep(0.3)
        deadline = time.monotonic() + 30
        while not moved and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        sub.undeclare()
    assert moved, "no box-moved report"
    assert {m.object_id for m in moved} == {"red-1"}
    assert "object.red.1 pushed" in moved[0].message
    world = wait_for_map(client, "r1", timeout=10)
    assert world is not None
    (red,) = [o for o in world.objects if o.object_id == "red-1"]
    actual = math.dist((red.x, red.y), (2.0, 2.4))
    assert actual > 0.3  # ground truth: the box was dragged
    reported = sum(m.distance for m in moved)
    assert 0.1 < reported <= actual + 0.02
    assert moved[0].start.x == pytest.approx(2.0, abs=0.05)
