"""The status line (services alive, sim time, driving, recording) and the message line."""

from __future__ import annotations

import time

from rich.text import Text
from textual.reactive import reactive
from textual.widget import Widget

from protocol.messages import RobotState

#: Services the teacher needs; others (the mirror) show only while they are up.
REQUIRED = ("robot", "features", "segmenter")

#: A refusal or a presence change stays on the message line at least this long (seconds)
#: against other news, so a boundary arriving a moment later does not hide why a click
#: failed or that a service went away.
STICKY_SECONDS = 6.0


def nav_text(state: RobotState | None) -> str:
    """``driving, 2 waypoints`` / ``idle`` / ``blocked``."""
    if state is None:
        return "no state"
    n = len(state.waypoints)
    return f"{state.nav} ({n} wp)" if n else state.nav


class StatusBar(Widget):
    """One line at the top: who is alive, what time it is in the simulation, what runs."""

    DEFAULT_CSS = """
    StatusBar { height: 1; background: $panel; }
    """

    robot: reactive[str] = reactive("r1")
    services: reactive[frozenset[str]] = reactive(frozenset())
    #: Services with more than one writer for this robot, and how many (a conflict).
    doubled: reactive[tuple[tuple[str, int], ...]] = reactive(())
    state: reactive[RobotState | None] = reactive(None)
    recording: reactive[str | None] = reactive(None)
    replace_mode: reactive[bool] = reactive(False)
    #: Optional services (skills, mirror) that were up and went away: shown as down.
    gone: reactive[frozenset[str]] = reactive(frozenset())
    #: While recording: ``seg 4 after carry``, the segment under way and the last label.
    behavior: reactive[str] = reactive("")
    #: A performance under way: ``▶ pick-place 3/7 carry``.
    performing: reactive[str] = reactive("")

    def render(self) -> Text:
        """The status line; on a narrow terminal the services that are up shrink to a
        count, so the time, the driving state and the recording always fit."""
        width = self.size.width or 80
        text = self._line(compact=False)
        if text.cell_len > width:
            text = self._line(compact=True)
        text.no_wrap, text.overflow = True, "ellipsis"
        return text

    def _line(self, *, compact: bool) -> Text:
        text = Text(f" {self.robot} ", style="bold reverse")
        for name, count in self.doubled:  # first: a conflict must never be cut off
            text.append(f" ⚠ {count} {name}s ", style="bold white on red1")
        optional = (self.services | self.gone) - set(REQUIRED) - {"console"}
        names = (*REQUIRED, *sorted(optional))
        up = [name for name in names if name in self.services]
        for name in names:
            if compact and name in self.services:
                continue
            alive = name in self.services
            text.append(f" {name}", style="" if alive else "dim")
            text.append("●" if alive else "○", style="green3" if alive else "red1")
        if compact and up:
            text.append(f" {len(up)} up", style="")
            text.append("●", style="green3")
        if self.recording:  # before the rest: it must not be cut off on a narrow terminal
            text.append(" │ ", style="dim")
            text.append(f"● REC {self.recording}", style="bold red1")
            if self.behavior:
                text.append(f" {self.behavior}", style="green")
        if self.performing:
            text.append(" │ ", style="dim")
            text.append(self.performing, style="bold magenta")
        state = self.state
        text.append(" │ ", style="dim")
        text.append(f"t {state.t:.1f} s" if state is not None else "t --")
        text.append(" │ ", style="dim")
        text.append(nav_text(state))
        if self.replace_mode:
            text.append(" │ ", style="dim")
            text.append("REPLACE", style="bold magenta")
        return text


class MessageLine(Widget):
    """The last thing the teacher should read: a refusal in red, an answer in plain, and
    a presence change that nothing hides while it is fresh."""

    DEFAULT_CSS = """
    MessageLine { height: 1; background: $boost; }
    """

    message: reactive[str] = reactive("")
    severity: reactive[str] = reactive("information")
    #: A fresh presence change that newer news displaced: still shown, in front.
    notice: reactive[tuple[str, str] | None] = reactive(None)

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self._shown_at = self._notice_at = -STICKY_SECONDS
        self._sticky = self._important = False

    def show(
        self,
        message: str,
        severity: str = "information",
        *,
        force: bool = False,
        important: bool = False,
    ) -> bool:
        """Show ``message`` (``severity``: information, warning or error); True if shown.

        An error or an ``important`` message (a presence change) is sticky: for
        :data:`STICKY_SECONDS` other news does not replace it, except another sticky one
        (the newest wins) or a ``force``d one (the answer to the teacher's own action).
        An important message that is replaced while fresh stays in front of the newer
        one as the :attr:`notice`, so a presence change is never hidden; a newer
        important message takes its place.
        """
        now = time.monotonic()
        sticky = important or severity == "error"
        fresh = now - self._shown_at < STICKY_SECONDS
        if fresh and self._sticky and not (force or sticky):
            return False
        if important:
            self.notice = None
        elif fresh and self._important:
            self.notice, self._notice_at = (self.message, self.severity), self._shown_at
        elif now - self._notice_at >= STICKY_SECONDS:
            self.notice = None
        self.message, self.severity = message, severity
        self._shown_at, self._sticky, self._important = now, sticky, important
        return True

    def render(self) -> Text:
        """The notice (if any), then the message, each with a marker for its severity."""
        parts = [self.notice] if self.notice else []
        parts.append((self.message, self.severity))
        text = Text(no_wrap=True, overflow="ellipsis")
        for i, (message, severity) in enumerate(parts):
            style = {"error": "bold red1", "warning": "yellow1"}.get(severity, "")
            mark = {"error": "✗ ", "warning": "! "}.get(severity, "")
            text.append(" │ " if i else " ", style="dim")
            text.append(f"{mark}{message}", style=style)
        return text
