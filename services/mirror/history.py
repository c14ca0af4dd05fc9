"""Time-indexed memories the mirror needs to draw events where and when they happened.

A boundary arrives seconds after its time ``t`` (the segmenter must see the frames
after it); :class:`PoseHistory` answers where the robot was at ``t`` and
:class:`SeriesHistory` what a feature read then, so the boundary's square lands on the
path and its marker on the series.
"""

from __future__ import annotations

import bisect

#: Samples kept per history: 10 minutes of simulation of the robot's states (20 Hz), 20 of
#: a feature (10 Hz); a boundary or marker older than that (a late mirror replaying a
#: long demonstration) is not drawn. With 64 robots of 64 features, this bounds the
#: histories to a few hundred MB; a few robots of a few features take a few MB.
DEFAULT_CAPACITY = 12_000


class PoseHistory:
    """Robot positions by simulation time, for placing past events on the path."""

    def __init__(self, capacity: int = DEFAULT_CAPACITY) -> None:
        self._capacity = capacity
        self._t: list[float] = []
        self._pose: list[tuple[float, float, float]] = []

    def __len__(self) -> int:
        return len(self._t)

    @property
    def first_t(self) -> float | None:
        """Time of the oldest pose kept, or ``None`` before the first."""
        return self._t[0] if self._t else None

    @property
    def last_t(self) -> float | None:
        """Time of the newest pose, or ``None`` before the first."""
        return self._t[-1] if self._t else None

    def add(self, t: float, x: float, y: float, theta: float) -> None:
        """Remember the pose at ``t`` (out-of-order samples are inserted in place)."""
        i = bisect.bisect_left(self._t, t)
        if i < len(self._t) and self._t[i] == t:
            self._pose[i] = (x, y, theta)
            return
        self._t.insert(i, t)
        self._pose.insert(i, (x, y, theta))
        if len(self._t) > self._capacity:
            # Drop the oldest half at once: amortized O(1) instead of a shift per sample.
            keep = self._capacity // 2
            del self._t[:-keep], self._pose[:-keep]

    def at(self, t: float) -> tuple[float, float] | None:
        """Position at ``t``, interpolated between the poses around it; ``None`` outside them."""
        if not self._t or t < self._t[0] or t > self._t[-1]:
            return None
        i = bisect.bisect_left(self._t, t)
        if self._t[i] == t:
            return self._pose[i][:2]
        t0, t1 = self._t[i - 1], self._t[i]
        (x0, y0, _), (x1, y1, _) = self._pose[i - 1], self._pose[i]
        w = (t - t0) / (t1 - t0)
        return (x0 + w * (x1 - x0), y0 + w * (y1 - y0))

    def nearest(self, t: float, max_gap: float) -> tuple[float, float, float] | None:
        """The stored pose ``(x, y, theta)`` closest in time to ``t``, within ``max_gap`` s.

        Not interpolated: a laser scan is drawn from the pose the robot reported with it.
        """
        if not self._t:
            return None
        i = bisect.bisect_left(self._t, t)
        best = min(
            (j for j in (i - 1, i) if 0 <= j < len(self._t)), key=lambda j: abs(self._t[j] - t)
        )
        return self._pose[best] if abs(self._t[best] - t) <= max_gap else None


class SeriesHistory:
    """Valid values of one feature by simulation time, to mark events on its series."""

    def __init__(self, capacity: int = DEFAULT_CAPACITY) -> None:
        self._capacity = capacity
        self._t: list[float] = []
        self._v: list[float] = []

    def __len__(self) -> int:
        return len(self._t)

    def add(self, t: float, value: float) -> None:
        """Remember a valid value at ``t`` (``None`` readings are simply not added)."""
        i = bisect.bisect_left(self._t, t)
        if i < len(self._t) and self._t[i] == t:
            self._v[i] = value
            return
        self._t.insert(i, t)
        self._v.insert(i, value)
        if len(self._t) > self._capacity:
            keep = self._capacity // 2
            del self._t[:-keep], self._v[:-keep]

    def nearest(self, t: float, max_gap: float) -> float | None:
        """The valid value closest in time to ``t``, if one lies within ``max_gap`` seconds.

        A "disappear" candidate sits where the feature turned invalid; its marker goes at
        the last valid value just before, which this returns.
        """
        if not self._t:
            return None
        i = bisect.bisect_left(self._t, t)
        best: int | None = None
        for j in (i - 1, i):
            if 0 <= j < len(self._t) and (
                best is None or abs(self._t[j] - t) < abs(self._t[best] - t)
            ):
                best = j
        if best is None or abs(self._t[best] - t) > max_gap:
            return None
        return self._v[best]
