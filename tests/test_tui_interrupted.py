"""The console shows an interrupted demonstration's summary as provisional, and its final
summary in the same place (issue 23), over real Zenoh sessions."""

from __future__ import annotations

from typing import Any

import zenoh
from test_tui_app import ScriptedPeer, bus, run_app, until
from test_tui_conflicts import boundary

from protocol.messages import DemoStarted, DemoSummary, Segment
from tui.app import ApprenticeConsole
from tui.widgets.boundaries import BoundaryLog

__all__ = ["bus"]  # the fixture, shared with test_tui_app

INTERRUPTED = "interrupted: the feature service went away (its liveliness token is gone)"


def summary(demo: str, t_end: float, reason: str = "ended") -> DemoSummary:
    return DemoSummary(
        robot="r1",
        demo=demo,
        t_start=0.0,
        t_end=t_end,
        boundaries=[boundary(1, 2.0)] if demo == "demo-7" else [],
        segments=[Segment(1, 0.0, 2.0), Segment(2, 2.0, t_end)],
        reason=reason,
    )


def test_the_final_summary_takes_the_interrupted_ones_line(
    bus: tuple[ScriptedPeer, zenoh.Session],
) -> None:
    peer, session = bus

    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        log = app.query_one(BoundaryLog)

        def lines(demo: str) -> list[str]:
            return [e for e in log.entries if e.startswith(f"■ {demo} ")]

        peer.publish(peer.demo, DemoStarted(robot="r1", demo="demo-7", t=0.0, rate=10, features=[]))
        peer.publish(peer.boundaries, boundary(1, 2.0))
        peer.publish(peer.boundaries, summary("demo-7", 3.0, INTERRUPTED))
        await until(pilot, lambda: lines("demo-7"), "the interrupted summary")
        assert "interrupted so far (may resume)" in lines("demo-7")[0]
        peer.publish(peer.boundaries, summary("demo-7", 9.0))  # resumed, then ended
        await until(pilot, lambda: "-9.0 s" in "".join(lines("demo-7")), "the final summary")
        (line,) = lines("demo-7")
        assert "interrupted" not in line and "1 boundary, 2 segments, 0.0-9.0 s" in line
        # A provisional summary heard after the final one (history) changes nothing.
        peer.publish(peer.boundaries, summary("demo-8", 5.0))
        await until(pilot, lambda: lines("demo-8"), "demo-8's summary")
        peer.publish(peer.boundaries, summary("demo-8", 4.0, INTERRUPTED))
        await until(
            pilot, lambda: ("r1", "demo-8", "interrupted summary") in log.ledger, "the late one"
        )
        (line,) = lines("demo-8")
        assert "interrupted" not in line and "0.0-5.0 s" in line

    run_app(session, script)
