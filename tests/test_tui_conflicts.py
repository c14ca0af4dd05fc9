"""The console shows a writer conflict (two robots or two segmenters for its robot id),
conflicting boundaries, and every presence change, over real Zenoh sessions.

The second writer is a real :class:`~protocol.bus.WriterGuard` claim on its own session:
exactly what a robot or segmenter service declares when it starts at the same moment as
another (a later one refuses to start: tests/test_bus_writers.py). The real second
segmenter is in test_tui_services.py.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import pytest
import zenoh
from test_tui_app import ScriptedPeer, bus, message, run_app, until

from protocol import keys
from protocol.bus import WriterGuard
from protocol.messages import Boundary, DemoStarted
from protocol.session import JSON
from tui.app import ApprenticeConsole
from tui.capture import screen_text
from tui.widgets import status
from tui.widgets.boundaries import BoundaryLog
from tui.widgets.map import MapView
from tui.widgets.status import MessageLine, StatusBar

__all__ = ["bus"]  # the fixture, shared with test_tui_app

log = logging.getLogger("test.writers")


def boundary(index: int, t: float) -> Boundary:
    return Boundary(
        robot="r1",
        demo="demo-7",
        index=index,
        t=t,
        features=["wall.left", "wall.right"],
        candidates=[],
        score=0.9,
        quorum=2,
    )


def red_spans(app: ApprenticeConsole) -> list[str]:
    """The parts of the status bar drawn on red."""
    text = app.part(StatusBar).render()
    return [
        text.plain[span.start : span.end]
        for span in text.spans
        if "on red1" in str(span.style) or "on red" in str(span.style)
    ]


def test_two_robots_for_the_id_show_red_until_one_goes(peers: Callable[[], zenoh.Session]) -> None:
    peer = ScriptedPeer(peers())
    peer.serve_robot()
    session, rogue = peers(), peers()
    first = WriterGuard(peer.session, "r1", "robot", log)
    first.claim_robot("r1")
    second = WriterGuard(rogue, "r1", "robot", log)

    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        await until(pilot, lambda: app.query_one(MapView).world, "the map")
        await until(pilot, lambda: len(app.bus.writers()["robot"]) == 1, "the robot's token")
        assert "⚠" not in screen_text(app).splitlines()[0] and not red_spans(app)
        second.claim_robot("r1")  # a robot service for r1 started at the same moment
        await until(pilot, lambda: "⚠ 2 robots" in screen_text(app).splitlines()[0], "the flag")
        assert red_spans(app) == [" ⚠ 2 robots "]
        line = app.part(MessageLine)
        assert line.message.startswith("2 robots serve robot 'r1': stop one (sessions ")
        row = screen_text(app).splitlines()[-2]
        assert row.rstrip().endswith(")") and "…" not in row  # all of it fits at 80
        assert line.severity == "error"  # drawn in bold red
        sessions = {str(peer.session.zid())[:8], str(rogue.zid())[:8]}
        assert all(zid in line.message for zid in sessions)
        second.release("r1")  # it stopped
        await until(pilot, lambda: "⚠" not in screen_text(app).splitlines()[0], "the flag to clear")
        assert not red_spans(app)
        assert message(app) == "only one robot for robot 'r1' again"

    try:
        run_app(session, script)
    finally:
        second.close()
        first.close()
        peer.close()


def test_conflicting_boundaries_are_flagged_not_merged(
    bus: tuple[ScriptedPeer, zenoh.Session], peers: Callable[[], zenoh.Session]
) -> None:
    peer, session = bus
    rival = ScriptedPeer(peers())  # a second segmenter's boundaries, on its session
    started = DemoStarted(robot="r1", demo="demo-7", t=0.0, rate=10, features=[])

    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        log = app.query_one(BoundaryLog)
        await until(pilot, lambda: "not running" in message(app), "the missing-robot notice")
        peer.publish(peer.demo, started)
        peer.publish(peer.boundaries, boundary(1, 2.0))
        await until(pilot, lambda: ("r1", "demo-7", "boundary 1") in log.ledger, "boundary 1")
        peer.publish(peer.boundaries, boundary(1, 2.0))  # the same again: a duplicate
        rival.publish(rival.boundaries, boundary(1, 2.6))
        await until(pilot, lambda: "CONFLICT" in message(app), "the conflict")
        assert app.part(MessageLine).severity == "error"
        assert message(app) == (
            "CONFLICT: boundary 1 of r1 demo-7 came twice with different content "
            "(two segmenters for one robot?)"
        )
        # Shown once, as first heard; the other is flagged in red in the log, once.
        assert [e for e in log.entries if e.startswith("#")] == ["#1 2.0s wall.left wall.right"]
        rival.publish(rival.boundaries, boundary(1, 2.6))
        rival.publish(rival.boundaries, boundary(2, 5.0))  # a new boundary from either is logged
        await until(pilot, lambda: ("r1", "demo-7", "boundary 2") in log.ledger, "boundary 2")
        notes = [e for e in log.entries if "CONFLICT" in e]
        assert notes == ["⚠ CONFLICT: boundary 1 of demo-7 came twice, different"]

    try:
        run_app(session, script)
    finally:
        rival.close()


def test_a_presence_change_right_after_a_refusal_is_shown(
    bus: tuple[ScriptedPeer, zenoh.Session], monkeypatch: pytest.MonkeyPatch
) -> None:
    # A "went away" within 6 s of a refusal was not shown: the refusal kept the line.
    # Sticky for a minute here, so the test does not depend on how fast the machine is.
    monkeypatch.setattr(status, "STICKY_SECONDS", 60.0)
    peer, session = bus
    peer.serve_robot()
    peer.refuse = "the robot is blocked"

    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        await until(pilot, lambda: app.query_one(MapView).world, "the map")
        token = peer.session.liveliness().declare_token(keys.alive_key("r1", "segmenter"))
        await until(pilot, lambda: "segmenter" in app.services, "the segmenter")
        await pilot.press("c")
        await until(pilot, lambda: "refused: the robot is blocked" in message(app), "refusal")
        token.undeclare()
        went = "the segmenter service went away: waiting for it"
        await until(pilot, lambda: message(app) == went, "the presence change")
        assert app.part(MessageLine).severity == "warning"
        # Background news does not hide it either.
        peer.publish(peer.demo, DemoStarted(robot="r1", demo="demo-9", t=0.0, rate=10, features=[]))
        await until(pilot, lambda: app.recording == "demo-9", "the demonstration")
        assert message(app) == went
        assert app.part(MessageLine).notice is None
        # The refusal is still on screen too, as a notification.
        assert any("the robot is blocked" in n.message for n in app._notifications)
        # The teacher's own action is answered, and the departure stays in front of it.
        peer.refuse = None
        await pilot.press("o")
        await until(pilot, lambda: message(app) == "gripper open: accepted", "the answer")
        assert app.part(MessageLine).notice == (went, "warning")
        row = screen_text(app).splitlines()[-2]
        assert row.startswith(f" ! {went} │ gripper open: accepted"), row
        # The newest presence change wins.
        token = peer.session.liveliness().declare_token(keys.alive_key("r1", "segmenter"))
        await until(pilot, lambda: message(app) == "the segmenter service is back", "back")
        assert app.part(MessageLine).notice is None and "went away" not in screen_text(app)
        token.undeclare()

    run_app(session, script)


def test_a_rogue_map_reply_does_not_win_and_a_silent_robot_is_reported(
    bus: tuple[ScriptedPeer, zenoh.Session], peers: Callable[[], zenoh.Session]
) -> None:
    peer, session = bus
    rogue = peers()
    answered: list[str] = []

    def rogue_map(query: zenoh.Query) -> None:  # answers first, with junk and an error
        answered.append(str(query.key_expr))
        query.reply(query.key_expr, b'{"tag": "map", "robot": [[[[', encoding=JSON)
        query.reply_err(b"no map here", encoding=JSON)

    queryable = rogue.declare_queryable(keys.map_key("r1"), rogue_map)
    token = rogue.liveliness().declare_token(keys.alive_key("r1", "robot"))

    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        # Only the rogue answers: the console keeps asking, and says so now and then.
        await until(pilot, lambda: "has not sent its map after 5 tries" in message(app), "notice")
        assert app.query_one(MapView).world is None and len(answered) >= 5
        peer.serve_robot()  # the real robot: its map is taken, the rogue's skipped
        await until(pilot, lambda: app.query_one(MapView).world is not None, "the map")
        assert "test-room" in screen_text(app).splitlines()[1]

    try:
        run_app(session, script)
    finally:
        token.undeclare()
        queryable.undeclare()
