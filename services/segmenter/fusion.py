"""Fusion: per-feature candidates to behavior boundaries (one boundary per event).

Candidates of every feature are ordered by ``(t, feature, kind)`` and taken greedily:

- ``c0`` is the earliest pending candidate; its *cluster* is every pending candidate
  with ``t`` in ``[c0.t, c0.t + tolerance]``.
- The *quorum* is 1 when only one feature is monitored (no correlation), else
  ``max(1, min(min_agree, n_valid))`` where ``n_valid`` counts the features with at
  least one valid sample in ``[c0.t - tolerance, c0.t + tolerance]``: where fewer
  features hold data, fewer must agree (the paper's one-wall stretches).
- If the cluster holds candidates of at least ``quorum`` distinct features it becomes
  one boundary and consumes the whole cluster; otherwise ``c0`` alone is dropped
  (filtered) and the next pending candidate is tried.
- The boundary's time is the mean, over the agreeing features in order of their first
  candidate, of each feature's earliest candidate time in the cluster. Its score is
  ``agreeing / max(n_valid, agreeing) * (1 - spread / tolerance)`` with ``spread`` the
  range of those earliest times: 1 when every feature with data agrees at one instant,
  lower when some stay silent or the agreement is loose.

:class:`Fuser` decides online as candidates arrive in order; a recording is segmented by
running the same code over it, so offline equals online by construction.
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

Kind = Literal["peak", "appear", "disappear"]


@dataclass(frozen=True, slots=True)
class CandidatePoint:
    """A point where one feature's sequence changes: a cost peak or a validity edge."""

    feature: str
    t: float
    kind: Kind
    cost: float


@dataclass(frozen=True, slots=True)
class BoundaryPoint:
    """A fused behavior boundary: ``index`` counts from 1 within one demonstration.

    ``features`` are the agreeing features (in order of their first candidate),
    ``candidates`` every candidate the boundary consumed, ``quorum`` how many features
    had to agree, ``score`` in [0, 1] (see the module docstring).
    """

    index: int
    t: float
    features: tuple[str, ...]
    candidates: tuple[CandidatePoint, ...]
    score: float
    quorum: int


def quorum_for(n_valid: int, n_features: int, min_agree: int) -> int:
    """How many distinct features must agree, given how many hold valid data."""
    if n_features == 1:
        return 1
    return max(1, min(min_agree, n_valid))


def make_boundary(
    index: int, cluster: Sequence[CandidatePoint], n_valid: int, quorum: int, tolerance: float
) -> BoundaryPoint:
    """The boundary a cluster (time-ordered, enough features agreeing) becomes."""
    features: list[str] = []
    earliest: list[float] = []
    for cand in cluster:
        if cand.feature not in features:  # a handful of features: a list is fastest
            features.append(cand.feature)
            earliest.append(cand.t)
    total = 0.0
    for t in earliest:
        total += t
    agreeing = len(features)
    # Cluster times ascend, so the earliest times do too: spread is last minus first.
    spread = earliest[-1] - earliest[0]
    score = agreeing / max(n_valid, agreeing) * (1.0 - spread / tolerance)
    return BoundaryPoint(
        index=index,
        t=total / agreeing,
        features=tuple(features),
        candidates=tuple(cluster),
        score=min(1.0, max(0.0, score)),
        quorum=quorum,
    )


class ValidityIndex:
    """Answers "does feature f hold a valid sample in [a, b]?" from frame times and runs.

    ``times`` is every frame time so far (increasing); each feature's valid runs are two
    lists of frame indices (start, end inclusive; end -1 while the run is open).
    """

    def __init__(self, times: Sequence[float], runs: Sequence[tuple[list[int], list[int]]]):
        self._times = times
        self._runs = runs

    def _frames(self, a: float, b: float) -> tuple[int, int]:
        """First and last frame index whose time is in [a, b] (last < first: none)."""
        return bisect_left(self._times, a), bisect_right(self._times, b) - 1

    def _last_run(self, feature: int, hi: int) -> tuple[int, int] | None:
        """The (start, end) of ``feature``'s last valid run starting at or before frame
        ``hi`` (end -1 while open), or None."""
        starts, ends = self._runs[feature]
        k = bisect_right(starts, hi) - 1
        return (starts[k], ends[k]) if k >= 0 else None

    def valid_in(self, feature: int, a: float, b: float) -> bool:
        """Whether feature number ``feature`` has a valid sample whose time is in [a, b]."""
        lo, hi = self._frames(a, b)
        run = self._last_run(feature, hi) if hi >= lo else None
        return run is not None and (run[1] == -1 or run[1] >= lo)

    def valid_throughout(self, feature: int, a: float, b: float) -> bool:
        """Whether feature number ``feature`` is valid at every frame whose time is in [a, b]."""
        lo, hi = self._frames(a, b)
        run = self._last_run(feature, hi) if hi >= lo else None
        return run is not None and run[0] <= lo and (run[1] == -1 or run[1] >= hi)

    def count(self, a: float, b: float) -> int:
        """Number of features with at least one valid sample whose time is in [a, b]."""
        return sum(self.valid_in(f, a, b) for f in range(len(self._runs)))


class Fuser:
    """Online fusion: feed candidates in ``(t, feature, kind)`` order, decide when certain.

    :meth:`decide` takes a *horizon*: every candidate earlier than it has been added, and
    validity is known up to it. A cluster is decided only when it lies below the horizon,
    so the result does not depend on how the frames were fed.
    """

    def __init__(
        self, n_features: int, min_agree: int, tolerance: float, validity: ValidityIndex
    ) -> None:
        self._n_features = n_features
        self._min_agree = min_agree
        self._tolerance = tolerance
        self._validity = validity
        #: Candidates not yet consumed or dropped, in order (read-only for callers).
        self.pending: deque[CandidatePoint] = deque()
        self._count = 0

    @property
    def horizon(self) -> float:
        """How long after ``c0.t`` frames must reach before its cluster is decided."""
        return self._tolerance

    def set_period(self, period: float) -> None:
        """Nothing to do: the paper's fusion counts in seconds only."""

    def add(self, candidate: CandidatePoint) -> None:
        """Queue a candidate; it must not sort before one already added."""
        self.pending.append(candidate)

    def decide(self, known_until: float, valid_until: float, out: list[BoundaryPoint]) -> None:
        """Decide every cluster that is certain.

        ``known_until``: all candidates with ``t < known_until`` have been added;
        ``valid_until``: validity of every feature is known for ``t <= valid_until``.
        New boundaries are appended to ``out``.
        """
        pending = self.pending
        tolerance = self._tolerance
        while pending:
            c0 = pending[0]
            end = c0.t + tolerance
            if not (end < known_until and end <= valid_until):
                return
            cluster = []
            features = set()
            for cand in pending:
                if cand.t > end:
                    break
                cluster.append(cand)
                features.add(cand.feature)
            n_valid = self._validity.count(c0.t - tolerance, end)
            quorum = quorum_for(n_valid, self._n_features, self._min_agree)
            if len(features) >= quorum:
                self._count += 1
                out.append(make_boundary(self._count, cluster, n_valid, quorum, tolerance))
                for _ in cluster:
                    pending.popleft()
            else:
                pending.popleft()
