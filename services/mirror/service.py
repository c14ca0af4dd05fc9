"""The mirror service: subscribes to one robot (or every robot) and draws it into Rerun.

``run(session, config, stop)`` declares the subscriptions and a liveliness token
(serving ``*``: one per robot drawn, like the segmenter), then its own thread is the one
worker that decodes and logs; Zenoh callbacks only store payloads in an :class:`EventRings`.
Each subscription's callback runs on its own thread, so messages of different keys can
arrive in any order: markers wait for the frames of their time, squares for the poses.

Boundaries, lifecycle events, feature specs, frames and candidates use advanced
subscribers with history, so a mirror that starts late still draws the current
demonstration's boundaries and series (the robot's poses from before it started are not
on the bus, so those boundaries get no square on the map). A malformed payload is
logged (the key and the failing field) and dropped. When ``stop`` is set, everything
received is drawn, waiting boundaries are placed, and the recording is flushed and closed.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import zenoh
import zenoh.ext as zext

from protocol import keys
from protocol.bus import Presence, Throttle, payload_of
from protocol.errors import KeyFormatError, ProtocolError
from protocol.messages import (
    MAX_PAYLOAD_BYTES,
    Candidate,
    DemoEvent,
    Detections,
    FeatureFrame,
    FeatureSpecs,
    FeatureStream,
    LabelStream,
    RobotState,
    Scan,
    SegmentStream,
    decode,
)
from services.mirror.core import Mirror
from services.mirror.inbox import RING_DEPTH, EventRings, Item
from services.mirror.maps import MapFetcher
from services.mirror.outputs import OutputConfig, open_recording

log = logging.getLogger("apprentice.mirror")

#: kind -> (key builder, message type); "map" comes from the MapFetcher already decoded.
PLAIN: dict[str, tuple[Callable[[str], str], Any]] = {
    "state": (keys.state_key, RobotState),
    "scan": (keys.scan_key, Scan),
    "detections": (keys.detections_key, Detections),
}
#: Kinds whose publishers keep a history cache a late subscriber can ask for (the
#: feature service caches the frames too, so a late mirror still draws whole series).
WITH_HISTORY: dict[str, tuple[Callable[[str], str], Any]] = {
    "features": (keys.features_key, FeatureStream),
    "feature-specs": (keys.feature_specs_key, FeatureSpecs),
    "candidates": (keys.candidates_key, Candidate),
    "boundaries": (keys.boundaries_key, SegmentStream),
    "demo": (keys.demo_key, DemoEvent),
    "labels": (keys.labels_key, LabelStream),
}
MESSAGE_TYPES = {kind: kind_type for kind, (_, kind_type) in (PLAIN | WITH_HISTORY).items()}


@dataclass(frozen=True)
class MirrorConfig:
    """One mirror run: which robot (``*`` for every robot) and where the recording goes."""

    robot: str = "r1"
    outputs: OutputConfig = field(default_factory=OutputConfig)
    map_retry: float = 1.0
    map_timeout: float = 2.0


#: What ``run``'s ``on_progress`` hook receives: per robot, messages drawn by kind
#: (``states``, ``frames``, ``boundaries``, ...) and ``dropped`` payloads.
Progress = dict[str, dict[str, int]]


#: Robots a '*' mirror draws at most; payloads of further robot ids are dropped, so made-up
#: ids cannot grow its scenes, tokens and counters without bound.
MAX_ROBOTS = 64


class _Drops:
    """Counts dropped payloads per key (a bounded number of keys); throttled warnings."""

    def __init__(self, max_keys: int = 4 * MAX_ROBOTS) -> None:
        self.counts: Counter[str] = Counter()
        self._max_keys = max_keys
        self._throttle = Throttle(log)

    def drop(self, key: str, reason: str) -> None:
        if key not in self.counts and len(self.counts) >= self._max_keys:
            key = "(other keys)"
        self.counts[key] += 1
        n = self.counts[key]
        self._throttle.warn(
            f"drop/{key}", f"dropped a payload on {key} ({n} so far on that key): {reason}"
        )

    def by_robot(self) -> Counter[str]:
        out: Counter[str] = Counter()
        for key, n in self.counts.items():
            parts = key.split("/")
            out[parts[2] if len(parts) > 2 else key] += n
        return out


class _Worker:
    """Decodes inbox items and hands them to the :class:`Mirror`; asks for missing maps.

    Serving ``*``, it declares ``alive_key(robot, "mirror")`` for each robot it has drawn
    (as the segmenter does): a token under a wildcard would claim robots that may not exist.
    """

    def __init__(self, mirror: Mirror, maps: MapFetcher, session: zenoh.Session | None) -> None:
        self.mirror = mirror
        self.maps = maps
        self.drops = _Drops()
        self._session = session
        self._seen: set[str] = set()
        self.tokens: list[Any] = []

    def progress(self) -> Progress:
        drops = self.drops.by_robot()
        out = {robot: dict(scene.counts) for robot, scene in self.mirror.scenes.items()}
        for robot, n in drops.items():
            out.setdefault(robot, {})["dropped"] = n
        return out

    def process(self, items: list[Item]) -> None:
        for item in items:
            if item.kind == "miss":
                log.warning(
                    "missed %d sample(s) on %s: the mirror may lack some", item.payload, item.key
                )
            elif item.kind == "robot-left":
                log.info("the robot service of %s left the bus", item.payload)
            elif item.kind == "oversized":
                self.drops.drop(item.key, f"{item.payload}-byte payload over the limit")
            else:
                self._draw(item)

    def _draw(self, item: Item) -> None:
        try:
            robot = keys.robot_of(item.key)
        except KeyFormatError as exc:
            self.drops.drop(item.key, str(exc))
            return
        if robot not in self._seen and len(self._seen) >= MAX_ROBOTS:
            self.drops.drop(item.key, f"already drawing {MAX_ROBOTS} robots, the most it will")
            return
        message = item.payload
        if isinstance(message, bytes):
            try:
                message = decode(message, MESSAGE_TYPES[item.kind])
            except ProtocolError as exc:
                self.drops.drop(item.key, str(exc))
                return
            if item.kind == "features" and not isinstance(message, FeatureFrame):
                return  # a start or end in band: drawn from the demo key's copy
        try:
            if not self.mirror.handle(robot, message):
                self.drops.drop(item.key, "payload names another robot")
                return
        except Exception:  # a drawing bug must not stop the mirror of every other message
            log.exception("failed to draw a %s from %s", type(message).__name__, item.key)
        if robot not in self._seen:
            self._seen.add(robot)
            if self.mirror.scene(robot).world is None:
                self.maps.want(robot)
            if self._session is not None:
                token = self._session.liveliness().declare_token(keys.alive_key(robot, "mirror"))
                self.tokens.append(token)


def run(
    session: zenoh.Session,
    config: MirrorConfig,
    stop: threading.Event,
    *,
    on_progress: Callable[[Progress], None] | None = None,
) -> None:
    """Mirror ``config.robot`` until ``stop`` is set; the recording is complete on return.

    ``on_progress``, if given, is called from the worker after each batch it drew with
    the counts so far (an observer for tests and status lines; it must return quickly).
    """
    robot = keys.validate_robot(config.robot, wildcard=True)
    recording = open_recording(config.outputs, name=f"apprentice mirror {robot}")
    for line in recording.where:
        log.info("%s", line)
    if recording.web_url:
        print(f"Rerun web viewer: {recording.web_url}", flush=True)
    mirror = Mirror(recording.stream, () if robot == keys.ANY_ROBOT else (robot,))
    inbox = EventRings()
    maps = MapFetcher(session, inbox, retry=config.map_retry, timeout=config.map_timeout)
    every_robot = robot == keys.ANY_ROBOT
    worker = _Worker(mirror, maps, session if every_robot else None)
    declared: list[Any] = []
    try:
        if not every_robot:
            worker.tokens.append(
                session.liveliness().declare_token(keys.alive_key(robot, "mirror"))
            )
        declared.extend(_subscribe(session, robot, inbox, maps))
        maps.start()
        if not every_robot:
            maps.want(robot)
        log.info("mirror of %s running", "every robot" if every_robot else robot)
        overflowed = 0
        while not stop.is_set():
            if inbox.wait(0.1):
                worker.process(inbox.take())
                if on_progress is not None:
                    on_progress(worker.progress())
            if recording.rotate_if_full():
                mirror.restate()
            if inbox.overflowed != overflowed:
                log.warning(
                    "the mirror fell behind: %d events dropped", inbox.overflowed - overflowed
                )
                overflowed = inbox.overflowed
    finally:
        for entity in reversed(declared):
            entity.undeclare()
        maps.close()
        worker.process(inbox.take())  # what arrived before the subscriptions closed
        mirror.finish()
        recording.close()
        for token in worker.tokens:
            token.undeclare()
        log.info("mirror stopped; recording closed")


def _subscribe(
    session: zenoh.Session, robot: str, inbox: EventRings, maps: MapFetcher
) -> list[Any]:
    """Declare every subscription of the mirror; returns them for undeclaring."""
    declared: list[Any] = []
    for kind, (key_of, _) in PLAIN.items():
        declared.append(session.declare_subscriber(key_of(robot), sample_handler(inbox, kind)))
    for kind, (key_of, _) in WITH_HISTORY.items():
        key = key_of(robot)
        sub = zext.declare_advanced_subscriber(
            session,
            key,
            sample_handler(inbox, kind),
            history=zext.HistoryConfig(detect_late_publishers=True),
            recovery=zext.RecoveryConfig(heartbeat=True, periodic_queries=None),
            subscriber_detection=True,
        )
        declared.append(sub)
        declared.append(sub.sample_miss_listener(_on_miss(inbox, key)))

    def on_robot(who: str, alive: bool) -> None:
        if alive:
            maps.want(who)  # a robot (re)joined: its world may have changed
        else:
            inbox.put("robot-left", keys.alive_key(who, "robot"), who)

    declared.append(
        Presence(
            session,
            keys.alive_key(robot, "robot"),
            parse=lambda key: keys.parse_alive_key(key)[0],
            on_change=on_robot,
        )
    )
    return declared


def sample_handler(inbox: EventRings, kind: str) -> Callable[[zenoh.Sample], None]:
    """The Zenoh callback of the subscription to ``kind``: it only stores the payload
    (sensor samples in their ring, everything else in the FIFO), refusing an oversized
    one before it is copied."""
    store = inbox.put_ring if kind in RING_DEPTH else inbox.put

    def on_sample(sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.PUT:
            return
        payload = payload_of(sample, MAX_PAYLOAD_BYTES)
        if payload is None:  # refused before it is copied or queued
            inbox.put("oversized", str(sample.key_expr), len(sample.payload))
            return
        store(kind, str(sample.key_expr), payload)

    return on_sample


def _on_miss(inbox: EventRings, key: str) -> Callable[[zext.Miss], None]:
    """A miss listener that reports to the worker (which logs it) instead of logging here."""

    def on_miss(miss: zext.Miss) -> None:
        inbox.put("miss", key, miss.nb)

    return on_miss
