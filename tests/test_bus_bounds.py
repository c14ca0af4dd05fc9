"""Everything a peer can fill is bounded: inboxes (count and bytes, before queueing), the
throttled logger, and the per-robot state of a ``*`` segmenter (released when idle)."""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Callable

import pytest
import zenoh
from test_segmenter_service_support import segmenter_running, wait_until

from protocol import keys
from protocol.bus import Inbox, Throttle
from protocol.messages import FeatureFrame, encode
from services.segmenter.service import SegmenterConfig


def test_an_inbox_refuses_past_its_count_before_queueing(caplog: pytest.LogCaptureFixture) -> None:
    inbox: Inbox[int] = Inbox("test", max_items=3, max_bytes=1000)
    with caplog.at_level(logging.WARNING):
        accepted = [inbox.offer(i, 10) for i in range(1000)]
    assert accepted == [True] * 3 + [False] * 997
    assert (len(inbox), inbox.bytes, inbox.dropped, inbox.accepted) == (3, 30, 997, 3)
    warned = [r for r in caplog.records if "inbox test full" in r.getMessage()]
    assert len(warned) == 1, "one warning per interval, not one per drop"
    assert [inbox.get_nowait() for _ in range(3)] == [0, 1, 2]
    assert inbox.bytes == 0
    with pytest.raises(queue.Empty):
        inbox.get(timeout=0.01)


def test_an_inbox_refuses_past_its_bytes() -> None:
    inbox: Inbox[str] = Inbox("test", max_items=1000, max_bytes=100)
    assert inbox.offer("a", 60) and not inbox.offer("b", 60) and inbox.offer("c", 40)
    assert inbox.drain() == ["a", "c"] and inbox.bytes == 0 and inbox.dropped == 1


def test_an_inbox_wakes_its_worker() -> None:
    inbox: Inbox[str] = Inbox("test", max_items=10, max_bytes=100)
    threading.Timer(0.05, lambda: inbox.offer("x", 1)).start()
    assert inbox.get(timeout=5.0) == "x"


def test_the_throttle_logs_once_per_interval_with_a_count(
    caplog: pytest.LogCaptureFixture,
) -> None:
    throttle = Throttle(logging.getLogger("test.throttle"), interval=10.0, max_kinds=8)
    with caplog.at_level(logging.WARNING, logger="test.throttle"):
        logged = [throttle.warn("bad/x", "bad x", now=float(i) * 0.01) for i in range(500)]
        assert sum(logged) == 1
        assert throttle.warn("bad/x", "bad x", now=20.0)
    assert "(499 more like it suppressed)" in caplog.records[-1].getMessage()
    for i in range(10_000):  # kinds made of hostile input cannot grow it without bound
        throttle.warn(f"key/{i}", "x", now=30.0)
    assert len(throttle._last) <= 8
    assert throttle.total["key"] == 10_000


def test_a_wildcard_segmenter_releases_idle_robots(peers: Callable[[], zenoh.Session]) -> None:
    # 500 made-up ids once gave 508 liveliness tokens that never went away.
    service, feature, watcher = peers(), peers(), peers()
    tokens: set[str] = set()
    lock = threading.Lock()

    def alive(sample: zenoh.Sample) -> None:
        with lock:
            if sample.kind == zenoh.SampleKind.PUT:
                tokens.add(str(sample.key_expr))
            else:
                tokens.discard(str(sample.key_expr))

    liveliness = watcher.liveliness().declare_subscriber(
        keys.alive_key("*", "segmenter"), alive, history=True
    )
    robots = [f"ghost-{i}" for i in range(40)]
    pubs = [feature.declare_publisher(keys.features_key(r)) for r in robots]
    config = SegmenterConfig(robot="*", release_after=0.5)
    try:
        with segmenter_running(service, config):
            assert wait_until(lambda: bool(pubs[0].matching_status.matching))
            for robot, pub in zip(robots, pubs, strict=True):
                pub.put(encode(FeatureFrame(robot=robot, t=1.0, seq=0, values={})))
            assert wait_until(lambda: len(tokens) == len(robots)), f"{len(tokens)} tokens"
            assert wait_until(lambda: not tokens), f"{len(tokens)} tokens left after release"
    finally:
        liveliness.undeclare()
        for pub in pubs:
            pub.undeclare()


def test_release_after_must_be_positive() -> None:
    with pytest.raises(Exception, match="release"):
        SegmenterConfig(robot="*", release_after=0.0)


def test_the_mirror_inbox_is_bounded_by_bytes_and_by_keys() -> None:
    from services.mirror.inbox import EventRings

    inbox = EventRings(capacity=1000, max_bytes=1000, max_rings=2)
    for _ in range(100):
        inbox.put("boundaries", "k", b"x" * 100)
    assert inbox.bytes == 1000 and inbox.overflowed == 90
    for robot in range(10):
        inbox.put_ring("scan", f"apprentice/@v2/r{robot}/scan", b"s")
    assert inbox.refused_rings == 8
    assert len(inbox.take()) == 10 + 2 and inbox.bytes == 0
