"""The feature service on the bus: robot messages in, feature frames and demonstrations out.

Zenoh callbacks only enqueue: robot messages, commands and the world map go into one
FIFO that the :func:`run` loop drains in arrival order. One queue, not a latest-value
slot per sensor, because a frame must pair the scan of a tick with the state and
detections of that same tick (:mod:`.assembly`), and in ``--max-speed`` mode the robot
runs up to its lead ahead of us: nothing of a tick may be overwritten before its frame.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

from protocol import keys
from protocol.bus import Inbox, Throttle, exact_key_problem, payload_of, wait_for_map
from protocol.errors import ApprenticeError, ProtocolError
from protocol.messages import (
    MAX_FEATURES,
    MAX_PAYLOAD_BYTES,
    CommandReply,
    DemoCommand,
    Detections,
    FeaturesCommand,
    RobotState,
    Scan,
    WorldMap,
    decode,
    encode,
)
from protocol.session import JSON
from services.features.engine import CommandResult, FeatureEngine, FeatureMessage
from services.features.gates import StartLimiter, TimeGate
from services.features.publishers import Publishers
from services.features.recovery import recover_open_logs
from services.features.registry import Registry

log = logging.getLogger("apprentice.features")


@dataclass(frozen=True)
class FeaturesConfig:
    """What ``apprentice features`` was asked to do."""

    robot: str = "r1"
    rate: float = 10.0
    select: tuple[str, ...] = ()  # empty: every feature the world has
    log_dir: Path = Path("out/logs")
    map_retry: float = 0.5  # seconds between requests for the robot's map
    demo_starts: int = 30  # at most this many demonstrations started ...
    demo_window: float = 60.0  # ... per this many wall seconds (more are refused)
    inbox_items: int = 20_000  # robot messages and commands waiting for the loop
    inbox_bytes: int = 64 << 20

    def __post_init__(self) -> None:
        if self.demo_starts < 1 or not self.demo_window > 0:
            raise ApprenticeError(
                f"the demonstration start limit must be >= 1 per > 0 s, got "
                f"{self.demo_starts} per {self.demo_window} s"
            )


#: Robot messages the service listens to: inbox tag -> (key builder, message type).
_SENSORS: dict[str, tuple[Callable[[str], str], type[RobotState | Detections | Scan]]] = {
    "state": (keys.state_key, RobotState),
    "detections": (keys.detections_key, Detections),
    "scan": (keys.scan_key, Scan),
}
#: Malformed commands: one line per command, then at most one per 10 s with a count.
_MALFORMED = Throttle(log)
_COMMANDS: dict[str, type[DemoCommand] | type[FeaturesCommand]] = {
    "demo": DemoCommand,
    "features": FeaturesCommand,
}


def run(session: zenoh.Session, config: FeaturesConfig, stop: threading.Event) -> None:
    """Serve features for ``config.robot`` until ``stop`` is set; undeclares all on return."""
    robot = keys.validate_robot(config.robot)
    engine = FeatureEngine(
        robot=robot, rate=config.rate, log_dir=config.log_dir, select=config.select
    )
    throttle = Throttle(log)
    inbox: Inbox[tuple[str, Any]] = Inbox(
        f"features-{robot}",
        max_items=config.inbox_items,
        max_bytes=config.inbox_bytes,
        throttle=throttle,
    )
    limiter = StartLimiter(config.demo_starts, config.demo_window)
    gate = TimeGate()
    declared: list[Any] = []
    try:
        declared.append(session.liveliness().declare_token(keys.alive_key(robot, "features")))
        publishers = Publishers(session, robot)
        declared.extend(publishers.all)
        for kind, (key_of, _) in _SENSORS.items():
            declared.append(
                session.declare_subscriber(
                    key_of(robot),
                    _enqueue_sample(inbox, kind, throttle),
                )
            )
        for command in _COMMANDS:
            declared.append(
                session.declare_queryable(
                    keys.cmd_key(robot, command),
                    _enqueue_query(inbox, f"cmd/{command}", robot),
                )
            )
        fetcher = threading.Thread(
            target=_fetch_map,
            args=(session, robot, config.map_retry, inbox, stop),
            name=f"features-map-{robot}",
            daemon=True,
        )
        fetcher.start()
        log.info(
            "feature service for robot %s at %g Hz, logs in %s", robot, config.rate, engine.log_dir
        )
        publishers.publish(recover_open_logs(engine.log_dir, robot))  # left open by the last
        try:
            while not stop.is_set():
                try:
                    kind, item = inbox.get(timeout=0.05)
                except queue.Empty:
                    publishers.publish(engine.poll(time.monotonic()))
                    continue
                try:
                    outputs = _handle(engine, kind, item, time.monotonic(), limiter, throttle, gate)
                except Exception:  # a bug on one message must not end every robot's frames
                    log.exception("internal error on a %s message: dropped", kind)
                    if kind.startswith("cmd/"):
                        _refuse(item, "internal error in the feature service")
                    continue
                publishers.publish(outputs)
        finally:
            publishers.publish(engine.close(), mark=False)  # closed again at the next start
            fetcher.join(timeout=config.map_retry + 1.0)
    finally:
        for entity in reversed(declared):
            entity.undeclare()


def _enqueue_sample(
    inbox: Inbox[tuple[str, Any]], kind: str, throttle: Throttle
) -> Callable[[zenoh.Sample], None]:
    """A subscriber callback that only queues the payload (callbacks must not block)."""

    def callback(sample: zenoh.Sample) -> None:
        payload = payload_of(sample, MAX_PAYLOAD_BYTES)
        if payload is None:  # refused before it is copied or queued
            throttle.warn(
                f"oversized/{kind}",
                f"dropped a {len(sample.payload)}-byte payload on {sample.key_expr}: over "
                f"{MAX_PAYLOAD_BYTES} bytes",
            )
            return
        inbox.offer((kind, payload), len(payload))

    return callback


def _enqueue_query(
    inbox: Inbox[tuple[str, Any]], kind: str, robot: str
) -> Callable[[zenoh.Query], None]:
    """A queryable callback that queues the query; the run loop replies to it.

    A query that does not fit (the loop is far behind) is refused at once, retryable, so
    no query is left unanswered.
    """

    key = keys.cmd_key(robot, kind.removeprefix("cmd/"))

    def callback(query: zenoh.Query) -> None:
        wildcard = exact_key_problem(query, key)
        if wildcard is not None:
            _refuse(query, wildcard)
            return
        size = len(query.payload) if query.payload is not None else 0
        if size > MAX_PAYLOAD_BYTES or not inbox.offer((kind, query), size):
            _refuse(query, "the feature service is busy: try again", retryable=True)

    return callback


def _handle(
    engine: FeatureEngine,
    kind: str,
    item: Any,
    now: float,
    limiter: StartLimiter | None = None,
    throttle: Throttle | None = None,
    gate: TimeGate | None = None,
) -> list[FeatureMessage]:
    """Apply one inbox item to the engine; a malformed payload is logged and dropped."""
    if kind == "map":
        return engine.set_map(item)
    if kind.startswith("cmd/"):
        return _serve(engine, kind.removeprefix("cmd/"), item, limiter, now)
    key_of, message_type = _SENSORS[kind]
    try:
        message = decode(item, message_type)
    except ProtocolError as exc:
        text = f"dropped a malformed message on {key_of(engine.robot)}: {exc}"
        if throttle is not None:
            throttle.warn(f"malformed/{kind}/{exc.field}", text, now)
        else:
            log.warning("%s", text)
        return []
    if gate is not None and not gate.admit(kind, message.t, now):
        if throttle is not None:
            throttle.warn(
                f"jump/{kind}",
                f"dropped a {kind} at t={message.t:g} on {key_of(engine.robot)}: more than "
                f"{gate.max_jump:g} s from the last one, and nothing confirms that clock yet",
                now,
            )
        return []
    if isinstance(message, RobotState):
        return engine.on_state(message, now)
    if isinstance(message, Detections):
        return engine.on_detections(message, now)
    return engine.on_scan(message, now)


def _serve(
    engine: FeatureEngine,
    command: str,
    query: zenoh.Query,
    limiter: StartLimiter | None = None,
    now: float = 0.0,
) -> list[FeatureMessage]:
    """Answer one command query and return what the engine wants published."""
    with query:
        payload = query.payload.to_bytes() if query.payload is not None else b""
        try:
            message = decode(payload, _COMMANDS[command])
        except ProtocolError as exc:
            _MALFORMED.warn(
                f"malformed/{command}", f"refused a malformed command on {query.key_expr}: {exc}"
            )
            outcome = CommandResult(CommandReply(accepted=False, reason=str(exc)))
        else:
            if isinstance(message, DemoCommand):
                outcome = _demo(engine, message, limiter, now)
            else:
                outcome = engine.command_features(message)
        if outcome.reply.accepted:
            query.reply(query.key_expr, encode(outcome.reply), encoding=JSON)
        else:
            query.reply_err(encode(outcome.reply), encoding=JSON)
    return outcome.outputs


def _demo(
    engine: FeatureEngine, command: DemoCommand, limiter: StartLimiter | None, now: float
) -> CommandResult:
    """A demonstration command, starts limited in rate (see :class:`StartLimiter`)."""
    if command.action == "start" and limiter is not None and engine.demo is None:
        wait = limiter.wait(now)
        if wait > 0:
            return CommandResult(
                CommandReply(
                    accepted=False,
                    reason=f"too many demonstrations started: at most {limiter.limit} per "
                    f"{limiter.window:g} s; the next may start in {wait:.1f} s",
                    retryable=True,
                )
            )
    outcome = engine.command_demo(command)
    if command.action == "start" and outcome.reply.accepted and limiter is not None:
        limiter.took(now)
    return outcome


def _refuse(query: zenoh.Query, reason: str, *, retryable: bool = False) -> None:
    """Answer ``query`` with a refusal, if it was not answered yet."""
    answer = CommandReply(accepted=False, reason=reason, retryable=retryable)
    try:
        with query:
            query.reply_err(encode(answer), encoding=JSON)
    except zenoh.ZError:
        pass  # answered (and finalised) before the error


def usable_map(world_map: WorldMap) -> str | None:
    """Why the feature service cannot use ``world_map`` (or ``None``): checked before it is
    taken, so a rogue reply (64 boxes: more features than a frame may carry) is skipped
    instead of ending the service as the first reply once did."""
    try:
        registry = Registry.for_map(world_map)
    except (ApprenticeError, ValueError) as exc:
        return str(exc)
    if len(registry.names) > MAX_FEATURES:
        return f"{len(registry.names)} features, more than the {MAX_FEATURES} a frame may carry"
    return None


def _fetch_map(
    session: zenoh.Session,
    robot: str,
    retry: float,
    inbox: Inbox[tuple[str, Any]],
    stop: threading.Event,
) -> None:
    """Ask the robot for its map until it answers (runs in its own thread: ``get`` blocks)."""
    key = keys.map_key(robot)

    def waiting(attempt: int) -> None:
        # Say so on the first miss and then every tenth, not once a second forever.
        if attempt == 1 or attempt % 10 == 0:
            log.info(
                "waiting for the robot's map on %s (attempt %d): is 'apprentice robot "
                "--robot %s' running?",
                key,
                attempt,
                robot,
            )

    world_map = wait_for_map(
        session,
        robot,
        retry=retry,
        query_timeout=retry,
        stop=stop,
        accept=usable_map,
        on_miss=waiting,
    )
    if world_map is None:
        return  # stopped
    log.info("got the map of world %s from robot %s", world_map.world, robot)
    while not inbox.offer(("map", world_map)) and not stop.wait(0.1):
        pass  # the map must get through: retry while the inbox is full
