"""The robust method's fusion: a boundary is a change that lasts, seen by enough features.

Candidates of every feature arrive in ``(t, feature, kind)`` order (see
:mod:`services.segmenter.robust`); each has a cost, the size of its jump. ``L`` is the
look-ahead (half the detector's window, in seconds) and ``T`` the tolerance. ``c0`` is the
earliest pending candidate and its *cluster* every pending candidate in
``[c0.t, c0.t + T]``, as in the paper. A feature's level over a stretch is the mean of its
filled values there (null reads as 1, the far end). The cluster is judged by what lasted:

- a feature of the cluster *changed* if its level over ``L`` after ``c0.t + T`` differs by
  at least ``min_change`` both from its level over ``L`` before ``c0.t`` and from its
  level when the current segment began (just after the last boundary, or at the start;
  a feature that had candidates in that boundary's cluster but did not change there, one
  that came and went across it, keeps the level it had before): an excursion that
  returns (an obstacle passed, a box lost from view for a moment, the return from one,
  a box put down seen for a moment while backing away) changed nothing. Nor did ``c0``'s
  feature if it was back within ``min_change`` of its level before ``c0`` over a quiet
  stretch of the cluster (below: a second excursion may be under way when the levels
  after the tolerance are read). If ``c0``'s own feature did not change, ``c0`` is
  dropped and the next candidate opens a cluster;
- each changed feature's *moment* is its biggest jump in the cluster;
- the *quorum* is the paper's, counting the features that could have voted:
  ``max(1, min(min_agree, n))`` with ``n`` the changed features plus those valid both
  before ``c0.t`` and after the cluster; with a single monitored feature, 1;
- two or more changed features reaching the quorum make a boundary (so does the one
  feature of a single-feature recording). One changed feature among several monitored
  makes a boundary only as a new situation on its own: it vanished for good having been
  within ``1 - alone`` of the range (close) and present when the segment began; or it
  appeared for good to within ``1 - alone`` and was absent when the segment began (and,
  where another feature held valid data throughout, it then held steady on a straight
  line: a wall entered or a box closed on, not an obstacle swept past); or it moved at
  least ``alone`` from its level before, kept that distance and held steady from its
  moment on, ending at least ``alone`` from where the segment began. A lone change is
  judged only from a cluster its own moment opens (the moment at most a window after
  ``c0``): it must last a whole tolerance after it, and a cluster an earlier flicker of
  the feature opened is dropped instead (an obstacle passed on one side for 2.3 s is no
  lone change however it is preceded).

A boundary's time is the mean of its changed features' moments; its score is
``changed / max(n, changed) * (1 - spread / T)`` like the paper's. It takes the changed
features' candidates in the cluster and every other candidate up to its last moment plus
``2 L`` (a later change of another feature inside the tolerance keeps its own cluster).
Two events inside one tolerance (a short corridor driven fast: its entry and its exit)
are told apart by the situation between them. The cluster's *events* are its candidates
that are no side lobe of a bigger one of their feature less than a window away. Where
two consecutive events leave a *quiet stretch* of at least two windows (their line fits
do not overlap), read from ``L`` after the first to ``L`` before the second, the cluster is cut
there if: a quorum of features changed from before ``c0`` to the quiet stretch (no
feature alone), each of them held a level (within ``min_change``; a ramp is a way from
one situation to the next) both before ``c0`` and over the quiet stretch, a quorum of
the monitored features held valid data throughout it (a stretch too few features see is
no situation of its own), and a quorum changed again from the quiet stretch to after the
tolerance. The first part is then the boundary, with its levels read in the quiet
stretch, and takes only its own candidates; the rest stays pending as a cluster of its
own. So the shortest segment told apart is two windows, not the tolerance.

A cluster is decided once frames reach ``c0.t + T + 2 L`` (filled values are final half a
window back, where a dropout might still be bridged): a boundary is published at most
``T`` plus one window after its time.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from itertools import pairwise

from services.segmenter.fusion import (
    BoundaryPoint,
    CandidatePoint,
    ValidityIndex,
    make_boundary,
    quorum_for,
)
from services.segmenter.levels import Levels
from services.segmenter.robust import longest_dropout_of


class EvidenceFuser(Levels):
    """Online fusion for the robust method (see the module docstring).

    ``filled[f]`` holds feature ``f``'s filled, normalized value of every frame so far,
    parallel to ``times``; ``names`` maps feature names to their index there.
    """

    def __init__(
        self,
        names: Sequence[str],
        min_agree: int,
        tolerance: float,
        window: int,
        min_change: float,
        alone: float,
        times: Sequence[float],
        filled: Sequence[Sequence[float]],
        validity: ValidityIndex,
    ) -> None:
        #: Seconds of frames on each side an event's levels are averaged over (set
        #: with the period, :meth:`set_period`).
        self.lookahead = 0.0
        self._window = window
        self._index = {name: f for f, name in enumerate(names)}
        self._n_features = len(names)
        self._min_agree = min_agree
        self._tolerance = tolerance
        self._min_change = min_change
        self._alone = alone
        self._times = times
        self._filled = filled
        self._validity = validity
        #: Candidates not yet consumed or dropped, in order (read-only for callers).
        self.pending: deque[CandidatePoint] = deque()
        self._count = 0
        #: Each feature's level when the current segment began (see :meth:`_remember`).
        self._reference: dict[str, float] = {}
        self._began_valid: dict[str, bool] = {}

    #: Seconds by which filled values lag the newest frame (a dropout may still be bridged).
    settle = 0.0

    def set_period(self, period: float) -> None:
        """Split the detector's window of latency between look-ahead and settling."""
        settle = longest_dropout_of(self._window)
        self.settle = settle * period
        self.lookahead = (self._window - settle) * period

    @property
    def horizon(self) -> float:
        """How long after ``c0.t`` frames must reach before its cluster is decided."""
        return self._tolerance + self.lookahead + self.settle

    def _steady_valid(self, feature: str, t0: float, after: tuple[float, float]) -> bool:
        """Whether ``feature`` held valid data both before ``t0`` and over ``after``: it
        could have shown a lasting change there, and did not."""
        f = self._index[feature]
        return self._validity.valid_in(f, t0 - self.lookahead, t0 - 1e-9) and (
            self._validity.valid_in(f, *after)
        )

    def _alone_ok(self, feature: str, t0: float, since: float, edge: CandidatePoint | None) -> bool:
        """Whether one feature's change is a new situation on its own (module docstring):
        it turned valid or invalid and stayed so, or it moved at least ``alone`` to a
        settled level and stayed there; either way away from where the segment began."""
        f = self._index[feature]
        end = t0 + self._tolerance
        horizon = end + self.lookahead
        validity = self._validity
        was_valid = validity.valid_in(f, t0 - self.lookahead, t0 - 1e-9)
        start = self._times[0] if self._times else t0
        began_valid = self._began_valid.get(
            feature, validity.valid_throughout(f, start, start + self.lookahead)
        )
        before = self._before(feature, t0)
        after = self.level(feature, end + 1e-9, horizon)
        # Null reads as the far end (1): a wall lost from close by, or a box come well
        # within reach, moved at least `alone`; one that flickers at the edge of reach not.
        flipped = edge.t if edge is not None else since
        if was_valid and not validity.valid_in(f, flipped, horizon):
            # Lost for good; it was there when the segment began.
            return began_valid and before is not None and 1.0 - before >= self._alone
        if not was_valid and validity.valid_throughout(f, flipped, horizon):
            # Found for good; it was not there when the segment began. Where another
            # feature held valid data throughout (a wall followed on the other side), the
            # new one must also hold steady, on a straight line, from then on: an obstacle
            # swept past reads as a U, a wall or a box closed on as a line.
            if began_valid or after is None or 1.0 - after < self._alone:
                return False
            others = any(
                k != f and validity.valid_throughout(k, t0 - self.lookahead, horizon)
                for k in self._index.values()
            )
            return not others or self.settled(feature, flipped + self.settle, horizon)
        if after is None or not self.settled(feature, end + 1e-9, horizon):
            return False
        if self.held_change(feature, t0, since) < self._alone:
            return False
        reference = self._start_level(feature)
        return reference is None or abs(after - reference) >= self._alone

    def decide(self, known_until: float, valid_until: float, out: list[BoundaryPoint]) -> None:
        """Decide every cluster that is certain (the contract of ``fusion.Fuser.decide``)."""
        pending = self.pending
        tolerance = self._tolerance
        while pending:
            c0 = pending[0]
            end = c0.t + tolerance
            if not (end < known_until and end + self.lookahead + self.settle <= valid_until):
                return
            cluster: list[CandidatePoint] = []
            for cand in pending:
                if cand.t > end:
                    break
                cluster.append(cand)
            stretches = self._quiet_stretches(cluster)
            if self._undone(c0, stretches):
                pending.popleft()
                continue
            first = self._first_of_two(c0.t, cluster, stretches)
            boundary = first[0] if first is not None else self._judge(c0.t, cluster)
            if boundary is None:
                pending.popleft()
                continue
            if first is not None:
                # Two events inside one tolerance: the first takes its own candidates only.
                boundary, head = first
                taken = {id(c) for c in head}
            else:
                # The boundary takes its changed features' candidates within the tolerance
                # (a feature's own flicker after its change) and everything up to its last
                # moment plus the detector's reach; a later change of another feature
                # inside the tolerance is left for its own cluster.
                last = max(c.t for c in boundary.candidates if c.feature in boundary.features)
                reach = last + self.lookahead + self.settle
                taken = {id(c) for c in cluster if c.feature in boundary.features or c.t <= reach}
            self._count += 1
            out.append(boundary)
            consumed = tuple(c for c in cluster if id(c) in taken)
            out[-1] = BoundaryPoint(
                index=boundary.index,
                t=boundary.t,
                features=boundary.features,
                candidates=consumed,
                score=boundary.score,
                quorum=boundary.quorum,
            )
            remaining = [c for c in pending if id(c) not in taken]
            pending.clear()  # in place: the segmenter appends to this very deque
            pending.extend(remaining)
            # A feature that moved inside the cluster and came back (an excursion across
            # it) keeps the level its segment began with: it did not change here.
            returned = {c.feature for c in cluster} - set(boundary.features)
            self._remember(boundary.t, returned)

    def _changed(
        self, t0: float, cluster: Sequence[CandidatePoint], after: tuple[float, float]
    ) -> set[str]:
        """The cluster's features that moved from before ``t0`` to their level over
        ``after``, and to somewhere else than the level the current segment began with
        (the return from an excursion is no change)."""
        moved: dict[str, float] = {}
        for cand in cluster:
            if cand.feature not in moved:
                moved[cand.feature] = self.net_change(cand.feature, t0, after)
        return {
            f
            for f, m in moved.items()
            if m >= self._min_change and self._away_from_start(f, after) >= self._min_change
        }

    def _quiet_stretches(self, cluster: Sequence[CandidatePoint]) -> list[tuple[float, float]]:
        """The stretches between the cluster's events that are quiet for two windows,
        each read from ``L`` after one event to ``L`` before the next."""
        window = self.lookahead + self.settle
        # Where the events are: a candidate with a bigger one of its feature within a
        # window is a side lobe of that one (the line fits reach a step a window early).
        events = [
            c.t
            for c in cluster
            if not any(
                o.feature == c.feature and o.cost > c.cost and abs(o.t - c.t) < window
                for o in cluster
            )
        ]
        return [
            (a + self.lookahead, b - self.lookahead)
            for a, b in pairwise(events)
            if b - a >= 2.0 * window
        ]

    def _undone(self, c0: CandidatePoint, stretches: Sequence[tuple[float, float]]) -> bool:
        """Whether ``c0``'s feature was back at its level before ``c0`` over one of its
        cluster's quiet ``stretches``: its change did not last (an excursion, however the
        levels after the tolerance read)."""
        before = self._before(c0.feature, c0.t)
        if before is None:
            return False
        for quiet in stretches:
            level = self.level(c0.feature, *quiet)
            if level is not None and abs(level - before) < self._min_change:
                return True
        return False

    def _first_of_two(
        self, t0: float, cluster: list[CandidatePoint], stretches: Sequence[tuple[float, float]]
    ) -> tuple[BoundaryPoint, list[CandidatePoint]] | None:
        """The first of two events the cluster opened at ``t0`` holds, with its
        candidates, or None (the rule is the module docstring's); ``stretches`` are the
        cluster's quiet stretches.

        The tolerance lets features that see one event at different times agree; a
        situation lasting less than the tolerance (a short corridor driven fast) would
        otherwise merge its entry and exit into one boundary.
        """
        for quiet in stretches:
            head = [c for c in cluster if c.t < quiet[0]]
            tail = [c for c in cluster if c.t > quiet[0]]
            first = self._judge(t0, head, quiet)
            if first is None or not self._seen_steady(first.features, t0, quiet):
                continue
            then = self._changed_since(tail, quiet, self._after_stretch(t0))
            if len(then) >= max(2, first.quorum) or (self._n_features == 1 and then):
                return first, head
        return None

    def _seen_steady(self, features: Sequence[str], t0: float, quiet: tuple[float, float]) -> bool:
        """Whether the situation before ``t0`` and the one in ``quiet`` were each seen
        steady: every changed feature held a level over both (a ramp is a way from one
        situation to the next, not one), and a quorum of the monitored features valid
        in the quiet one (a stretch too few features see is no situation of its own)."""
        before = (t0 - self.lookahead, t0 - 1e-9)
        if not all(
            self.settled(f, *before, level=True) and self.settled(f, *quiet, level=True)
            for f in features
        ):
            return False
        valid = sum(1 for k in self._index.values() if self._validity.valid_throughout(k, *quiet))
        return valid >= quorum_for(self._n_features, self._n_features, self._min_agree)

    def _changed_since(
        self,
        cluster: Sequence[CandidatePoint],
        before: tuple[float, float],
        after: tuple[float, float],
    ) -> set[str]:
        """The cluster's features whose level over ``after`` differs by at least
        ``min_change`` from their level over ``before``."""
        changed: set[str] = set()
        for cand in cluster:
            f = cand.feature
            if f in changed:
                continue
            a = self.level(f, *before)
            b = self.level(f, *after)
            if a is not None and b is not None and abs(b - a) >= self._min_change:
                changed.add(f)
        return changed

    def _judge(
        self,
        t0: float,
        cluster: Sequence[CandidatePoint],
        after: tuple[float, float] | None = None,
    ) -> BoundaryPoint | None:
        """The boundary the cluster opened at ``t0`` makes, or None (see the module docstring).

        ``after``: where the levels after the cluster are read (default: past its
        tolerance); a cluster cut at a quiet stretch reads them there, and then only
        features agreeing in a quorum make its boundary.
        """
        stretch = after or self._after_stretch(t0)
        changed = self._changed(t0, cluster, stretch)
        if cluster[0].feature not in changed:
            return None  # c0's own feature changed nothing: its cluster is no event of c0's
        n_valid = len(changed) + sum(
            1 for f in self._index if f not in changed and self._steady_valid(f, t0, stretch)
        )
        quorum = quorum_for(n_valid, self._n_features, self._min_agree)
        # Each changed feature's moment: its biggest jump in the cluster, edge or not (a
        # jump's side lobes and a ragged edge's flicker lie around it).
        moment: dict[str, CandidatePoint] = {}
        for cand in cluster:
            if cand.feature in changed:
                best = moment.get(cand.feature)
                if best is None or cand.cost > best.cost:
                    moment[cand.feature] = cand
        # One changed feature among several monitored must be a new situation on its own,
        # whatever the quorum; two or more need the quorum.
        agreed = len(changed) >= quorum and (len(changed) > 1 or self._n_features == 1)
        edges = {c.feature: c for c in cluster if c.kind != "peak"}  # each one's last edge
        # A lone change is judged from a cluster its own moment opens (within a window:
        # a jump's side lobes lie up to a window before it), so that the change lasts a
        # whole tolerance after it; an earlier flicker's cluster is dropped instead.
        reach = self.lookahead + self.settle
        if not agreed and (
            after is not None
            or not any(
                moment[f].t - t0 <= reach and self._alone_ok(f, t0, moment[f].t, edges.get(f))
                for f in changed
            )
        ):
            return None
        agreeing = sorted(moment.values(), key=lambda c: (c.t, c.feature))
        return make_boundary(
            self._count + 1, agreeing, n_valid, min(quorum, len(changed)), self._tolerance
        )

    def _remember(self, t: float, keep: set[str]) -> None:
        """Each feature's level and validity as the segment that begins at ``t`` finds it,
        but for those in ``keep``, which hold on to theirs."""
        for f, k in self._index.items():
            if f in keep:
                continue
            level = self.level(f, t, t + self.lookahead)
            if level is not None:
                self._reference[f] = level
            self._began_valid[f] = self._validity.valid_throughout(k, t, t + self.lookahead)
