"""The scripted teacher: drives one scenario over Zenoh exactly as the console would.

It queries the map, starts a demonstration with the scenario's salient features
(``cmd/demo``), queues the whole script (``cmd/waypoints`` appends and
``cmd/gripper`` with ``queued=True``), watches the robot's state to record the ground
truth (the sim time each part's trigger fires) and the path, waits until the robot
has done every task and is idle, stops the demonstration and collects the boundaries
and the segmenter's summary from the bus.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import zenoh
import zenoh.ext

from protocol import keys
from protocol.bus import Presence, poll, service_name, wait_for_map
from protocol.errors import ApprenticeError, ProtocolError
from protocol.messages import (
    Boundary,
    CommandReply,
    DemoCommand,
    DemoEnded,
    DemoEvent,
    DemoStarted,
    DemoSummary,
    PauseCommand,
    Point,
    RobotState,
    SegmentStream,
    WaypointsCommand,
    WorldMap,
    decode,
)
from protocol.session import JSON, request
from services.demo.route import resolve, script_commands
from services.demo.scenarios import Done, Enters, Near, Scenario, Sees

log = logging.getLogger("apprentice.demo")


@dataclass(frozen=True)
class Progress:
    """What the teacher knows right now (for the progress line)."""

    scenario: str
    t: float
    boundaries: int
    tasks_done: int
    tasks_total: int
    label: str


@dataclass(frozen=True)
class TeacherConfig:
    """How long to wait for things, in wall-clock seconds."""

    robot: str = "r1"
    discovery_timeout: float = 30.0
    run_timeout: float = 900.0
    summary_timeout: float = 30.0
    services: tuple[str, ...] = ("robot", "features", "segmenter")


@dataclass
class TruthEvent:
    """A ground-truth event at sim time ``t``: the labeled behavior changes.

    With ``dont_care`` the label stays the same (``before == after``, say a corner turned
    while following the same wall): not a boundary, and a boundary found near it is
    neither a hit nor a false positive.
    """

    t: float
    before: str
    after: str
    trigger: str
    dont_care: bool = False


@dataclass
class TeacherResult:
    """Everything one scripted run produced."""

    scenario: str
    demo: str
    t_start: float
    t_end: float
    truth: list[TruthEvent]
    parts: list[tuple[str, float, float]]
    path: list[tuple[float, float, float, float]]  # (t, x, y, theta)
    boundaries: list[Boundary]
    summary: DemoSummary | None
    log_path: str | None
    world_map: WorldMap
    warnings: list[str] = field(default_factory=list)


class _Bus:
    """Subscriptions the teacher holds; callbacks only hand data over (never block)."""

    def __init__(self, session: zenoh.Session, robot: str) -> None:
        self.states: queue.Queue[RobotState] = queue.Queue()
        self.lock = threading.Lock()
        self.latest: RobotState | None = None
        self.boundaries: dict[tuple[str, int], Boundary] = {}
        self.events: list[DemoEvent] = []
        self.changed = threading.Condition(self.lock)
        self._subs: list[Any] = [
            session.declare_subscriber(keys.state_key(robot), self._on_state),
            zenoh.ext.declare_advanced_subscriber(
                session,
                keys.boundaries_key(robot),
                self._on_boundary,
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True),
            ),
            zenoh.ext.declare_advanced_subscriber(
                session,
                keys.demo_key(robot),
                self._on_demo,
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True),
            ),
        ]

    def _on_state(self, sample: zenoh.Sample) -> None:
        try:
            state = decode(sample.payload.to_bytes(), RobotState)
        except ProtocolError as exc:
            log.warning("dropped a state on %s: %s", sample.key_expr, exc)
            return
        with self.lock:
            self.latest = state
        self.states.put(state)

    def _on_boundary(self, sample: zenoh.Sample) -> None:
        # Boundaries, then the demonstration's summary, in band on one key.
        try:
            message = decode(sample.payload.to_bytes(), SegmentStream)
        except ProtocolError as exc:
            log.warning("dropped a message on %s: %s", sample.key_expr, exc)
            return
        with self.changed:
            if isinstance(message, Boundary):
                self.boundaries[(message.demo, message.index)] = message
            else:
                self.events.append(message)
            self.changed.notify_all()

    def _on_demo(self, sample: zenoh.Sample) -> None:
        try:
            event = decode(sample.payload.to_bytes(), DemoEvent)
        except ProtocolError as exc:
            log.warning("dropped a demo event on %s: %s", sample.key_expr, exc)
            return
        with self.changed:
            self.events.append(event)
            self.changed.notify_all()

    def boundaries_of(self, demo: str) -> list[Boundary]:
        """Boundaries of ``demo`` received so far, by index."""
        with self.lock:
            found = [b for (d, _), b in self.boundaries.items() if d == demo]
        return sorted(found, key=lambda b: b.index)

    def wait_event(self, kind: type, demo: str, timeout: float) -> DemoEvent | None:
        """The first lifecycle event of type ``kind`` for ``demo``, or None after ``timeout``."""
        deadline = time.monotonic() + timeout
        with self.changed:
            while True:
                for event in self.events:
                    if isinstance(event, kind) and event.demo == demo:
                        return event
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self.changed.wait(min(left, 0.2))

    def close(self) -> None:
        """Undeclare every subscription."""
        for sub in self._subs:
            sub.undeclare()


def query_map(
    session: zenoh.Session, robot: str, timeout: float, check: Callable[[], None] | None = None
) -> WorldMap:
    """Ask the robot service for its map, retrying until it answers or ``timeout`` passes."""
    world = wait_for_map(session, robot, timeout=timeout, retry=0.1, check=check)
    if world is None:
        raise ApprenticeError(
            f"the robot {robot!r} did not answer its map within {timeout:g} s (an error or "
            "malformed reply, if one came, is in the log)"
        )
    return world


def wait_alive(
    session: zenoh.Session,
    robot: str,
    services: tuple[str, ...],
    timeout: float,
    check: Callable[[], None] | None = None,
) -> None:
    """Wait until every service in ``services`` has its liveliness token on the bus.

    ``check()`` runs every poll and may raise to give up (a child process died).
    """

    def ready() -> bool:
        if check is not None:
            check()
        return not presence.missing(services)

    with Presence(session, keys.alive_key(robot), parse=service_name) as presence:
        if poll(ready, timeout, interval=0.1):
            return
        missing = presence.missing(services)
    raise ApprenticeError(
        f"services not on the bus after {timeout:g} s: {', '.join(missing)} (robot {robot!r})"
    )


def _accept(session: zenoh.Session, robot: str, command: str, message: object) -> str | None:
    reply = request(session, keys.cmd_key(robot, command), message)
    if not reply.accepted:
        raise ApprenticeError(f"the {command} command was refused: {reply.reason}")
    return reply.demo


class _Truth:
    """Fires the scenario's part triggers, in order, from the state stream."""

    def __init__(
        self, scenario: Scenario, base_tasks: int, places: Mapping[str, Point] | None = None
    ) -> None:
        self.scenario = scenario
        self.places = dict(places or {})
        self.ends = scenario.step_task_ends()
        self.base = base_tasks
        self.next = 1
        self.events: list[TruthEvent] = []

    @property
    def label(self) -> str:
        return self.scenario.parts[self.next - 1].label

    def feed(self, state: RobotState) -> None:
        # One state can fire several triggers in a row (a step that ends where a region starts).
        parts = self.scenario.parts
        while self.next < len(parts):
            trigger = parts[self.next].begins
            if isinstance(trigger, Done):
                fired = state.tasks_done - self.base >= self.ends[trigger.step]
                what = f"step {trigger.step!r} done"
            elif isinstance(trigger, Enters):
                fired = trigger.contains(state.pose.x, state.pose.y)
                what = "entered " + _region_text(trigger)
            elif isinstance(trigger, Near):
                p = self.places[trigger.place]
                fired = math.hypot(state.pose.x - p.x, state.pose.y - p.y) <= trigger.radius
                if trigger.after is not None:
                    fired = fired and state.tasks_done - self.base >= self.ends[trigger.after]
                what = f"within {trigger.radius:g} m of {trigger.place}"
            elif isinstance(trigger, Sees):
                fired = _in_view(state, self.places[trigger.box], trigger)
                if trigger.after is not None:
                    fired = fired and state.tasks_done - self.base >= self.ends[trigger.after]
                what = f"{trigger.box} in view"
            else:  # pragma: no cover - Scenario.check refuses this
                raise ApprenticeError(f"part {parts[self.next].label!r} has no trigger")
            if not fired:
                return
            before, after = parts[self.next - 1].label, parts[self.next].label
            self.events.append(TruthEvent(state.t, before, after, what, before == after))
            self.next += 1


def _in_view(state: RobotState, box: Point, trigger: Sees) -> bool:
    """Whether ``box`` lies within the camera's range and field of view from the pose."""
    dx, dy = box.x - state.pose.x, box.y - state.pose.y
    if math.hypot(dx, dy) > trigger.range:
        return False
    bearing = math.atan2(dy, dx) - state.pose.theta
    bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
    return abs(bearing) <= math.radians(trigger.fov) / 2


def _region_text(region: Enters) -> str:
    bits = []
    for name in ("xmin", "xmax", "ymin", "ymax"):
        value = getattr(region, name)
        if value is not None:
            bits.append(f"{name[0]} {'>=' if name.endswith('min') else '<='} {value:g}")
    return " and ".join(bits) or "anywhere"


def run_teacher(
    session: zenoh.Session,
    scenario: Scenario,
    places: Mapping[str, Point],
    config: TeacherConfig = TeacherConfig(),
    progress: Callable[[Progress], None] | None = None,
    stop: threading.Event | None = None,
    check: Callable[[], None] | None = None,
) -> TeacherResult:
    """Run ``scenario`` against the services on ``session``'s bus and return what happened."""
    scenario.check()
    stop = stop or threading.Event()
    robot = config.robot
    bus = _Bus(session, robot)
    warnings: list[str] = []
    try:
        world_map = query_map(session, robot, config.discovery_timeout, check)
        wait_alive(session, robot, config.services, config.discovery_timeout, check)
        first = _first_state(bus, config.discovery_timeout)
        truth = _Truth(scenario, first.tasks_done, places)
        total = scenario.task_count()
        demo = start_demo(
            session,
            robot,
            DemoCommand(action="start", features=list(scenario.features), name=scenario.name),
            config.discovery_timeout,
        ).demo
        if not demo:
            raise ApprenticeError(
                "the feature service accepted the demonstration but named no demo id"
            )
        started = bus.wait_event(DemoStarted, demo, config.discovery_timeout)
        if not isinstance(started, DemoStarted):
            raise ApprenticeError(
                f"no DemoStarted for demo {demo!r} within {config.discovery_timeout:g} s"
            )
        first_tasks = _send_script(session, robot, scenario, places)
        with bus.lock:
            sent_at = bus.latest
        if (
            sent_at is not None
            and sent_at.tasks_done - truth.base >= first_tasks
            and len(scenario.script) > 1
        ):
            warnings.append(
                "the robot finished the first command before the whole script was queued "
                f"(tasks done {sent_at.tasks_done - truth.base} at t={sent_at.t:.2f}): the run "
                "may not be deterministic"
            )
        path: list[tuple[float, float, float, float]] = []
        deadline = time.monotonic() + config.run_timeout
        state = first
        while True:
            if stop.is_set():
                raise ApprenticeError("interrupted")
            if check is not None:
                check()
            if time.monotonic() > deadline:
                raise ApprenticeError(
                    f"scenario {scenario.name!r} did not finish within {config.run_timeout:g} s "
                    f"(sim t={state.t:.1f}, tasks {state.tasks_done - truth.base}/{total})"
                )
            try:
                state = bus.states.get(timeout=0.5)
            except queue.Empty:
                continue
            path.append((state.t, state.pose.x, state.pose.y, state.pose.theta))
            truth.feed(state)
            if progress is not None:
                progress(
                    Progress(
                        scenario.name,
                        state.t,
                        len(bus.boundaries_of(demo)),
                        state.tasks_done - truth.base,
                        total,
                        truth.label,
                    )
                )
            if (
                state.tasks_done - truth.base >= total
                and state.tasks_pending == 0
                and state.nav == "idle"
            ):
                break
        # The robot may still brake for a few ticks after its last task: stop the
        # demonstration only once sim time has stopped advancing, so the last frame is the
        # same in every run (a max-speed robot with no work does not tick).
        quiet_since = time.monotonic()
        while time.monotonic() - quiet_since < 0.5:
            try:
                later = bus.states.get(timeout=0.1)
            except queue.Empty:
                continue
            if later.t > state.t:
                state = later
                path.append((state.t, state.pose.x, state.pose.y, state.pose.theta))
                truth.feed(state)
                quiet_since = time.monotonic()
        if truth.next < len(scenario.parts):
            warnings.append(
                f"part {scenario.parts[truth.next].label!r} never began: its trigger did not fire"
            )
        _accept(session, robot, "demo", DemoCommand(action="stop"))
        ended = bus.wait_event(DemoEnded, demo, config.summary_timeout)
        summary = bus.wait_event(DemoSummary, demo, config.summary_timeout)
        if not isinstance(ended, DemoEnded):
            raise ApprenticeError(
                f"no DemoEnded for demo {demo!r} within {config.summary_timeout:g} s"
            )
        if not isinstance(summary, DemoSummary):
            warnings.append(
                f"no DemoSummary from the segmenter within {config.summary_timeout:g} s"
            )
            summary = None
        # The summary comes after its boundaries on the same key: they are all in.
        boundaries = bus.boundaries_of(demo)
        if summary is not None and [b.index for b in summary.boundaries] != [
            b.index for b in boundaries
        ]:
            warnings.append(
                f"live boundaries {[b.index for b in boundaries]} differ from the summary's "
                f"{[b.index for b in summary.boundaries]}; using the summary"
            )
            boundaries = list(summary.boundaries)
        t_end = ended.t
        spans = [truth.events[i].t for i in range(len(truth.events))]
        starts = [started.t, *spans]
        ends = [*spans, t_end]
        parts = [(scenario.parts[i].label, starts[i], ends[i]) for i in range(len(starts))]
        return TeacherResult(
            scenario=scenario.name,
            demo=demo,
            t_start=started.t,
            t_end=t_end,
            truth=truth.events,
            parts=parts,
            path=path,
            boundaries=boundaries,
            summary=summary,
            log_path=ended.log,
            world_map=world_map,
            warnings=warnings,
        )
    finally:
        bus.close()


def start_demo(
    session: zenoh.Session,
    robot: str,
    command: DemoCommand,
    timeout: float,
    *,
    request_timeout: float = 5.0,
    what: str = "the demo command",
) -> CommandReply:
    """Send ``command`` on ``cmd/demo``, again every 0.1 s while the refusal is retryable
    (a feature service still waiting for the map, nobody serving yet), up to ``timeout`` s.

    Returns the accepting reply; raises :class:`ApprenticeError` saying why ``what`` was
    refused (at once for a refusal that is not retryable).
    """
    key = keys.cmd_key(robot, "demo")
    last = CommandReply(accepted=False, reason="not sent")

    def accepted() -> bool:
        nonlocal last
        last = request(session, key, command, timeout=request_timeout)
        if not last.accepted and not last.retryable:
            raise ApprenticeError(f"{what} was refused: {last.reason}")
        return last.accepted

    if not poll(accepted, timeout, interval=0.1):
        raise ApprenticeError(f"{what} was refused for {timeout:g} s: {last.reason}")
    return last


def _first_state(bus: _Bus, timeout: float) -> RobotState:
    try:
        return bus.states.get(timeout=timeout)
    except queue.Empty:
        raise ApprenticeError(f"no robot state on the bus within {timeout:g} s") from None


def _send_script(
    session: zenoh.Session, robot: str, scenario: Scenario, places: Mapping[str, Point]
) -> int:
    """Queue the whole script while the robot is paused; return the first command's tasks.

    The robot is paused (``PauseCommand``) while the script is queued and resumed after,
    so no command can race the robot: under ``--max-speed`` a paused robot's sim time
    stands still, and the whole script starts at one sim instant whatever the bus delay.
    Consecutive :class:`Goto` steps go out as one ``WaypointsCommand``.
    """
    batches = script_commands(scenario, places)
    _accept(session, robot, "pause", PauseCommand(paused=True))
    try:
        for command in batches:
            _accept(session, robot, command.__struct_config__.tag, command)  # type: ignore[arg-type]
    finally:
        _accept(session, robot, "pause", PauseCommand(paused=False))
    first = batches[0] if batches else None
    return len(first.points) if isinstance(first, WaypointsCommand) else 1


__all__ = [
    "JSON",
    "Progress",
    "TeacherConfig",
    "TeacherResult",
    "TruthEvent",
    "resolve",
    "run_teacher",
]
