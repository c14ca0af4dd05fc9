"""The mirror's real handlers under more than 10,000 hostile payloads: 0 crashes, bounded.

Every key the mirror reads (state, scan, detections, features, feature specs,
candidates, boundaries, demo, and the map replies) gets the shared flood of
:mod:`fuzz_payloads` (deep nesting, huge arrays, NaN, wrong tags, absurd values, times
going backwards, random bytes, hypothesis and mutations) plus payloads that decode but
carry absurd values within the protocol's bounds (:class:`fuzz_payloads.Absurd`), for
more robots than a ``*`` mirror draws. They go through the subscription callbacks
(:func:`services.mirror.service.sample_handler`), the inbox and the worker that decodes
and draws into a real, size-capped recording. Nothing may raise or be logged as a drawing
failure; the memory grows less than 50 MB over the shared flood, and a second pass of the
payloads that decode adds less than :data:`ABSURD_RSS_LIMIT`; and a clean demonstration
afterwards is drawn exactly.
"""

from __future__ import annotations

import contextlib
import logging
import random
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import zenoh
from fuzz_payloads import Absurd, FakePayload, N, hostile_payloads, report, rss

from protocol import keys
from protocol.errors import ProtocolError
from protocol.messages import (
    MAX_FEATURES,
    Boundary,
    DemoStarted,
    FeatureFrame,
    FeatureSpec,
    GripperState,
    Pose2D,
    RobotState,
    WorldMap,
    decode,
    encode,
)
from services.mirror.core import Mirror
from services.mirror.inbox import EventRings
from services.mirror.maps import MapFetcher
from services.mirror.outputs import OutputConfig, open_recording
from services.mirror.readback import Row, latest, read_rrd, series
from services.mirror.service import (
    MAX_ROBOTS,
    MESSAGE_TYPES,
    PLAIN,
    WITH_HISTORY,
    _Worker,
    sample_handler,
)

#: Kind -> key of a robot, for every key the mirror reads ("map": the fetcher's replies).
KEYS: dict[str, Callable[[str], str]] = {
    **{kind: key_of for kind, (key_of, _) in (PLAIN | WITH_HISTORY).items()},
    "map": keys.map_key,
}
TYPES: dict[str, Any] = {**MESSAGE_TYPES, "map": WorldMap}
#: Payloads that decode, on top of the shared flood.
ABSURD = 3_000
#: Robot ids the flood uses: more than a '*' mirror draws.
ROBOTS = ["r1", *(f"x{n}" for n in range(100))]


class FakeSample:
    """What the subscription callback reads of a ``zenoh.Sample``: a put."""

    kind = zenoh.SampleKind.PUT

    def __init__(self, key_expr: str, payload: FakePayload) -> None:
        self.key_expr = key_expr
        self.payload = payload


def flood(rng: random.Random) -> list[tuple[str, str, bytes]]:
    """``(kind, robot, payload)``: the shared flood on every key, then absurd payloads."""
    kinds = sorted(KEYS)
    out = [
        (kinds[i % len(kinds)], "r1" if i % 5 else ROBOTS[i % len(ROBOTS)], payload)
        for i, payload in enumerate(hostile_payloads())
    ]
    absurd = Absurd(rng)
    for i in range(ABSURD):
        kind = kinds[i % len(kinds)]
        absurd.robot = "r1" if rng.random() < 0.7 else rng.choice(ROBOTS)
        out.append((kind, absurd.robot, absurd.payload(TYPES[kind])))
    return out


def merged(files: list[Path]) -> dict[str, list[Row]]:
    """The rows of several files of one recording, per entity, static first then by time."""
    rows: dict[str, list[Row]] = {}
    for path in files:
        for entity, entity_rows in read_rrd(path).items():
            rows.setdefault(entity, []).extend(entity_rows)
    for entity_rows in rows.values():
        entity_rows.sort(key=lambda r: (r.t is not None, r.t or 0.0, r.row_id))
    return rows


@pytest.mark.timeout(400)
def test_the_mirror_survives_the_flood_and_still_draws_exactly(
    peers: Callable[[], zenoh.Session],
    tmp_path: Path,
    caplog: pytest.LogCaptureFixture,
    capsys: pytest.CaptureFixture[str],
) -> None:
    session = peers()
    save = tmp_path / "fuzz.rrd"
    recording = open_recording(OutputConfig(save=save, max_mb=4, keep=3), name="fuzz")
    mirror = Mirror(recording.stream, ())  # a '*' mirror
    inbox = EventRings()
    maps = MapFetcher(session, inbox)  # not started: the flood brings the maps itself
    worker = _Worker(mirror, maps, session)
    handlers = {kind: sample_handler(inbox, kind) for kind in MESSAGE_TYPES}
    payloads = flood(random.Random(7))
    shared = len(hostile_payloads())
    assert shared >= N
    # The payloads that decode go through twice: the first pass meets 64 new robots (their
    # scenes, series and Rerun's buffers for such sizes), the second must not grow further.
    payloads += payloads[shared:]
    marks = {shared: "shared", len(payloads) - ABSURD: "first pass"}
    caplog.set_level(logging.ERROR, logger="apprentice.mirror")
    before = rss()
    at: dict[str, int] = {}
    logging.disable(logging.WARNING)  # the throttled drop warnings; errors still count
    try:
        for i, (kind, robot, payload) in enumerate(payloads):
            if i in marks:
                worker.process(inbox.take())
                at[marks[i]] = rss()
            key = KEYS[kind](robot)
            if kind == "map":  # as the fetcher hands over a reply that decodes
                with contextlib.suppress(ProtocolError):
                    inbox.put("map", key, decode(payload, WorldMap))
            else:
                handlers[kind](FakeSample(key, FakePayload(payload)))
            if i % 50 == 49:
                worker.process(inbox.take())
                if recording.rotate_if_full():
                    mirror.restate()
        worker.process(inbox.take())
        at["second pass"] = rss()
        drawn = dict(worker.progress())
        # Still exact: a clean demonstration of r1 after the flood, read back below.
        t0 = 5e8
        demo(worker, inbox, t0)
        mirror.finish()
    finally:
        logging.disable(logging.NOTSET)
        recording.close()
        for token in worker.tokens:
            token.undeclare()
    failures = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]
    assert not failures, f"{len(failures)} drawing failures, first: {failures[0]}"
    assert len(worker.tokens) <= MAX_ROBOTS and len(mirror.scenes) <= MAX_ROBOTS
    # What a new file begins with stays bounded: per robot, its styles and three rows per
    # feature series, made-up names given way.
    assert recording.stream.static_rows <= MAX_ROBOTS * (3 * MAX_FEATURES + 20)
    assert sum(n for counts in drawn.values() for k, n in counts.items() if k != "dropped") > 500
    assert recording.files is not None
    rows = merged(sorted(recording.files.kept))
    squares = latest(rows["/r1/boundaries"], "Boxes2D:centers", at=t0 + 9.0)
    assert squares == [pytest.approx([2.5, 1.0])]
    values = [(t, v) for t, v in series(rows["/r1/features/wall.left"]) if t >= t0]
    assert values == [
        (pytest.approx(t0 + k * 0.1), pytest.approx(1.0 + 0.01 * k)) for k in range(90)
    ]
    report("mirror (the shared flood)", at["shared"] - before, capsys)
    first, second = at["first pass"] - at["shared"], at["second pass"] - at["first pass"]
    with capsys.disabled():
        print(
            f"[fuzz] mirror: the absurd payloads grew RSS {first / 2**20:.1f} MiB on the first "
            f"pass, {second / 2**20:.1f} MiB on the second"
        )
    # Payloads at the protocol's bounds (lists of thousands of points, 64 made-up features)
    # make Rerun allocate in bursts; what RSS keeps of that varies by tens of MB from run
    # to run. This bound catches a leak like the blueprint one (1.7 GB), not that noise.
    assert second < ABSURD_RSS_LIMIT, f"a second pass grew RSS {second / 2**20:.1f} MiB"


#: RSS a second pass of the absurd payloads may add (see the test).
ABSURD_RSS_LIMIT = 150 << 20


def demo(worker: _Worker, inbox: EventRings, t0: float) -> None:
    """A clean 9 s demonstration of r1 from ``t0``: states at 20 Hz along y = 1 at
    0.5 m/s, frames at 10 Hz, and one boundary at ``t0 + 5`` (drawn at x = 2.5)."""
    spec = FeatureSpec(name="wall.left", unit="m", low=0.0, high=5.0)
    events: list[tuple[str, Any]] = [
        ("demo", DemoStarted(robot="r1", demo="clean", t=t0, rate=10.0, features=[spec]))
    ]
    for k in range(180):
        t = t0 + k * 0.05
        state = RobotState(
            robot="r1",
            t=t,
            pose=Pose2D(x=0.5 * (t - t0), y=1.0, theta=0.0),
            v=0.5,
            omega=0.0,
            gripper=GripperState(),
        )
        events.append(("state", state))
        if k % 2 == 0:
            frame = FeatureFrame(
                robot="r1",
                t=t,
                seq=k // 2,
                values={"wall.left": 1.0 + 0.01 * (k // 2)},
                demo="clean",
            )
            events.append(("features", frame))
    boundary = Boundary(
        robot="r1",
        demo="clean",
        index=1,
        t=t0 + 5.0,
        features=["wall.left"],
        candidates=[],
        score=1.0,
        quorum=1,
    )
    events.append(("boundaries", boundary))
    handlers = {kind: sample_handler(inbox, kind) for kind in MESSAGE_TYPES}
    for n, (kind, message) in enumerate(events):
        handlers[kind](FakeSample(KEYS[kind]("r1"), FakePayload(encode(message))))
        if n % 10 == 9:
            worker.process(inbox.take())
    worker.process(inbox.take())
