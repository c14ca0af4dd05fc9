"""The segmenter: one object that segments a demonstration streaming or in batch.

``Segmenter(specs).push(frame)`` consumes one feature frame and returns what became
certain with it; ``finish()`` ends the demonstration. ``run(frames)`` and
``run_arrays(t, values)`` do the same over a whole recording with numpy. The per-feature
pipeline is in :mod:`services.segmenter.pipeline`, fusion in
:mod:`services.segmenter.fusion`; both modules document the algorithm exactly.

Streaming and batch give identical candidates and boundaries (same floats, same
order): every float is computed by the same operations in the same order in both.

**The named option ``step-floor``** (``min_step > 0``; the paper's value is 0): the
paper thresholds cost below its *running mean*, a relative rule, so on a noisy sensor a
steady stretch at the start of a demonstration (a hallway) turns noise wiggles into
peaks, and two walls' noise peaks always fall within the tolerance of each other. With
``min_step`` a peak must also reach :func:`pipeline.step_cost` of a clean step of
``min_step`` of the feature's range in one window. Validity edges are unaffected.
Dropping peaks below an absolute floor after peak detection equals zeroing the
thresholded cost below it first (a value at or above the floor is a peak iff its
neighbours are lower, which zeroing smaller values cannot change), so both paths drop
them where they collect candidates.

**Online certainty.** A feature's candidates are final up to just before its earliest
still-possible peak (a rising cost plateau not yet closed, or samples whose cost is not
yet known); validity edges can only come with later frames. Candidates are emitted in
``(t, feature, kind)`` order once nothing can still sort before them. The cluster of the
earliest pending candidate ``c0`` is decided once every candidate up to
``c0.t + tolerance`` is emitted and a frame at or after that time has arrived. A
boundary is therefore emitted no later than ``tolerance + window * period`` after its
time, except while some feature's cost sits on an exactly flat plateau.

Boundaries are numbered 1.. in time order; one Segmenter serves one demonstration.
Memory grows by 8 bytes per frame (frame times, for the validity look-back).
"""

from __future__ import annotations

import contextlib
import heapq
from array import array
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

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
from services.segmenter import pipeline
from services.segmenter.fusion import (
    BoundaryPoint,
    CandidatePoint,
    Fuser,
    Kind,
    ValidityIndex,
    candidate_points,
    fuse_batch,
)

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
    """A whole demonstration's candidates and boundaries, in time order."""

    candidates: list[CandidatePoint] = field(default_factory=list)
    boundaries: list[BoundaryPoint] = field(default_factory=list)


class Segmenter:
    """Segments one demonstration of the features ``specs`` (see the module docstring).

    ``window`` samples per variance window, candidates of at least ``min_agree`` features
    within ``tolerance`` seconds make a boundary. ``period`` (seconds between frames) is
    only used for :attr:`latency_bound`; when None it is taken from the first two frames.
    """

    def __init__(
        self,
        specs: Sequence[FeatureSpec],
        *,
        window: int = 5,
        tolerance: float = 4.0,
        min_agree: int = 2,
        min_step: float = 0.0,
        period: float | None = None,
    ) -> None:
        self._specs = _check_specs(specs)
        if isinstance(window, bool) or not isinstance(window, int) or window < 2:
            raise SegmenterError(f"window must be an integer >= 2 samples, got {window!r}")
        if not 0.0 < tolerance < _INF:
            raise SegmenterError(
                f"tolerance must be a positive number of seconds, got {tolerance!r}"
            )
        if isinstance(min_agree, bool) or not isinstance(min_agree, int) or min_agree < 1:
            raise SegmenterError(f"min_agree must be an integer >= 1, got {min_agree!r}")
        if not 0.0 <= min_step <= 1.0:
            raise SegmenterError(
                f"min_step must be a fraction of the feature range in [0, 1], got {min_step!r}"
            )
        if period is not None and not 0.0 < period < _INF:
            raise SegmenterError(f"period must be a positive number of seconds, got {period!r}")
        self.window = window
        self.tolerance = float(tolerance)
        self.min_agree = min_agree
        self.min_step = float(min_step)
        self._floor = pipeline.step_cost(window, self.min_step)
        self._centre = pipeline.centre_offset(window)
        self._period = period
        self._names = frozenset(spec.name for spec in self._specs)
        # Streaming state.
        self._times = array("d")
        self._last_t = -_INF
        self._raw: list[pipeline.RawCandidate] = []
        self._waiting: list[tuple[float, str, str, float]] = []  # heap by (t, feature, kind)
        runs = [(list[int](), list[int]()) for _ in self._specs]
        self._streams = [
            pipeline.feature_stream(spec.name, spec.low, spec.high, window, self._raw, run)
            for spec, run in zip(self._specs, runs, strict=True)
        ]
        for stream in self._streams:
            next(stream)
        self._sends = [
            (spec.name, s.send) for spec, s in zip(self._specs, self._streams, strict=True)
        ]
        self._fuser = fuser = Fuser(
            len(self._specs), min_agree, self.tolerance, ValidityIndex(self._times, runs)
        )
        self._pending = fuser.pending
        self._finished = False

    @classmethod
    def from_params(cls, specs: Sequence[FeatureSpec], params: SegmenterParams) -> Segmenter:
        """A segmenter with the parameters of a :class:`SegmenterParams` message."""
        return cls(
            specs,
            window=params.window,
            tolerance=params.tolerance,
            min_agree=params.min_agree,
            min_step=params.min_step,
        )

    @property
    def specs(self) -> tuple[FeatureSpec, ...]:
        """The monitored features."""
        return self._specs

    @property
    def params(self) -> SegmenterParams:
        """The parameters, as a message."""
        return SegmenterParams(
            window=self.window,
            tolerance=self.tolerance,
            min_agree=self.min_agree,
            min_step=self.min_step,
        )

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
        get = values.get
        # Sample index below which no candidate can still come: peaks of later samples
        # lie at least `centre` samples back, an open rising plateau may hold one.
        bound = n + 1 - self._centre
        for name, send in self._sends:
            b = send(get(name))
            if b < bound:
                bound = b
        if n == 1 and self._period is None:
            self._period = t - times[0]
        update = Update([], [])
        if self._raw:
            self._collect()
        waiting = self._waiting
        if waiting:
            known_until = times[bound if bound > 0 else 0] if bound <= n else _INF
            if waiting[0][0] < known_until:
                self._emit(known_until, update.candidates)
        pending = self._pending
        if pending and pending[0].t + self.tolerance <= t:
            known_until = times[bound if bound > 0 else 0] if bound <= n else _INF
            self._fuser.decide(known_until, t, update.boundaries)
        return update

    def finish(self) -> Update:
        """End the demonstration: close every feature's last run and flush everything."""
        if self._finished:
            raise SegmenterError("finish() called twice: a Segmenter serves one demonstration")
        self._finished = True
        self._last_t = _INF  # refuse every later push
        for stream in self._streams:
            with contextlib.suppress(StopIteration):
                stream.throw(pipeline.Finish())
        update = Update([], [])
        self._collect()
        self._emit(_INF, update.candidates)
        self._fuser.decide(_INF, _INF, update.boundaries)
        return update

    def _collect(self) -> None:
        """Move the pipelines' new candidates into the heap that orders them."""
        times = self._times
        waiting = self._waiting
        floor = self._floor
        for name, index, kind, cost in self._raw:
            if kind == "peak" and cost < floor:
                continue  # below the step floor (0 unless the option is on)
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

    # --- batch -------------------------------------------------------------------------

    def run(self, frames: Iterable[FeatureFrame]) -> Result:
        """Segment a whole demonstration in batch (same result as push-all-then-finish)."""
        names = [spec.name for spec in self._specs]
        columns: list[list[float]] = [[] for _ in names]
        times: list[float] = []
        last = -_INF
        nan = float("nan")
        for frame in frames:
            if not frame.t > last:
                raise SegmenterError(_order_message(frame.t, last))
            if not self._names.issuperset(frame.values):
                raise SegmenterError(_unknown_message(frame.t, frame.values, self._names))
            last = frame.t
            times.append(frame.t)
            for name, column in zip(names, columns, strict=True):
                v = frame.values.get(name)
                column.append(nan if v is None else v)
        return self.run_arrays(
            np.array(times, dtype=np.float64),
            {
                name: np.array(column, dtype=np.float64)
                for name, column in zip(names, columns, strict=True)
            },
        )

    def run_arrays(self, t: np.ndarray, values: Mapping[str, np.ndarray]) -> Result:
        """Segment a demonstration given as arrays: frame times and one column per feature.

        NaN (or any non-finite value) means no valid data; a feature left out of
        ``values`` is invalid throughout. This is the fast path.
        """
        t = np.asarray(t, dtype=np.float64)
        if t.ndim != 1:
            raise SegmenterError(f"t must be a 1-D array of frame times, got shape {t.shape}")
        if t.size and not np.all(np.isfinite(t)):
            raise SegmenterError("t must hold finite frame times")
        if t.size > 1:
            steps = np.diff(t)
            if not np.all(steps > 0):
                k = int(np.flatnonzero(steps <= 0)[0]) + 1
                raise SegmenterError(
                    f"frame {k} at t={t[k]} is not after frame {k - 1} at t={t[k - 1]}: "
                    "frame times must be strictly increasing"
                )
        unknown = set(values) - self._names
        if unknown:
            raise SegmenterError(
                f"values for feature(s) {', '.join(sorted(unknown))} not monitored; "
                f"expected some of: {', '.join(sorted(self._names))}"
            )
        n = t.size
        specs = self._specs
        empty = np.empty(0, dtype=np.int64)
        runs = [(empty, empty) for _ in specs]
        counts = np.arange(1, n + 1, dtype=np.float64)  # shared by every feature's mean
        parts_t, parts_f, parts_k, parts_c = [], [], [], []
        # Rank of each feature by name: candidates sort by (t, feature name, kind).
        rank = {name: r for r, name in enumerate(sorted(spec.name for spec in specs))}
        by_rank = np.empty(len(specs), dtype=np.int64)
        for f, spec in enumerate(specs):
            column = values.get(spec.name)
            if column is None:
                continue
            column = np.asarray(column, dtype=np.float64)
            if column.shape != t.shape:
                raise SegmenterError(
                    f"values for {spec.name!r} have shape {column.shape}, expected {t.shape} like t"
                )
            found = pipeline.batch_candidates(column, spec.low, spec.high, self.window, counts)
            runs[f] = (found.run_start, found.run_end)
            keep = (found.kind != _PEAK) | (found.cost >= self._floor)
            parts_t.append(t[found.index[keep]])
            parts_f.append(np.full(int(keep.sum()), rank[spec.name], dtype=np.int64))
            parts_k.append(found.kind[keep])
            parts_c.append(found.cost[keep])
        for f, spec in enumerate(specs):
            by_rank[rank[spec.name]] = f
        if not parts_t:
            return Result()
        cand_t = np.concatenate(parts_t)
        cand_f = np.concatenate(parts_f)
        cand_k = np.concatenate(parts_k)
        cand_c = np.concatenate(parts_c)
        order = np.lexsort((cand_k, cand_f, cand_t))
        cand_t, cand_f, cand_k, cand_c = cand_t[order], cand_f[order], cand_k[order], cand_c[order]
        names_by_rank = sorted(spec.name for spec in specs)
        kinds: tuple[Kind, ...] = ("appear", "disappear", "peak")
        candidates = candidate_points(
            [names_by_rank[f] for f in cand_f.tolist()],
            cand_t.tolist(),
            [kinds[k] for k in cand_k.tolist()],
            cand_c.tolist(),
        )
        boundaries = fuse_batch(
            candidates,
            cand_t,
            by_rank[cand_f],
            t,
            runs,
            min_agree=self.min_agree,
            tolerance=self.tolerance,
        )
        return Result(candidates=candidates, boundaries=boundaries)


def _kind(kind: str) -> Kind:
    if kind == "peak":
        return "peak"
    if kind == "appear":
        return "appear"
    return "disappear"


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
