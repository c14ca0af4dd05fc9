"""The console's side of the Zenoh bus: every declaration, decoding, and command sending.

Zenoh callbacks run on a shared dispatch thread, so each one here only decodes and hands
the result on: low-rate events (liveliness, feature specs, boundaries, demonstration
events) are posted as Textual messages (thread-safe); high-rate data (state at 20 Hz,
feature frames) is kept as the latest value under a lock and polled by the app, so a
fast robot never queues up stale screens. Commands go through one FIFO thread, so they
reach the robot in the order the teacher gave them and never block the UI.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import zenoh
import zenoh.ext

from protocol import bus as kit
from protocol import keys
from protocol.bus import Presence, Throttle, service_name
from protocol.errors import ProtocolError
from protocol.messages import (
    Boundary,
    BoxMoved,
    CommandReply,
    DemoEvent,
    DemoSummary,
    FeatureFrame,
    FeatureSpecs,
    FeatureStream,
    LabelStream,
    PerformanceStatus,
    RepertoireView,
    RobotState,
    SegmentStream,
    WorldMap,
    decode,
    encode,
)
from protocol.session import request
from tui.messages import (
    BoundaryReceived,
    BoxMovedReceived,
    BusProblem,
    CommandAnswered,
    DemoEventReceived,
    LabelReceived,
    PerformanceReceived,
    ServiceChanged,
    SpecsReceived,
    WritersChanged,
)

log = logging.getLogger("apprentice.console")

#: How often the same kind of bus problem may be reported to the teacher, seconds.
PROBLEM_INTERVAL = 5.0

#: Services that must have one writer per robot (they hold a ``writer_key`` token each).
WRITERS = ("robot", "segmenter")


@dataclass
class Snapshot:
    """What arrived since the last :meth:`ConsoleBus.take`: the latest state and frame,
    and every pose (t, x, y) in between, so the driven path has no gaps."""

    state: RobotState | None = None
    frame: FeatureFrame | None = None
    poses: list[tuple[float, float, float]] = field(default_factory=list)


class ConsoleBus:
    """Subscriptions, liveliness and commands of one console for one robot.

    ``post`` receives the Textual messages (usually ``app.post_message``); it is called
    from Zenoh's threads and the command thread, so it must be thread-safe.
    """

    def __init__(
        self,
        session: zenoh.Session,
        robot: str,
        post: Callable[[Any], object],
        *,
        command_timeout: float = 5.0,
    ) -> None:
        self.session = session
        self.robot = keys.validate_robot(robot)
        self.post = post
        self.command_timeout = command_timeout
        self._lock = threading.Lock()
        self._latest = Snapshot()
        self._declared: list[Any] = []
        self._problems: dict[str, float] = {}
        self._commands: queue.Queue[tuple[str, Any, str] | None] = queue.Queue()
        self._sender: threading.Thread | None = None
        self._watchers: list[Presence] = []
        self._writers: dict[str, Presence] = {}
        self._throttle = Throttle(log)

    # --- lifecycle ------------------------------------------------------------------------

    def start(self) -> None:
        """Declare the liveliness token, subscribers, and start the command thread."""
        s, robot = self.session, self.robot
        self._declared.append(s.liveliness().declare_token(keys.alive_key(robot, "console")))
        self._watchers.append(
            Presence(
                s,
                keys.alive_key(robot, "*"),
                parse=service_name,
                on_change=self._on_service,
            )
        )
        self._declared.append(s.declare_subscriber(keys.state_key(robot), self._on_state))
        self._declared.append(s.declare_subscriber(keys.features_key(robot), self._on_frame))
        # Published once per push (no history): heard live or not at all, like the state.
        self._declared.append(s.declare_subscriber(keys.box_moved_key(robot), self._on_box_moved))
        for key, callback in (
            (keys.feature_specs_key(robot), self._on_specs),
            (keys.boundaries_key(robot), self._on_boundary),
            (keys.demo_key(robot), self._on_demo),
            (keys.labels_key(robot), self._on_label),
            (keys.performance_key(robot), self._on_performance),
        ):
            sub = zenoh.ext.declare_advanced_subscriber(
                s,
                key,
                callback,
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True),
                recovery=zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True),
                subscriber_detection=True,
            )
            self._declared.append(sub)
            self._declared.append(sub.sample_miss_listener(self._miss_reporter(key)))
        # Who writes the robot's keys: the alive tokens cannot tell two robots apart
        # (Zenoh merges equal tokens: one PUT for two), the writer tokens carry each
        # writer's session id. The console claims nothing, it only watches.
        for service in WRITERS:
            self._writers[service] = Presence(
                s,
                keys.writer_key(robot, service),
                parse=_writer_session,
                on_change=partial(self._on_writer, service),
            )
        self._watchers += self._writers.values()
        self._sender = threading.Thread(
            target=self._send_loop, name="apprentice-console-commands", daemon=True
        )
        self._sender.start()

    def close(self) -> None:
        """Undeclare everything (listeners before their subscribers) and stop the thread."""
        self._commands.put(None)
        for entity in reversed(self._declared):
            try:
                entity.undeclare()
            except zenoh.ZError as exc:  # the session may already be closing
                log.debug("undeclare failed: %s", exc)
        self._declared.clear()
        for watcher in self._watchers:
            watcher.close()
        self._watchers.clear()
        self._writers.clear()
        if self._sender is not None:
            # A request in flight ends within command_timeout; the thread is a daemon,
            # so quitting the console never waits on a robot that stopped answering.
            self._sender.join(timeout=0.5)
            self._sender = None

    # --- high-rate data, polled by the UI ---------------------------------------------------

    def take(self) -> Snapshot:
        """The latest state and frame, and the poses since the last call (then forgotten)."""
        with self._lock:
            snap = self._latest
            self._latest = Snapshot(state=snap.state, frame=snap.frame)
        return snap

    def writers(self) -> dict[str, frozenset[str]]:
        """The sessions (zids) that write this robot's keys now, per service of
        :data:`WRITERS`; more than one is a conflict."""
        return {service: watcher.alive() for service, watcher in self._writers.items()}

    # --- commands -------------------------------------------------------------------------

    def send(self, command_name: str, command: Any, label: str) -> None:
        """Queue ``command`` for ``cmd/<command_name>``; its reply is posted as
        :class:`CommandAnswered` with ``label`` (how the teacher would name it)."""
        self._commands.put((keys.cmd_key(self.robot, command_name), command, label))

    def send_skills(self, command_name: str, command: Any, label: str) -> None:
        """Like :meth:`send`, for the skills service's ``skills/cmd/<command_name>``."""
        self._commands.put((keys.skills_cmd_key(self.robot, command_name), command, label))

    def repertoire(self) -> RepertoireView | None:
        """Ask the skills service for its repertoire (blocking: call from a worker
        thread); ``None`` when no answer decodes within the command timeout."""
        view: RepertoireView | None = kit.get_one(
            self.session,
            keys.repertoire_key(self.robot),
            RepertoireView,
            timeout=min(self.command_timeout, 3.0),
            accept=lambda v: None if v.robot == self.robot else f"robot {v.robot!r} answered",
            throttle=self._throttle,
        )
        return view

    def wait_for_map(
        self,
        *,
        retry: float,
        stop: threading.Event,
        keep_asking: Callable[[], bool],
        on_miss: Callable[[int], None],
    ) -> WorldMap | None:
        """Ask the robot for its map every ``retry`` s until it answers (blocking: call
        from a worker thread); ``None`` once ``stop`` is set or ``keep_asking()`` is false.

        A reply that is an error, does not decode or names another robot is skipped (with
        a throttled warning in the log), so a rogue reply cannot win by being first.
        """

        def check() -> None:
            if not keep_asking():
                raise _GaveUp

        try:
            return kit.wait_for_map(
                self.session,
                self.robot,
                retry=retry,
                query_timeout=min(self.command_timeout, 2.0),
                stop=stop,
                check=check,
                on_miss=on_miss,
                throttle=self._throttle,
            )
        except _GaveUp:
            return None

    def _send_loop(self) -> None:
        while (item := self._commands.get()) is not None:
            key, command, label = item
            try:
                reply = request(self.session, key, command, timeout=self.command_timeout)
            except zenoh.ZError as exc:
                reply = CommandReply(accepted=False, reason=f"could not send to {key}: {exc}")
            verdict = "accepted" if reply.accepted else f"refused: {reply.reason}"
            log.info("%s %s: %s", label, encode(command).decode(), verdict)
            self.post(CommandAnswered(label, command, reply))

    # --- Zenoh callbacks: decode, hand over, return -----------------------------------------

    def _decode(self, sample: zenoh.Sample, kind: Any) -> Any:
        try:
            return decode(sample.payload.to_bytes(), kind)
        except ProtocolError as exc:
            key = str(sample.key_expr)
            log.warning("dropped a bad payload on %s: %s", key, exc)
            self._problem(key, f"bad message on {key}: {exc}")
            return None

    def _problem(self, kind: str, text: str) -> None:
        # A broken publisher at 20 Hz must not flood the teacher's screen.
        now = time.monotonic()
        if now - self._problems.get(kind, -PROBLEM_INTERVAL) >= PROBLEM_INTERVAL:
            self._problems[kind] = now
            self.post(BusProblem(text))

    def _on_service(self, service: str, alive: bool) -> None:
        self.post(ServiceChanged(service, alive))

    def _on_writer(self, service: str, _zid: str, _alive: bool) -> None:
        self.post(WritersChanged(service))

    def _on_state(self, sample: zenoh.Sample) -> None:
        state = self._decode(sample, RobotState)
        if state is None:
            return
        with self._lock:
            self._latest.state = state
            self._latest.poses.append((state.t, state.pose.x, state.pose.y))

    def _on_frame(self, sample: zenoh.Sample) -> None:
        frame = self._decode(sample, FeatureStream)
        if isinstance(frame, FeatureFrame):  # starts and ends come on the demo key too
            with self._lock:
                self._latest.frame = frame

    def _on_specs(self, sample: zenoh.Sample) -> None:
        specs = self._decode(sample, FeatureSpecs)
        if specs is not None:
            self.post(SpecsReceived(specs))

    def _on_boundary(self, sample: zenoh.Sample) -> None:
        message = self._decode(sample, SegmentStream)
        if isinstance(message, Boundary):
            self.post(BoundaryReceived(message))
        elif isinstance(message, DemoSummary):  # after its last boundary, in band
            self.post(DemoEventReceived(message))

    def _on_demo(self, sample: zenoh.Sample) -> None:
        event = self._decode(sample, DemoEvent)
        if event is not None:
            self.post(DemoEventReceived(event))

    def _on_label(self, sample: zenoh.Sample) -> None:
        message = self._decode(sample, LabelStream)
        if message is not None:
            self.post(LabelReceived(message))

    def _on_performance(self, sample: zenoh.Sample) -> None:
        status = self._decode(sample, PerformanceStatus)
        if status is not None:
            self.post(PerformanceReceived(status))

    def _on_box_moved(self, sample: zenoh.Sample) -> None:
        moved = self._decode(sample, BoxMoved)
        if moved is not None:
            self.post(BoxMovedReceived(moved))

    def _miss_reporter(self, key: str) -> Callable[[Any], None]:
        def report(miss: Any) -> None:
            log.warning("missed %d samples on %s", miss.nb, key)
            self._problem("miss:" + key, f"missed {miss.nb} message(s) on {key}")

        return report


class _GaveUp(Exception):
    """The map is no longer wanted (the robot went away, the console is leaving)."""


def _writer_session(key: str) -> str:
    """The session id (zid) of a :func:`~protocol.keys.writer_key` token."""
    return keys.parse_writer_key(key)[2]
