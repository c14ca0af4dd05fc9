"""The mirror's record says an interrupted summary is provisional; the final one follows."""

from __future__ import annotations

from test_mirror_scene import Recorded, boundary, recorded

from protocol.messages import DemoSummary, Segment

__all__ = ["recorded"]  # the fixture, shared with test_mirror_scene


def test_an_interrupted_summary_is_recorded_as_provisional_then_the_final_one(
    recorded: Recorded,
) -> None:
    mirror, close = recorded()
    for reason, t_end in (("interrupted: the feature service went away", 0.4), ("ended", 0.5)):
        summary = DemoSummary(
            robot="r1",
            demo="d1",
            t_start=0.0,
            t_end=t_end,
            boundaries=[boundary(1, 0.25)],
            segments=[Segment(index=1, t_start=0.0, t_end=0.25), Segment(2, 0.25, t_end)],
            reason=reason,
        )
        assert mirror.handle("r1", summary)
    rec = close()
    texts = [r.get("TextLog:text")[0] for r in rec["/r1/events"]]
    assert texts[-2:] == [
        "demo d1 interrupted, segmented so far (may resume): 1 boundaries, 2 segments: "
        "1 [0.0-0.2 s]; 2 [0.2-0.4 s]",
        "demo d1 segmented: 1 boundaries, 2 segments: 1 [0.0-0.2 s]; 2 [0.2-0.5 s]",
    ]
    levels = [r.get("TextLog:level")[0] for r in rec["/r1/events"]][-2:]
    assert levels == ["WARN", "INFO"]
