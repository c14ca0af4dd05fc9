"""How the robust fusion reads a feature's situation: levels, lines and held changes.

:class:`Levels` reads each feature's filled, normalized values (``filled[f]``, parallel
to the frame ``times``) over stretches of time; :class:`services.segmenter.evidence.EvidenceFuser`
judges clusters with it (the rules are that module's docstring).
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from collections.abc import Sequence


class Levels:
    """Level, line and change readings over stretches of the frames (see the module)."""

    #: Seconds of frames on each side an event's levels are averaged over.
    lookahead: float
    _index: dict[str, int]
    _times: Sequence[float]
    _filled: Sequence[Sequence[float]]
    _tolerance: float
    _min_change: float
    #: Each feature's level when the current segment began.
    _reference: dict[str, float]

    def level(self, feature: str, a: float, b: float) -> float | None:
        """Mean filled value of ``feature`` over frames with time in ``[a, b]``."""
        times = self._times
        lo = bisect_left(times, a)
        hi = bisect_right(times, b)
        if hi <= lo:
            return None
        values = self._filled[self._index[feature]]
        total = 0.0
        for k in range(lo, hi):
            total += values[k]
        return total / (hi - lo)

    def _before(self, feature: str, t0: float) -> float | None:
        """The level of ``feature`` before a cluster opened at ``t0``."""
        before = self.level(feature, t0 - self.lookahead, t0 - 1e-9)
        if before is None:  # the demonstration starts here: its first level
            before = self.level(feature, t0, t0 + 1e-9)
        return before

    def _after_stretch(self, t0: float) -> tuple[float, float]:
        """Where a cluster opened at ``t0`` reads its features' levels after it."""
        end = t0 + self._tolerance
        return end + 1e-9, end + self.lookahead

    def net_change(
        self, feature: str, t0: float, after: tuple[float, float] | None = None
    ) -> float:
        """How far ``feature`` moved across a cluster opened at ``t0`` (0 if unknown):
        from its level before ``t0`` to its level over ``after`` (default: after the
        cluster's tolerance)."""
        before = self._before(feature, t0)
        level = self.level(feature, *(after or self._after_stretch(t0)))
        if before is None or level is None:
            return 0.0
        return abs(level - before)

    def settled(self, feature: str, a: float, b: float, *, level: bool = False) -> bool:
        """Whether ``feature`` follows a straight line within ``min_change`` over ``[a, b]``.

        A level or a steady ramp is settled; an excursion (an obstacle sweeping past, a
        corner's bump) is not. With ``level``, only a level is (the line is flat).
        """
        times = self._times
        lo = bisect_left(times, a)
        hi = bisect_right(times, b)
        n = hi - lo
        if n < 3:
            return False
        values = self._filled[self._index[feature]]
        xs = [values[k] for k in range(lo, hi)]
        k_mean = (n - 1) / 2.0
        mean = sum(xs) / n
        slope = 0.0
        if not level:
            slope = sum((k - k_mean) * (x - mean) for k, x in enumerate(xs)) / (
                n * (n * n - 1) / 12.0
            )
        return all(
            abs(x - mean - slope * (k - k_mean)) <= self._min_change for k, x in enumerate(xs)
        )

    def held_change(self, feature: str, t0: float, since: float) -> float:
        """The least distance from its level before ``t0`` that ``feature`` kept from ``since``
        to the end of the cluster's look-ahead: how far it moved *and stayed*."""
        before = self._before(feature, t0)
        if before is None:
            return 0.0
        times = self._times
        lo = bisect_left(times, since)
        hi = bisect_right(times, t0 + self._tolerance + self.lookahead)
        values = self._filled[self._index[feature]]
        least = float("inf")
        for k in range(lo, hi):
            d = abs(values[k] - before)
            if d < least:
                least = d
        return 0.0 if least == float("inf") else least

    def _start_level(self, feature: str) -> float | None:
        """The level ``feature`` had when the current segment began."""
        reference = self._reference.get(feature)
        if reference is None and self._times:  # no boundary yet: the demonstration's start
            start = self._times[0]
            reference = self.level(feature, start, start + self.lookahead)
        return reference

    def _away_from_start(self, feature: str, after: tuple[float, float]) -> float:
        """How far ``feature``'s level over ``after`` is from its level at the start of
        the current segment."""
        level = self.level(feature, *after)
        start = self._start_level(feature)
        if level is None or start is None:
            return 0.0
        return abs(level - start)
