"""The robot service's side of the bus: publishers, command queryables, feature watch.

Zenoh callbacks only decode and hand over: a command (with its query, to be answered
by the simulation thread) goes into a bounded FIFO, ``stop`` and ``pause`` into their own
lane that the simulation thread empties first; a feature frame's time and the feature
service's presence are kept as latest values. Every callback sets ``wake`` so the
simulation loop reacts at once instead of at its next poll.
"""

from __future__ import annotations

import itertools
import logging
import queue
import threading
from dataclasses import dataclass
from typing import Any

import zenoh

from protocol import keys
from protocol.bus import Inbox, Presence, Throttle, exact_key_problem, payload_of
from protocol.errors import ProtocolError
from protocol.messages import (
    MAX_PAYLOAD_BYTES,
    CommandReply,
    FeatureFrame,
    FeatureStream,
    GripperCommand,
    MapObject,
    PauseCommand,
    PutCommand,
    StopCommand,
    TakeCommand,
    VelocityCommand,
    WaitCommand,
    WaypointsCommand,
    decode,
    encode,
)
from protocol.session import JSON
from sim.contact import ContactWatch

log = logging.getLogger("apprentice.robot")

#: The commands this service serves, by queryable name.
COMMAND_TYPES: dict[str, type] = {
    "waypoints": WaypointsCommand,
    "stop": StopCommand,
    "pause": PauseCommand,
    "gripper": GripperCommand,
    "wait": WaitCommand,
    "take": TakeCommand,  # take and put: handled in services/robot/tasks.py
    "put": PutCommand,
}


#: Commands that preempt everything else: handled before any queued command, so a stop
#: never waits behind a flood of waypoint appends being planned.
URGENT = frozenset({"stop", "pause"})
#: Requests waiting for the simulation thread, by count and bytes (checked before queueing;
#: past them a command is refused at once, retryable).
MAX_REQUESTS = 1024
MAX_REQUEST_BYTES = 8 << 20
MAX_URGENT = 256


@dataclass
class Request:
    """A query waiting for the simulation thread: a decoded command, or ``None`` for the map.

    ``arrival`` numbers requests as they came, across lanes: a stop cancels the commands
    that arrived before it and were not handled yet.
    """

    query: zenoh.Query
    key: str
    command: Any | None
    arrival: int = 0


def reply(request: Request, answer: CommandReply) -> None:
    """Answer a command: ``reply`` when accepted, ``reply_err`` with the reason when not."""
    with request.query as query:  # leaving the block finalises the query
        if answer.accepted:
            query.reply(request.key, encode(answer), encoding=JSON)
        else:
            query.reply_err(encode(answer), encoding=JSON)


class Bus:
    """Declares everything the robot service puts on Zenoh; :meth:`close` undeclares it."""

    def __init__(self, session: zenoh.Session, robot: str, *, blocking: bool) -> None:
        self.robot = robot
        self.throttle = Throttle(log)
        self.requests: Inbox[Request] = Inbox(
            f"robot-{robot}-commands",
            max_items=MAX_REQUESTS,
            max_bytes=MAX_REQUEST_BYTES,
            throttle=self.throttle,
        )
        self.urgent: Inbox[Request] = Inbox(
            f"robot-{robot}-urgent", max_items=MAX_URGENT, max_bytes=1 << 20, throttle=self.throttle
        )
        self._arrivals = itertools.count(1)
        self.stop_barrier = 0  # arrival number of the last stop handled
        self.wake = threading.Event()
        self.frame_t: float | None = None  # sim time of the newest feature frame
        self.features_joined = False  # a feature service appeared since last looked
        self.last_tick: list[tuple[zenoh.Publisher, Any]] = []  # the last 10 Hz messages
        self.taught_map: tuple[MapObject, ...] | None = None  # a performance's map boxes
        self.truth: Any = None  # a performance's ground-truth recorder (robot/performance.py)
        congestion = zenoh.CongestionControl.BLOCK if blocking else zenoh.CongestionControl.DROP
        self._declared: list[Any] = []

        def publisher(key: str) -> zenoh.Publisher:
            pub = session.declare_publisher(
                key,
                encoding=JSON,
                congestion_control=congestion,
                reliability=zenoh.Reliability.RELIABLE,
            )
            self._declared.append(pub)
            return pub

        self.state = publisher(keys.state_key(robot))
        self.detections = publisher(keys.detections_key(robot))
        self.scan = publisher(keys.scan_key(robot))
        self.box_moved = publisher(keys.box_moved_key(robot))
        self.contacts = ContactWatch()  # boxes moved by contact (services/robot/contact.py)
        for name, kind in COMMAND_TYPES.items():
            key = keys.cmd_key(robot, name)
            self._declared.append(session.declare_queryable(key, self._on_command(key, kind)))
        velocity_key = keys.velocity_cmd_key(robot)  # skills: services/robot/velocity.py
        self._declared.append(
            session.declare_queryable(velocity_key, self._on_command(velocity_key, VelocityCommand))
        )
        map_key = keys.map_key(robot)
        self._declared.append(session.declare_queryable(map_key, self._on_map(map_key)))
        self._declared.append(session.declare_subscriber(keys.features_key(robot), self._on_frame))
        self._features = Presence(
            session, keys.alive_key(robot, "features"), on_change=self._on_features_alive
        )
        self._declared.append(self._features)
        self._declared.append(session.liveliness().declare_token(keys.alive_key(robot, "robot")))

    # --- callbacks (Zenoh's dispatch thread: never block here) -------------------------

    def _on_command(self, key: str, kind: type) -> Any:
        name = keys.parse_cmd_key(key)[1]
        lane = self.urgent if name in URGENT else self.requests

        def handle(query: zenoh.Query) -> None:
            try:
                wildcard = exact_key_problem(query, key)
                if wildcard is not None:
                    raise ProtocolError(wildcard)
                payload = payload_of(query, MAX_PAYLOAD_BYTES)
                if payload is None:
                    raise ProtocolError(
                        f"command payload over {MAX_PAYLOAD_BYTES} bytes: expected a small "
                        f"{kind.__name__}"
                    )
                command: Any = decode(payload, kind)
            except ProtocolError as exc:
                self.throttle.warn(f"refused/{key}", f"refused a command on {key}: {exc}")
                with query:
                    query.reply_err(
                        encode(CommandReply(accepted=False, reason=str(exc))), encoding=JSON
                    )
                return
            self._offer(lane, Request(query, key, command, next(self._arrivals)), len(payload))

        return handle

    def _on_map(self, key: str) -> Any:
        def handle(query: zenoh.Query) -> None:
            self._offer(self.requests, Request(query, key, None, next(self._arrivals)), 0)

        return handle

    def _offer(self, lane: Inbox[Request], request: Request, size: int) -> None:
        if lane.offer(request, size):
            self.wake.set()
            return
        reply(
            request,
            CommandReply(
                accepted=False,
                reason=f"the robot is busy ({len(lane)} requests waiting): try again",
                retryable=True,
            ),
        )

    def next_request(self) -> Request | None:
        """The next request to handle: every urgent one (stop, pause) first, then FIFO."""
        for lane in (self.urgent, self.requests):
            try:
                return lane.get_nowait()
            except queue.Empty:
                continue
        return None

    def _on_frame(self, sample: zenoh.Sample) -> None:
        try:
            frame = decode(sample.payload.to_bytes(), FeatureStream)
        except ProtocolError as exc:
            self.throttle.warn(
                "malformed/frame", f"dropped a feature frame on {sample.key_expr}: {exc}"
            )
            return
        if not isinstance(frame, FeatureFrame):
            return  # a demonstration's start or end, in band
        if self.frame_t is None or frame.t > self.frame_t:
            self.frame_t = frame.t
        self.wake.set()

    @property
    def features_alive(self) -> frozenset[str]:
        """The feature services' tokens alive now (the robot steps in lockstep if any)."""
        return self._features.alive()

    def _on_features_alive(self, key: str, alive: bool) -> None:
        if alive:
            self.features_joined = True
            log.info("feature service %s is alive: stepping in lockstep with its frames", key)
        else:
            log.info("feature service %s is gone", key)
        self.wake.set()

    # --- publishing ------------------------------------------------------------------

    def publish(self, publisher: zenoh.Publisher, message: Any) -> None:
        """Encode and put one message."""
        publisher.put(encode(message))

    def close(self) -> None:
        """Undeclare everything, newest first; answer any query still waiting."""
        for item in reversed(self._declared):
            try:
                item.undeclare()
            except zenoh.ZError as exc:  # the session may already be closing
                log.debug("undeclare failed: %s", exc)
        self._declared.clear()
        while (request := self.next_request()) is not None:
            reply(request, CommandReply(accepted=False, reason="the robot service is stopping"))
