"""The help dialog: every key, and what the symbols on the map mean."""

from __future__ import annotations

from typing import ClassVar

from textual.app import ComposeResult
from textual.binding import Binding, BindingType
from textual.containers import VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Static

HELP = """\
Driving
  click the map        add a waypoint there (arrows + Enter do the same)
  g                    type a waypoint "x y", or "x y heading" (degrees) to end
                       facing that way (0 east, 90 north)
  r                    replace mode: a new waypoint replaces the queue
  c                    clear the pending waypoints
  s or space           stop now (drops every waypoint, cancels a take or put)
  A short leg (under 1 m) to a point behind the robot is driven backwards
  instead of turning on the spot; give a heading or a farther point to avoid it.
Boxes
  click a box, or p    take it: drive to a pose facing it, approach, close, lift
                       holding one: put it down beside the box clicked / named
                       (p also takes "x y" to put it down there)
  o  k  u  d           gripper by hand: open, close, lift, lower; a close that
                       catches nothing says so
Teaching
  f, then space        tick the salient features to record
  t                    start / stop the demonstration
Elsewhere
  tab / shift+tab      next / previous panel     m  back to the map
  ?                    this help                 q  quit
The map
  → ↗ ↑ ...  the robot, pointing where it heads (coloured: holding a box)
  •  planned path     +  pending waypoint     ·  path driven so far
  1 2 3  boundaries, where the robot was when each happened
  █  wall     O  obstacle     ×  keyboard cursor
  ■R1 ■B2  boxes, red / blue: R1 is object.red.1, B2 object.blue.2
The status line
  robot● segmenter○    service up / not running
  ⚠ 2 segmenters        two serve this robot (or ⚠ 2 robots): stop one; the
                        log flags their conflicting boundaries in red"""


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

    def action_close(self) -> None:
        """Back to the console."""
        self.dismiss(None)
