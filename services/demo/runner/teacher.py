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
import queue
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import zenoh
import zenoh.ext

from protocol import keys
from protocol.client import query_map, start_demo, wait_alive
from protocol.errors import ApprenticeError, ProtocolError
from protocol.messages import (
    Boundary,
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
from protocol.session import request
from services.demo.runner.script import script_commands
from services.demo.scenario.model import Scenario
from services.demo.truth import TeacherResult, Truth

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

    @staticmethod
    def _decoded(sample: zenoh.Sample, kind: Any, what: str) -> Any | None:
        """The message in ``sample``, or None (logged) when it does not decode as ``kind``."""
        try:
            return decode(sample.payload.to_bytes(), kind)
        except ProtocolError as exc:
            log.warning("dropped %s on %s: %s", what, sample.key_expr, exc)
            return None

    def _on_state(self, sample: zenoh.Sample) -> None:
        state = self._decoded(sample, RobotState, "a state")
        if state is None:
            return
        with self.lock:
            self.latest = state
        self.states.put(state)

    def _on_boundary(self, sample: zenoh.Sample) -> None:
        # Boundaries, then the demonstration's summary, in band on one key.
        message = self._decoded(sample, SegmentStream, "a message")
        if message is None:
            return
        with self.changed:
            if isinstance(message, Boundary):
                self.boundaries[(message.demo, message.index)] = message
            else:
                self.events.append(message)
            self.changed.notify_all()

    def _on_demo(self, sample: zenoh.Sample) -> None:
        event = self._decoded(sample, DemoEvent, "a demo event")
        if event is None:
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


def _accept(session: zenoh.Session, robot: str, command: str, message: object) -> str | None:
    reply = request(session, keys.cmd_key(robot, command), message)
    if not reply.accepted:
        raise ApprenticeError(f"the {command} command was refused: {reply.reason}")
    return reply.demo


@dataclass
class _Run:
    """One scripted run in progress: the bus, the truth model, the path, the warnings."""

    session: zenoh.Session
    scenario: Scenario
    config: TeacherConfig
    bus: _Bus
    truth: Truth
    demo: str = ""
    started: DemoStarted | None = None
    path: list[tuple[float, float, float, float]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def record(self, state: RobotState) -> None:
        """Add ``state`` to the path and fire the truth triggers it meets."""
        self.path.append((state.t, state.pose.x, state.pose.y, state.pose.theta))
        self.truth.feed(state)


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
    bus = _Bus(session, config.robot)
    try:
        world_map = query_map(session, config.robot, config.discovery_timeout, check)
        wait_alive(session, config.robot, config.services, config.discovery_timeout, check)
        first = _first_state(bus, config.discovery_timeout)
        run = _Run(session, scenario, config, bus, Truth(scenario, first.tasks_done, places))
        _start(run, places)
        last = _drive(run, first, progress, stop or threading.Event(), check)
        _settle(run, last)
        return _finish(run, world_map)
    finally:
        bus.close()


def _start(run: _Run, places: Mapping[str, Point]) -> None:
    """Start the demonstration with the scenario's features and queue the whole script."""
    scenario, config, robot = run.scenario, run.config, run.config.robot
    command = DemoCommand(action="start", features=list(scenario.features), name=scenario.name)
    run.demo = start_demo(run.session, robot, command, config.discovery_timeout).demo or ""
    if not run.demo:
        raise ApprenticeError("the feature service accepted the demonstration but named no demo id")
    started = run.bus.wait_event(DemoStarted, run.demo, config.discovery_timeout)
    if not isinstance(started, DemoStarted):
        raise ApprenticeError(
            f"no DemoStarted for demo {run.demo!r} within {config.discovery_timeout:g} s"
        )
    run.started = started
    first_tasks = _send_script(run.session, robot, scenario, places)
    with run.bus.lock:
        sent_at = run.bus.latest
    done = sent_at.tasks_done - run.truth.base if sent_at is not None else 0
    if sent_at is not None and done >= first_tasks and len(scenario.script) > 1:
        run.warnings.append(
            "the robot finished the first command before the whole script was queued "
            f"(tasks done {done} at t={sent_at.t:.2f}): the run may not be deterministic"
        )


def _drive(
    run: _Run,
    state: RobotState,
    progress: Callable[[Progress], None] | None,
    stop: threading.Event,
    check: Callable[[], None] | None,
) -> RobotState:
    """Follow the states until every task is done and the robot idles; the last state."""
    scenario, truth = run.scenario, run.truth
    total = scenario.task_count()
    deadline = time.monotonic() + run.config.run_timeout
    while True:
        if stop.is_set():
            raise ApprenticeError("interrupted")
        if check is not None:
            check()
        if time.monotonic() > deadline:
            raise ApprenticeError(
                f"scenario {scenario.name!r} did not finish within {run.config.run_timeout:g} s "
                f"(sim t={state.t:.1f}, tasks {state.tasks_done - truth.base}/{total})"
            )
        try:
            state = run.bus.states.get(timeout=0.5)
        except queue.Empty:
            continue
        run.record(state)
        done = state.tasks_done - truth.base
        if progress is not None:
            boundaries = len(run.bus.boundaries_of(run.demo))
            progress(Progress(scenario.name, state.t, boundaries, done, total, truth.label))
        if done >= total and state.tasks_pending == 0 and state.nav == "idle":
            return state


def _settle(run: _Run, state: RobotState) -> None:
    """Follow the states until sim time stops advancing.

    The robot may still brake for a few ticks after its last task: the demonstration
    stops only once sim time has stood still, so the last frame is the same in every run
    (a max-speed robot with no work does not tick).
    """
    quiet_since = time.monotonic()
    while time.monotonic() - quiet_since < 0.5:
        try:
            later = run.bus.states.get(timeout=0.1)
        except queue.Empty:
            continue
        if later.t > state.t:
            state = later
            run.record(state)
            quiet_since = time.monotonic()


def _finish(run: _Run, world_map: WorldMap) -> TeacherResult:
    """Stop the demonstration and collect its end, summary and boundaries."""
    scenario, config, truth, demo = run.scenario, run.config, run.truth, run.demo
    if truth.next < len(scenario.parts):
        run.warnings.append(
            f"part {scenario.parts[truth.next].label!r} never began: its trigger did not fire"
        )
    _accept(run.session, config.robot, "demo", DemoCommand(action="stop"))
    ended = run.bus.wait_event(DemoEnded, demo, config.summary_timeout)
    summary = run.bus.wait_event(DemoSummary, demo, config.summary_timeout)
    if not isinstance(ended, DemoEnded):
        raise ApprenticeError(f"no DemoEnded for demo {demo!r} within {config.summary_timeout:g} s")
    if not isinstance(summary, DemoSummary):
        run.warnings.append(
            f"no DemoSummary from the segmenter within {config.summary_timeout:g} s"
        )
        summary = None
    # The summary comes after its boundaries on the same key: they are all in.
    boundaries = run.bus.boundaries_of(demo)
    if summary is not None and [b.index for b in summary.boundaries] != [
        b.index for b in boundaries
    ]:
        run.warnings.append(
            f"live boundaries {[b.index for b in boundaries]} differ from the summary's "
            f"{[b.index for b in summary.boundaries]}; using the summary"
        )
        boundaries = list(summary.boundaries)
    assert run.started is not None  # set by _start
    changes = [event.t for event in truth.events]
    starts, ends = [run.started.t, *changes], [*changes, ended.t]
    parts = [(scenario.parts[i].label, starts[i], ends[i]) for i in range(len(starts))]
    return TeacherResult(
        scenario=scenario.name,
        demo=demo,
        t_start=run.started.t,
        t_end=ended.t,
        truth=truth.events,
        parts=parts,
        path=run.path,
        boundaries=boundaries,
        summary=summary,
        log_path=ended.log,
        world_map=world_map,
        warnings=run.warnings,
    )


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


__all__ = ["Progress", "TeacherConfig", "run_teacher"]
