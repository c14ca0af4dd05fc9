"""Bad input to the segmenter service, over real in-process Zenoh peers: each case is
handled as documented in services/segmenter/tracker.py, with a log line, without a crash
and without a boundary from garbage."""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator

import msgspec
import pytest
import zenoh
from test_segmenter_service_support import (
    Collector,
    FeaturePublisher,
    as_dicts,
    batch_boundaries,
    segmenter_running,
    wait_until,
)

from protocol.messages import DemoStarted, FeatureFrame, encode
from services.segmenter.service import SegmenterConfig
from services.segmenter.synthetic import SyntheticDemo, make_demo

FAST = SegmenterConfig(robot="r1", end_grace=0.3)


@pytest.fixture
def bus(
    peers: Callable[[], zenoh.Session],
) -> Iterator[tuple[zenoh.Session, FeaturePublisher, Collector]]:
    """(segmenter session, a feature publisher, a collector), each on its own peer."""
    service, feature, watcher = peers(), peers(), peers()
    publisher = FeaturePublisher(feature)
    collector = Collector(watcher)
    yield service, publisher, collector
    publisher.close()
    collector.close()


def messages(caplog: pytest.LogCaptureFixture) -> str:
    """Every segmenter log message so far, one per line."""
    return "\n".join(r.getMessage() for r in caplog.records if r.name == "apprentice.segmenter")


def demo() -> tuple[SyntheticDemo, list[FeatureFrame]]:
    synthetic = make_demo(3, duration=60.0)
    return synthetic, list(synthetic.frames(demo="demo-1"))


def test_duplicate_and_out_of_order_frames_are_dropped(
    bus: tuple[zenoh.Session, FeaturePublisher, Collector], caplog: pytest.LogCaptureFixture
) -> None:
    service, publisher, collector = bus
    synthetic, frames = demo()
    expected = as_dicts(batch_boundaries(synthetic, frames))
    # A repeated frame (same time, same seq) and a stray old one (earlier time and seq).
    noisy = [*frames[:100], frames[99], *frames[100:200], frames[150], *frames[200:]]
    with (
        caplog.at_level(logging.INFO, logger="apprentice.segmenter"),
        segmenter_running(service, FAST),
    ):
        publisher.play(synthetic, "demo-1", frames=noisy)
        summary = collector.wait_summary("demo-1")
    assert as_dicts(collector.boundaries) == expected == as_dicts(summary.boundaries)
    text = messages(caplog)
    assert "duplicate frame at t=9.900" in text
    assert "out of order frame at t=15.000" in text
    assert "dropped 1 duplicate, 1 out of order" in text
    assert "restarted" not in text  # a stray old seq is not a feature-service restart


def test_values_of_unannounced_features_are_dropped_and_their_frames_kept(
    bus: tuple[zenoh.Session, FeaturePublisher, Collector], caplog: pytest.LogCaptureFixture
) -> None:
    service, publisher, collector = bus
    synthetic, frames = demo()
    expected = as_dicts(batch_boundaries(synthetic, frames))
    # A wild third feature that would make boundaries of its own if it were segmented.
    wild = [
        msgspec.structs.replace(f, values={**f.values, "intruder": float(i % 2)})
        for i, f in enumerate(frames)
    ]
    with (
        caplog.at_level(logging.INFO, logger="apprentice.segmenter"),
        segmenter_running(service, FAST),
    ):
        publisher.play(synthetic, "demo-1", frames=wild)
        summary = collector.wait_summary("demo-1")
    assert as_dicts(collector.boundaries) == expected == as_dicts(summary.boundaries)
    text = messages(caplog)
    assert "feature(s) intruder not in the announced spec (expected f0, f1)" in text
    assert text.count("not in the announced spec") == 1  # throttled, not one per frame
    assert f"{len(frames)} of {len(frames)} frames used" in text


def test_malformed_payloads_are_dropped_and_the_service_keeps_going(
    bus: tuple[zenoh.Session, FeaturePublisher, Collector], caplog: pytest.LogCaptureFixture
) -> None:
    service, publisher, collector = bus
    synthetic, frames = demo()
    expected = as_dicts(batch_boundaries(synthetic, frames))
    bad = [
        b"not json at all",
        b'{"type": "frame", "robot": "r1"}',
        b'{"type": "frame", "robot": "r1", "t": -1.0, "seq": 0, "values": {}}',
        encode(msgspec.structs.replace(frames[10], robot="r2")),  # on r1's key
        encode(DemoStarted(robot="r1", demo="x", t=0.0, rate=10.0, features=[])),
    ]
    with (
        caplog.at_level(logging.INFO, logger="apprentice.segmenter"),
        segmenter_running(service, FAST),
    ):
        publisher.specs(synthetic.specs, synthetic.rate, "demo-1")
        publisher.start("demo-1", synthetic.specs, synthetic.rate, 0.0)
        for i, frame in enumerate(frames):
            if i % 50 == 25 and bad:
                publisher.raw(bad.pop())
            publisher.frame(frame)
        publisher.end("demo-1", frames[-1].t, len(frames))
        summary = collector.wait_summary("demo-1")
    assert not bad
    assert as_dicts(collector.boundaries) == expected == as_dicts(summary.boundaries)
    text = messages(caplog)
    assert "malformed payload on apprentice/@v1/r1/features" in text
    assert "field $.robot" in text and "field $.t" in text


def test_a_demonstration_that_never_ends_times_out_with_its_summary(
    bus: tuple[zenoh.Session, FeaturePublisher, Collector], caplog: pytest.LogCaptureFixture
) -> None:
    service, publisher, collector = bus
    synthetic, frames = demo()
    half = frames[: len(frames) // 2]
    expected = as_dicts(batch_boundaries(synthetic, half))
    config = SegmenterConfig(robot="r1", idle_timeout=1.0, end_grace=0.3)
    with (
        caplog.at_level(logging.INFO, logger="apprentice.segmenter"),
        segmenter_running(service, config),
    ):
        publisher.play(synthetic, "demo-1", frames=half, end=False)
        summary = collector.wait_summary("demo-1")
    assert as_dicts(summary.boundaries) == expected == as_dicts(collector.boundaries)
    assert summary.t_end == half[-1].t
    assert "demonstration demo-1 finished (timed out: no frame for 1 s)" in messages(caplog)


def test_a_feature_service_restart_mid_demonstration_finishes_the_open_one(
    peers: Callable[[], zenoh.Session], caplog: pytest.LogCaptureFixture
) -> None:
    service, first, second, watcher = peers(), peers(), peers(), peers()
    collector = Collector(watcher)
    synthetic, frames = demo()
    half = frames[: len(frames) // 2]
    old = FeaturePublisher(first)
    try:
        with (
            caplog.at_level(logging.INFO, logger="apprentice.segmenter"),
            segmenter_running(service, FAST),
        ):
            old.play(synthetic, "demo-1", frames=half, end=False)
            assert wait_until(lambda: bool(collector.boundaries))
            old.close()  # the feature service dies mid-demonstration ...
            new = FeaturePublisher(second)  # ... and comes back: seq starts over, no demo
            try:
                other = make_demo(4, duration=60.0)
                idle = list(other.frames(demo=None))[:20]
                for frame in idle:
                    new.frame(frame)
                summary = collector.wait_summary("demo-1")
                # The new run's own demonstration is segmented normally.
                fresh = [
                    msgspec.structs.replace(f, seq=f.seq + len(idle))
                    for f in other.frames(demo="demo-2")
                ]
                new.play(other, "demo-2", frames=fresh)
                second_summary = collector.wait_summary("demo-2")
            finally:
                new.close()
        assert as_dicts(summary.boundaries) == as_dicts(batch_boundaries(synthetic, half))
        assert as_dicts(second_summary.boundaries) == as_dicts(batch_boundaries(other, fresh))
        text = messages(caplog)
        assert "feature frame seq went back" in text
        assert "demonstration demo-1 finished (interrupted: the feature service restarted" in text
    finally:
        collector.close()


def test_frames_moving_on_without_demo_ended_finish_the_demonstration(
    bus: tuple[zenoh.Session, FeaturePublisher, Collector], caplog: pytest.LogCaptureFixture
) -> None:
    service, publisher, collector = bus
    synthetic, frames = demo()
    half, rest = frames[: len(frames) // 2], frames[len(frames) // 2 :]
    with (
        caplog.at_level(logging.INFO, logger="apprentice.segmenter"),
        segmenter_running(service, FAST),
    ):
        publisher.play(synthetic, "demo-1", frames=half, end=False)  # DemoEnded lost
        for frame in rest[:10]:
            publisher.frame(msgspec.structs.replace(frame, demo=None))
        summary = collector.wait_summary("demo-1")
    assert as_dicts(summary.boundaries) == as_dicts(batch_boundaries(synthetic, half))
    assert "finished (interrupted: frames moved on and no DemoEnded came)" in messages(caplog)


def test_frames_before_their_demo_started_are_held_and_specs_stand_in_for_a_lost_start(
    bus: tuple[zenoh.Session, FeaturePublisher, Collector], caplog: pytest.LogCaptureFixture
) -> None:
    service, publisher, collector = bus
    synthetic, frames = demo()
    expected = as_dicts(batch_boundaries(synthetic, frames))
    # A grace long enough that demo-1's DemoStarted, sent after its frames, is in time.
    config = SegmenterConfig(robot="r1", end_grace=1.5)
    with (
        caplog.at_level(logging.INFO, logger="apprentice.segmenter"),
        segmenter_running(service, config),
    ):
        # demo-1: every frame first, DemoStarted after (as history can deliver them).
        for frame in frames:
            publisher.frame(frame)
        publisher.start("demo-1", synthetic.specs, synthetic.rate, 0.0)
        publisher.end("demo-1", frames[-1].t, len(frames))
        first = collector.wait_summary("demo-1")
        # demo-2: no DemoStarted at all, only the feature specs naming it.
        again = [msgspec.structs.replace(f, demo="demo-2", seq=f.seq + len(frames)) for f in frames]
        publisher.specs(synthetic.specs, synthetic.rate, "demo-2")
        for frame in again:
            publisher.frame(frame)
        publisher.end("demo-2", frames[-1].t, len(frames))
        second = collector.wait_summary("demo-2")
    assert as_dicts(first.boundaries) == expected
    assert [b.t for b in second.boundaries] == [b["t"] for b in expected]
    assert "no DemoStarted for demo-2 within 1.5 s; starting it from the announced" in messages(
        caplog
    )


def test_an_end_without_start_or_frames_publishes_no_summary(
    bus: tuple[zenoh.Session, FeaturePublisher, Collector], caplog: pytest.LogCaptureFixture
) -> None:
    service, publisher, collector = bus
    synthetic, frames = demo()
    with (
        caplog.at_level(logging.INFO, logger="apprentice.segmenter"),
        segmenter_running(service, FAST),
    ):
        publisher.end("demo-0", 5.0, 50)  # its start and frames are long gone
        publisher.play(synthetic, "demo-1", frames=frames)
        collector.wait_summary("demo-1")
    assert collector.summaries("demo-0") == []
    assert "demonstration demo-0 ended but neither its start nor any of its frames" in messages(
        caplog
    )
