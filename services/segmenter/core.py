"""The segmenter: one streaming object that segments a demonstration, live or recorded.

``Segmenter(specs, params).push(frame)`` consumes one feature frame and returns what
became certain with it; ``finish()`` ends the demonstration; ``run(frames)`` is the same
code over a whole recording, so offline equals online by construction. ``params.method``
names the method; :func:`services.segmenter.methods.parts_for` builds its detector and
fusion (:mod:`services.segmenter.parts`), and the core drives them the same way whatever
the method: ``robust`` (:mod:`services.segmenter.robust`, :mod:`services.segmenter.evidence`)
or ``paper`` (:mod:`services.segmenter.pipeline`, :mod:`services.segmenter.fusion`), the
paper's Algorithm 1 exactly, and ``step-floor``, its cost peaks also required to reach a
clean step of ``min_step`` of the range. Each module documents its rules.

A *lazy* detector (robust: numpy over blocks of frames) is given the frames as they come
and processed only when something could be due: when the earliest pending cluster's
decision time is reached, or that of a candidate at the detector's bound (no candidate
comes before it). So blocks are about ``tolerance`` long, and the latency is that of
processing every frame. Candidates are therefore reported up to a block late;
boundaries are not.

**Online certainty.** A feature's candidates are final up to its detector's *bound*
(the paper: just before its earliest still-possible peak, a rising cost plateau not yet
closed; robust: ``window`` samples back). Candidates are emitted in
``(t, feature, kind)`` order once nothing can still sort before them. The cluster of the
earliest pending candidate ``c0`` is decided once every candidate up to
``c0.t + tolerance`` is emitted and frames reach the fusion's horizon (the paper:
``c0.t + tolerance``; robust: one window more). A boundary is therefore emitted no later
than ``tolerance + window * period`` after its time (the paper: except while some
feature's cost sits on an exactly flat plateau); :attr:`Segmenter.latency_bound`.

Boundaries are numbered 1.. in time order; one Segmenter serves one demonstration.
Memory grows by 8 bytes per frame, plus 8 per frame and feature for the robust method
(filled values, for the levels before and after a cluster).
"""

from __future__ import annotations

import heapq
from array import array
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

from protocol.errors import ApprenticeError
from protocol.messages import (
    Boundary,
    Candidate,
    CandidateRef,
    FeatureFrame,
    FeatureSpec,
    Segment,
    SegmenterParams,
)
from services.segmenter import methods, pipeline
from services.segmenter.fusion import (
    BoundaryPoint,
    CandidatePoint,
    Kind,
    ValidityIndex,
)
from services.segmenter.parts import Context

__all__ = [
    "BoundaryPoint",
    "CandidatePoint",
    "Result",
    "Segmenter",
    "SegmenterError",
    "Update",
    "boundary_message",
    "candidate_message",
    "segments_of",
]

_INF = float("inf")
_SLACK = 1e-6
_PEAK = pipeline.KINDS.index(pipeline.PEAK)


class SegmenterError(ApprenticeError):
    """Bad parameters or a frame the segmenter cannot take (out of order, unknown feature)."""


@dataclass(slots=True)
class Update:
    """What became certain with one frame: candidates and boundaries, in time order."""

    candidates: list[CandidatePoint] = field(default_factory=list)
    boundaries: list[BoundaryPoint] = field(default_factory=list)


@dataclass(slots=True)
class Result:
    """A whole demonstration's candidates and boundaries, in time order.

    ``emitted[k]`` is the time of the frame with which ``boundaries[k]`` became certain
    (the last frame's, for those only the end of the demonstration settled).
    """

    candidates: list[CandidatePoint] = field(default_factory=list)
    boundaries: list[BoundaryPoint] = field(default_factory=list)
    emitted: list[float] = field(default_factory=list)


class Segmenter:
    """Segments one demonstration of the features ``specs`` (see the module docstring).

    ``params`` names the method and its parameters (:mod:`services.segmenter.methods`).
    ``period`` (seconds between frames) is only used for :attr:`latency_bound`; when None
    it is taken from the first two frames.
    """

    def __init__(
        self,
        specs: Sequence[FeatureSpec],
        params: SegmenterParams | None = None,
        *,
        period: float | None = None,
    ) -> None:
        self._specs = _check_specs(specs)
        params = SegmenterParams() if params is None else params
        _check_params(params)
        if period is not None and not 0.0 < period < _INF:
            raise SegmenterError(f"period must be a positive number of seconds, got {period!r}")
        self._params = params
        self.window = params.window
        self.tolerance = float(params.tolerance)
        self.min_agree = params.min_agree
        self._period = period
        self._names = frozenset(spec.name for spec in self._specs)
        # Streaming state.
        self._times = array("d")
        self._last_t = -_INF
        self._raw: list[pipeline.RawCandidate] = []
        self._waiting: list[tuple[float, str, str, float]] = []  # heap by (t, feature, kind)
        runs = [(list[int](), list[int]()) for _ in self._specs]
        validity = ValidityIndex(self._times, runs)
        parts = methods.parts_for(
            Context(self._specs, params, self._raw, runs, self._times, validity)
        )
        self._detector = parts.detector
        self._fuser = parts.fusion
        if period is not None:
            self._fuser.set_period(period)
        self._bound = 0
        #: Before this frame time nothing is due (a lazy detector's frames wait).
        self._next_due = -_INF
        self._pending = self._fuser.pending
        self._finished = False

    @classmethod
    def from_params(cls, specs: Sequence[FeatureSpec], params: SegmenterParams) -> Segmenter:
        """A segmenter with the method and parameters of a :class:`SegmenterParams`."""
        return cls(specs, params)

    @property
    def specs(self) -> tuple[FeatureSpec, ...]:
        """The monitored features."""
        return self._specs

    @property
    def params(self) -> SegmenterParams:
        """The method and parameters, as a message."""
        return self._params

    @property
    def period(self) -> float | None:
        """Seconds between frames: given, or inferred from the first two frames."""
        return self._period

    @property
    def latency_bound(self) -> float | None:
        """Longest delay, in sim seconds, from a boundary's time to its emission (no plateau)."""
        if self._period is None:
            return None
        return self.tolerance + self.window * self._period

    # --- streaming ---------------------------------------------------------------------

    def push(self, frame: FeatureFrame) -> Update:
        """Consume the next frame; return the candidates and boundaries now certain."""
        t = frame.t
        if not t > self._last_t:
            self._refuse(frame)
        values = frame.values
        if not self._names.issuperset(values):
            raise SegmenterError(_unknown_message(t, values, self._names))
        self._last_t = t
        times = self._times
        times.append(t)
        n = len(times) - 1
        self._detector.push(values)
        if t + _SLACK < self._next_due:
            return Update([], [])  # nothing can be due: the detector may wait
        if n == 1 and self._period is None:
            self._period = t - times[0]
            self._fuser.set_period(self._period)
        bound = self._bound = self._detector.process()
        update = Update([], [])
        if self._raw:
            self._collect()
        waiting = self._waiting
        if waiting:
            known_until = times[bound if bound > 0 else 0] if bound <= n else _INF
            if waiting[0][0] < known_until:
                self._emit(known_until, update.candidates)
        pending = self._pending
        horizon = self._fuser.horizon
        # A microsecond of slack: frame times summed in floats drift by far less than a
        # frame, and a cluster should not wait a whole extra frame for that drift.
        if pending and pending[0].t + horizon <= t + _SLACK:
            known_until = times[bound if bound > 0 else 0] if bound <= n else _INF
            self._fuser.decide(known_until, t + _SLACK, update.boundaries)
        if self._detector.lazy and n >= 1:
            # The next time anything can be due: the earliest pending cluster's decision,
            # or that of a candidate at the detector's bound (none comes before it).
            due = times[min(bound, n)] + horizon
            self._next_due = min(due, pending[0].t + horizon) if pending else due
        return update

    def finish(self) -> Update:
        """End the demonstration: close every feature's last run and flush everything."""
        if self._finished:
            raise SegmenterError("finish() called twice: a Segmenter serves one demonstration")
        self._finished = True
        self._last_t = _INF  # refuse every later push
        self._detector.finish()
        update = Update([], [])
        self._collect()
        self._emit(_INF, update.candidates)
        self._fuser.decide(_INF, _INF, update.boundaries)
        return update

    def _collect(self) -> None:
        """Move the pipelines' new candidates into the heap that orders them."""
        times = self._times
        waiting = self._waiting
        for name, index, kind, cost in self._raw:
            heapq.heappush(waiting, (times[index], name, kind, cost))
        self._raw.clear()

    def _emit(self, known_until: float, out: list[CandidatePoint]) -> None:
        """Emit, in order, every waiting candidate before ``known_until`` (now final)."""
        waiting = self._waiting
        add = self._pending.append
        while waiting and waiting[0][0] < known_until:
            t, name, kind, cost = heapq.heappop(waiting)
            cand = CandidatePoint(name, t, _kind(kind), cost)
            out.append(cand)
            add(cand)

    def _refuse(self, frame: FeatureFrame) -> None:
        if self._finished:
            raise SegmenterError("push() after finish(): a Segmenter serves one demonstration")
        raise SegmenterError(_order_message(frame.t, self._last_t))

    # --- a whole recording ---------------------------------------------------------------

    def run(self, frames: Iterable[FeatureFrame]) -> Result:
        """Segment a whole recording: the streaming code run over it, then :meth:`finish`.

        ``Result.emitted`` gives, for each boundary, the time of the frame with which it
        became certain (the last frame's for those only :meth:`finish` settled).
        """
        result = Result()
        for frame in frames:
            update = self.push(frame)
            result.candidates += update.candidates
            result.boundaries += update.boundaries
            result.emitted += [frame.t] * len(update.boundaries)
        update = self.finish()
        result.candidates += update.candidates
        result.boundaries += update.boundaries
        # The end of the demonstration settles them: they are published with its last frame.
        last = self._times[-1] if self._times else _INF
        result.emitted += [last] * len(update.boundaries)
        return result


def _kind(kind: str) -> Kind:
    if kind == "peak":
        return "peak"
    if kind == "appear":
        return "appear"
    return "disappear"


def _check_params(params: SegmenterParams) -> None:
    """Refuse parameters a message could not carry either, naming the field."""
    if not isinstance(params, SegmenterParams):
        raise SegmenterError(f"expected SegmenterParams, got {type(params).__name__}")
    problems = []
    if params.method not in ("robust", "paper"):
        problems.append(f"method must be 'robust' or 'paper', got {params.method!r}")
    if isinstance(params.window, bool) or not isinstance(params.window, int) or params.window < 2:
        problems.append(f"window must be an integer >= 2 samples, got {params.window!r}")
    if not 0.0 < params.tolerance < _INF:
        problems.append(f"tolerance must be a positive number of seconds, got {params.tolerance!r}")
    if not isinstance(params.min_agree, int) or params.min_agree < 1:
        problems.append(f"min_agree must be an integer >= 1, got {params.min_agree!r}")
    for name in ("min_step", "min_change", "alone"):
        value = getattr(params, name)
        if not 0.0 <= value <= 1.0:
            problems.append(
                f"{name} must be a fraction of the feature range in [0, 1], got {value!r}"
            )
    if not 0.0 <= params.significance < _INF:
        problems.append(
            f"significance must be a number of noise deviations >= 0, got {params.significance!r}"
        )
    if problems:
        raise SegmenterError("; ".join(problems))


def _check_specs(specs: Sequence[FeatureSpec]) -> tuple[FeatureSpec, ...]:
    specs = tuple(specs)
    if not specs:
        raise SegmenterError("a Segmenter needs at least one feature spec, got none")
    seen: set[str] = set()
    for spec in specs:
        if not isinstance(spec, FeatureSpec):
            raise SegmenterError(f"expected FeatureSpec objects, got {type(spec).__name__}")
        if spec.name in seen:
            raise SegmenterError(f"feature {spec.name!r} is listed twice")
        if not spec.high > spec.low:
            raise SegmenterError(
                f"feature {spec.name!r}: range high {spec.high} must exceed low {spec.low}"
            )
        seen.add(spec.name)
    return specs


def _order_message(t: float, last: float) -> str:
    if t != t:
        return "frame time is NaN: expected a finite time after the previous frame's"
    what = "duplicates" if t == last else "is before"
    return (
        f"frame at t={t} {what} the previous frame at t={last}: "
        "frames must come in strictly increasing time order"
    )


def _unknown_message(t: float, values: Mapping[str, object], names: frozenset[str]) -> str:
    unknown = sorted(set(values) - names)
    return (
        f"frame at t={t} has value(s) for feature(s) {', '.join(unknown)} not monitored; "
        f"expected some of: {', '.join(sorted(names))}"
    )


# --- results as messages ----------------------------------------------------------------------


def segments_of(boundaries: Sequence[BoundaryPoint], t_start: float, t_end: float) -> list[Segment]:
    """The segments a demonstration from ``t_start`` to ``t_end`` splits into.

    ``n`` boundaries give ``n + 1`` segments; a segment's ``features`` are those of the
    boundary that opens it (none for the first).
    """
    if not t_end >= t_start:
        raise SegmenterError(f"demonstration end {t_end} is before its start {t_start}")
    segments: list[Segment] = []
    start, features = t_start, list[str]()
    for b in boundaries:
        at = min(max(b.t, t_start), t_end)
        segments.append(
            Segment(index=len(segments) + 1, t_start=start, t_end=at, features=features)
        )
        start, features = at, list(b.features)
    segments.append(Segment(index=len(segments) + 1, t_start=start, t_end=t_end, features=features))
    return segments


def boundary_message(robot: str, demo: str, b: BoundaryPoint) -> Boundary:
    """The :class:`Boundary` message of a boundary."""
    return Boundary(
        robot=robot,
        demo=demo,
        index=b.index,
        t=b.t,
        features=list(b.features),
        candidates=[CandidateRef(feature=c.feature, t=c.t, kind=c.kind) for c in b.candidates],
        score=b.score,
        quorum=b.quorum,
    )


def candidate_message(robot: str, demo: str, c: CandidatePoint) -> Candidate:
    """The :class:`Candidate` message of a candidate."""
    return Candidate(robot=robot, demo=demo, feature=c.feature, t=c.t, kind=c.kind, cost=c.cost)
