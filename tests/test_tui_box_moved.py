"""A box pushed by contact is reported where the teacher looks: console and ``apprentice watch``.

The REAL robot service (pick-and-place, max speed) on one in-process peer, the console on
another, ``watch.run`` on a third, and a driver peer that pushes ``red-1`` as
tests/test_robot_box_moved.py does: to (2.9, 2.4) facing west, then straight on into the
box by velocity (no planner checks that). Judged by the robot's map (the simulation's
positions): the console's map must show the box where that map has it after the push, the
log and the message line must name it, and watch must print its line.
"""

from __future__ import annotations

import asyncio
import io
import json
import logging
import math
import threading
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import zenoh
from test_robot_take_put import States, send
from test_tui_take_put import run_console, until

from protocol.bus import wait_for_map
from protocol.messages import (
    BoxMoved,
    Point,
    StopCommand,
    VelocityCommand,
    WaypointsCommand,
)
from services.robot.config import RobotConfig
from services.robot.service import run
from services.watch import WatchConfig
from services.watch import run as watch_run
from services.watch_print import Printer, format_box_moved
from tui.app import ApprenticeConsole
from tui.widgets.boundaries import BoundaryLog
from tui.widgets.map import MapView
from tui.widgets.status import MessageLine

#: Where red-1 stands in the pick-and-place world before the push.
RED_1 = (2.0, 2.4)


def push_red_1(client: zenoh.Session, states: States) -> None:
    """Drive to (2.9, 2.4) facing west, then 3 s at 0.4 m/s into red-1 (paced by sim time)."""
    placed = WaypointsCommand("append", [Point(2.9, 2.4)], heading=math.pi)
    assert send(client, "waypoints", placed).accepted
    states.wait_for(
        lambda s: s.nav == "idle" and abs(s.pose.x - 2.9) < 0.1 and abs(s.pose.theta) > 3.1,
        timeout=60,
    )
    assert send(client, "stop", StopCommand()).accepted  # the last degrees of the turn
    for _ in range(3):
        began = states.wait_for(lambda s: True, timeout=5).t
        answer = send(client, "velocity", VelocityCommand(v=0.4, omega=0.0, duration=1.0))
        assert answer.accepted, answer.reason
        states.wait_for(lambda s, t=began: s.t >= t + 1.0, timeout=30)


class Subscribed(logging.Handler):
    """Set once ``watch`` logs that it is watching (every subscriber declared)."""

    def __init__(self) -> None:
        super().__init__()
        self.done = threading.Event()

    def emit(self, record: logging.LogRecord) -> None:
        if record.getMessage().startswith("watching "):
            self.done.set()


@pytest.fixture
def pushed_world(
    peers: Callable[[], zenoh.Session],
) -> Iterator[tuple[zenoh.Session, zenoh.Session, io.StringIO]]:
    """The robot service and a watch (readable lines) in threads; yields the console's and
    the driver's peers and what watch printed."""
    robot, console, watcher, driver = peers(), peers(), peers(), peers()
    stop = threading.Event()
    thread = threading.Thread(
        target=run, args=(robot, RobotConfig(world="pick-and-place", max_speed=True), stop)
    )
    thread.start()
    out, err = io.StringIO(), io.StringIO()
    watching = Subscribed()
    watch_log = logging.getLogger("apprentice.watch")
    level = watch_log.level
    watch_log.setLevel(logging.INFO)
    watch_log.addHandler(watching)
    watch = threading.Thread(
        target=watch_run,
        args=(watcher, WatchConfig(robot="r1"), stop),
        kwargs={"out": out, "err": err},
    )
    watch.start()
    try:
        assert watching.done.wait(20), "watch did not subscribe"
        yield console, driver, out
    finally:
        watch_log.removeHandler(watching)
        watch_log.setLevel(level)
        stop.set()
        thread.join(timeout=20)
        watch.join(timeout=20)
        assert not thread.is_alive() and not watch.is_alive(), "a service did not stop"


def test_a_pushed_box_shows_in_the_console_and_in_watch(
    pushed_world: tuple[zenoh.Session, zenoh.Session, io.StringIO],
) -> None:
    console, driver, out = pushed_world
    states = States(driver)

    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        map_view = app.query_one(MapView)
        await until(pilot, lambda: map_view.world and map_view.state, "map and state")
        assert map_view.world is not None
        before = map_view.world
        await asyncio.to_thread(push_red_1, driver, states)
        log = app.query_one(BoundaryLog)
        await until(
            pilot, lambda: any("object.red.1 pushed" in e for e in log.entries), "the log line"
        )
        (line,) = [e for e in log.entries if "pushed" in e]
        assert line.startswith("⚠ object.red.1 pushed ") and "by contact (not held)" in line
        shown = app.query_one(MessageLine)
        assert "object.red.1 pushed" in shown.message and shown.severity == "warning"
        truth = await asyncio.to_thread(wait_for_map, driver, "r1", timeout=10)
        assert truth is not None
        (red,) = [o for o in truth.objects if o.object_id == "red-1"]
        assert math.dist((red.x, red.y), RED_1) > 0.3  # ground truth: it was pushed

        def moved_on_map() -> bool:
            world = map_view.world
            if world is None or world is before:
                return False
            (box,) = [o for o in world.objects if o.object_id == "red-1"]
            return math.dist((box.x, box.y), (red.x, red.y)) < 0.02

        await until(pilot, moved_on_map, "the console's map to show red-1 where it is now")

    try:
        run_console(console, script)
    finally:
        states.sub.undeclare()

    def printed() -> list[str]:
        return [line for line in out.getvalue().splitlines() if "box-moved" in line]

    deadline = 100  # the watcher may print a beat after the console showed it
    while not printed() and deadline:
        threading.Event().wait(0.1)
        deadline -= 1
    lines = printed()
    assert lines, f"watch printed no box-moved line: {out.getvalue()!r}"
    assert lines[0].startswith("r1  box-moved object.red.1 pushed ")
    assert "by contact (not held), from (2.0" in lines[0] and " t=" in lines[0]


def test_watch_prints_one_line_or_one_json_object_per_box_moved() -> None:
    moved = BoxMoved(
        robot="r1",
        t=12.3,
        object_id="red-1",
        start=Point(2.0, 2.4),
        end=Point(1.58, 2.41),
        distance=0.42,
        message="",
    )
    assert format_box_moved(moved) == (
        "r1  box-moved object.red.1 pushed 0.42 m by contact (not held), from (2.00, 2.40)"
        " to (1.58, 2.41)  t=12.30 s"
    )
    out = io.StringIO()
    Printer(WatchConfig(json=True), out).box_moved(moved)
    (line,) = out.getvalue().splitlines()
    record = json.loads(line)
    assert record["type"] == "box-moved" and record["object_id"] == "red-1"
    assert record["end"] == {"x": 1.58, "y": 2.41} and record["distance"] == 0.42
