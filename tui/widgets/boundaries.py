"""The boundary log: each boundary as it arrives, demonstration events, and the summary."""

from __future__ import annotations

from rich.text import Text
from textual import events
from textual.widgets import RichLog

from protocol.events import Event, EventId, EventLedger, Verdict, event_id
from protocol.messages import Boundary, DemoStarted, DemoSummary


def boundary_text(boundary: Boundary) -> Text:
    """``#2 14.3s wall.left wall.right`` (short: the log is narrow at 80 columns)."""
    line = Text(f"#{boundary.index}", style="bold black on yellow1")
    line.append(f" {boundary.t:.1f}s ", style="bold")
    line.append(" ".join(boundary.features) or "(no feature)", style="cyan")
    return line


def method_text(summary: DemoSummary) -> str:
    """``robust`` / ``paper`` / ``step-floor (custom)``: the method the summary ran with,
    named as every report names it."""
    return summary.method


def summary_text(summary: DemoSummary) -> Text:
    """The segments of a finished demonstration: a short header, one line per segment.

    Short lines (``seg 2  4.1-9.8 s wall.left``): the log is 32 cells wide at 80
    columns, so nothing but a long feature list wraps.
    """
    n_b, n_s = len(summary.boundaries), len(summary.segments)
    text = Text(f"■ {summary.demo} segmented ({method_text(summary)})", style="bold green")
    text.append(
        f"\n {n_b} boundar{'y' if n_b == 1 else 'ies'}, {n_s} segment{'' if n_s == 1 else 's'},"
        f" {summary.t_start:.1f}-{summary.t_end:.1f} s"
    )
    for segment in summary.segments:
        text.append(
            f"\n seg {segment.index} {segment.t_start:.1f}-{segment.t_end:.1f}s "
            + (" ".join(segment.features) or "-")
        )
    return text


class BoundaryLog(RichLog):
    """A scrolling log; a boundary heard twice (history and live) is shown once, one heard
    twice with different content is flagged as a conflict."""

    DEFAULT_CSS = """
    BoundaryLog { height: 1fr; min-height: 3; background: $surface; }
    """

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(
            id=id, classes=classes, wrap=True, markup=False, auto_scroll=True, min_width=20
        )
        self.ledger = EventLedger()  # every event logged, to tell duplicates from conflicts
        self.conflicts: set[EventId] = set()
        self.summarised: set[str] = set()
        self.entries: list[str] = []
        self._texts: list[Text] = []
        self._width = 0

    def _add(self, text: Text) -> None:
        self.entries.append(text.plain)
        self._texts.append(text)
        self.write(text)

    def on_resize(self, event: events.Resize) -> None:
        """Wrap everything again for the new width (a log keeps the lines it wrapped)."""
        if event.size.width != self._width:
            self._width = event.size.width
            self.clear()
            for text in self._texts:
                self.write(text)

    def add(self, event: Event) -> Verdict:
        """Log a boundary or demonstration event once.

        Returns ``"new"`` when it was logged, ``"duplicate"`` when it was heard before
        (history and live), ``"conflict"`` the first time an event of the same id came
        with other content (two segmenters for one robot): that is noted in red, once
        per event, and never merged into what is shown.
        """
        verdict = self.ledger.judge(event)
        if verdict == "conflict":
            key = event_id(event)
            if key in self.conflicts:
                return "duplicate"
            self.conflicts.add(key)
            self._add(Text(f"⚠ CONFLICT: {key[2]} of {key[1]} came twice, different", "bold red1"))
            return verdict
        if verdict == "duplicate":
            return verdict
        self.ledger.record(event)
        if isinstance(event, Boundary):
            self._add(boundary_text(event))
        elif isinstance(event, DemoSummary):
            self.summarised.add(event.demo)
            self._add(summary_text(event))
        elif isinstance(event, DemoStarted):
            names = " ".join(spec.name for spec in event.features)
            self._add(Text(f"▶ {event.demo} started {event.t:.1f}s: {names}", style="bold"))
        else:
            self._add(Text(f"■ {event.demo} ended {event.t:.1f}s, {event.frames} frames", "bold"))
        return verdict

    def add_note(self, text: str, style: str = "dim") -> None:
        """Log a line of the console's own (e.g. a refused demo command)."""
        self._add(Text(text, style=style))
