"""The boundary log: one line per boundary, with the behavior of the segment it closed.

``#3 71.1s approach-red → carry · wall.left``: boundary 3 at 71.1 s closed a segment of
``approach-red``, the next is ``carry`` (once the skills service labeled it), and the
features that agreed on it. Every line is one line: at 80 columns the log is ~32 cells
wide, so a long line ends in ``…`` instead of wrapping and pushing boundaries out. A
label that comes late, or changes (a rename), rewrites its line in place.
"""

from __future__ import annotations

from dataclasses import dataclass

from rich.text import Text
from textual import events
from textual.widgets import RichLog

from protocol.events import Event, EventId, EventLedger, Verdict, event_id
from protocol.messages import Boundary, DemoStarted, DemoSummary


def boundary_text(
    boundary: Boundary,
    closed: str | None = None,
    after: str | None = None,
    width: int | None = None,
) -> Text:
    """``#2 14.3s wall.left wall.right``, or with labels ``#2 14.3s follow-wall → carry ·
    wall.left wall.right``. The next segment's name shows once it is labeled, and where
    ``width`` cells can hold it (its own boundary line, or the summary, shows it anyway)."""
    line = Text(f"#{boundary.index}", style="bold black on yellow1")
    line.append(f" {boundary.t:.1f}s ", style="bold")
    features = " ".join(boundary.features) or "(no feature)"
    if closed is None and after is None:
        line.append(features, style="cyan")
        return _one_line(line)
    line.append(closed or "?", style="bold green")
    if after is not None and (width is None or line.cell_len + 3 + len(after) <= width):
        line.append(" → ", style="dim")
        line.append(after, style="green")
    line.append(f" · {features}", style="cyan")
    return _one_line(line)


def method_text(summary: DemoSummary) -> str:
    """``robust`` / ``paper`` / ``step-floor (custom)``: the method the summary ran with,
    named as every report names it."""
    return summary.method


def summary_text(summary: DemoSummary, last: str | None = None) -> Text:
    """A finished demonstration in one line: the last segment's behavior (which no
    boundary line closes) first, then the method and how many boundaries and segments."""
    n_b, n_s = len(summary.boundaries), len(summary.segments)
    text = Text(f"■ {summary.demo} ", style="bold green")
    if last is not None:
        text.append(f"#{n_s} {last}", style="bold green")
        text.append(" · ", style="dim")
    text.append(f"segmented ({method_text(summary)}): ", style="green")
    text.append(
        f"{n_b} boundar{'y' if n_b == 1 else 'ies'}, {n_s} segment{'' if n_s == 1 else 's'},"
        f" {summary.t_start:.1f}-{summary.t_end:.1f} s"
    )
    if _provisional(summary):
        text.append(" · interrupted so far (may resume)", style="yellow")
    return _one_line(text)


def _provisional(summary: DemoSummary) -> bool:
    """An ``interrupted`` summary: the final one replaces it if the demonstration resumes."""
    return summary.reason.startswith("interrupted")


def _summary_of(row: _Row) -> tuple[str, str] | None:
    return None if row.summary is None else (row.summary.robot, row.summary.demo)


def _one_line(text: Text) -> Text:
    text.no_wrap, text.overflow = True, "ellipsis"
    return text


@dataclass
class _Row:
    """One entry of the log, and what it needs to be drawn again with new labels."""

    text: Text
    boundary: Boundary | None = None
    summary: DemoSummary | None = None
    #: The demonstration whose end this row tells (its summary then takes the row).
    ended: tuple[str, str] | None = None
    #: Sim time it is about (rows stay in time order when history comes out of order).
    t: float | None = None


class BoundaryLog(RichLog):
    """A scrolling log; a boundary heard twice (history and live) is shown once, one heard
    twice with different content is flagged as a conflict."""

    DEFAULT_CSS = """
    BoundaryLog { height: 1fr; min-height: 3; background: $surface; }
    """

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(
            id=id, classes=classes, wrap=False, markup=False, auto_scroll=True, min_width=20
        )
        self.ledger = EventLedger()  # every event logged, to tell duplicates from conflicts
        self.conflicts: set[EventId] = set()
        self.summarised: set[str] = set()
        #: (robot, demo, segment index) -> the behavior name shown for it.
        self.labels: dict[tuple[str, str, int], str] = {}
        self._rows: list[_Row] = []
        self._width = 0
        self._redraw_due = False  # several labels changed at once: one redraw after them

    @property
    def entries(self) -> list[str]:
        """Every entry's plain text, as shown now (labels included)."""
        return [row.text.plain for row in self._rows]

    def _add(self, row: _Row) -> None:
        """Append ``row``, or insert it in time order when it is about an earlier time
        (a late console hears the demo key's history after the boundaries')."""
        if row.t is None or all(r.t is None or r.t <= row.t for r in self._rows):
            self._rows.append(row)
            self.write(row.text)
            return
        at = next(i for i, r in enumerate(self._rows) if r.t is not None and r.t > row.t)
        self._rows.insert(at, row)
        self._redraw()

    def _redraw(self) -> None:
        self.clear()
        for row in self._rows:
            if row.boundary is not None:
                row.text = self._boundary_line(row.boundary)
            self.write(row.text)

    def on_resize(self, event: events.Resize) -> None:
        """Draw everything again for the new width (a log keeps the lines it drew)."""
        if event.size.width != self._width:
            self._width = event.size.width
            self._redraw()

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
            note = f"⚠ CONFLICT: {key[2]} of {key[1]} came twice, different"
            self._add(_Row(_one_line(Text(note, "bold red1"))))
            return verdict
        if verdict == "duplicate":
            return verdict
        self.ledger.record(event)
        if isinstance(event, Boundary):
            self._add(_Row(self._boundary_line(event), boundary=event, t=event.t))
        elif isinstance(event, DemoSummary):
            self.summarised.add(event.demo)
            mine = (event.robot, event.demo)
            rows = [r for r in self._rows if r.ended == mine or _summary_of(r) == mine]
            if _provisional(event) and any(r.summary and not _provisional(r.summary) for r in rows):
                return verdict  # the final summary is shown already (history came late)
            row = _Row(self._summary_line(event), summary=event, t=event.t_end)
            if not rows:
                self._add(row)
            else:  # one line per demonstration's end: the summary says more than "ended",
                for old in rows:  # and a final summary more than an interrupted one
                    self._rows.remove(old)
                self._add(row)
                self._redraw()
        elif isinstance(event, DemoStarted):
            names = " ".join(spec.name for spec in event.features)
            line = Text(f"▶ {event.demo} started {event.t:.1f}s: {names}", style="bold")
            self._add(_Row(_one_line(line), t=event.t))
        else:
            line = Text(f"■ {event.demo} ended {event.t:.1f}s, {event.frames} frames", "bold")
            summarised = event.demo in self.summarised
            if not summarised:
                self._add(_Row(_one_line(line), ended=(event.robot, event.demo), t=event.t))
        return verdict

    def set_label(self, robot: str, demo: str, index: int, name: str) -> bool:
        """Show ``name`` for segment ``index`` of ``demo``: the lines that name it are
        drawn again in place. False when nothing shown changed."""
        key = (robot, demo, index)
        if self.labels.get(key) == name:
            return False
        self.labels[key] = name
        changed = False
        for row in self._rows:
            b, s = row.boundary, row.summary
            if b is not None and (b.robot, b.demo) == (robot, demo) and index - b.index in (0, 1):
                row.text, changed = self._boundary_line(b), True
            elif s is not None and (s.robot, s.demo) == (robot, demo):
                row.text, changed = self._summary_line(s), True
        if changed and not self._redraw_due:
            self._redraw_due = True
            self.call_later(self._redraw_now)
        return changed

    def _redraw_now(self) -> None:
        self._redraw_due = False
        self._redraw()

    def _boundary_line(self, b: Boundary) -> Text:
        closed = self.labels.get((b.robot, b.demo, b.index))
        after = self.labels.get((b.robot, b.demo, b.index + 1))
        width = self.scrollable_content_region.width or None
        return boundary_text(b, closed, after, width)

    def _summary_line(self, s: DemoSummary) -> Text:
        last = s.segments[-1].index if s.segments else 1
        return summary_text(s, self.labels.get((s.robot, s.demo, last)))

    def add_note(self, text: str, style: str = "dim") -> None:
        """Log a line of the console's own (e.g. a refused demo command)."""
        self._add(_Row(_one_line(Text(text, style=style))))
