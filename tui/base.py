"""The console's base: its state, the bus, and how it speaks to the teacher.

:class:`ConsoleBase` holds what every part of the console shares (the config, the bus,
the services alive, the recording, the labels heard) and the few ways it tells the
teacher something (:meth:`say`, :meth:`refused`, :meth:`perform` of an outcome). The
app (:mod:`tui.app`) is this base with the teacher's actions (:mod:`tui.actions`) and
the skills view (:mod:`tui.skills_view`) mixed in.
"""

from __future__ import annotations

import threading
from typing import TypeVar

import zenoh
from textual.app import App
from textual.widget import Widget

from protocol.boxes import box_name
from protocol.events import Event, conflict_text, event_id
from protocol.labelbook import LabelBook
from protocol.messages import PerformanceStatus, RobotState, TaskStatus, WorldMap
from tui.bus import ConsoleBus
from tui.config import ConsoleConfig
from tui.hints import start_hint
from tui.teaching import Outcome, Refuse, Teaching
from tui.widgets.boundaries import BoundaryLog
from tui.widgets.demo import DemoPanel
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


class ConsoleBase(App[None]):
    """State and speech shared by the console's parts (see the module docstring)."""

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
        self.labels = LabelBook()  # behavior labels of every segment heard, renamed in place
        self.map_demo: str | None = None  # the demonstration the map draws
        self.performance: PerformanceStatus | None = None  # the last one heard
        self.segment_under_way: dict[str, int] = {}  # demo -> last boundary's index + 1
        self.push_going = False  # a box was reported pushed: fetch the map once still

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

    def set_recording(self, demo: str | None) -> None:
        """Show whether a demonstration is being recorded (and which)."""
        self.recording = demo
        self.part(DemoPanel).recording = demo
        self.part(StatusBar).recording = demo
        self.show_behavior()

    def show_behavior(self) -> None:
        """Show the behavior under way in the status bar (the skills view does)."""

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
