"""The online segmenter service: feature streams in, candidates, boundaries and summaries out.

It subscribes (an advanced subscriber with history and late-publisher detection) to the
features key of one robot or of every robot (``*``), which carries each demonstration in
band: ``DemoStarted``, its numbered frames, ``DemoEnded``. A segmenter that starts or
restarts in the middle of a demonstration replays it from the feature service's cache
and reaches the same boundaries, with the same numbers, which it publishes again so its
own cache is complete.

Zenoh callbacks only offer the raw samples to a bounded :class:`~protocol.bus.Inbox`;
the thread calling :func:`run` decodes and processes them in order, one
:class:`~services.segmenter.tracker.RobotTracker` per robot. Nothing on that thread
waits on the bus: a tracker that sees frames of a demonstration it never saw start asks
for a replay of the cache, which a helper thread fetches and offers to the inbox as one
item. Out per robot:

- ``candidates_key``: every candidate point (plain publisher);
- ``boundaries_key``: every boundary as soon as the core is certain of it, then the
  demonstration's ``DemoSummary``, in band (advanced publisher: cache of
  ``boundary_cache`` samples, reliable, blocking, publisher detection, miss detection
  with a sporadic heartbeat) so a late subscriber gets whole demonstrations;
- a liveliness token ``alive_key(robot, "segmenter")``; serving ``*``, one per robot seen
  (a token under a wildcard would claim robots that may not exist), released with the
  robot's state after ``release_after`` idle seconds.

It watches the feature service's liveliness token of every robot it serves: a
demonstration whose feature service went away is finished as interrupted within
``end_grace`` seconds, and resumed if its frames come back (see the tracker).

Malformed payloads, and payloads whose ``robot`` is not the robot of their key, are
dropped with a throttled warning naming the key and the field. The other bad-input rules
are in :mod:`services.segmenter.tracker`. Stopping the service does not finish the open
demonstrations (they did not end): a segmenter started again recovers them from history.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from dataclasses import dataclass, field

import zenoh
import zenoh.ext as zext

from protocol import keys
from protocol.bus import Inbox, Presence, Throttle, WriterGuard, payload_of
from protocol.errors import ApprenticeError, ProtocolError
from protocol.messages import (
    MAX_PAYLOAD_BYTES,
    Boundary,
    Candidate,
    DemoStarted,
    DemoSummary,
    FeatureFrame,
    FeatureStream,
    SegmenterParams,
    decode,
    encode,
)
from protocol.session import JSON
from services.segmenter import shards
from services.segmenter.bookkeeping import TrackerSettings
from services.segmenter.replay import Item, Replayer
from services.segmenter.tracker import RobotTracker

log = logging.getLogger("apprentice.segmenter")

#: How often the wall-clock rules (idle timeout, grace periods) are checked, seconds.
TICK = 0.1


@dataclass(frozen=True)
class SegmenterConfig:
    """What ``apprentice segmenter`` runs with (see ``--help`` for each field)."""

    robot: str = "r1"
    params: SegmenterParams = field(default_factory=SegmenterParams)
    idle_timeout: float = 60.0
    end_grace: float = 2.0
    boundary_cache: int = 10_000
    heartbeat: float = 0.5
    inbox_items: int = 200_000  # a few robots' whole cached demonstrations
    inbox_bytes: int = 128 << 20
    release_after: float = 300.0  # '*': a robot idle this long (wall s) is forgotten
    shard: str | None = None  # '*' shared with other shards (services.segmenter.shards)

    def __post_init__(self) -> None:
        keys.validate_robot(self.robot, wildcard=True)
        if self.shard is not None:
            keys.shard_key("segmenter", self.shard)  # a valid name, or KeyFormatError saying why
            if self.robot != keys.ANY_ROBOT:
                raise ApprenticeError(f"a shard serves '*', not robot {self.robot!r}")
        if not self.idle_timeout > 0 or not self.end_grace >= 0:
            raise ApprenticeError(
                f"idle timeout must be > 0 and end grace >= 0 seconds, got "
                f"{self.idle_timeout} and {self.end_grace}"
            )
        if not self.release_after > 0:
            raise ApprenticeError(f"release after must be > 0 seconds, got {self.release_after}")
        if self.inbox_items < 1 or self.inbox_bytes < 1:
            raise ApprenticeError("the inbox must hold at least one item and one byte")
        if self.boundary_cache < 1:
            raise ApprenticeError("the boundary cache must hold at least one sample")


class _RobotOutputs:
    """The publishers and the liveliness token of one served robot."""

    def __init__(self, session: zenoh.Session, robot: str, config: SegmenterConfig) -> None:
        # Sporadic: a heartbeat only in periods with something new, so an idle robot of a
        # '*' segmenter costs nothing, and a lost last sample is still detected.
        miss = zext.MissDetectionConfig(heartbeat=None, sporadic_heartbeat=config.heartbeat)
        self.candidates = session.declare_publisher(
            keys.candidates_key(robot),
            encoding=JSON,
            congestion_control=zenoh.CongestionControl.BLOCK,
        )
        self.boundaries = zext.declare_advanced_publisher(
            session,
            keys.boundaries_key(robot),
            encoding=JSON,
            congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE,
            cache=zext.CacheConfig(max_samples=config.boundary_cache),
            publisher_detection=True,
            sample_miss_detection=miss,
        )
        self.token = session.liveliness().declare_token(keys.alive_key(robot, "segmenter"))

    def undeclare(self) -> None:
        for entity in (self.token, self.boundaries, self.candidates):
            entity.undeclare()


class _Outbox:
    """Publishes what the trackers produce; declares a robot's outputs on first use."""

    def __init__(
        self, session: zenoh.Session, config: SegmenterConfig, guard: WriterGuard | None = None
    ) -> None:
        self._session = session
        self._config = config
        self.guard = guard
        self.robots: dict[str, _RobotOutputs] = {}

    def outputs(self, robot: str) -> _RobotOutputs:
        found = self.robots.get(robot)
        if found is None:
            if self.guard is not None:
                self.guard.claim_robot(robot)  # never blocks: conflicts are warned about
            found = self.robots[robot] = _RobotOutputs(self._session, robot, self._config)
            log.info("%s: serving (boundaries on %s)", robot, keys.boundaries_key(robot))
        return found

    def candidate(self, robot: str, message: Candidate) -> None:
        self.outputs(robot).candidates.put(encode(message))

    def boundary(self, robot: str, message: Boundary) -> None:
        log.info(
            "%s: %s boundary %d at t=%.2f (%s, score %.2f)",
            robot,
            message.demo,
            message.index,
            message.t,
            "+".join(message.features),
            message.score,
        )
        self.outputs(robot).boundaries.put(encode(message))

    def summary(self, robot: str, message: DemoSummary) -> None:
        self.outputs(robot).boundaries.put(encode(message))  # after its boundaries, in band

    def release(self, robot: str) -> None:
        outputs = self.robots.pop(robot, None)
        if outputs is not None:
            outputs.undeclare()
        if self.guard is not None:
            self.guard.release(robot)

    def undeclare(self) -> None:
        for robot in list(self.robots):
            self.release(robot)


_Item = Item


class _Service:
    """The processing side: decode, route to the robot's tracker, apply wall-clock rules."""

    def __init__(
        self, session: zenoh.Session, config: SegmenterConfig, inbox: Inbox[_Item]
    ) -> None:
        self.config = config
        self.throttle = Throttle(log)
        self.history = Replayer(session, inbox, self.throttle)
        self.guard = WriterGuard(session, config.robot, "segmenter", log)
        self.outbox = _Outbox(session, config, self.guard)
        self.settings = TrackerSettings(
            params=config.params,
            idle_timeout=config.idle_timeout,
            end_grace=config.end_grace,
        )
        self.trackers: dict[str, RobotTracker] = {}
        self.last_seen: dict[str, float] = {}  # robot -> wall time of its last message

    def tracker(self, robot: str, now: float | None = None) -> RobotTracker:
        if now is not None:
            self.last_seen[robot] = now
        found = self.trackers.get(robot)
        if found is None:
            self.outbox.outputs(robot)  # token and publishers before any output
            found = self.trackers[robot] = RobotTracker(
                robot, self.settings, self.outbox, self.throttle, self.history
            )
        return found

    def handle(self, item: _Item, now: float) -> None:
        kind, key, payload = item
        if kind == "miss":
            self.throttle.warn(
                f"miss/{key}",
                f"missed {payload} sample(s) on {key} (publisher gave up on them)",
                now,
            )
            return
        if kind == "replay":
            for cached in (*payload, *self.history.done(key)):
                self._message(key, cached, now)
            return
        self.history.keep(key, payload)  # a replay on its way: handed over after it too
        self._message(key, payload, now)

    def _message(self, key: str, payload: bytes, now: float) -> None:
        try:
            robot = keys.parse_features_key(key)
            message = decode(payload, FeatureStream)
            self._same_robot(key, robot, message.robot)
            tracker = self.tracker(robot, now)
            if isinstance(message, FeatureFrame):
                tracker.on_frame(message, now)
            elif isinstance(message, DemoStarted):
                tracker.on_started(message, now)
            else:
                tracker.on_ended(message, now)
        except ProtocolError as exc:
            where = f" (field {exc.field})" if exc.field else ""
            self.throttle.warn(
                f"malformed/{exc.field}",
                f"malformed payload on {key}{where}: {exc}: dropped",
                now,
            )
        except ApprenticeError as exc:
            self.throttle.warn("refused", f"payload on {key} refused: {exc}: dropped", now)

    @staticmethod
    def _same_robot(key: str, robot: str, claimed: str) -> None:
        if claimed != robot:
            raise ProtocolError(
                f"robot {claimed!r} in a payload on {robot!r}'s key {key}", field="$.robot"
            )

    def tick(self, now: float, sources: frozenset[str] | None = None) -> None:
        """Apply the wall-clock rules; ``sources``: robots whose feature service is alive."""
        for robot, tracker in self.trackers.items():
            if sources is not None and robot in sources:
                tracker.source_back()
            elif sources is not None:
                tracker.source_lost(now)
            tracker.tick(now)
        if self.config.robot == keys.ANY_ROBOT:
            self._release_idle(now)

    def _release_idle(self, now: float) -> None:
        """Serving ``*``: forget robots with nothing open and no message for a while.

        Their tracker, publishers and liveliness token go, so robot ids that come and go
        (or are made up) cannot grow the service without bound; a robot that comes back
        is served afresh.
        """
        for robot, tracker in list(self.trackers.items()):
            idle = now - self.last_seen.get(robot, now)
            if tracker.open_demos or idle < self.config.release_after:
                continue
            self.forget(robot)
            log.info("%s: no message for %.0f s: released", robot, idle)

    def forget(self, robot: str) -> None:
        """Drop ``robot``'s tracker, then its publishers, token and writer token."""
        self.trackers.pop(robot, None)
        self.last_seen.pop(robot, None)
        self.outbox.release(robot)


def run(session: zenoh.Session, config: SegmenterConfig, stop: threading.Event) -> None:
    """Serve ``config.robot`` (or every robot) until ``stop`` is set; undeclares everything."""
    inbox: Inbox[_Item] = Inbox(
        "segmenter", max_items=config.inbox_items, max_bytes=config.inbox_bytes
    )
    service = _Service(session, config, inbox)
    if config.shard is not None:  # its own per-robot subscribers and loop
        try:
            shards.serve(session, config.shard, service, inbox, stop)
        finally:
            service.outbox.undeclare()
            service.guard.close()
        return
    if config.robot != keys.ANY_ROBOT:
        try:  # one segmenter per robot: refuse to be the second
            service.guard.claim(config.robot)
        except ApprenticeError:
            service.guard.close()
            raise

    def on_sample(sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        payload = payload_of(sample, MAX_PAYLOAD_BYTES)
        if payload is None:  # refused before it is copied or queued
            service.throttle.warn(
                "oversized",
                f"payload of {len(sample.payload)} bytes on {key} exceeds "
                f"{MAX_PAYLOAD_BYTES} bytes: dropped",
            )
            return
        inbox.offer(("frame", key, payload), len(payload))

    key = keys.features_key(config.robot)

    def on_miss(miss: zext.Miss) -> None:
        inbox.offer(("miss", key, miss.nb))

    subscriber = zext.declare_advanced_subscriber(
        session,
        key,
        on_sample,
        history=zext.HistoryConfig(detect_late_publishers=True),
        recovery=zext.RecoveryConfig(heartbeat=True, periodic_queries=None),
        subscriber_detection=True,  # publishers can see it joined
    )
    listener = subscriber.sample_miss_listener(on_miss)
    # Whose feature service is alive: a demonstration whose source went away is closed.
    sources = Presence(session, keys.alive_key(config.robot, "features"), parse=_robot_of)
    try:
        if config.robot != keys.ANY_ROBOT:
            # Liveliness token right away, not at the first frame; after the subscriber,
            # so whoever sees the token knows the segmenter is listening.
            service.tracker(config.robot)
        log.info(
            "segmenter for %s: method %s, window %d, tolerance %g s, min agree %d, "
            "idle timeout %g s",
            config.robot,
            getattr(config.params, "method", "paper"),
            config.params.window,
            config.params.tolerance,
            config.params.min_agree,
            config.idle_timeout,
        )
        _loop(service, inbox, stop, sources)
    finally:
        sources.close()
        listener.undeclare()
        subscriber.undeclare()
        service.outbox.undeclare()
        service.guard.close()


def _robot_of(key: str) -> str:
    return keys.parse_alive_key(key)[0]


def _loop(service: _Service, inbox: Inbox[_Item], stop: threading.Event, sources: Presence) -> None:
    next_tick = time.monotonic() + TICK
    while not stop.is_set():
        timeout = max(0.0, next_tick - time.monotonic())
        try:
            item = inbox.get(timeout=timeout)
        except queue.Empty:
            item = None
        now = time.monotonic()
        if item is not None:
            try:
                service.handle(item, now)
            except Exception:  # a bug must not take every robot's segmentation down with it
                log.exception("internal error on %s: message dropped", item[1])
        if now >= next_tick:
            service.tick(now, sources.alive())
            next_tick = now + TICK
