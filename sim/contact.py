"""Boxes moved by contact: a box the robot does not hold that the robot pushed or dragged.

:class:`ContactWatch` is fed every box's position (and which box is held) a few times a
second. A box not held keeps a *rest* position; once it lies :data:`MOVED` metres or more
from it, it was moved by contact (a box only moves when something touches it), and a
:class:`Push` is reported when the box has come to rest again (no motion for
:data:`SETTLE` s) or, while the push goes on, every :data:`EVERY` s. A held box's rest
position follows it, so carrying and putting a box down is no push; neither are the
few centimetres paddles shift a box as they close on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

XY = tuple[float, float]

#: Metres a box not held must move from its rest position to count as pushed.
MOVED = 0.10
#: Seconds without motion after which a pushed box counts as at rest again.
SETTLE = 0.5
#: While a push goes on, at most one report per this many seconds.
EVERY = 1.0
#: Motion between two updates below this (metres) is no motion (physics jitter).
STILL = 0.002


@dataclass(frozen=True)
class Push:
    """Box ``object_id`` moved by contact from ``start`` to ``end`` (reported at time ``t``)."""

    object_id: str
    start: XY
    end: XY
    t: float

    @property
    def distance(self) -> float:
        """How far it moved, metres."""
        return math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1])


@dataclass
class _Box:
    rest: XY
    last: XY
    moved_at: float = -math.inf
    #: When the push began or was last reported; None while the box is not being pushed.
    since: float | None = None


@dataclass
class ContactWatch:
    """Reports boxes not held that moved by contact (see the module's docstring)."""

    moved: float = MOVED
    settle: float = SETTLE
    every: float = EVERY
    _boxes: dict[str, _Box] = field(default_factory=dict)

    def update(self, t: float, positions: dict[str, XY], holding: str | None) -> list[Push]:
        """Take every box's position at time ``t``; the pushes that are due now."""
        out: list[Push] = []
        for object_id, where in sorted(positions.items()):
            box = self._boxes.get(object_id)
            if box is None or object_id == holding:
                self._boxes[object_id] = _Box(where, where)
                continue
            if math.dist(where, box.last) > STILL:
                box.moved_at = t
            box.last = where
            if box.since is None:
                if math.dist(where, box.rest) < self.moved:
                    continue
                box.since = t  # a push began
            resting = t - box.moved_at >= self.settle
            if resting or t - box.since >= self.every:
                if math.dist(where, box.rest) > STILL:
                    out.append(Push(object_id, box.rest, where, t))
                box.rest, box.since = where, None if resting else t
        return out
