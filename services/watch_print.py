"""What ``apprentice watch`` prints: one readable line per event (or JSON), each once.

:class:`Printer` takes the decoded events of the boundaries and demo keys, and the
messages of the labels key, and prints each once in the order a reader needs: a
segment's behavior label after the boundary that closed it, a rename as one line, a box
the robot pushed by contact as one line.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from typing import Any, Protocol, TextIO

from protocol.boxes import box_name
from protocol.events import MEMORY, Event, EventId, EventLedger, conflict_text, event_id
from protocol.labelbook import LabelBook, LabelId, Shown, label_id
from protocol.messages import (
    BehaviorRenamed,
    Boundary,
    BoxMoved,
    DemoEnded,
    DemoStarted,
    DemoSummary,
    SegmentLabel,
    encode,
    to_builtins,
)

#: Wall seconds a label waits for its boundary to be printed before it is printed anyway.
LABEL_WAIT = 2.0


class PrintConfig(Protocol):
    """What the printer needs of ``watch``'s config: its ``json`` flag."""

    @property
    def json(self) -> bool:
        """Print JSON lines instead of readable ones."""
        ...


def format_event(event: Event) -> list[str]:
    """The readable line(s) for one event (a summary gets one more line per segment)."""
    head = f"{event.robot} {event.demo} "
    if isinstance(event, Boundary):
        return [
            f"{head} boundary {event.index} at t={event.t:.2f} s  "
            f"{'+'.join(event.features) or '-'}  score {event.score:.2f}"
        ]
    if isinstance(event, DemoStarted):
        names = ", ".join(spec.name for spec in event.features) or "no features"
        label = f" ({event.name})" if event.name else ""
        return [f"{head} started{label} at t={event.t:.2f} s  {names} at {event.rate:g} Hz"]
    if isinstance(event, DemoEnded):
        where = f"  log {event.log}" if event.log else ""
        return [f"{head} ended at t={event.t:.2f} s after {event.frames} frames{where}"]
    lines = [
        f"{head} summary  {len(event.boundaries)} boundaries, {len(event.segments)} segments, "
        f"t={event.t_start:.2f}-{event.t_end:.2f} s  (method {event.method}: "
        f"{event.params.describe()})"
    ]
    if event.reason.startswith("interrupted"):  # provisional: a final one follows on resume
        lines[0] += f"  PROVISIONAL ({event.reason}; a final summary follows if it resumes)"
    for segment in event.segments:
        lines.append(
            f"    segment {segment.index}  t={segment.t_start:.2f}-{segment.t_end:.2f} s  "
            f"{'+'.join(segment.features) or '-'}"
        )
    return lines


def format_label(shown: Shown, *, again: bool = False) -> str:
    """``r1 demo-1  label 3 approach-red  t=30.00-42.30 s  [b3, new]``: a segment's behavior."""
    label = shown.label
    detail = f"{label.behavior}, new" if label.new else label.behavior
    verb = "labeled again" if again else "label"
    return (
        f"{label.robot} {label.demo}  {verb} {label.index} {shown.name}  "
        f"t={label.t_start:.2f}-{label.t_end:.2f} s  [{detail}]"
    )


def format_rename(renamed: BehaviorRenamed) -> str:
    """``r1  behavior b3 renamed approach-red -> carry-red``."""
    was = f"{renamed.old} -> " if renamed.old else ""
    return f"{renamed.robot}  behavior {renamed.behavior} renamed {was}{renamed.name}"


def format_box_moved(moved: BoxMoved) -> str:
    """``r1  box-moved object.red.1 pushed 0.42 m by contact (not held), from (2.00, 2.40)
    to (1.58, 2.41)  t=12.30 s``: a box the robot does not hold moved by contact (the
    robot's own line, or one made of the fields when it sent none)."""
    start, end = moved.start, moved.end
    text = moved.message or (
        f"{box_name(moved.object_id)} pushed {moved.distance:.2f} m by contact (not held), "
        f"from ({start.x:.2f}, {start.y:.2f}) to ({end.x:.2f}, {end.y:.2f})"
    )
    return f"{moved.robot}  box-moved {text}  t={moved.t:.2f} s"


#: The history burst is over once no event came for HISTORY_QUIET s (or after HISTORY_MAX).
HISTORY_QUIET, HISTORY_MAX = 0.3, 2.0
_KIND_ORDER = {DemoStarted: 0, Boundary: 1, DemoEnded: 2, DemoSummary: 3}


def event_time(event: Event) -> tuple[float, int, int]:
    """Sort key of an event: its sim time, then started < boundary < ended < summary."""
    t = event.t_end if isinstance(event, DemoSummary) else event.t
    index = event.index if isinstance(event, Boundary) else 0
    return t, _KIND_ORDER[type(event)], index


class Printer:
    """Prints each event once, and reports events that contradict one already printed.

    Boundaries and the summary after them come in band on one key, in order, so nothing
    of theirs is held. A behavior label (another key, in no order with the boundaries) is
    held until the boundary that closed its segment (or the summary) is printed, at most
    :data:`LABEL_WAIT` s, then printed once; a rename prints one line, once. The same
    event twice (a restarted segmenter publishes a demonstration again) is printed once;
    the same event with other content (two segmenters with different parameters on one
    robot) is a conflict: reported on stderr, never merged silently.
    """

    def __init__(
        self,
        config: PrintConfig,
        out: TextIO,
        refetch: Callable[[str], list[Boundary]] | None = None,
        err: TextIO | None = None,
    ) -> None:
        self._config = config
        self._out = out
        self._err = err or sys.stderr
        self._refetch = refetch
        self._refetched: set[tuple[str, str]] = set()
        self.seen = EventLedger(MEMORY)  # to tell duplicates from conflicts
        self.boundaries = 0
        self.conflicts: list[EventId] = []
        self.book = LabelBook()
        self._held: dict[LabelId, tuple[Shown, float]] = {}
        #: Each label printed: its (behavior, name) as printed (or as a rename line renamed it).
        self._printed: dict[LabelId, tuple[str, str]] = {}

    def event(self, event: Event, now: float = 0.0) -> None:
        """Print ``event`` unless it was printed before; report it if it contradicts that."""
        verdict = self.seen.judge(event)
        if verdict == "conflict":
            key = event_id(event)
            self._conflict(key, self.seen.first(key) or b"", encode(event))
        if verdict != "new":
            return
        if isinstance(event, Boundary):
            self._fill_gap(event)
        elif isinstance(event, DemoSummary):
            self._fill_from_summary(event)
        self._print(event)

    def label(self, message: SegmentLabel | BehaviorRenamed, now: float = 0.0) -> None:
        """A message of the labels key: hold a new label for its boundary; print a rename
        (or a segment labeled again) once."""
        if isinstance(message, BehaviorRenamed):
            if self.book.names.get((message.robot, message.behavior)) == message.name:
                return  # heard before (history, a restarted service)
            for shown in self.book.add(message):
                if not self._update_held(shown) and shown.id in self._printed:
                    self._printed[shown.id] = (shown.label.behavior, shown.name)
            self._write(message, format_rename(message))
            return
        key = label_id(message)
        first = key not in self.book.labels
        for shown in self.book.add(message):
            if shown.first:
                self._held[shown.id] = (shown, now)
            else:
                self._update_held(shown)
        if not first and key not in self._held:
            self._again(Shown(message, self.book.shown[key], False))
        self.release(now)

    def _again(self, shown: Shown) -> None:
        """A segment labeled again: printed when what a reader sees changed (the name; in
        JSON the behavior id too), not for a name it showed already."""
        was = self._printed.get(shown.id)
        now = (shown.label.behavior, shown.name)
        if was is None or was == now or (not self._config.json and was[1] == now[1]):
            return
        self._printed[shown.id] = now
        self._write(shown.label, format_label(shown, again=True))

    def _update_held(self, shown: Shown) -> bool:
        held = self._held.get(shown.id)
        if held is not None:
            self._held[shown.id] = (Shown(shown.label, shown.name, True), held[1])
        return held is not None

    def release(self, now: float) -> None:
        """Print the labels whose boundary (or summary) is out, or that waited long enough."""
        for key, (shown, since) in list(self._held.items()):
            robot, demo, index = key
            out = self.seen.keys()
            if (
                (robot, demo, f"boundary {index}") in out
                or (robot, demo, "summary") in out
                or now - since >= LABEL_WAIT
            ):
                del self._held[key]
                if key not in self._printed:
                    self._printed[key] = (shown.label.behavior, shown.name)
                    self._write(shown.label, format_label(shown))

    def box_moved(self, moved: BoxMoved) -> None:
        """Print a box the robot pushed (one message per push: nothing to deduplicate)."""
        self._write(moved, format_box_moved(moved))

    def _conflict(self, key: EventId, first: bytes, other: bytes) -> None:
        self.conflicts.append(key)
        print(
            f"apprentice watch: warning: CONFLICT: {conflict_text(key)}: kept "
            f"{first.decode()}, other {other.decode()}",
            file=self._err,
            flush=True,
        )

    def _fill_gap(self, boundary: Boundary) -> None:
        """Boundary k came but not 1..k-1: fetch them from the cache (once per demo).

        Zenoh 1.10's advanced subscriber can drop history that a live sample overtook
        while it was joining; the publisher's cache still has it.
        """
        demo = (boundary.robot, boundary.demo)
        if self._refetch is None or demo in self._refetched:
            return
        earlier = {
            (boundary.robot, boundary.demo, f"boundary {i}") for i in range(1, boundary.index)
        }
        if earlier <= self.seen.keys():
            return
        self._refetched.add(demo)
        cached = [
            b
            for b in self._refetch(boundary.robot)
            if b.demo == boundary.demo and b.index < boundary.index
        ]
        for b in sorted(cached, key=lambda b: b.index):
            self._print(b)

    def _fill_from_summary(self, summary: DemoSummary) -> None:
        """Print the summary's boundaries not printed yet, in order, before the summary.

        The summary carries the very Boundary messages published before it, so one that
        never came (its history sample overtaken by the live summary while joining: no
        later boundary asks the cache for it, and no miss is reported) still prints, and
        counts, once.
        """
        for b in sorted(summary.boundaries, key=lambda b: b.index):
            self._print(b)

    def _print(self, event: Event) -> None:
        if not self.seen.record(event):
            return
        self.boundaries += isinstance(event, Boundary)
        self._write(event, "\n".join(format_event(event)))
        if isinstance(event, Boundary | DemoSummary):
            self.release(-1.0)  # the labels this boundary (or summary) was waiting for

    def _write(self, message: Any, text: str) -> None:
        if self._config.json:
            text = json.dumps(to_builtins(message), separators=(",", ":"))
        print(text, file=self._out, flush=True)
