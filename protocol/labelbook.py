"""Behavior labels as a view shows them: one per segment, renamed in place.

The skills service publishes, in band on ``labels_key``, a :class:`SegmentLabel` per
closed segment and a :class:`BehaviorRenamed` per rename. A view (the console,
``apprentice watch``, the mirror) feeds every message it decodes to a :class:`LabelBook`
and redraws only what :meth:`LabelBook.add` says changed: a label heard again (history,
a restarted service) changes nothing; a label replaced (the service labeled the segment
again) or a rename of its behavior changes its shown name once.
"""

from __future__ import annotations

from dataclasses import dataclass

from protocol.messages import BehaviorRenamed, SegmentLabel

#: (robot, demo, segment index): one label each.
LabelId = tuple[str, str, int]


@dataclass(frozen=True)
class Shown:
    """A segment's label as shown now: ``name`` is its behavior's current name;
    ``first`` is True the first time the segment got a label, False for an update."""

    label: SegmentLabel
    name: str
    first: bool

    @property
    def id(self) -> LabelId:
        """The segment this label is for."""
        return label_id(self.label)


def label_id(label: SegmentLabel) -> LabelId:
    """``(robot, demo, index)`` of a label."""
    return label.robot, label.demo, label.index


class LabelBook:
    """Every segment's label and every behavior's current name, for one view.

    A behavior's current name is the last word on it, in the order the labels key
    carried them: a rename, or a label (which carries its behavior's name as it was
    when the segment was labeled, so it is newer than any rename heard before it).
    """

    def __init__(self) -> None:
        self.labels: dict[LabelId, SegmentLabel] = {}
        self.shown: dict[LabelId, str] = {}
        #: (robot, behavior) -> its current name.
        self.names: dict[tuple[str, str], str] = {}

    def add(self, message: SegmentLabel | BehaviorRenamed) -> list[Shown]:
        """Take one message of the labels key; the labels whose shown name is new or changed."""
        if isinstance(message, BehaviorRenamed):
            return self._rename(message.robot, message.behavior, message.name)
        key = label_id(message)
        first = key not in self.labels
        self.labels[key] = message
        changed = self._rename(message.robot, message.behavior, message.name, besides=key)
        if first or self.shown.get(key) != message.name:
            self.shown[key] = message.name
            changed.insert(0, Shown(message, message.name, first))
        return changed

    def _rename(
        self, robot: str, behavior: str, name: str, besides: LabelId | None = None
    ) -> list[Shown]:
        self.names[(robot, behavior)] = name
        changed: list[Shown] = []
        for key, label in self.labels.items():
            if key == besides or label.robot != robot or label.behavior != behavior:
                continue
            if self.shown.get(key) != name:
                self.shown[key] = name
                changed.append(Shown(label, name, False))
        return changed

    def name(self, robot: str, demo: str, index: int) -> str | None:
        """The shown name of segment ``index`` of ``demo``, if it has a label yet."""
        return self.shown.get((robot, demo, index))

    def latest(self, robot: str, demo: str) -> tuple[int, str] | None:
        """The last labeled segment of ``demo`` and its shown name."""
        found = [(i, n) for (r, d, i), n in self.shown.items() if r == robot and d == demo]
        return max(found) if found else None
