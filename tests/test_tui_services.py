"""The console against the REAL robot, feature and segmenter services (threads, own peers).

The robot runs ``--max-speed`` in the single-room world, so a waypoint is driven in a
fraction of the wall time it takes in real time and the scripted drive is deterministic.
The console is driven only as a teacher would: clicks, buttons and keys.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Iterator
from functools import partial
from pathlib import Path
from typing import Any

import pytest
import zenoh
from test_tui_app import run_app
from test_tui_app import until as _until

from tui.app import ApprenticeConsole
from tui.capture import screen_text
from tui.config import ConsoleConfig
from tui.widgets.boundaries import BoundaryLog
from tui.widgets.map import MapView
from tui.widgets.meters import FeatureMeters

robot_service = pytest.importorskip("services.robot.service")
robot_config = pytest.importorskip("services.robot.config")
features_service = pytest.importorskip("services.features.service")
segmenter_service = pytest.importorskip("services.segmenter.service")

HALLWAY_Y = 1.8  # single-room: the hallway's centre line


#: The console with its own default command timeout, driven at 80x24.
run_console = partial(run_app, command_timeout=ConsoleConfig().command_timeout)
#: Real services take longer than the scripted peer: a longer default wait.
until = partial(_until, timeout=30.0)


@pytest.fixture
def console_session(peers: Callable[[], zenoh.Session], tmp_path: Path) -> Iterator[zenoh.Session]:
    """Robot (max speed), features and segmenter running in threads; yields the console's peer."""
    robot, features, segmenter, console = peers(), peers(), peers(), peers()
    stop = threading.Event()
    errors: list[BaseException] = []

    def guarded(target: Callable[..., None], *args: Any) -> threading.Thread:
        def go() -> None:
            try:
                target(*args)
            except BaseException as exc:  # surfaced by the fixture, not lost in a thread
                errors.append(exc)

        return threading.Thread(target=go)

    threads = [
        guarded(
            robot_service.run,
            robot,
            robot_config.RobotConfig(world="single-room", max_speed=True, seed=5),
            stop,
        ),
        guarded(
            features_service.run,
            features,
            features_service.FeaturesConfig(log_dir=tmp_path, map_retry=0.2),
            stop,
        ),
        guarded(
            segmenter_service.run,
            segmenter,
            segmenter_service.SegmenterConfig(end_grace=0.5),
            stop,
        ),
    ]
    for thread in threads:
        thread.start()
    try:
        yield console
    finally:
        stop.set()
        for thread in threads:
            thread.join(timeout=20)
        assert not any(t.is_alive() for t in threads), "a service did not stop"
        assert not errors, errors


async def ready(pilot: Any, app: ApprenticeConsole) -> MapView:
    """Wait for every service, the map and the robot's first state."""
    await until(pilot, lambda: {"robot", "features", "segmenter"} <= app.services, "three services")
    map_view = app.query_one(MapView)
    await until(pilot, lambda: map_view.frame is not None and map_view.state, "map and state")
    # The meters grow once the feature specs arrive, and the map shrinks to make room:
    # wait for that before computing where to click.
    await until(pilot, lambda: app.query_one(FeatureMeters).specs, "the feature meters")
    await pilot.pause(0.2)
    return map_view


def robot_cell(map_view: MapView) -> tuple[int, int]:
    frame, state = map_view.frame, map_view.state
    assert frame is not None and state is not None
    return frame.cell(state.pose.x, state.pose.y)


def test_clicking_the_map_drives_the_robot_there(console_session: zenoh.Session) -> None:
    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        map_view = await ready(pilot, app)
        frame = map_view.frame
        assert frame is not None
        start = robot_cell(map_view)
        col, row = frame.cell(3.5, HALLWAY_Y)
        assert (col, row) != start
        await pilot.click(MapView, offset=(col + 1, row + 1))  # +1: the map's border
        target = frame.point(col, row)
        await until(pilot, lambda: "accepted" in app.query_one("#message").message, "reply")  # type: ignore[attr-defined]

        def arrived() -> bool:
            s = map_view.state
            assert s is not None
            near = math.hypot(s.pose.x - target.x, s.pose.y - target.y) < 0.3
            return near and s.nav == "idle" and not s.waypoints

        await until(pilot, arrived, "the robot to reach the clicked spot")
        await pilot.pause(0.2)
        canvas = map_view.canvas()
        assert canvas is not None
        end = robot_cell(map_view)
        assert abs(end[0] - col) <= 1 and abs(end[1] - row) <= 1
        assert canvas.rows[end[1]][end[0]][1] == "robot"  # the marker moved with it
        assert canvas.rows[start[1]][start[0]][1] != "robot"
        assert len(map_view.track.since(0.0)) > 10  # and left a driven path behind

    run_console(console_session, script)


def test_gripper_buttons_change_the_gripper_state(console_session: zenoh.Session) -> None:
    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        map_view = await ready(pilot, app)

        def gripper() -> Any:
            assert map_view.state is not None
            return map_view.state.gripper

        assert gripper().open and not gripper().raised
        await pilot.click("#gripper-close")
        await until(pilot, lambda: not gripper().open, "the gripper to close")
        await pilot.click("#gripper-lift")
        await until(pilot, lambda: gripper().raised, "the gripper to lift")
        await until(pilot, lambda: "closed · raised" in screen_text(app), "the state line")
        await pilot.click("#gripper-lower")
        await pilot.click("#gripper-open")
        await until(pilot, lambda: gripper().open and not gripper().raised, "open and lowered")

    run_console(console_session, script)


def test_a_short_demonstration_logs_a_boundary_and_its_summary(
    console_session: zenoh.Session,
) -> None:
    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        map_view = await ready(pilot, app)
        listing = app.query_one("#feature-list")
        await until(pilot, lambda: listing.option_count >= 6, "the feature registry")  # type: ignore[attr-defined]
        # The paper's choice for this room: the walls on either side, nothing else.
        for index, name in enumerate(listing.options):  # type: ignore[attr-defined]
            wanted = name.value in ("wall.left", "wall.right")
            if wanted != (name.value in listing.selected):  # type: ignore[attr-defined]
                await pilot.click("#feature-list", offset=(2, index))
        await until(
            pilot,
            lambda: [s.name for s in app.query_one("#meters").specs] == ["wall.left", "wall.right"],  # type: ignore[attr-defined]
            "the service to compute just the two walls",
        )
        await pilot.press("t")
        await until(pilot, lambda: app.recording, "the demonstration to start")
        # The zigzag's opening, typed as a teacher would: out of the hallway, then north.
        for where in ("3.8 1.8", "7.4 1.8", "7.4 6.2"):
            await pilot.press("g", *where, "enter")
        log = app.query_one(BoundaryLog)

        def done() -> bool:
            s = map_view.state
            assert s is not None
            return s.pose.y > 5.8 and s.nav == "idle" and not s.tasks_pending

        await until(pilot, done, "the scripted drive", timeout=60)
        await pilot.press("t")
        await until(pilot, lambda: log.summarised, "the segment summary", timeout=30)
        boundaries = [line for line in log.entries if line.startswith("#")]
        assert boundaries, log.entries
        assert boundaries[0].startswith("#1 ") and "wall." in boundaries[0]
        assert any(" segmented (" in line for line in log.entries)
        assert map_view.marks and map_view.marks[0].index == 1  # numbered on the map
        assert app.recording is None

    run_console(console_session, script)


def test_a_second_segmenter_shows_red_and_its_boundaries_conflict_until_it_stops(
    console_session: zenoh.Session, peers: Callable[[], zenoh.Session]
) -> None:
    # Two segmenters with different parameters once published conflicting boundaries
    # and nobody noticed. A '*' segmenter claims r1 without checking when r1's frames
    # reach it (it cannot know every robot in advance), so both serve r1: a real race.
    from services.segmenter.methods import METHODS

    stop = threading.Event()
    rival = threading.Thread(
        target=segmenter_service.run,
        args=(
            peers(),
            segmenter_service.SegmenterConfig(
                robot="*", params=METHODS["paper"].params, end_grace=0.5
            ),
            stop,
        ),
    )

    def status(app: ApprenticeConsole) -> str:
        return screen_text(app).splitlines()[0]

    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        map_view = await ready(pilot, app)
        assert "⚠" not in status(app)
        rival.start()
        await pilot.press("t")
        await until(pilot, lambda: app.recording, "the demonstration to start")
        for where in ("3.8 1.8", "7.4 1.8", "7.4 6.2"):
            await pilot.press("g", *where, "enter")
        await until(pilot, lambda: "⚠ 2 segmenters" in status(app), "the second segmenter")

        def done() -> bool:
            s = map_view.state
            assert s is not None
            return s.pose.y > 5.8 and s.nav == "idle" and not s.tasks_pending

        await until(pilot, done, "the scripted drive", timeout=60)
        await pilot.press("t")
        log = app.query_one(BoundaryLog)
        # Their summaries name different methods: the same event, different content.
        summary = "⚠ CONFLICT: summary of"
        await until(pilot, lambda: any(e.startswith(summary) for e in log.entries), "conflict")
        assert len(log.summarised) == 1  # one shown, the other flagged, not merged
        stop.set()
        rival.join(timeout=20)
        await until(pilot, lambda: "⚠" not in status(app), "the flag to clear")
        assert "segmenter●" in status(app)  # the first one is still up

    try:
        run_console(console_session, script)
    finally:
        stop.set()
        if rival.is_alive():
            rival.join(timeout=20)
    assert not rival.is_alive()
