"""The console over real Zenoh against the scripted peer (test_tui_app.py's): the feature
choice and meters, the map fetch, the hints, and what fits at 80x24 and 120x40."""

from __future__ import annotations

from typing import Any

import pytest
import zenoh
from test_tui_app import SPECS, ScriptedPeer, bus, message, run_app, state, until  # noqa: F401

from protocol import keys
from protocol.messages import (
    Boundary,
    DemoCommand,
    DemoStarted,
    DemoSummary,
    FeatureFrame,
    FeaturesCommand,
    FeatureSpecs,
    Point,
    Segment,
)
from protocol.session import ZenohOptions
from tui.app import ApprenticeConsole
from tui.capture import screen_text
from tui.widgets.boundaries import BoundaryLog
from tui.widgets.map import MapView


def test_features_choice_meters_and_demo_start(bus: tuple[ScriptedPeer, zenoh.Session]) -> None:  # noqa: F811
    peer, session = bus
    peer.serve_features()
    peer.publish(peer.specs, FeatureSpecs(robot="r1", rate=10, selected=SPECS[:2], available=SPECS))

    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        listing = app.query_one("#feature-list")
        await until(pilot, lambda: listing.option_count == 3, "the registry")  # type: ignore[attr-defined]
        assert listing.selected == ["wall.left", "wall.right"]  # type: ignore[attr-defined]
        # The panel lays out again once the registry is in (a frame later).
        await until(pilot, lambda: "▐ ▌ robot.speed" in screen_text(app), "the list drawn")
        text = screen_text(app)
        assert "0..2.5 m · clearance on the left" in text
        assert "▐X▌ wall.left" in text and "▐ ▌ robot.speed" in text  # ticked or not, in text
        peer.publish(
            peer.frames,
            FeatureFrame(robot="r1", t=1.0, seq=1, values={"wall.left": 1.25, "wall.right": None}),
        )
        await until(pilot, lambda: "1.25 m" in screen_text(app), "the meters")
        meters = [r for r in screen_text(app).splitlines() if r.startswith("wall.")]
        assert meters[0].startswith("wall.left") and "█" in meters[0]
        assert meters[1].startswith("wall.right") and meters[1].rstrip().endswith("no data")
        await pilot.click("#feature-list", offset=(2, 2))  # tick robot.speed
        await until(pilot, lambda: peer.commands, "the feature selection")
        assert peer.commands[0] == FeaturesCommand(
            select=["wall.left", "wall.right", "robot.speed"]
        )
        # Keys typed faster than the list handles them (a real terminal delivers a burst
        # at once) toggle the option each key was on, not the one highlighted last.
        listing.focus()
        listing.highlighted = 0  # type: ignore[attr-defined]
        listing.action_select()  # type: ignore[attr-defined]
        listing.action_cursor_down()  # type: ignore[attr-defined]
        listing.action_select()  # type: ignore[attr-defined]
        await until(pilot, lambda: len(peer.commands) == 2, "the second selection")
        assert peer.commands[1] == FeaturesCommand(select=["robot.speed"])
        listing.action_select()  # type: ignore[attr-defined]
        listing.action_cursor_up()  # type: ignore[attr-defined]
        listing.action_select()  # type: ignore[attr-defined]
        await until(pilot, lambda: len(peer.commands) == 3, "the third selection")
        assert peer.commands[2] == FeaturesCommand(
            select=["wall.left", "wall.right", "robot.speed"]
        )
        app.part(MapView).focus()
        await pilot.press("t")
        await until(pilot, lambda: app.recording == "demo-7", "the demonstration")
        assert peer.commands[-1] == DemoCommand(
            action="start", features=["wall.left", "wall.right", "robot.speed"]
        )
        assert "REC demo-7" in screen_text(app).splitlines()[0]
        assert "Stop demonstration" in screen_text(app)
        assert listing.disabled  # no changing features mid-demonstration
        await pilot.press("t")
        await until(pilot, lambda: app.recording is None, "the stop")
        assert peer.commands[-1] == DemoCommand(action="stop")

    run_app(session, script)


def test_map_is_fetched_once_the_robot_appears(bus: tuple[ScriptedPeer, zenoh.Session]) -> None:  # noqa: F811
    peer, session = bus

    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        await until(pilot, lambda: "not running" in message(app), "the missing-robot notice")
        assert app.query_one(MapView).world is None
        peer.serve_robot()
        await until(pilot, lambda: app.query_one(MapView).world is not None, "the map")
        assert "test-room" in screen_text(app).splitlines()[1]
        assert "robot●" in screen_text(app).splitlines()[0]

    run_app(session, script)


def test_hints_name_the_bus_the_console_joined_and_went_away_clears(
    bus: tuple[ScriptedPeer, zenoh.Session],  # noqa: F811
) -> None:
    peer, session = bus
    flags = ZenohOptions(connect=("tcp/127.0.0.1:7447",), multicast=False)

    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        await until(pilot, lambda: "not running" in message(app), "the missing-robot notice")
        assert "apprentice up --listen tcp/127.0.0.1:7447" in app.query_one(MapView).waiting
        assert "Start everything with: apprentice up" in screen_text(app)
        token = peer.session.liveliness().declare_token(keys.alive_key("r1", "segmenter"))
        await until(pilot, lambda: "segmenter" in app.services, "the segmenter")
        token.undeclare()
        await until(pilot, lambda: "segmenter service went away" in message(app), "went away")
        token = peer.session.liveliness().declare_token(keys.alive_key("r1", "segmenter"))
        await until(pilot, lambda: "segmenter service is back" in message(app), "back")
        assert "went away" not in screen_text(app)
        token.undeclare()
        await until(pilot, lambda: "segmenter service went away" in message(app), "went away")
        await pilot.press("c")
        assert "apprentice robot --robot r1 --connect tcp/127.0.0.1:7447 --no-multicast" in message(
            app
        )

    run_app(session, script, flags)


@pytest.mark.parametrize("size", [(80, 24), (120, 40)])
def test_summary_lines_fit_the_log_and_the_status_bar_fits_the_width(
    bus: tuple[ScriptedPeer, zenoh.Session],  # noqa: F811
    size: tuple[int, int],
) -> None:
    from services.segmenter.methods import METHODS

    peer, session = bus
    peer.serve_robot()
    for name in ("features", "segmenter", "mirror"):
        peer._declared.append(peer.session.liveliness().declare_token(keys.alive_key("r1", name)))
    features = ["wall.left", "wall.right"]

    def boundary(index: int) -> Boundary:
        return Boundary(
            robot="r1",
            demo="demo-12",
            index=index,
            t=10.0 * index,
            features=features,
            candidates=[],
            score=0.9,
            quorum=2,
        )

    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        log = app.query_one(BoundaryLog)
        await until(pilot, lambda: app.query_one(MapView).frame, "the map")
        started = DemoStarted(robot="r1", demo="demo-12", t=0.0, rate=10, features=SPECS[:2])
        peer.publish(peer.demo, started)
        await until(pilot, lambda: app.recording == "demo-12", "the demonstration")
        await pilot.press("r")
        many = [Point(x=1.0 + i, y=2.0) for i in range(5)]
        peer.publish(peer.state, state(123.4, 1.0, 2.0, nav="driving", waypoints=many))
        await until(pilot, lambda: "123.4" in screen_text(app).splitlines()[0], "the state")
        status = screen_text(app).splitlines()[0]
        # Everything that matters fits: the services, the recording, time, driving, mode.
        assert "REC demo-12" in status and "driving (5 wp)" in status and "REPLACE" in status
        assert "…" not in status and len(status.rstrip()) <= size[0]
        segments = [
            Segment(index=i, t_start=10.0 * (i - 1), t_end=10.0 * i, features=features)
            for i in (1, 2, 3)
        ]
        summary = DemoSummary(
            robot="r1",
            demo="demo-12",
            t_start=0.0,
            t_end=125.5,
            boundaries=[boundary(i) for i in (1, 2)],
            segments=segments,
            params=METHODS["paper"].params,
        )
        peer.publish(peer.demo, summary)
        await until(pilot, lambda: log.summarised, "the summary")
        await pilot.pause(0.2)
        assert log.border_title == "Boundaries · paper"  # the method the segmenter ran
        assert "method paper" in message(app)
        logical = sum(entry.count("\n") + 1 for entry in log.entries)
        if size[0] >= 120:  # nothing wraps at 120 columns
            assert len(log.lines) == logical, [s.text for s in log.lines]

    run_app(session, script, size=size)
