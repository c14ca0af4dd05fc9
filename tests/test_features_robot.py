"""The feature service with the REAL robot service, both running in threads on their own peers.

The log it writes then goes through ``apprentice segment``.

The robot runs ``--max-speed`` in the single-room world: it drives along the hallway into
the room while a demonstration records ``wall.left`` and ``wall.right``. The hallway is
1.6 m wide (0.56 m of clearance on each side); in the room the left wall is far beyond
reach and the right one 1.75 m from the centreline.
"""

from __future__ import annotations

import statistics
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from protocol import keys
from protocol.featurelog import read_log
from protocol.messages import (
    DemoCommand,
    DemoEnded,
    DemoEvent,
    DemoSummary,
    Point,
    RobotState,
    WaypointsCommand,
    decode,
)
from protocol.session import request
from services.cli import main as apprentice
from services.features.service import FeaturesConfig
from services.features.service import run as run_features
from services.segmenter.offline import segment_log

robot_service = pytest.importorskip("services.robot.service")
robot_config = pytest.importorskip("services.robot.config")

HALLWAY_CLEARANCE = 0.8 - 0.05 - 0.19  # half the width, half a wall, half the robot
ROOM_RIGHT_CLEARANCE = 1.8 - 0.05 - 0.19


def wait_for(predicate: Callable[[], Any], timeout: float = 20.0, what: str = "") -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        result = predicate()
        if result:
            return result
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture
def services(peers: Callable[[], zenoh.Session], tmp_path: Path) -> Iterator[zenoh.Session]:
    """Robot (max speed, single-room) and feature service in threads; yields a client."""
    robot_session, features_session, client = peers(), peers(), peers()
    stop = threading.Event()
    errors: list[BaseException] = []

    def guarded(target: Callable[..., None], *args: Any) -> Callable[[], None]:
        def go() -> None:
            try:
                target(*args)
            except BaseException as exc:  # surfaced by the fixture, not lost in a thread
                errors.append(exc)

        return go

    config = robot_config.RobotConfig(world="single-room", max_speed=True, seed=3)
    threads = [
        threading.Thread(target=guarded(robot_service.run, robot_session, config, stop)),
        threading.Thread(
            target=guarded(
                run_features,
                features_session,
                FeaturesConfig(log_dir=tmp_path, map_retry=0.2),
                stop,
            )
        ),
    ]
    for thread in threads:
        thread.start()
    try:
        yield client
    finally:
        stop.set()
        for thread in threads:
            thread.join(timeout=20)
        assert not any(t.is_alive() for t in threads), "a service did not stop"
        assert not errors, errors


def test_hallway_walls_are_steady_and_the_left_one_vanishes_in_the_room(
    services: zenoh.Session, capsys: pytest.CaptureFixture[str]
) -> None:
    client = services
    poses: dict[float, float] = {}
    states: list[RobotState] = []
    events: list[Any] = []

    def on_state(sample: zenoh.Sample) -> None:
        message = decode(sample.payload.to_bytes(), RobotState)
        poses[round(message.t, 6)] = message.pose.x
        states.append(message)

    def on_demo(sample: zenoh.Sample) -> None:
        events.append(decode(sample.payload.to_bytes(), DemoEvent))

    subs = [
        client.declare_subscriber(keys.state_key("r1"), on_state),
        client.declare_subscriber(keys.demo_key("r1"), on_demo),
    ]
    try:
        demo_key = keys.cmd_key("r1", "demo")
        start = DemoCommand(action="start", features=["wall.left", "wall.right"], name="hall")
        started = wait_for(
            lambda: (r := request(client, demo_key, start, timeout=1.0)).accepted and r,
            what="the demonstration to start (the feature service got the robot's map)",
        )
        assert started.demo == "demo-1"
        # Refusals over the real queryables, mid-demonstration.
        again = request(client, demo_key, DemoCommand(action="start"))
        assert not again.accepted and "already being recorded" in again.reason
        wait_for(lambda: states, what="the robot's state")
        drive = WaypointsCommand(action="append", points=[Point(8.0, 1.8)])
        assert request(client, keys.cmd_key("r1", "waypoints"), drive).accepted
        wait_for(
            lambda: states[-1].tasks_done >= 1 and states[-1].nav == "idle",
            timeout=60,
            what="the robot to reach the room",
        )
        stopped = request(client, demo_key, DemoCommand(action="stop"))
        assert stopped.accepted and stopped.demo == "demo-1"
        idle = request(client, demo_key, DemoCommand(action="stop"))
        assert not idle.accepted and "no demonstration" in idle.reason
        ended = wait_for(lambda: [e for e in events if isinstance(e, DemoEnded)], what="DemoEnded")[
            0
        ]
    finally:
        for sub in subs:
            sub.undeclare()

    assert ended.log is not None
    log = read_log(ended.log)
    assert ended.frames == len(log.frames) > 100
    hallway, room = [], []
    for frame in log.frames:
        x = poses.get(round(frame.t, 6))
        assert x is not None, f"no robot state at the frame time {frame.t}"
        if 1.5 <= x <= 3.8:
            hallway.append(frame.values)
        elif x >= 5.8:
            room.append(frame.values)
    assert len(hallway) > 30 and len(room) > 10, (len(hallway), len(room))
    for side in ("wall.left", "wall.right"):
        series = [v[side] for v in hallway]
        assert all(value is not None for value in series), f"{side} lost in the hallway"
        values = [value for value in series if value is not None]
        assert statistics.fmean(values) == pytest.approx(HALLWAY_CLEARANCE, abs=0.06), side
        assert statistics.pstdev(values) < 0.03, f"{side} not steady: {values}"
    assert all(v["wall.left"] is None for v in room), "the left wall should be out of reach"
    right = [v["wall.right"] for v in room]
    assert all(value is not None for value in right)
    assert statistics.fmean(r for r in right if r is not None) == pytest.approx(
        ROOM_RIGHT_CLEARANCE, abs=0.1
    )

    # The written log round-trips through `apprentice segment`: it reads every frame of
    # demo-1 over the whole span, and at the hallway exit (where wall.left vanished) both
    # features mark the event: wall.right's cost peaks on its step, wall.left disappears.
    capsys.readouterr()
    assert apprentice(["segment", "--json", ended.log]) == 0
    summary = decode(capsys.readouterr().out, DemoSummary)
    assert (summary.robot, summary.demo) == ("r1", "demo-1")
    assert (summary.t_start, summary.t_end) == (log.frames[0].t, log.frames[-1].t)
    assert all(summary.t_start <= b.t <= summary.t_end for b in summary.boundaries)
    exit_t = next(f.t for f in log.frames if f.values["wall.left"] is None)
    candidates = segment_log(Path(ended.log)).result.candidates
    near_exit = {(c.feature, c.kind) for c in candidates if abs(c.t - exit_t) <= 0.5}
    assert {("wall.right", "peak"), ("wall.left", "disappear")} <= near_exit, near_exit
