"""The teaching console app: layout, the bus's lifecycle, and what each event changes.

Built by :func:`create_app` from a :class:`ConsoleConfig` and an open Zenoh session;
the CLI and the tests build it the same way. What each teacher action sends is decided
in :mod:`tui.teaching` and done in :mod:`tui.actions`; labels, renames and performances
are :mod:`tui.skills_view`'s; this module wires the screen to the bus.
"""

from __future__ import annotations

import math
from typing import ClassVar

import zenoh
from textual import events, work
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.widgets import Footer
from textual.worker import get_current_worker

from protocol.boxes import box_name
from protocol.messages import DemoEnded, DemoStarted, DemoSummary, RobotState
from tui.actions import TeacherActions
from tui.base import TASK_PHASES, ConsoleBase
from tui.config import ConsoleConfig
from tui.hints import start_hint
from tui.messages import (
    BoundaryReceived,
    BoxMovedReceived,
    BusProblem,
    DemoEventReceived,
    MapReceived,
    ServiceChanged,
    SpecsReceived,
    WritersChanged,
)
from tui.skills_view import SkillsView
from tui.widgets.boundaries import BoundaryLog, method_text
from tui.widgets.demo import DemoPanel
from tui.widgets.gripper import GripperPanel
from tui.widgets.map import MapView
from tui.widgets.meters import FeatureMeters
from tui.widgets.status import MessageLine, StatusBar

__all__ = ["TASK_PHASES", "ApprenticeConsole", "ConsoleBase", "create_app"]

#: Width of the right column (gripper, features, log) at 80 columns; wider terminals get 40 %.
RIGHT_MIN = 34

#: Seconds after start before a missing robot is reported (liveliness history is quick).
ROBOT_GRACE = 1.5

#: Unanswered map requests between two notices that the console is still asking.
MAP_PATIENCE = 5

#: Metres (and radians) between two states (20 Hz) under which the robot stands still.
STILL = 2e-4

#: Services whose going away the teacher is told about (the robot has its own notices).
WATCHED = {"features", "segmenter", "skills"}

CSS = """
#body { height: 1fr; }
#left { width: 1fr; }
#right { width: 34; }
.panel { border-top: solid $primary-darken-1; border-title-color: $text-accent; }
.panel:focus-within { border-top: solid $accent; }
MapView { border: round $primary-darken-1; border-title-color: $text-accent; }
MapView:focus { border: round $accent; }
#meters { height: auto; max-height: 7; overflow-y: auto; }
"""


class ApprenticeConsole(TeacherActions, SkillsView):
    """The console for one robot: map, gripper, features, meters, boundaries, status."""

    TITLE = "Apprentice console"
    CSS = CSS

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("g", "goto", "Go to"),
        Binding("c", "clear", "Clear"),
        Binding("s", "stop", "Stop"),
        Binding("space", "stop", "Stop", show=False),
        Binding("r", "replace", "Replace"),
        Binding("t", "demo", "Teach"),
        Binding("p", "take_put", "Take/put"),
        Binding("b", "repertoire", "Behaviors"),
        Binding("l", "labels", "Labels", show=False),
        Binding("o", "gripper('open')", "Open", show=False),
        Binding("k", "gripper('close')", "Close", show=False),
        Binding("u", "gripper('lift')", "Lift", show=False),
        Binding("d", "gripper('lower')", "Lower", show=False),
        Binding("m", "focus('map')", "Map", show=False),
        Binding("f", "focus('feature-list')", "Features", show=False),
        Binding("question_mark", "help", "Help"),
        Binding("q", "quit", "Quit"),
    ]

    def compose(self) -> ComposeResult:
        yield StatusBar(id="status")
        with Horizontal(id="body"):
            with Vertical(id="left"):
                yield MapView(id="map")
                yield FeatureMeters(id="meters", classes="panel")
            with Vertical(id="right"):
                yield GripperPanel(id="gripper", classes="panel")
                yield DemoPanel(id="demo", classes="panel")
                yield BoundaryLog(id="log", classes="panel")
        yield MessageLine(id="message")
        yield Footer(show_command_palette=False)  # ctrl+p still opens it; room for keys

    def on_mount(self) -> None:
        """Join the bus, start polling high-rate data, and say what we wait for."""
        for kind in (StatusBar, MapView, FeatureMeters, GripperPanel, DemoPanel, BoundaryLog):
            self.part(kind)
        self.part(MessageLine)
        robot = self.config.robot
        self.part(StatusBar).robot = robot
        map_view = self.part(MapView)
        map_view.border_title = f"Map · {robot}"
        map_view.waiting = f"Looking for robot '{robot}' on the bus..."
        self.part(FeatureMeters).border_title = "Feature meters"
        self.part(GripperPanel).border_title = "Gripper · keys o k u d"
        self.part(DemoPanel).border_title = "Salient features"
        self.part(BoundaryLog).border_title = "Boundaries"
        self.bus.start()
        self.set_interval(1.0 / self.config.refresh_hz, self.poll_bus, name="poll-bus")
        self.set_timer(ROBOT_GRACE, self._report_missing_robot)
        map_view.focus()
        self.say("Click the map to add a waypoint; press ? for every key.")

    def on_resize(self, event: events.Resize) -> None:
        """Give the log more room on a wide terminal (34 columns at 80, 48 at 120)."""
        self.query_one("#right").styles.width = max(RIGHT_MIN, event.size.width * 2 // 5)

    def on_unmount(self) -> None:
        """Leave the bus: undeclare everything the console declared."""
        self._leaving.set()
        self.workers.cancel_all()
        self.bus.close()

    # --- high-rate data: latest value only, at refresh_hz ------------------------------------

    def poll_bus(self) -> None:
        """Redraw from the newest state and frame; extend the driven path."""
        snap = self.bus.take()
        map_view = self.part(MapView)
        if snap.poses:
            map_view.add_poses(snap.poses)
        state = snap.state
        if state is not None and state is not self._last_state:
            previous, self._last_state = self._last_state, state
            map_view.state = state
            self.part(StatusBar).state = state
            self.part(GripperPanel).gripper = state.gripper
            if previous is not None and previous.gripper.holding != state.gripper.holding:
                self.fetch_map()  # a box was picked or placed: the map has it somewhere else
            elif self.push_going and previous is not None and _still(previous, state):
                self.push_going = False
                self.fetch_map()  # the push is over: the map has the box where it stopped
            if state.task != (previous.task if previous is not None else None):
                self.part(GripperPanel).job = state.task
                if previous is not None and state.task is not None:
                    self.report_task(state.task)
        meters = self.part(FeatureMeters)
        if snap.frame is not None and snap.frame is not meters.frame:
            meters.frame = snap.frame

    def on_writers_changed(self, event: WritersChanged) -> None:
        """Two robots or two segmenters for this robot id: say so loudly, until one goes."""
        writers = self.bus.writers()
        if writers == self._writers:
            return  # several changes came at once: the first message showed them all
        before, self._writers = self._writers, writers
        robot = self.config.robot
        self.part(StatusBar).doubled = tuple(
            (service, len(zids)) for service, zids in writers.items() if len(zids) > 1
        )
        for service, zids in writers.items():
            was = len(before.get(service, ()))
            if len(zids) > 1 and len(zids) != was:
                sessions = ", ".join(sorted(zid[:8] for zid in zids))
                # Short enough for one line at 80 columns, sessions included.
                self.refused(
                    f"{len(zids)} {service}s serve robot '{robot}': stop one (sessions {sessions})",
                    title="Conflict: both act on the robot's keys",
                )
            elif len(zids) <= 1 < was:
                self.say(f"only one {service} for robot '{robot}' again", important=True)

    # --- presence and the map -----------------------------------------------------------

    def on_service_changed(self, event: ServiceChanged) -> None:
        """A liveliness token came or went: update the status, fetch the map if needed."""
        was = event.service in self.services
        if event.alive:
            self.services.add(event.service)
        else:
            self.services.discard(event.service)
        came_back = event.alive and not was and event.service in self._gone
        if event.alive:
            self._gone.discard(event.service)
        elif was:
            self._gone.add(event.service)
        bar = self.part(StatusBar)
        bar.services, bar.gone = frozenset(self.services), frozenset(self._gone)
        if event.service != "robot":
            if was and not event.alive and event.service in WATCHED:
                self.presence(f"the {event.service} service went away: waiting for it", "warning")
            elif came_back:
                self.presence(f"the {event.service} service is back")
            return
        if event.alive:
            self._robot_alive.set()
            if came_back:
                self.presence(f"robot '{self.config.robot}' is back; loading its map...")
            elif not was:
                self.say(f"robot '{self.config.robot}' is up; loading its map...")
            if not was:
                self.fetch_map()
        else:
            self._robot_alive.clear()
            text = f"robot '{self.config.robot}' went away: waiting for it to return"
            self.presence(text, "warning")

    def _report_missing_robot(self) -> None:
        if "robot" not in self.services:
            robot = self.config.robot
            text = (
                f"The robot service '{robot}' is not running: waiting for it.\n"
                f"Start everything with: {start_hint(robot, self.config.zenoh)}"
            )
            self.part(MapView).waiting = text
            self.say(f"robot '{robot}' is not running: waiting for it", "warning")

    @work(thread=True, exclusive=True, group="map", exit_on_error=False)
    def fetch_map(self) -> None:
        """Ask the robot for its map until it answers or goes away (in a thread)."""
        worker = get_current_worker()
        robot = self.config.robot

        def missed(attempt: int) -> None:
            if attempt % MAP_PATIENCE == 0:  # the log has why (throttled)
                text = f"robot '{robot}' has not sent its map after {attempt} tries: still asking"
                self.post_message(BusProblem(text))

        try:
            world = self.bus.wait_for_map(
                retry=self.config.map_retry,
                stop=self._leaving,
                keep_asking=lambda: not worker.is_cancelled and self._robot_alive.is_set(),
                on_miss=missed,
            )
        except zenoh.ZError as exc:  # the session is closing
            if not self._leaving.is_set():
                self.post_message(BusProblem(f"map: {exc}"))
            return
        if world is not None:
            self.post_message(MapReceived(world))

    def on_map_received(self, event: MapReceived) -> None:
        """Show the world the robot lives in."""
        first = self.world is None or self.world.world != event.world.world
        self.world = event.world
        map_view = self.part(MapView)
        map_view.world = event.world
        map_view.border_title = f"Map · {event.world.robot} · {event.world.world}"
        if first:
            self.say(f"map of '{event.world.world}' loaded: click it to send the robot there")

    def on_box_moved_received(self, event: BoxMovedReceived) -> None:
        """The robot pushed a box it does not hold: say so, log it, and fetch the map
        again (the robot's map has the box where it is now)."""
        moved = event.moved
        if moved.robot != self.config.robot:
            return
        name = box_name(moved.object_id)
        line = f"⚠ {name} pushed {moved.distance:.2f} m by contact (not held)"
        self.part(BoundaryLog).add_note(line, "yellow1")
        # Background news: a fresh presence notice stays in front of it (MessageLine).
        self.say(moved.message or line.removeprefix("⚠ "), "warning")
        self.fetch_map()
        # The robot may still be creeping on with the box (a push is reported once it is
        # moved far enough): where it comes to rest is asked for once the robot is still.
        self.push_going = True

    # --- features, demonstrations, boundaries ------------------------------------------------

    def on_specs_received(self, event: SpecsReceived) -> None:
        """The feature registry (and current selection) arrived or changed."""
        self.part(DemoPanel).show_specs(event.specs)
        self.part(FeatureMeters).specs = tuple(event.specs.selected)
        if event.specs.demo is not None and self.recording is None:
            self.set_recording(event.specs.demo)

    def on_demo_event_received(self, event: DemoEventReceived) -> None:
        """A demonstration started, ended or was summarised."""
        demo = event.event
        log = self.part(BoundaryLog)
        if not self.logged(demo):
            return
        if isinstance(demo, DemoStarted):
            self.map_demo = demo.demo
            self.set_recording(demo.demo)
            self.part(MapView).restart_path(demo.t)
            self.part(FeatureMeters).specs = tuple(demo.features)
            self.say(f"recording demonstration {demo.demo}: drive the robot to teach")
        elif isinstance(demo, DemoEnded):
            if self.recording == demo.demo:
                self.set_recording(None)
            self.say(f"demonstration {demo.demo} ended after {demo.frames} frames")
        elif isinstance(demo, DemoSummary):
            method = method_text(demo)
            log.border_title = f"Boundaries · {method}"  # the method the segmenter runs
            self.say(
                f"{demo.demo}: {len(demo.boundaries)} boundaries, {len(demo.segments)} segments"
                f" (method {method})"
            )

    def on_boundary_received(self, event: BoundaryReceived) -> None:
        """Log a new boundary and mark it on the map where the robot was."""
        boundary = event.boundary
        if not self.logged(boundary):
            return
        map_view = self.part(MapView)
        map_view.mark_boundary(boundary.index, boundary.t)
        if boundary.demo == self.map_demo:
            name = self.labels.name(boundary.robot, boundary.demo, boundary.index)
            if name is not None:
                map_view.set_label(boundary.index, name)
        under_way = self.segment_under_way.get(boundary.demo, 1)
        self.segment_under_way[boundary.demo] = max(under_way, boundary.index + 1)
        self.show_behavior()
        features = ", ".join(boundary.features)
        self.say(f"boundary #{boundary.index} at {boundary.t:.1f} s ({features})")

    def on_bus_problem(self, event: BusProblem) -> None:
        """Something on the bus went wrong; the console keeps working."""
        self.say(event.text, "warning")


def _still(previous: RobotState, state: RobotState) -> bool:
    """Whether the robot did not move between two states (so it pushes nothing now)."""
    a, b = previous.pose, state.pose
    turned = abs(math.remainder(b.theta - a.theta, math.tau))
    return math.hypot(b.x - a.x, b.y - a.y) < STILL and turned < STILL


def create_app(config: ConsoleConfig, session: zenoh.Session) -> ApprenticeConsole:
    """The console app for ``config`` on an open ``session`` (the caller closes it)."""
    return ApprenticeConsole(config, session)
