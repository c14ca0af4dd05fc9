"""What the skills service adds to the console: labels, renames, the repertoire, performances.

Mixed into the console app (:mod:`tui.app`). Every message of the labels key goes
through one :class:`~protocol.labelbook.LabelBook`, and only the labels whose shown name
changed are drawn again: on the boundary log's lines, beside the map's numbers (``l``
toggles them) and in the status bar while recording. ``b`` opens the repertoire: rename
a behavior, or perform a saved task (its progress shows in the status bar; ``s`` stops
it with the robot).
"""

from __future__ import annotations

import zenoh
from textual import work

from protocol.labelbook import Shown
from protocol.messages import BehaviorRenamed, PerformanceStatus, PerformCommand, RenameBehavior
from tui.base import ConsoleBase
from tui.messages import LabelReceived, PerformanceReceived, RepertoireReceived
from tui.widgets.boundaries import BoundaryLog
from tui.widgets.map import MapView
from tui.widgets.repertoire import Perform, Picked, Rename, RepertoireScreen
from tui.widgets.status import StatusBar

#: Order of a performance's phases, to tell a newer status from one replayed from history.
_PHASE_ORDER = {"started": 0, "step": 1, "done": 2, "failed": 2, "stopped": 2}


class SkillsView(ConsoleBase):
    """The console's side of the skills service."""

    # --- labels ------------------------------------------------------------------------

    def on_label_received(self, event: LabelReceived) -> None:
        """A segment's label or a rename: redraw what it changed, once."""
        message = event.message
        if message.robot != self.config.robot:
            return
        for shown in self.labels.add(message):
            self.show_label(shown)
        if isinstance(message, BehaviorRenamed):
            was = f" (was {message.old})" if message.old else ""
            self.say(f"behavior {message.behavior} is now '{message.name}'{was}", mine=True)

    def show_label(self, shown: Shown) -> None:
        """Show one segment's behavior wherever its boundary is shown."""
        label = shown.label
        self.part(BoundaryLog).set_label(label.robot, label.demo, label.index, shown.name)
        if label.demo == self.map_demo:
            self.part(MapView).set_label(label.index, shown.name)
        self.show_behavior()

    def show_behavior(self) -> None:
        """The status bar's ``seg 4 after carry`` while recording (nothing otherwise)."""
        demo = self.recording
        status = self.part(StatusBar)
        if demo is None:
            status.behavior = ""
            return
        latest = self.labels.latest(self.config.robot, demo)
        segment = max(self.segment_under_way.get(demo, 1), latest[0] + 1 if latest else 1)
        status.behavior = f"seg {segment}" + (f" after {latest[1]}" if latest else "")

    def action_labels(self) -> None:
        """Toggle the behavior names beside the map's boundary numbers."""
        map_view = self.part(MapView)
        map_view.show_labels = not map_view.show_labels
        state = "shown" if map_view.show_labels else "hidden"
        self.say(f"behavior labels on the map {state} (l toggles)", mine=True)

    # --- the repertoire: rename, perform -------------------------------------------------

    def action_repertoire(self) -> None:
        """Ask the skills service for its repertoire, then show it."""
        refusal = self.teaching.missing("skills")
        if refusal is not None:
            self.refused(refusal)
            return
        self.say("asking the skills service for its repertoire...", mine=True)
        self.fetch_repertoire()

    @work(thread=True, exclusive=True, group="repertoire", exit_on_error=False)
    def fetch_repertoire(self) -> None:
        """The repertoire query, in a thread (it blocks until the service answers)."""
        try:
            view = self.bus.repertoire()
        except zenoh.ZError as exc:  # the session is closing
            self.post_message(RepertoireReceived(None, str(exc)))
            return
        self.post_message(RepertoireReceived(view, "" if view else "no answer within 3 s"))

    def on_repertoire_received(self, event: RepertoireReceived) -> None:
        """Open the repertoire dialog (or say why there is none)."""
        if event.view is None:
            self.refused(f"the skills service did not send its repertoire: {event.reason}")
            return
        self.push_screen(RepertoireScreen(event.view, self.picked))

    def picked(self, picked: Picked | None) -> None:
        """The teacher renamed a behavior or chose a task to perform in the dialog."""
        if isinstance(picked, Rename):
            command = RenameBehavior(behavior=picked.behavior, name=picked.name)
            label = f"rename {picked.behavior} to {picked.name}"
            self.bus.send_skills("rename", command, label)
            self.say(f"{label}: sent...", mine=True)
        elif isinstance(picked, Perform):
            label = f"perform {picked.task}"
            self.bus.send_skills("perform", PerformCommand(action="start", task=picked.task), label)
            self.say(f"{label}: sent...", mine=True)

    # --- performances ------------------------------------------------------------------

    def on_performance_received(self, event: PerformanceReceived) -> None:
        """A performance's progress: in the status bar while it runs, its end on the line."""
        status = event.status
        before = self.performance
        if status.robot != self.config.robot:
            return
        if before and status.run == before.run and _order(status) <= _order(before):
            return  # replayed from history after a newer one
        self.performance = status
        running = status.phase in ("started", "step")
        bar = self.part(StatusBar)
        bar.performing = performance_text(status) if running else ""
        if before is None and not running:
            return  # a console that joins late: an old performance's end is no news
        what = f"performing {status.task}"
        if status.phase == "started":
            self.say(f"{what}: {status.steps} steps (s stops it)", mine=True)
        elif status.phase == "step":
            self.say(f"{what}: step {status.step}/{status.steps} {status.text}", mine=True)
        elif status.phase == "done":
            self.say(f"{what}: done, {status.step}/{status.steps} steps", mine=True)
        elif status.phase == "failed":
            self.refused(f"{what} failed: {status.reason}", title="Performance")
        else:
            self.say(f"{what}: stopped after {status.step}/{status.steps} steps", "warning")


def performance_text(status: PerformanceStatus) -> str:
    """``▶ pick-place 3/7 carry``: the status bar's account of a performance under way."""
    text = f"▶ {status.task} {status.step}/{status.steps}"
    return f"{text} {status.behavior}" if status.behavior else text


def _order(status: PerformanceStatus) -> tuple[int, int, int]:
    return status.run, _PHASE_ORDER[status.phase], status.step
