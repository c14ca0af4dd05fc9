"""The help dialog: every key, and what the symbols on the map mean.

Each entry is a key and what it does; the text is laid out for the dialog's width when
it opens (and again on a resize): the description wraps at word boundaries beside its
key, so nothing breaks mid-phrase at 80 columns.
"""

from __future__ import annotations

import textwrap
from typing import ClassVar

from textual import events
from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Static

#: (section, [(keys, what they do)]); a key of "" continues the entry above as a note.
SECTIONS: list[tuple[str, list[tuple[str, str]]]] = [
    (
        "Driving",
        [
            ("click the map", "add a waypoint there (arrows + Enter do the same)"),
            ("g", 'type a waypoint "x y", or "x y heading" (degrees: 0 east, 90 north)'),
            ("r", "replace mode: a new waypoint replaces the queue"),
            ("c", "clear the pending waypoints"),
            (
                "s or space",
                "stop now (drops every waypoint, cancels a take or put, stops a performance)",
            ),
            (
                "",
                "A short leg (under 1 m) to a point behind the robot is driven backwards "
                "instead of turning on the spot; give a heading or a farther point to avoid it.",
            ),
        ],
    ),
    (
        "Boxes",
        [
            (
                "click a box, or p",
                "take it: drive to a pose facing it, approach, close, lift; "
                'holding one: put it down beside the box clicked or named (p also takes "x y")',
            ),
            (
                "o  k  u  d",
                "gripper by hand: open, close, lift, lower; a close that catches nothing says so",
            ),
        ],
    ),
    (
        "Teaching",
        [
            ("f, then space", "tick the salient features to record"),
            ("t", "start / stop the demonstration"),
            ("b", "the repertoire: rename a behavior, perform a saved task"),
            ("l", "behavior names beside the map's boundary numbers, on or off"),
        ],
    ),
    (
        "Elsewhere",
        [
            ("tab / shift+tab", "next / previous panel;  m  back to the map"),
            ("?", "this help;  q  quit"),
        ],
    ),
    (
        "The map",
        [
            ("→ ↗ ↑ ...", "the robot, pointing where it heads (coloured: holding a box)"),
            ("• + ·", "planned path, pending waypoint, path driven so far"),
            ("1 2 3", "boundaries, where the robot was when each happened"),
            ("█  O  ×", "wall, obstacle, keyboard cursor"),
            ("■R1 ■B2", "boxes, red / blue: R1 is object.red.1, B2 object.blue.2"),
        ],
    ),
    (
        "The status line and the log",
        [
            ("robot● skills○", "service up / not running"),
            (
                "⚠ 2 segmenters",
                "two serve this robot (or ⚠ 2 robots): stop one; the log flags "
                "their conflicting boundaries in red",
            ),
            ("#3 71.1s a → b", "boundary 3 closed a segment of behavior a; b came next"),
        ],
    ),
]

#: Cells of the key column.
KEY_CELLS = 19


def help_text(width: int) -> str:
    """The help laid out for ``width`` cells: keys in a column, descriptions wrapped
    at word boundaries beside them."""
    text_width = max(20, width - KEY_CELLS - 2)
    lines: list[str] = []
    for title, entries in SECTIONS:
        lines.append(title)
        for key, what in entries:
            if not key:
                lines += textwrap.wrap(what, width - 2, initial_indent="  ", subsequent_indent="  ")
                continue
            wrapped = textwrap.wrap(what, text_width) or [""]
            head = f"  {key:<{KEY_CELLS}}"
            if len(key) > KEY_CELLS:  # a long key gets a line of its own
                lines.append(f"  {key}")
                head = " " * (KEY_CELLS + 2)
            lines.append(head + wrapped[0])
            lines += [" " * (KEY_CELLS + 2) + rest for rest in wrapped[1:]]
    return "\n".join(lines)


#: The text as the tests and a plain capture read it (laid out for 74 cells, the dialog
#: at 80 columns).
HELP = help_text(74)


class HelpScreen(ModalScreen[None]):
    """Keys and legend; any of Escape, ? or q closes it."""

    DEFAULT_CSS = """
    HelpScreen { align: center middle; }
    HelpScreen > VerticalScroll {
        width: 78; max-width: 100%; height: auto; max-height: 100%;
        border: round $accent; background: $surface; padding: 0 1;
    }
    """

    BINDINGS: ClassVar[list[BindingType]] = [
        Binding("escape", "close", "Close"),
        Binding("question_mark", "close", "Close", show=False),
        Binding("q", "close", "Close", show=False),
    ]

    def compose(self) -> ComposeResult:
        with VerticalScroll() as box:
            box.border_title = "Apprentice console · help (Esc closes)"
            yield Static(HELP, markup=False)

    def on_resize(self, event: events.Resize) -> None:
        """Lay the text out again for the dialog's width."""
        box = self.query_one(VerticalScroll)
        width = box.scrollable_content_region.width or 74
        self.query_one(Static).update(help_text(width))

    def action_close(self) -> None:
        """Back to the console."""
        self.dismiss(None)
