"""The teaching console app: layout, the bus's lifecycle, and what each event changes.

Built by :func:`create_app` from a :class:`ConsoleConfig` and an open Zenoh session;
the CLI and the tests build it the same way. What each teacher action sends is decided
in :mod:`tui.teaching`; this module wires the screen to the bus.
"""

from __future__ import annotations

import threading
from typing import ClassVar, TypeVar

import zenoh
from textual import events, work
from textual.app import App, ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import Horizontal, Vertical
from textual.widget import Widget
from textual.widgets import Footer
from textual.worker import get_current_worker

from protocol.boxes import box_name
from protocol.events import Event, conflict_text, event_id
from protocol.messages import (
    DemoCommand,
    DemoEnded,
    DemoStarted,
    DemoSummary,
    GripperAction,
    GripperCommand,
    Point,
    RobotState,
    TaskStatus,
    WorldMap,
)
from tui.bus import ConsoleBus
from tui.config import ConsoleConfig
from tui.hints import start_hint
from tui.messages import (
    BoundaryReceived,
    BoxPicked,
    BusProblem,
    CommandAnswered,
    DemoEventReceived,
    MapReceived,
    PickRefused,
    ServiceChanged,
    SpecsReceived,
    WaypointPicked,
    WritersChanged,
)
from tui.teaching import Outcome, Refuse, Teaching
from tui.widgets.boundaries import BoundaryLog, method_text
from tui.widgets.boxes import BoxScreen, Choice, Mode
from tui.widgets.demo import DemoPanel
from tui.widgets.goto import GotoScreen
from tui.widgets.gripper import GripperPanel
from tui.widgets.help import HelpScreen
from tui.widgets.map import MapView
from tui.widgets.meters import FeatureMeters
from tui.widgets.status import MessageLine, StatusBar

W = TypeVar("W", bound=Widget)

#: A take's or put's phases in the teacher's words.
TASK_PHASES = {
    "driving": "driving to the pre-grasp pose",
    "turning": "turning to face it",
    "approaching": "driving straight in",
    "gripping": "working the gripper",
    "backing-off": "backing out",
}

#: Width of the right column (gripper, features, log) at 80 columns; wider terminals get 40 %.
RIGHT_MIN = 34

#: Seconds after start before a missing robot is reported (liveliness history is quick).
ROBOT_GRACE = 1.5

#: Unanswered map requests between two notices that the console is still asking.
MAP_PATIENCE = 5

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


class ApprenticeConsole(App[None]):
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
        Binding("o", "gripper('open')", "Open", show=False),
        Binding("k", "gripper('close')", "Close", show=False),
        Binding("u", "gripper('lift')", "Lift", show=False),
        Binding("d", "gripper('lower')", "Lower", show=False),
        Binding("m", "focus('map')", "Map", show=False),
        Binding("f", "focus('feature-list')", "Features", show=False),
        Binding("question_mark", "help", "Help"),
        Binding("q", "quit", "Quit"),
    ]

    def __init__(self, config: ConsoleConfig, session: zenoh.Session) -> None:
        super().__init__()
        self.config = config
        self.bus = ConsoleBus(
            session, config.robot, self.post_message, command_timeout=config.command_timeout
        )
        self.services: set[str] = set()
        self.world: WorldMap | None = None
        self.recording: str | None = None
        self.replace_mode = False
        self.teaching = Teaching(
            config.robot,
            lambda: self.services,
            lambda service: start_hint(config.robot, config.zenoh, service),
        )
        self._gone: set[str] = set()  # services that went away and have not come back
        self._writers: dict[str, frozenset[str]] = {}  # who writes the robot's keys
        self._robot_alive = threading.Event()
        self._leaving = threading.Event()
        self._last_state: RobotState | None = None
        self._parts: dict[type[Widget], Widget] = {}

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
        self.part(StatusBar).services = frozenset(self.services)
        came_back = event.alive and not was and event.service in self._gone
        if event.alive:
            self._gone.discard(event.service)
        elif was:
            self._gone.add(event.service)
        if event.service != "robot":
            if was and not event.alive and event.service in {"features", "segmenter"}:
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
        self.part(MapView).mark_boundary(boundary.index, boundary.t)
        features = ", ".join(boundary.features)
        self.say(f"boundary #{boundary.index} at {boundary.t:.1f} s ({features})")

    def logged(self, event: Event) -> bool:
        """Log ``event`` once; True when it is new. One that contradicts an event logged
        before (two segmenters for this robot) is reported loudly, not merged."""
        verdict = self.part(BoundaryLog).add(event)
        if verdict == "conflict":
            self.refused(f"CONFLICT: {conflict_text(event_id(event))}", title="Conflict")
        return verdict == "new"

    def report_task(self, task: TaskStatus) -> None:
        """Say how a take or put goes; a failed one loudly, with why."""
        what = f"{task.kind} {box_name(task.box)}"
        if task.kind == "put":
            what += f" beside {box_name(task.target)}" if task.target else ""
        if task.phase == "failed":
            self.refused(f"{what} failed: {task.reason}", title="Failed")
        elif task.phase == "cancelled":
            self.say(f"{what} cancelled: {task.reason}", "warning")
        elif task.phase == "done":
            done = "holding it" if task.kind == "take" else "put down"
            self.say(f"{what}: done, {done}", mine=True)
        else:
            self.say(f"{what}: {TASK_PHASES.get(task.phase, task.phase)}", mine=True)

    def on_bus_problem(self, event: BusProblem) -> None:
        """Something on the bus went wrong; the console keeps working."""
        self.say(event.text, "warning")

    def set_recording(self, demo: str | None) -> None:
        """Show whether a demonstration is being recorded (and which)."""
        self.recording = demo
        self.part(DemoPanel).recording = demo
        self.part(StatusBar).recording = demo

    def say(
        self,
        text: str,
        severity: str = "information",
        *,
        mine: bool = False,
        important: bool = False,
    ) -> None:
        """Put ``text`` on the message line. Background news does not hide a fresh
        refusal or ``important`` news (a presence change); answers to the teacher's own
        action (``mine``) and newer important news always show."""
        self.part(MessageLine).show(text, severity, force=mine, important=important)

    def presence(self, text: str, severity: str = "information") -> None:
        """A service went away or came back: on the message line, where neither an older
        refusal nor newer news hides it while it is fresh (see :class:`MessageLine`)."""
        self.say(text, severity, important=True)

    def part(self, kind: type[W]) -> W:
        """The console's widget of type ``kind``, even while a dialog is on top or the
        screen is being torn down (a bus message may still arrive then)."""
        found = self._parts.get(kind)
        if found is None:
            found = self._parts[kind] = self.screen_stack[0].query_one(kind)
        return found  # type: ignore[return-value]

    # --- teacher actions ---------------------------------------------------------------

    def perform(self, outcome: Outcome) -> None:
        """Send a command through the bus's FIFO thread, or show why it was refused."""
        if isinstance(outcome, Refuse):
            self.refused(outcome.reason)
            return
        self.bus.send(outcome.name, outcome.command, outcome.label)
        self.say(f"{outcome.label}: sent...", mine=True)

    def refused(self, reason: str, title: str = "Not sent") -> None:
        """Show a refusal (or a failure, a conflict) where the teacher is looking: red on
        the message line, and a notification."""
        self.say(reason, "error")
        self.notify(reason, title=title, severity="error", timeout=6)

    def on_waypoint_picked(self, event: WaypointPicked) -> None:
        """A click or Enter on the map: send the robot there."""
        self.perform(
            self.teaching.waypoint(event.point, replace=self.replace_mode, heading=event.heading)
        )

    def on_box_picked(self, event: BoxPicked) -> None:
        """A click on a box: take it, or put the held box down beside it."""
        self.take_or_put(event.object_id)

    def take_or_put(self, choice: Choice) -> None:
        """Take box ``choice`` when the gripper is empty, else put the held box there."""
        state = self._last_state
        held = state.gripper.holding if state is not None else None
        if held is None:
            if isinstance(choice, Point):
                self.refused("nothing held to put down: name a box to take")
            else:
                self.perform(self.teaching.take(choice))
        elif isinstance(choice, Point):
            self.perform(self.teaching.put(at=choice))
        elif choice == held:
            self.refused(f"{box_name(held)} is the box being carried: pick another to put it by")
        else:
            self.perform(self.teaching.put(beside=choice))

    def action_take_put(self) -> None:
        """Name a box to take (gripper empty) or to put the held box beside."""
        if self.world is None:
            self.refused("the map is not loaded yet: waiting for the robot")
            return
        state = self._last_state
        held = state.gripper.holding if state is not None else None

        def chosen(choice: Choice | None) -> None:
            if choice is not None:
                self.take_or_put(choice)

        mode: Mode = "put" if held else "take"
        self.push_screen(BoxScreen(mode, self.world.objects, held, self.world.bounds), chosen)

    def on_pick_refused(self, event: PickRefused) -> None:
        """A click where no waypoint can go."""
        self.refused(event.reason, title="No waypoint")

    def on_gripper_panel_pressed(self, event: GripperPanel.Pressed) -> None:
        """A gripper button."""
        self.perform(self.teaching.gripper(event.action))

    def on_demo_panel_toggle_demo(self, event: DemoPanel.ToggleDemo) -> None:
        """The Start/Stop button."""
        self.action_demo()

    def on_demo_panel_features_chosen(self, event: DemoPanel.FeaturesChosen) -> None:
        """The teacher ticked features: have the service compute them, for the meters."""
        self.perform(self.teaching.features(event.names))

    def on_command_answered(self, event: CommandAnswered) -> None:
        """A reply came back: say so, and loudly when the command was refused."""
        reply = event.reply
        if not reply.accepted and isinstance(event.command, GripperCommand):
            self.refused(f"{event.label} failed: {reply.reason}", title="Gripper")
            return
        if not reply.accepted:
            self.refused(f"{event.label} refused: {reply.reason}", title="Refused")
            if isinstance(event.command, DemoCommand):
                self.part(BoundaryLog).add_note(f"{event.label} refused: {reply.reason}")
            return
        detail = reply.reason if isinstance(event.command, GripperCommand) else ""
        self.say(f"{event.label}: {detail or 'accepted'}", mine=True)
        if isinstance(event.command, DemoCommand):
            if event.command.action == "start" and reply.demo:
                self.set_recording(reply.demo)
            elif event.command.action == "stop":
                self.set_recording(None)

    def action_goto(self) -> None:
        """Type a waypoint's coordinates."""

        def chosen(picked: tuple[Point, float | None] | None) -> None:
            if picked is not None:
                self.post_message(WaypointPicked(*picked))

        bounds = self.world.bounds if self.world is not None else None
        self.push_screen(GotoScreen(bounds), chosen)

    def action_clear(self) -> None:
        """Drop the pending waypoints."""
        self.perform(self.teaching.clear())

    def action_stop(self) -> None:
        """Stop the robot now."""
        self.perform(self.teaching.stop())

    def action_replace(self) -> None:
        """Toggle whether a new waypoint replaces the queue instead of joining it."""
        self.replace_mode = not self.replace_mode
        self.part(StatusBar).replace_mode = self.replace_mode
        mode = "replace the queue" if self.replace_mode else "join the queue"
        self.say(f"new waypoints now {mode} (r toggles)", mine=True)

    def action_gripper(self, action: GripperAction) -> None:
        """Open, close, lift or lower."""
        self.perform(self.teaching.gripper(action))

    def action_demo(self) -> None:
        """Start a demonstration with the ticked features, or stop the one running."""
        chosen = self.part(DemoPanel).chosen
        self.perform(self.teaching.demo(self.recording, chosen))

    def action_help(self) -> None:
        """Show every key and the map's legend."""
        self.push_screen(HelpScreen())


def create_app(config: ConsoleConfig, session: zenoh.Session) -> ApprenticeConsole:
    """The console app for ``config`` on an open ``session`` (the caller closes it)."""
    return ApprenticeConsole(config, session)
