"""The skills service: behavior labels for every closed segment, and the repertoire.

Subscribes to one robot's state, scan and detections (to rebuild the context track,
:mod:`services.skills.recorder`), its demonstration events and its boundaries (advanced
subscribers with history, so a late start still follows the demonstration). Out:

- ``labels_key``: a :class:`SegmentLabel` after each boundary, for the segment it
  closed, and for the last segment after the summary (advanced publisher with history);
- ``repertoire_key``: a queryable answering the :class:`RepertoireView`;
- ``skills_cmd_key(robot, "rename")``: the teacher renames a behavior
  (:class:`RenameBehavior` -> :class:`CommandReply`, refused with the reason);
- a liveliness token ``alive_key(robot, "skills")``.

Callbacks only queue raw samples (with who published them and when, :func:`_stamp`);
the thread calling :func:`run` decodes and processes them. A malformed
payload is logged (throttled) and dropped.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh
import zenoh.ext as zext

from protocol import keys
from protocol.bus import wait_for_map
from protocol.errors import ApprenticeError, ProtocolError
from protocol.messages import (
    BehaviorRenamed,
    Boundary,
    CommandReply,
    DemoEnded,
    DemoEvent,
    DemoStarted,
    DemoSummary,
    Detections,
    RenameBehavior,
    RepertoireView,
    RobotState,
    Scan,
    SegmentStream,
    decode,
    encode,
)
from protocol.session import JSON, wait_for_peers
from services.skills import performing
from services.skills.labeler import Labeler
from services.skills.repertoire import THRESHOLD, Repertoire

log = logging.getLogger("apprentice.skills")

LABEL_HISTORY = 10_000


@dataclass(frozen=True)
class SkillsConfig:
    """What ``apprentice skills serve`` runs with."""

    robot: str = "r1"
    store: Path = field(default_factory=lambda: Path("out/skills"))
    rate: float = 10.0
    threshold: float = THRESHOLD
    map_retry: float = 0.5
    #: False: label demonstrations (performances) without adding them to the repertoire.
    learn: bool = True

    def __post_init__(self) -> None:
        keys.validate_robot(self.robot)
        if not 0.0 < self.threshold <= 1.0:
            raise ApprenticeError(f"threshold must be in (0, 1], got {self.threshold}")
        if not 0.0 < self.rate <= 1000.0:
            raise ApprenticeError(f"rate must be in (0, 1000] Hz, got {self.rate}")

    @property
    def repertoire_path(self) -> Path:
        """The repertoire file in the store."""
        return self.store / "repertoire.json"


def open_repertoire(config: SkillsConfig) -> Repertoire:
    """The store's repertoire (new, with the configured threshold, if there is none yet)."""
    repertoire = Repertoire.load(config.repertoire_path)
    if not repertoire.data.demos:
        repertoire.data.threshold = config.threshold
    return repertoire


def run(session: zenoh.Session, config: SkillsConfig, stop: threading.Event) -> None:
    """Serve behavior labels for ``config.robot`` until ``stop`` is set."""
    robot = config.robot
    repertoire = open_repertoire(config)
    repertoire.path = config.repertoire_path
    labeler = Labeler(robot, repertoire, config.store, config.rate, learn=config.learn)
    inbox: queue.Queue[tuple[str, Any]] = queue.Queue()
    declared: list[Any] = []

    def put(kind: str) -> Any:
        return lambda sample: inbox.put(
            (kind, (str(sample.key_expr), sample.payload.to_bytes(), *_stamp(sample)))
        )

    try:
        labels = _labels_publisher(session, robot)
        declared.append(labels)
        # One subscriber for the robot's keys keeps state, scan and detections in order.
        declared.append(session.declare_subscriber(keys.robot_topics_key(robot), put("robot")))
        # A service started late (after a demonstration) must hear its history: let the
        # peers learnt by gossip connect first, as watch does (zenoh 1.10 can otherwise miss
        # the history of a publisher whose declaration comes in after ours).
        wait_for_peers(session)
        history = zext.HistoryConfig(detect_late_publishers=True)
        for kind, key in (("demo", keys.demo_key(robot)), ("boundary", keys.boundaries_key(robot))):
            declared.append(
                zext.declare_advanced_subscriber(session, key, put(kind), history=history)
            )
        declared.append(
            session.declare_queryable(
                keys.skills_cmd_key(robot, "rename"), lambda q: inbox.put(("rename", q))
            )
        )
        declared.append(
            session.declare_queryable(
                keys.repertoire_key(robot), lambda q: inbox.put(("repertoire", q))
            )
        )
        declared.append(
            performing.serve(session, robot, config.store, label_only=labeler.label_only)
        )
        fetcher = threading.Thread(
            target=_fetch_map, args=(session, robot, config.map_retry, inbox, stop), daemon=True
        )
        fetcher.start()
        log.info("skills service for robot %s, repertoire %s", robot, config.repertoire_path)
        warned: dict[str, float] = {}
        alive = False
        while not stop.is_set():
            try:
                kind, item = inbox.get(timeout=0.05)
            except queue.Empty:
                kind, item = "", None
            now = time.monotonic()
            if kind:
                try:
                    _handle(labeler, config, kind, item, now, labels)
                except ProtocolError as exc:
                    key = item[0] if isinstance(item, tuple) else kind
                    if now - warned.get(key, -1e9) > 5.0:
                        warned[key] = now
                        log.warning("dropped a malformed message on %s: %s", key, exc)
            if not alive and labeler.recorder.world is not None:
                # The token once the map is in: whoever sees it can use every key the
                # service serves, and the context track records from that moment (a
                # teacher who starts on seeing it loses no sample to the map fetch).
                declared.append(session.liveliness().declare_token(keys.alive_key(robot, "skills")))
                alive = True
            labeler.recorder.poll(now)
            for label in labeler.poll(now):
                labels.put(encode(label), encoding=JSON)
        fetcher.join(timeout=config.map_retry + 1.0)
    finally:
        for entity in reversed(declared):
            entity.undeclare()


def _labels_publisher(session: zenoh.Session, robot: str) -> Any:
    """The labels key's publisher: history for late views, miss detection, reliable."""
    return zext.declare_advanced_publisher(
        session,
        keys.labels_key(robot),
        encoding=JSON,
        congestion_control=zenoh.CongestionControl.BLOCK,
        reliability=zenoh.Reliability.RELIABLE,
        cache=zext.CacheConfig(max_samples=LABEL_HISTORY),
        publisher_detection=True,
        sample_miss_detection=zext.MissDetectionConfig(heartbeat=None, sporadic_heartbeat=1.0),
    )


_ROBOT_TYPES = {"state": RobotState, "scan": Scan, "detections": Detections}


def _handle(
    labeler: Labeler, config: SkillsConfig, kind: str, item: Any, now: float, labels: Any
) -> None:
    if kind == "map":
        labeler.recorder.set_map(item)
    elif kind == "robot":
        key, payload = item[0], item[1]
        chunk = key.rsplit("/", 1)[-1]
        message_type = _ROBOT_TYPES.get(chunk)
        if message_type is None:
            return  # the robot's other one-chunk keys (features, labels, ...)
        message = decode(payload, message_type)
        if isinstance(message, RobotState):
            labeler.recorder.on_state(message, now)
        elif isinstance(message, Scan):
            labeler.recorder.on_scan(message, now)
        else:
            labeler.recorder.on_detections(message, now)
    elif kind == "boundary":  # boundaries, then the summary, in band (wire @v2)
        _, payload, source, wall = item
        message = decode(payload, SegmentStream)
        if isinstance(message, Boundary):
            labeler.on_boundary(message, now, source)
        else:
            labeler.on_summary(message, now, source, wall)
    elif kind == "demo":
        _, payload, source, wall = item
        event = decode(payload, DemoEvent)
        if isinstance(event, DemoStarted):
            labeler.on_started(event, wall)
        elif isinstance(event, DemoEnded):
            labeler.on_ended(event)
        elif isinstance(event, DemoSummary):
            labeler.on_summary(event, now, source, wall)
    elif kind == "rename":
        _rename(labeler, item, labels)
    elif kind == "repertoire":
        with item:
            view = RepertoireView(
                robot=labeler.robot,
                demos=len(labeler.repertoire.data.demos),
                behaviors=labeler.repertoire.info(),
                path=str(config.repertoire_path),
                tasks=performing.saved_tasks(config.store),
            )
            item.reply(item.key_expr, encode(view), encoding=JSON)


def _rename(labeler: Labeler, query: zenoh.Query, labels: Any) -> None:
    with query:
        payload = query.payload.to_bytes() if query.payload is not None else b""
        try:
            command = decode(payload, RenameBehavior)
            old = labeler.repertoire.find(command.behavior).name
            behavior = labeler.repertoire.rename(command.behavior, command.name)
            labeler.repertoire.save()
        except (ProtocolError, ApprenticeError) as exc:
            log.warning("refused a rename on %s: %s", query.key_expr, exc)
            query.reply_err(encode(CommandReply(accepted=False, reason=str(exc))), encoding=JSON)
            return
        log.info("behavior %s renamed %r", behavior.id, behavior.name)
        # In band with the labels: every view (and a late one, from history) renames it.
        renamed = BehaviorRenamed(
            robot=labeler.robot, behavior=behavior.id, name=behavior.name, old=old
        )
        labels.put(encode(renamed), encoding=JSON)
        query.reply(query.key_expr, encode(CommandReply(accepted=True)), encoding=JSON)


def _fetch_map(
    session: zenoh.Session,
    robot: str,
    retry: float,
    inbox: queue.Queue[tuple[str, Any]],
    stop: threading.Event,
) -> None:
    """Ask the robot for its map until it answers (own thread: ``get`` blocks)."""
    world = wait_for_map(session, robot, retry=retry, query_timeout=retry, stop=stop)
    if world is not None:
        inbox.put(("map", world))


def _stamp(sample: zenoh.Sample) -> tuple[str, float | None]:
    """``(who published it, when)``: the publisher's entity id, and Unix seconds.

    The id is the advanced publisher's (``zid/eid`` from the sample's source info; or
    the timestamp's id): the same for a sample replayed from its history, another for
    the next run's. The time is the sample's timestamp, or now (when it arrived).
    """
    info, stamp = sample.source_info, sample.timestamp
    source = ""
    if info is not None:
        source = f"{info.source_id.zid}/{info.source_id.eid}"
    elif stamp is not None:
        source = str(stamp.get_id())
    if stamp is None:
        return source, time.time()
    try:
        return source, stamp.get_time().timestamp()
    except (AttributeError, ValueError, OverflowError):
        return source, time.time()
