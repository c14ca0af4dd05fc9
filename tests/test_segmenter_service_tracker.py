"""The segmenter service's demonstration bookkeeping without a bus: the orders in which
history can deliver events and frames, and the wall-clock rules, with a fake clock."""

from __future__ import annotations

import dataclasses
import logging
from typing import Any

import msgspec
import pytest

from protocol.messages import (
    Boundary,
    Candidate,
    DemoEnded,
    DemoStarted,
    DemoSummary,
    FeatureFrame,
    SegmenterParams,
)
from services.segmenter.bookkeeping import Throttle, TrackerSettings
from services.segmenter.core import Segmenter, boundary_message
from services.segmenter.synthetic import make_demo
from services.segmenter.tracker import RobotTracker

SYNTHETIC = make_demo(9, duration=60.0)
FRAMES = list(SYNTHETIC.frames(demo="demo-1"))
EXPECTED = [
    msgspec.to_builtins(boundary_message("r1", "demo-1", b))
    for b in Segmenter.from_params(SYNTHETIC.specs, SegmenterParams()).run(FRAMES).boundaries
]
STARTED = DemoStarted(robot="r1", demo="demo-1", t=0.0, rate=10.0, features=list(SYNTHETIC.specs))
ENDED = DemoEnded(robot="r1", demo="demo-1", t=FRAMES[-1].t, frames=len(FRAMES))


class Sink:
    """Collects what a tracker sends out (stands in for the service's publishers)."""

    def __init__(self) -> None:
        self.candidates: list[Candidate] = []
        self.boundaries: list[Boundary] = []
        self.summaries: list[DemoSummary] = []

    def candidate(self, robot: str, message: Candidate) -> None:
        self.candidates.append(message)

    def boundary(self, robot: str, message: Boundary) -> None:
        self.boundaries.append(message)

    def summary(self, robot: str, message: DemoSummary) -> None:
        self.summaries.append(message)


class Cache:
    """Stands in for the feature service's caches: what they hold, and who asked."""

    def __init__(
        self, frames: list[FeatureFrame], events: list[DemoStarted | DemoEnded] | None = None
    ) -> None:
        self._frames = frames
        self._events = events or []
        self.asked: list[tuple[str, str, float]] = []

    def frames(self, robot: str, demo: str, until_t: float) -> list[FeatureFrame]:
        self.asked.append((robot, demo, until_t))
        return self._frames

    def events(self, robot: str) -> list[DemoStarted | DemoEnded]:
        return self._events


def tracker(**settings: Any) -> tuple[RobotTracker, Sink]:
    sink = Sink()
    log = logging.getLogger("apprentice.segmenter")
    chosen = dataclasses.replace(TrackerSettings(), **settings)
    return RobotTracker("r1", chosen, sink, Throttle(log)), sink


def test_end_before_the_frames_waits_for_them() -> None:
    track, sink = tracker()
    track.on_started(STARTED, 0.0)
    track.on_ended(ENDED, 0.0)  # the event history came first
    track.tick(1.0)
    assert sink.summaries == []
    for frame in FRAMES:
        track.on_frame(frame, 1.0)
    assert [msgspec.to_builtins(b) for b in sink.summaries[0].boundaries] == EXPECTED
    assert track.finished_reason("demo-1") == "ended"


def test_an_end_whose_frames_never_come_finishes_after_the_grace_without_summary() -> None:
    track, sink = tracker(end_grace=2.0)
    track.on_started(STARTED, 0.0)
    track.on_ended(ENDED, 0.0)
    track.tick(1.9)
    assert track.open_demos == ["demo-1"]
    track.tick(2.0)
    assert track.open_demos == [] and sink.summaries == []


def test_a_stray_old_frame_is_out_of_order_not_a_restart() -> None:
    track, sink = tracker()
    track.on_started(STARTED, 0.0)
    for frame in FRAMES[:100]:
        track.on_frame(frame, 0.0)
    track.on_frame(FRAMES[10], 0.0)  # earlier seq, same demonstration
    assert track.open_demos == ["demo-1"]
    for frame in FRAMES[100:]:
        track.on_frame(frame, 0.0)
    track.on_ended(ENDED, 0.0)
    assert [msgspec.to_builtins(b) for b in sink.summaries[0].boundaries] == EXPECTED


def test_a_restarted_feature_service_may_reuse_a_finished_id() -> None:
    track, sink = tracker()
    track.on_started(STARTED, 0.0)
    for frame in FRAMES:
        track.on_frame(frame, 0.0)
    track.on_ended(ENDED, 0.0)
    assert len(sink.summaries) == 1
    track.on_frame(FRAMES[5], 0.0)  # a late frame of the finished one: dropped
    track.on_started(STARTED, 1.0)  # a new run hands out demo-1 again
    for frame in FRAMES:
        track.on_frame(frame, 1.0)
    track.on_ended(ENDED, 1.0)
    assert len(sink.summaries) == 2
    assert sink.summaries[0].boundaries == sink.summaries[1].boundaries


def test_idle_timeout_counts_wall_time_since_the_last_frame() -> None:
    track, sink = tracker(idle_timeout=5.0)
    track.on_started(STARTED, 0.0)
    for n, frame in enumerate(FRAMES[:200]):
        track.on_frame(frame, n / 10)  # 20 s of frames: never idle for 5 s
        track.tick(n / 10)
    assert sink.summaries == []
    track.tick(19.9 + 4.5)
    assert sink.summaries == []
    track.tick(19.9 + 5.5)
    assert sink.summaries[0].t_end == FRAMES[199].t
    assert track.finished_reason("demo-1") == "timed out"


def test_throttle_logs_the_first_and_then_counts(caplog: pytest.LogCaptureFixture) -> None:
    throttle = Throttle(logging.getLogger("apprentice.segmenter"), interval=10.0)
    with caplog.at_level(logging.WARNING):
        for n in range(5):
            throttle.warn("kind", f"trouble {n}", float(n))
        throttle.warn("kind", "trouble again", 10.0)
    assert [r.getMessage() for r in caplog.records] == [
        "trouble 0",
        "trouble again (4 more like it suppressed)",
    ]


def test_frames_of_a_never_started_demonstration_are_dropped_after_the_grace() -> None:
    track, sink = tracker(start_grace=2.0)
    for frame in FRAMES[:50]:
        track.on_frame(frame, 0.0)
    track.tick(2.0)
    assert track.open_demos == [] and track.finished_reason("demo-1") == "never started"
    assert sink.boundaries == [] and sink.summaries == []


def test_a_missing_feature_counts_as_no_data() -> None:
    names = [spec.name for spec in SYNTHETIC.specs]
    thinned = [
        msgspec.structs.replace(f, values={k: v for k, v in f.values.items() if v is not None})
        for f in FRAMES
    ]
    assert any(len(f.values) < len(names) for f in thinned)
    track, sink = tracker()
    track.on_started(STARTED, 0.0)
    for frame in thinned:
        track.on_frame(frame, 0.0)
    track.on_ended(ENDED, 0.0)
    assert [msgspec.to_builtins(b) for b in sink.summaries[0].boundaries] == EXPECTED


def test_first_frames_the_subscription_missed_are_fetched_before_any_boundary() -> None:
    history = Cache(FRAMES[:250])  # the cache, as far as the fetch went
    sink = Sink()
    log = logging.getLogger("apprentice.segmenter")
    track = RobotTracker("r1", TrackerSettings(), sink, Throttle(log), history)
    track.on_started(STARTED, 0.0)
    for frame in FRAMES[200:]:  # the first 200 never came through
        track.on_frame(frame, 0.0)
    track.on_ended(ENDED, 0.0)
    assert history.asked == [("r1", "demo-1", FRAMES[200].t)]
    assert [msgspec.to_builtins(b) for b in sink.boundaries] == EXPECTED
    assert [msgspec.to_builtins(b) for b in sink.summaries[0].boundaries] == EXPECTED


def test_without_the_missed_frames_it_segments_the_rest_and_says_so(
    caplog: pytest.LogCaptureFixture,
) -> None:
    sink = Sink()
    log = logging.getLogger("apprentice.segmenter")
    track = RobotTracker("r1", TrackerSettings(), sink, Throttle(log), Cache([]))
    with caplog.at_level(logging.WARNING):
        track.on_started(STARTED, 0.0)
        for frame in FRAMES[200:]:
            track.on_frame(frame, 0.0)
        track.on_ended(ENDED, 0.0)
        track.tick(TrackerSettings().end_grace)  # 200 frames short: it waits, then gives up
    assert "but its first frame here is at t=20.00" in caplog.text
    assert "200 frames never arrived" in caplog.text
    assert sink.summaries[0].t_start == 0.0


def test_a_lost_start_and_end_are_found_in_the_cache() -> None:
    sink = Sink()
    log = logging.getLogger("apprentice.segmenter")
    cache = Cache([], [STARTED, ENDED])
    track = RobotTracker("r1", TrackerSettings(start_grace=2.0), sink, Throttle(log), cache)
    for frame in FRAMES:  # neither DemoStarted nor DemoEnded came through
        track.on_frame(frame, 0.0)
    track.tick(2.0)
    assert [msgspec.to_builtins(b) for b in sink.summaries[0].boundaries] == EXPECTED
    assert sink.summaries[0].t_end == ENDED.t
