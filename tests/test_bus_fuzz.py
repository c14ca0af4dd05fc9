"""Hostile payloads through every service's real handlers: 0 crashes, 0 unanswered queries.

Each service's handlers (the code its Zenoh callbacks and worker run) get at least
10,000 payloads: a fixed corpus (deep nesting, huge arrays, NaN and Infinity, wrong tags,
absurd values, times going backwards, '*' robot ids, random bytes) plus payloads that
hypothesis generates from the message schemas and from free JSON. After each flood the
service still does its job exactly (live equals offline), and its RSS growth is measured
(reported; asserted under 50 MB). One end-to-end test sends a flood over real sessions
between a demonstration's frames. Every test is bounded in time.
"""

from __future__ import annotations

import io
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec
import pytest
import zenoh
from fuzz_payloads import FakePayload, N, hostile_payloads, report, rss
from test_robot_safety import FakeQuery
from test_segmenter_service_support import (
    Collector,
    FeaturePublisher,
    as_dicts,
    batch_boundaries,
    segmenter_running,
)

from protocol import keys
from protocol.bus import Inbox
from protocol.errors import ProtocolError
from protocol.messages import (
    Bounds,
    CommandReply,
    DemoEnded,
    DemoStarted,
    Detections,
    FeatureFrame,
    FeatureStream,
    GripperState,
    Pose2D,
    RobotState,
    Scan,
    WorldMap,
    decode,
    encode,
)
from services.features.engine import FeatureEngine
from services.features.service import StartLimiter, TimeGate, _handle
from services.robot.bus import COMMAND_TYPES, Bus
from services.robot.service import _answer
from services.segmenter.service import SegmenterConfig, _Service
from services.segmenter.synthetic import make_demo
from services.watch import WatchConfig, _decode, _Printer
from sim.simulation import Simulation
from sim.worlds import load


@pytest.fixture(scope="module")
def hostile() -> list[bytes]:
    """At least :data:`N` hostile payloads: the corpus, generated ones, mutations."""
    return hostile_payloads()


@pytest.mark.timeout(300)
def test_the_segmenter_handlers_survive_the_flood_and_still_segment_exactly(
    peers: Callable[[], zenoh.Session], hostile: list[bytes], capsys: pytest.CaptureFixture[str]
) -> None:
    session = peers()
    inbox: Inbox[Any] = Inbox("fuzz", max_items=10, max_bytes=1 << 20)
    service = _Service(session, SegmenterConfig(robot="*"), inbox)
    key = keys.features_key("r1")
    before = rss()
    logging.disable(logging.WARNING)
    try:
        for i, payload in enumerate(hostile):
            service.handle(("frame", key, payload), float(i))
            if i % 100 == 0:
                service.tick(float(i))
        grew = rss() - before
        # Still exact: a whole demonstration through the same handlers, live == offline.
        synthetic = make_demo(3, duration=60.0)
        frames = list(synthetic.frames(robot="r2", demo="demo-9"))
        sent: list[Any] = []
        service.outbox.summary = lambda robot, m: sent.append(m)  # type: ignore[method-assign]
        service.outbox.boundary = lambda robot, m: None  # type: ignore[method-assign]
        service.outbox.candidate = lambda robot, m: None  # type: ignore[method-assign]
        start = DemoStarted(
            robot="r2", demo="demo-9", t=frames[0].t, rate=10.0, features=list(synthetic.specs)
        )
        rkey = keys.features_key("r2")
        service.handle(("frame", rkey, encode(start)), 1e6)
        for frame in frames:
            service.handle(("frame", rkey, encode(frame)), 1e6)
        end = DemoEnded(
            robot="r2", demo="demo-9", t=frames[-1].t, frames=len(frames), seq=len(frames)
        )
        service.handle(("frame", rkey, encode(end)), 1e6)
    finally:
        logging.disable(logging.NOTSET)
        service.outbox.robots.clear()
    assert as_dicts(sent[0].boundaries) == as_dicts(batch_boundaries(synthetic, frames))
    assert len(service.trackers) <= 3  # r1, r2, and nothing made up from payloads
    report("segmenter", grew, capsys)


@pytest.mark.timeout(300)
def test_the_feature_service_handlers_survive_the_flood(
    hostile: list[bytes], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    engine = FeatureEngine(robot="r1", rate=10.0, log_dir=tmp_path)
    engine.set_map(
        WorldMap(robot="r1", world="t", bounds=Bounds(-5, -5, 5, 5), start=Pose2D(0, 0, 0))
    )
    limiter, gate = StartLimiter(30, 60.0), TimeGate()
    before = rss()
    logging.disable(logging.WARNING)
    try:
        for i, payload in enumerate(hostile):
            _handle(
                engine,
                ("state", "scan", "detections")[i % 3],
                payload,
                float(i),
                limiter,
                None,
                gate,
            )
        for i, payload in enumerate(hostile[: N // 5]):  # commands, with their replies
            query = FakeQuery(f"q{i}", replies := [])
            query.payload = FakePayload(payload)  # type: ignore[attr-defined]
            query.key_expr = keys.cmd_key("r1", "demo")  # type: ignore[attr-defined]
            _handle(
                engine, ("cmd/demo", "cmd/features")[i % 2], query, float(i), limiter, None, gate
            )
            assert len(replies) == 1, f"query {i} answered {len(replies)} times"
        grew = rss() - before
        # Still working: a tick of valid messages makes a frame.
        state = RobotState(
            robot="r1", t=5000.0, pose=Pose2D(0, 0, 0), v=0.0, omega=0.0, gripper=GripperState()
        )
        scan = Scan(
            robot="r1",
            t=5000.0,
            angle_min=-1.5,
            angle_increment=0.1,
            range_max=8.0,
            ranges=[8.0] * 31,
        )
        outputs: list[Any] = []
        # The flood's last message came at wall time len(hostile); the gate takes a new
        # robot clock once the old one has been silent for a second of wall time.
        quiet = float(len(hostile)) + 2.0
        for k in range(10):
            t = round(5000.0 + k * 0.1, 3)
            for kind, message in (
                ("state", msgspec.structs.replace(state, t=t)),
                ("detections", Detections(robot="r1", t=t)),
                ("scan", msgspec.structs.replace(scan, t=t)),
            ):
                now = quiet + k * 0.1
                outputs += _handle(engine, kind, encode(message), now, limiter, None, gate)
    finally:
        logging.disable(logging.NOTSET)
    assert any(isinstance(o, FeatureFrame) for o in outputs)
    report("features", grew, capsys)


@pytest.mark.timeout(300)
def test_the_robot_answers_every_hostile_query(
    peers: Callable[[], zenoh.Session], hostile: list[bytes], capsys: pytest.CaptureFixture[str]
) -> None:
    session = peers()
    bus = Bus(session, "r1", blocking=False)
    sim = Simulation(load("single-room"), seed=0)
    handlers = {
        name: bus._on_command(keys.cmd_key("r1", name), kind)
        for name, kind in COMMAND_TYPES.items()
    }
    names = sorted(handlers)
    answered: list[tuple[str, CommandReply]] = []
    before = rss()
    logging.disable(logging.WARNING)
    try:
        for i, payload in enumerate(hostile):
            name = names[i % len(names)]
            query = FakeQuery(f"{name}-{i}", answered)
            query.payload = FakePayload(payload)  # type: ignore[attr-defined]
            query.key_expr = keys.cmd_key("r1", name)  # type: ignore[attr-defined]
            handlers[name](query)
            if i % 50 == 0:
                while _answer(sim, bus, "r1", budget=1.0):
                    pass
        while _answer(sim, bus, "r1", budget=1.0):
            pass
        grew = rss() - before
    finally:
        logging.disable(logging.NOTSET)
        bus.close()
    assert len(answered) == len(hostile), "every query gets exactly one reply"
    assert len({name for name, _ in answered}) == len(hostile)
    report("robot", grew, capsys)


@pytest.mark.timeout(300)
def test_watch_survives_the_flood(hostile: list[bytes], capsys: pytest.CaptureFixture[str]) -> None:
    out, err = io.StringIO(), io.StringIO()
    printer = _Printer(WatchConfig(), out, None, err)
    before = rss()
    for i, payload in enumerate(hostile):
        key = (keys.boundaries_key("r1"), keys.demo_key("r1"))[i % 2]
        event = _decode(key, payload, err)
        if event is not None:
            printer.event(event)
    grew = rss() - before
    assert err.getvalue().count("\n") < 100, "warnings are throttled"
    report("watch", grew, capsys)


def forged(payload: bytes) -> bool:
    """Whether ``payload`` is a well-formed frame, start or end of ``demo-1``."""
    try:
        message = decode(payload, FeatureStream)
    except ProtocolError:
        return False
    return getattr(message, "demo", None) == "demo-1"


@pytest.mark.timeout(300)
def test_end_to_end_a_flood_between_the_frames_leaves_live_equal_to_offline(
    peers: Callable[[], zenoh.Session], hostile: list[bytes]
) -> None:
    service, feature, watcher = peers(), peers(), peers()
    publisher = FeaturePublisher(feature)
    collector = Collector(watcher)
    synthetic = make_demo(5, duration=60.0)
    frames = list(synthetic.frames(demo="demo-1"))
    # 2,500 of them, over real sessions. Left out: perfect forgeries, frames of demo-1
    # whose number and time fit the stream exactly (the corpus's times going backwards
    # include some): without authentication (protocol.security) nothing can tell them
    # from the real ones, and they are accepted in place of them.
    flood = iter([p for p in hostile[::4] if not forged(p)])
    try:
        with segmenter_running(service, SegmenterConfig(robot="r1", end_grace=0.3)):
            publisher.start("demo-1", synthetic.specs, synthetic.rate, frames[0].t, frames[0].seq)
            for frame in frames:
                for _ in range(4):
                    payload = next(flood, None)
                    if payload is not None and len(payload) < (1 << 20):
                        publisher.raw(payload)
                publisher.frame(frame)
            publisher.end("demo-1", frames[-1].t, len(frames))
            summary = collector.wait_summary("demo-1", timeout=60.0)
        assert as_dicts(summary.boundaries) == as_dicts(batch_boundaries(synthetic, frames))
        assert summary.frames == len(frames) and summary.missed == 0
    finally:
        publisher.close()
        collector.close()
