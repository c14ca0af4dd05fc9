"""The robust fusion's long scale and its noise: lasting shifts too small for the line
fits, and a lone feature's step judged against the others' stillness.

:class:`LongShifts` is the long scale's statistic; :class:`LongLane` the fusion's use of
it (the rules are :mod:`services.segmenter.evidence`'s docstring).
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from collections import deque
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import numpy.typing as npt

from services.segmenter.fusion import BoundaryPoint, CandidatePoint, ValidityIndex, make_boundary
from services.segmenter.levels import Levels
from services.segmenter.noise import (
    MAD_TO_SD,
    NOISE_FLOOR,
    NOISE_MEMORY,
    NOISE_WARMUP,
    checkpoints,
)

Array = npt.NDArray[np.float64]


#: The long scale's side, in windows: its mean-difference statistic compares the mean
#: of ``LONG_SIDE * window`` samples after a split with that of as many before it.
LONG_SIDE = 2


class LongShifts:
    """Lasting level shifts too small for the line fits: the long scale (step 1 of the
    rules in :mod:`services.segmenter.evidence`).

    At every split ``s`` of feature ``f``, ``E_s`` is the mean of its filled values over
    the ``m = LONG_SIDE * window`` samples from ``s`` minus their mean over the ``m``
    before. Its spread is the larger of the noise's (``sigma * sqrt(2 / m)``, ``sigma``
    from the median absolute first difference over the last ``NOISE_MEMORY`` samples, as
    the robust detector's) and ``1.4826 * median |E|`` over the last ``NOISE_MEMORY``
    splits, the latter once more than ``4 m`` splits are in (one step moves ``2 m`` of
    them: it cannot carry the median). Both are taken at the robust detector's
    checkpoints (:func:`services.segmenter.noise.checkpoints`). A split is
    found where ``|E_s|`` is a local maximum, at least ``significance`` spreads and
    ``min_change``, and no weaker one within ``m`` after a stronger one. ``found`` holds
    ``(feature, split, E_s)``; :meth:`scan` judges every split whose samples are final.
    """

    def __init__(self, n_features: int, side: int, significance: float, min_change: float) -> None:
        self.side = side
        self._n = n_features
        self._significance = significance
        self._min_change = min_change
        self._sd_unit = math.sqrt(2.0 / side)
        self._x: Array = np.empty((0, n_features))  # the last samples (row 0: sample `_x0`)
        self._x0 = 0
        self._e: Array = np.empty((0, n_features))  # E of splits `_e0 ..`
        self._e0 = side
        #: The next split to judge.
        self.next_split = side
        self._spread: Array = np.full(n_features, np.inf)
        #: Each feature's noise (sd of one sample) at the last checkpoint.
        self.sigma: Array = np.full(n_features, np.inf)
        self._checked = 0  # the last checkpoint taken
        self._lobes = [(-(1 << 62), 0.0)] * n_features
        #: ``(feature, split, E, sigma)`` of the shifts found, not yet decided.
        self.found: list[tuple[int, int, float, float]] = []

    def scan(self, filled: Sequence[Sequence[float]], n_final: int) -> None:
        """Take the filled values up to sample ``n_final`` (exclusive) and judge every
        split that is now complete with its neighbour."""
        m = self.side
        have = self._x0 + len(self._x)
        if n_final - m - 1 < self.next_split or n_final <= have:
            return
        new = np.array([column[have:n_final] for column in filled], dtype=float).T
        x = np.concatenate([self._x, new])
        # E of splits s with samples s - m .. s + m - 1 in x: s from x0 + m to n_final - m.
        first = max(self._e0 + len(self._e), self._x0 + m)
        lo = first - m - self._x0
        cum = np.concatenate([np.zeros((1, self._n)), np.cumsum(x[lo:], axis=0)])
        s = np.arange(first, n_final - m + 1) - (first - m)
        e = ((cum[s + m] - cum[s]) - (cum[s] - cum[s - m])) / m
        self._e = np.concatenate([self._e, e])
        last = n_final - m - 1  # the last split whose right neighbour is in
        spreads = np.empty((last + 1 - self.next_split, 2, self._n))
        spreads[:] = (self._spread, self.sigma)
        for c in checkpoints(self._checked + 1, last + m + 1):
            self._at_checkpoint(c, x)
            spreads[max(0, c - m - self.next_split) :] = (self._spread, self.sigma)
        self._judge(self.next_split, spreads)
        self.next_split = last + 1
        keep = max(NOISE_MEMORY + 1, 2 * m + 1)
        self._x0 += max(0, len(x) - keep)
        self._x = x[-keep:]
        drop = max(0, len(self._e) - (NOISE_MEMORY + 4))
        self._e0 += drop
        self._e = self._e[drop:]

    def _at_checkpoint(self, c: int, x: Array) -> None:
        """Move the spread to checkpoint ``c`` (from the samples before it)."""
        self._checked = c
        rows = x[max(0, c - NOISE_MEMORY - 1 - self._x0) : c - self._x0]
        steps = np.abs(np.diff(rows, axis=0))
        if len(steps) < NOISE_WARMUP:
            return
        sigma = np.maximum(NOISE_FLOOR, MAD_TO_SD * _upper_median(steps) / math.sqrt(2.0))
        self.sigma = sigma
        spread: Array = sigma * self._sd_unit
        done = c - self.side + 1 - self._e0  # splits complete before sample c
        e = self._e[max(0, done - NOISE_MEMORY) : max(0, done)]
        if len(e) > 4 * self.side:
            spread = np.maximum(spread, MAD_TO_SD * _upper_median(np.abs(e)))
        self._spread = spread

    def _judge(self, first: int, spreads: Array) -> None:
        """Find the peaks among splits ``first ..`` (rows of ``spreads``: spread, sigma)."""
        r0 = first - self._e0
        n = len(spreads)
        sigmas = spreads[:, 1]
        spreads = spreads[:, 0]
        here = np.abs(self._e[r0 : r0 + n])
        peak = (here >= self._min_change) & (here >= self._significance * spreads)
        if not peak.any():
            return  # the usual block: nothing big enough, whatever the neighbours
        before = (
            np.abs(self._e[r0 - 1 : r0 + n - 1])
            if r0 > 0
            else np.vstack([np.zeros((1, self._n)), np.abs(self._e[: n - 1])])
        )
        after = np.abs(self._e[r0 + 1 : r0 + n + 1])
        peak &= (here >= before) & (here > after)
        if not peak.any():
            return
        rows, features = np.nonzero(peak)
        for r, f in sorted(zip(rows.tolist(), features.tolist(), strict=True)):
            split, cost = first + r, float(here[r, f])
            lobe_at, lobe_cost = self._lobes[f]
            if split - lobe_at < self.side and cost < lobe_cost:
                continue
            self.found.append((f, split, float(self._e[r0 + r, f]), float(sigmas[r, f])))
            self._lobes[f] = (split, cost)


def _upper_median(values: Array) -> Array:
    """Each column's upper middle value (as :func:`services.segmenter.noise.upper_median`)."""
    k = len(values) // 2
    return np.partition(values, k, axis=0)[k]


class LongLane(Levels):
    """The robust fusion's long scale (its rule: :mod:`services.segmenter.evidence`)."""

    _long: LongShifts
    #: Seconds of the long scale's side; a long-scale boundary's extra latency.
    long_span = 0.0
    _live_due = float("inf")
    #: Seconds by which filled values lag the newest frame (a dropout may still be bridged).
    settle = 0.0
    _n_features: int
    _count: int
    _last_boundary: float
    pending: Sequence[CandidatePoint]
    _validity: ValidityIndex
    _short: deque[float]

    _window: int

    def _remember(self, t: float, keep: set[str]) -> None: ...

    @property
    def due(self) -> float:
        """When :meth:`decide` must run for the long scale: when the stretches of its
        earliest shift found, or of its next split to judge, are all in."""
        horizon = self._tolerance + self.long_span + self.settle
        due = self._live_due
        split = self._long.next_split
        if split < len(self._times):
            due = min(due, self._times[split] + horizon)
        return due

    def _flat(self, name: str, a: float, b: float, sigma: float) -> bool:
        """Whether ``name``'s values over ``[a, b]`` keep within twice its noise of their
        mean (sd): a level, not a ramp or a pattern (under white noise the sd of 20
        samples exceeds twice the noise's with probability below one in a million)."""
        lo = bisect_left(self._times, a)
        hi = bisect_right(self._times, b)
        values = self._filled[self._index[name]][lo:hi]
        return len(values) > 2 and float(np.std(values)) <= 2.0 * sigma

    def _judged_at(self, t: float) -> None:
        """Note that a candidate at ``t`` was judged by the clusters (kept a while)."""
        short = self._short
        short.append(t)
        while short[0] < t - 2.0 * self._tolerance - self.long_span - self.settle:
            short.popleft()

    def _seen_short(self, t: float) -> bool:
        """Whether the line fits gave a candidate within the tolerance of ``t`` (once
        true, it stays true)."""
        tolerance = self._tolerance
        return any(abs(c.t - t) <= tolerance for c in self.pending) or any(
            abs(u - t) <= tolerance for u in self._short
        )

    def _refresh_due(self) -> None:
        """The decision time of the earliest shift found that the line fits did not
        already see (the others are dropped when due, but need no decision of their own)."""
        horizon = self._tolerance + self.long_span + self.settle
        self._live_due = next(
            (
                self._times[split] + horizon
                for _, split, _, _ in self._long.found
                if not self._seen_short(self._times[split])
            ),
            float("inf"),
        )

    def _long_ok(self, f: int, t: float, signed: float, sigma: float) -> bool:
        """Whether feature number ``f``'s long-scale shift at ``t`` is a boundary."""
        name = self._names_by_index[f]
        span, end = self.long_span, t + self._tolerance
        if self._seen_short(t):
            return False  # the line fits saw something here: the clusters judge it
        validity = self._validity
        if not (
            validity.valid_throughout(f, t - span, t)
            and validity.valid_throughout(f, end, end + span)
        ):
            return False
        # Only where no other feature could vote (a quorum of long-scale shifts is not built).
        if any(
            k != f and validity.valid_in(k, t - span, t) and validity.valid_in(k, end, end + span)
            for k in range(self._n_features)
        ):
            return False
        before = self.level(name, t - span, t - 1e-9)
        after = self.level(name, end, end + span)
        if before is None or after is None:
            return False
        moved = after - before
        return (
            self._flat(name, t - span, t - 1e-9, sigma)
            and self._flat(name, end, end + span, sigma)
            and moved * signed > 0.0
            and abs(moved) >= max(self._min_change, 0.5 * abs(signed))
            and self._away_from_start(name, (end, end + span)) >= self._min_change
        )

    def _decide_long(self, valid_until: float, out: list[BoundaryPoint]) -> None:
        """Decide the long-scale shifts whose reading stretches are all in."""
        found = self._long.found
        horizon = self._tolerance + self.long_span + self.settle
        side = self._long.side
        while found and self._times[found[0][1]] + horizon <= valid_until:
            f, split, signed, sigma = found.pop(0)
            t = self._times[split]
            stronger = any(
                g == f and 0 < s - split <= side and abs(e) > abs(signed) for g, s, e, _ in found
            )
            if stronger or t - self._tolerance <= self._last_boundary:
                continue
            if not self._long_ok(f, t, signed, sigma):
                continue
            self._count += 1
            cand = CandidatePoint(self._names_by_index[f], t, "peak", abs(signed))
            boundary = make_boundary(self._count, [cand], 1, 1, self._tolerance)
            out.append(replace(boundary, extra_latency=self.long_span))
            self._last_boundary = t
            self._remember(t, set())

    def _only_mover(self, feature: str, t0: float, since: float) -> bool:
        """Whether ``feature`` stepped from one level to another (each within twice its
        noise) and stayed, while every other feature that could vote held a level
        throughout: the only thing that changed (and some other feature showed it still)."""
        f, sigma = self._index[feature], self._long.sigma
        end, span = t0 + self._tolerance, self.lookahead
        if not (
            self._flat(feature, t0 - span, t0 - 1e-9, sigma[f])
            and self._flat(feature, end, end + span, sigma[f])
            and self.held_change(feature, t0, since) >= self._min_change
        ):
            return False
        others = [
            (k, name)
            for name, k in self._index.items()
            if k != f and self._validity.valid_throughout(k, t0 - span, end + span)
        ]
        return bool(others) and all(
            self._flat(name, t0 - span, end + span, sigma[k]) for k, name in others
        )
