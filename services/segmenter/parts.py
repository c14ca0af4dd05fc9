"""What a segmentation method is made of: a detector and a fusion, behind one interface.

A method (:mod:`services.segmenter.methods`) builds, for one demonstration, a
:class:`Detector` that turns every feature's values into raw candidates and a
:class:`Fusion` that turns the ordered candidates into boundaries. The core
(:mod:`services.segmenter.core`) drives both the same way whatever the method: it pushes
each frame's values, asks the detector to process when a result could be due, orders the
candidates and lets the fusion decide. One algorithm per module, as ruptures does.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

from protocol.messages import FeatureSpec, SegmenterParams
from services.segmenter.fusion import BoundaryPoint, CandidatePoint, ValidityIndex
from services.segmenter.pipeline import RawCandidate


class Detector(Protocol):
    """Every feature's values to raw candidates ``(feature, sample index, kind, cost)``."""

    #: Whether :meth:`process` may be put off (the core then calls it only when a
    #: candidate it holds back could be due); False: it runs with every push.
    lazy: bool
    #: How many samples a candidate's index can lie before the last processed sample.
    reach: int

    def push(self, values: Mapping[str, float | None]) -> None:
        """Take one frame's values (a feature left out or None: invalid)."""

    def process(self) -> int:
        """Work through the frames pushed; return the *bound*: the sample index below
        which every candidate is out (a later one never has a lower index)."""

    @property
    def backlog(self) -> int:
        """Frames pushed but not processed."""

    def finish(self) -> None:
        """End of the demonstration: emit everything left."""


class Fusion(Protocol):
    """Ordered candidates to boundaries (``fusion.Fuser``'s contract)."""

    pending: deque[CandidatePoint]

    @property
    def horizon(self) -> float:
        """How long after ``c0.t`` frames must reach before its cluster is decided."""

    def set_period(self, period: float) -> None:
        """The seconds between frames, once known (windows in samples become seconds)."""

    def decide(self, known_until: float, valid_until: float, out: list[BoundaryPoint]) -> None:
        """Decide every cluster that is certain, appending boundaries to ``out``."""


@dataclass(frozen=True)
class Context:
    """What a method's parts are built on: shared with the core, filled as frames come."""

    specs: Sequence[FeatureSpec]
    params: SegmenterParams
    #: Raw candidates, appended by the detector, taken by the core.
    out: list[RawCandidate]
    #: Every feature's valid runs (start indices, end indices; -1 while open).
    runs: Sequence[tuple[list[int], list[int]]]
    #: Every frame's time.
    times: Sequence[float]
    validity: ValidityIndex


@dataclass(frozen=True)
class Parts:
    """A method's detector and fusion for one demonstration."""

    detector: Detector
    fusion: Fusion


class Builder(Protocol):
    """Builds a method's parts for one demonstration."""

    def __call__(self, context: Context) -> Parts: ...
