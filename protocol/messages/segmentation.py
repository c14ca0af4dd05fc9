"""Features, the segmenter's candidates and boundaries, a demonstration's lifecycle,
and the feature log's header."""

from __future__ import annotations

from typing import Annotated, Final, Literal

from msgspec import Meta, Struct

from protocol.messages.base import (
    MAX_FEATURES,
    MAX_LIST,
    Count,
    Finite,
    Message,
    Name,
    NonNegative,
    Text,
)

# --- features --------------------------------------------------------------------------------


class FeatureSpec(Struct, frozen=True):
    """A salient feature: its unit and the range ``[low, high]`` used to normalize it."""

    name: Name
    unit: Annotated[str, Meta(max_length=16)]
    low: Finite
    high: Finite
    description: Text = ""

    def __post_init__(self) -> None:
        if not self.high > self.low:
            raise ValueError(
                f"feature {self.name!r}: range high {self.high} must exceed low {self.low}"
            )


class FeatureSpecs(Message, tag="feature-specs"):
    """The feature service's announcement: what can be selected and what is selected."""

    robot: Name
    rate: Annotated[float, Meta(gt=0.0, le=1000.0)]
    selected: Annotated[list[FeatureSpec], Meta(max_length=MAX_FEATURES)]
    available: Annotated[list[FeatureSpec], Meta(max_length=MAX_FEATURES)] = []
    demo: Name | None = None


class FeatureFrame(Message, tag="frame"):
    """One sample of every selected feature at sim time ``t``; ``None`` is "no valid data".

    ``seq`` counts frames of one feature-service run; ``demo`` is set while a
    demonstration is being recorded.
    """

    robot: Name
    t: NonNegative
    seq: Count
    values: Annotated[dict[Name, Finite | None], Meta(max_length=MAX_FEATURES)]
    demo: Name | None = None


# --- segmentation ----------------------------------------------------------------------------

CandidateKind = Literal["peak", "appear", "disappear"]


class Candidate(Message, tag="candidate"):
    """A point where one feature's sequence changes: a cost peak or a validity edge."""

    robot: Name
    demo: Name
    feature: Name
    t: NonNegative
    kind: CandidateKind
    cost: NonNegative = 0.0


class CandidateRef(Struct, frozen=True):
    """The part of a candidate a boundary cites."""

    feature: Name
    t: NonNegative
    kind: CandidateKind


class Boundary(Message, tag="boundary"):
    """A behavior boundary: candidates of enough different features agree around ``t``.

    ``index`` numbers the boundaries of one demonstration from 1; ``quorum`` is how many
    features had to agree (it drops where fewer features held valid data); ``score`` is in
    [0, 1], higher when more features agree more tightly.
    """

    robot: Name
    demo: Name
    index: Annotated[int, Meta(ge=1)]
    t: NonNegative
    features: Annotated[list[Name], Meta(max_length=MAX_FEATURES)]
    candidates: Annotated[list[CandidateRef], Meta(max_length=MAX_LIST)]
    score: Annotated[float, Meta(ge=0.0, le=1.0)]
    quorum: Annotated[int, Meta(ge=1)]


class Segment(Struct, frozen=True):
    """The stretch between two boundaries (or a boundary and the demonstration's end)."""

    index: Annotated[int, Meta(ge=1)]
    t_start: NonNegative
    t_end: NonNegative
    features: Annotated[list[Name], Meta(max_length=MAX_FEATURES)] = []


#: The segmentation methods, by name: ``robust`` (the default) and ``paper`` (Algorithm 1
#: exactly). :mod:`services.segmenter.methods` describes each and gives its defaults.
MethodName = Literal["robust", "paper"]


class SegmenterParams(Struct, frozen=True):
    """The method and parameters a segmentation ran with (defaults: the robust method's).

    ``window`` is samples per window (the paper's variance window; the robust method's
    line fit on each side of a split), ``tolerance`` seconds within which candidates of
    different features agree, ``min_agree`` how many distinct features must agree.
    ``min_step`` is the paper's option ``step-floor`` (0: off). ``significance`` and
    ``min_change``, ``alone`` are the robust method's (see its module docstrings).
    """

    method: MethodName = "robust"
    window: Annotated[int, Meta(ge=2, le=1000)] = 10
    tolerance: Annotated[float, Meta(gt=0.0, le=1000.0)] = 4.0
    min_agree: Annotated[int, Meta(ge=1, le=MAX_FEATURES)] = 2
    #: The paper's option ``step-floor``: a cost peak counts only if it reaches the cost of
    #: a clean step of this fraction of the feature's range (0, the paper: no floor).
    min_step: Annotated[float, Meta(ge=0.0, le=1.0)] = 0.0
    significance: Annotated[float, Meta(ge=0.0, le=1000.0)] = 5.0
    min_change: Annotated[float, Meta(ge=0.0, le=1.0)] = 0.05
    alone: Annotated[float, Meta(ge=0.0, le=1.0)] = 0.25

    def describe(self) -> str:
        """The parameters that matter to ``method``, for one line of a report."""
        common = f"window {self.window}, tolerance {self.tolerance:g} s, min-agree {self.min_agree}"
        if self.method == "robust":
            return (
                f"{common}, significance {self.significance:g} sd, "
                f"min-change {self.min_change:g}, alone {self.alone:g}"
            )
        return f"{common}, step floor {self.min_step:g}" if self.min_step else common


#: Each named method's parameters, by the name reports use (the first is the default;
#: :mod:`services.segmenter.methods` builds each one's parts).
METHOD_PARAMS: dict[str, SegmenterParams] = {
    "robust": SegmenterParams(),
    "paper": SegmenterParams(method="paper", window=5, tolerance=4.0, min_agree=2),
    "step-floor": SegmenterParams(method="paper", window=5, tolerance=4.0, min_step=0.1),
}


def method_label(params: SegmenterParams) -> str:
    """The name a report gives these parameters (a method's name, marked if changed)."""
    for name, known in METHOD_PARAMS.items():
        if known == params:
            return name
    base = "step-floor" if params.method == "paper" and params.min_step > 0 else params.method
    return f"{base} (custom)"


class DemoStarted(Message, tag="demo-started"):
    """A demonstration began at sim time ``t`` recording ``features`` at ``rate`` Hz.

    ``seq`` is the sequence number of its first frame: its frames are numbered ``seq``,
    ``seq + 1``, ... on the features key, where this message comes first, in band.
    """

    robot: Name
    demo: Name
    t: NonNegative
    rate: Annotated[float, Meta(gt=0.0, le=1000.0)]
    features: Annotated[list[FeatureSpec], Meta(max_length=MAX_FEATURES)]
    name: Annotated[str, Meta(max_length=64)] = ""
    seq: Count = 0


class DemoEnded(Message, tag="demo-ended"):
    """A demonstration ended at sim time ``t`` after ``frames`` frames; ``log`` is its file.

    ``seq`` is the number the next frame would have had: the demonstration's frames are
    exactly ``[DemoStarted.seq, seq)``. It comes after the last of them on the features key.
    """

    robot: Name
    demo: Name
    t: NonNegative
    frames: Count
    log: Text | None = None
    seq: Count = 0


class Gap(Struct, frozen=True):
    """Frames of a demonstration that never reached the segmenter (a router outage ...).

    ``count`` frames from sequence number ``seq`` on, between sim times ``t_before`` (the
    last frame before) and ``t_after`` (the first after, or the end).
    """

    seq: Count
    count: Annotated[int, Meta(ge=1)]
    t_before: NonNegative
    t_after: NonNegative


class DemoSummary(Message, tag="demo-summary"):
    """The segmenter's account of a finished demonstration: its boundaries and segments.

    It comes after the demonstration's last boundary on the boundaries key. ``frames``
    were segmented; ``missed`` frames never arrived, in the ``gaps`` listed (a summary
    with gaps may differ from an offline run over the complete log).
    """

    robot: Name
    demo: Name
    t_start: NonNegative
    t_end: NonNegative
    boundaries: Annotated[list[Boundary], Meta(max_length=MAX_LIST)]
    segments: Annotated[list[Segment], Meta(max_length=MAX_LIST)]
    params: SegmenterParams = SegmenterParams()
    frames: Count = 0
    missed: Count = 0
    gaps: Annotated[list[Gap], Meta(max_length=MAX_LIST)] = []
    reason: Annotated[str, Meta(max_length=256)] = "ended"
    #: The method's label (:func:`method_label` of ``params`` unless given).
    method: Annotated[str, Meta(max_length=64)] = ""

    def __post_init__(self) -> None:
        if not self.method:
            self.method = method_label(self.params)


DemoEvent = DemoStarted | DemoEnded | DemoSummary
#: What the feature service's features key carries, in order: a demonstration's start,
#: its frames (and frames outside any demonstration), its end.
FeatureStream = DemoStarted | FeatureFrame | DemoEnded
#: What the segmenter's boundaries key carries: each boundary, then the summary.
SegmentStream = Boundary | DemoSummary


# --- feature log (one JSON line each) ---------------------------------------------------------

LOG_FORMAT: Final = "apprentice-feature-log"
LOG_VERSION: Final = 1


class FeatureLogHeader(Message, tag="feature-log"):
    """First line of a recorded feature log; every following line is a :class:`FeatureFrame`."""

    robot: Name
    rate: Annotated[float, Meta(gt=0.0, le=1000.0)]
    features: Annotated[list[FeatureSpec], Meta(min_length=1, max_length=MAX_FEATURES)]
    demo: Name | None = None
    format: Literal["apprentice-feature-log"] = "apprentice-feature-log"
    version: Literal[1] = 1
    name: Annotated[str, Meta(max_length=64)] = ""
