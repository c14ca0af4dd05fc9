"""Gripper buttons (open, close, lift, lower) and the gripper's current state."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.containers import Horizontal, Vertical
from textual.message import Message
from textual.reactive import reactive
from textual.widgets import Button, Static

from protocol.messages import GripperAction, GripperState

#: (action, button label, key) in the order shown.
GRIPPER_BUTTONS: tuple[tuple[GripperAction, str, str], ...] = (
    ("open", "Open", "o"),
    ("close", "Close", "k"),
    ("lift", "Lift", "u"),
    ("lower", "Lower", "d"),
)


def describe(state: GripperState | None) -> str:
    """The gripper state in words: ``open · lowered · holding red-1``."""
    if state is None:
        return "gripper: no data yet"
    parts = ["open" if state.open else "closed", "raised" if state.raised else "lowered"]
    parts.append(f"holding {state.holding}" if state.holding else "empty")
    return " · ".join(parts)


class GripperPanel(Vertical):
    """Four buttons and a line saying what the gripper is doing."""

    DEFAULT_CSS = """
    GripperPanel { height: auto; }
    GripperPanel #gripper-state { height: 1; color: $text-muted; }
    GripperPanel Horizontal { height: 1; }
    GripperPanel Button { margin-right: 1; min-width: 4; }
    """

    class Pressed(Message):
        """The teacher asked for a gripper action."""

        def __init__(self, action: GripperAction) -> None:
            super().__init__()
            self.action = action

    gripper: reactive[GripperState | None] = reactive(None)

    def compose(self) -> ComposeResult:
        yield Static(describe(None), id="gripper-state", markup=False)
        with Horizontal():
            for action, label, key in GRIPPER_BUTTONS:
                yield Button(
                    label,
                    id=f"gripper-{action}",
                    compact=True,
                    tooltip=f"{action} ({key})",
                )

    def watch_gripper(self, state: GripperState | None) -> None:
        self.query_one("#gripper-state", Static).update(describe(state))

    def on_button_pressed(self, event: Button.Pressed) -> None:
        """Turn a button press into a :class:`GripperPanel.Pressed`."""
        button_id = event.button.id or ""
        if button_id.startswith("gripper-"):
            event.stop()
            action = button_id.removeprefix("gripper-")
            for known, _, _ in GRIPPER_BUTTONS:
                if known == action:
                    self.post_message(self.Pressed(known))
