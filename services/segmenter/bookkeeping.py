"""What the segmenter service's tracker and its Zenoh wiring share.

:class:`TrackerSettings` (the parameters and wall-clock limits), :class:`DemoState` (one
demonstration being tracked), :class:`Outbox` (where a
tracker's output goes), :class:`History` (how a tracker asks, without waiting, for the
feature service's cache again) and :class:`~protocol.bus.Throttle` (the project's
throttled logger, re-exported).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Protocol

from protocol.bus import Throttle
from protocol.messages import (
    Boundary,
    Candidate,
    DemoEnded,
    DemoStarted,
    DemoSummary,
    Gap,
    SegmenterParams,
)
from services.segmenter.core import BoundaryPoint, Segmenter, segments_of
from services.segmenter.sequence import SequenceRule

__all__ = ["DemoState", "History", "Outbox", "Throttle", "TrackerSettings"]


class History(Protocol):
    """How a tracker asks for the feature service's cache of a robot's stream again."""

    def replay(self, robot: str) -> None:
        """Ask (without blocking) for ``robot``'s cached stream to be fed in again."""


class Outbox(Protocol):
    """Where a tracker sends what the segmentation produced (the service publishes it)."""

    def candidate(self, robot: str, message: Candidate) -> None:
        """A candidate point of one feature."""

    def boundary(self, robot: str, message: Boundary) -> None:
        """A boundary the core is certain of."""

    def summary(self, robot: str, message: DemoSummary) -> None:
        """The account of a finished demonstration."""


@dataclass(frozen=True)
class TrackerSettings:
    """Segmentation parameters and the wall-clock limits of the bad-input rules."""

    params: SegmenterParams = field(default_factory=SegmenterParams)
    idle_timeout: float = 60.0
    end_grace: float = 2.0


@dataclass
class DemoState:
    """One demonstration of one robot, from its ``DemoStarted`` to its summary."""

    started: DemoStarted
    segmenter: Segmenter
    names: frozenset[str]
    opened_wall: float
    rule: SequenceRule  # which frames are kept (the next number, the last time)
    kept_t: float | None = None  # time of the last frame fed to the core
    last_frame_wall: float = 0.0
    points: list[BoundaryPoint] = field(default_factory=list)
    boundaries: list[Boundary] = field(default_factory=list)
    pushed: int = 0
    gaps: list[Gap] = field(default_factory=list)
    dropped: Counter[str] = field(default_factory=Counter)

    @property
    def demo(self) -> str:
        return self.started.demo

    @property
    def expected(self) -> int:
        return self.rule.expected

    def summary(
        self,
        robot: str,
        params: SegmenterParams,
        reason: str,
        ended: DemoEnded | None = None,
    ) -> DemoSummary:
        """The account of this demonstration so far."""
        points = self.points
        t_start = self.started.t
        t_end = ended.t if ended is not None else (self.kept_t or t_start)
        t_end = max(t_end, t_start, *(p.t for p in points))
        return DemoSummary(
            robot=robot,
            demo=self.demo,
            t_start=t_start,
            t_end=t_end,
            boundaries=list(self.boundaries),
            segments=segments_of(points, t_start, t_end),
            params=params,
            frames=self.pushed,
            missed=sum(g.count for g in self.gaps),
            gaps=list(self.gaps),
            reason=reason[:256],
        )
