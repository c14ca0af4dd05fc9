"""What the teacher's keys, clicks and buttons do: drive, take and put, grip, teach.

Mixed into the console app (:mod:`tui.app`); each handler asks :class:`Teaching` what
to send (or why not) and hands it to :meth:`ConsoleBase.perform`.
"""

from __future__ import annotations

from protocol.boxes import box_name
from protocol.messages import (
    DemoCommand,
    GripperAction,
    GripperCommand,
    PerformCommand,
    Point,
)
from tui.base import ConsoleBase
from tui.messages import BoxPicked, CommandAnswered, PickRefused, WaypointPicked
from tui.widgets.boundaries import BoundaryLog
from tui.widgets.boxes import BoxScreen, Choice, Mode
from tui.widgets.demo import DemoPanel
from tui.widgets.goto import GotoScreen
from tui.widgets.gripper import GripperPanel
from tui.widgets.help import HelpScreen
from tui.widgets.status import StatusBar


class TeacherActions(ConsoleBase):
    """The teacher's actions on the robot and the demonstration."""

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
        """Stop the robot now (and the performance driving it, if one runs)."""
        status = self.performance
        if status is not None and status.phase in ("started", "step"):
            self.bus.send_skills("perform", PerformCommand(action="stop"), "stop the performance")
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
