"""Segmentation events by identity: one place that tells a new event, a duplicate and a
conflict, for every consumer of the boundaries and demonstration keys.

A restarted segmenter publishes a demonstration's boundaries again, and history and live
samples overlap: the same event twice is a *duplicate*, shown once. The same event with
other content (two segmenters with different parameters on one robot) is a *conflict*:
it must be reported, never merged silently. ``apprentice watch`` and the console both
judge events with an :class:`EventLedger`.
"""

from __future__ import annotations

from collections.abc import KeysView
from typing import Literal

from protocol.messages import Boundary, DemoEnded, DemoStarted, DemoSummary, encode

Event = Boundary | DemoStarted | DemoEnded | DemoSummary

#: What an event is, measured against the events seen before it.
Verdict = Literal["new", "duplicate", "conflict"]

EventId = tuple[str, str, str]

#: Distinct events a ledger remembers by default (oldest forgotten first).
MEMORY = 100_000

_KINDS: dict[type, str] = {DemoStarted: "started", DemoEnded: "ended", DemoSummary: "summary"}


def event_id(event: Event) -> EventId:
    """What makes an event unique: (robot, demo, ``boundary <index>`` or the event kind)."""
    if isinstance(event, Boundary):
        return event.robot, event.demo, f"boundary {event.index}"
    if isinstance(event, DemoSummary) and event.reason.startswith("interrupted"):
        # Provisional: the demonstration may resume, and its final summary follows.
        return event.robot, event.demo, "interrupted summary"
    return event.robot, event.demo, _KINDS[type(event)]


def conflict_text(key: EventId) -> str:
    """How a conflict is reported: ``boundary 2 of r1 demo-1 came twice with different
    content (two segmenters for one robot?)``."""
    robot, demo, what = key
    return (
        f"{what} of {robot} {demo} came twice with different content "
        "(two segmenters for one robot?)"
    )


class EventLedger:
    """The content of every event seen (up to ``memory`` of them), by :func:`event_id`.

    Not thread-safe: one consumer thread (the watcher's loop, the console's UI) owns it.
    """

    def __init__(self, memory: int = MEMORY) -> None:
        if memory < 1:
            raise ValueError(f"an event ledger must remember at least 1 event, got {memory}")
        self.memory = memory
        self._content: dict[EventId, bytes] = {}

    def judge(self, event: Event) -> Verdict:
        """Whether ``event`` is new, a duplicate of one seen, or contradicts it (not recorded)."""
        first = self._content.get(event_id(event))
        if first is None:
            return "new"
        return "duplicate" if first == encode(event) else "conflict"

    def record(self, event: Event) -> bool:
        """Remember ``event``'s content unless an event of its id is known; True if new."""
        key = event_id(event)
        if key in self._content:
            return False
        if len(self._content) >= self.memory:
            self._content.pop(next(iter(self._content)))  # dicts keep insertion order
        self._content[key] = encode(event)
        return True

    def first(self, key: EventId) -> bytes | None:
        """The encoded content first recorded for ``key`` (``None`` if unknown)."""
        return self._content.get(key)

    def keys(self) -> KeysView[EventId]:
        """The ids of the events remembered."""
        return self._content.keys()

    def __contains__(self, key: object) -> bool:
        return key in self._content

    def __len__(self) -> int:
        return len(self._content)
