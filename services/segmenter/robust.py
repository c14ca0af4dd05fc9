"""The robust method's per-feature detector: level jumps significant against the feature's noise.

For a feature with declared range ``[low, high]``, sampled once per frame:

1. **normalize and fill**: ``x = clip((v - low) / (high - low), 0, 1)``; a missing, null
   or non-finite value is *invalid* and reads as ``1`` (the far end of the range: for
   the distances this project measures, null means "nothing within reach"). A gap of at
   most half a window (:func:`longest_dropout_of`) is a sensor dropout: it is held at the
   last valid value and is no gap; a longer one reads as ``1`` from its first sample.
2. **jump statistic**: at every split ``s`` (between samples ``s-1`` and ``s``) a
   straight line is fitted to the ``w`` samples on each side; ``D_s`` is the right
   line's value minus the left line's, both taken at the split. A ramp (the robot
   closing on a box, drifting from a wall) continues across the split and gives
   ``D = 0``; a level jump gives its height.
3. **spread**: what ``|D|`` routinely is, estimated online two ways, the larger counting:
   from the feature's noise, ``sigma = 1.4826 * median|dx| / sqrt(2)`` over the last
   :data:`NOISE_MEMORY` first differences of consecutive valid samples (differencing
   removes slow trends; a level jump moves one difference, which the median ignores;
   never below :data:`NOISE_FLOOR`) times the ``sd`` of ``D`` under unit white noise
   (:func:`jump_sd`); and from the statistic itself, ``1.4826 * median|D|`` over the last
   :data:`NOISE_MEMORY` splits (a periodic or wandering signal moves ``D`` routinely).
4. **candidates**: a split is a ``peak`` candidate where ``|D_s|`` is a local maximum
   (``>=`` the split before, ``>`` the split after), at least ``significance`` spreads
   and at least ``min_change`` (a fraction of the declared range), and not a weaker one
   within a window after the last peak (its side lobe). Its cost is ``|D_s|``. A frame
   valid after an invalid one is an ``appear`` candidate, invalid after valid (not a
   dropout) a ``disappear``, whatever their size; their cost is the ``|D|`` at that split
   too (a wall lost from 0.5 m is a bigger change than one lost at the edge of reach), so
   they are emitted once it is known (unsized, cost 0, in a recording's first and last
   window).

A candidate at split ``s`` is final once sample ``s + w`` has arrived, so this detector
adds at most ``w`` samples of latency.
"""

from __future__ import annotations

import math
from bisect import bisect_left, insort
from collections import deque
from collections.abc import Generator

from services.segmenter.pipeline import APPEAR, DISAPPEAR, NO_BOUND, PEAK, Finish, RawCandidate

#: How many recent first differences the noise estimate uses (60 s at 10 Hz).
NOISE_MEMORY = 600
#: Fewest differences before the estimate is trusted; until then no peak is a candidate.
NOISE_WARMUP = 10
#: The smallest noise level assumed, as a fraction of the range: a noise-free signal
#: still has its float resolution, and steps below a thousandth of the range are not news.
NOISE_FLOOR = 1e-3
#: 1 / Phi^-1(3/4): turns a median absolute deviation into a standard deviation.
MAD_TO_SD = 1.4826


def longest_dropout_of(window: int) -> int:
    """The longest gap, in samples, bridged as a sensor dropout: half a window.

    The detector resolves nothing shorter than its window; a gap of up to half of one is
    held at the last value and only becomes a disappearance (at its first sample) once
    it has lasted longer. Fusion reads levels only once they are final, that many
    samples back.
    """
    return window // 2


def jump_sd(window: int) -> float:
    """Standard deviation of ``D`` under unit white noise, for line fits of ``window`` samples.

    A least-squares line through samples ``0 .. w-1`` evaluated half a sample past its
    end has variance ``1/w + 3w/(w^2-1)``; ``D`` is the difference of two such values.
    """
    w = window
    return math.sqrt(2.0 * (1.0 / w + 3.0 * w / (w * w - 1.0)))


def _line_end(xs: list[float], w: int, forward: bool) -> float:
    """Value of the least-squares line through ``xs`` half a sample beyond one end.

    ``forward``: beyond the last sample (the left window); else before the first.
    """
    k_mean = (w - 1) / 2.0
    total = 0.0
    moment = 0.0
    for k, x in enumerate(xs):
        total += x
        moment += k * x
    mean = total / w
    ss = w * (w * w - 1) / 12.0
    slope = (moment - k_mean * total) / ss
    at = w - 0.5 if forward else -0.5
    return mean + slope * (at - k_mean)


def robust_stream(
    name: str,
    low: float,
    high: float,
    window: int,
    significance: float,
    min_change: float,
    out: list[RawCandidate],
    runs: tuple[list[int], list[int]],
    filled: list[float],
) -> Generator[int, float | None, None]:
    """A coroutine running the robust detector for one feature, one value per frame.

    The protocol is :func:`services.segmenter.pipeline.feature_stream`'s: prime with
    ``next()``, ``send`` each value (``None``: invalid), get back a *bound* (no later
    candidate has a sample index below it), throw :class:`Finish` at the end. Valid runs
    go to ``runs``; every frame's filled, normalized value is appended to ``filled`` (the
    fusion reads levels before and after an event from it).
    """
    span = high - low
    w = window
    longest_dropout = longest_dropout_of(w)
    sd_unit = jump_sd(w)
    starts, ends = runs
    emit = out.append
    keep = filled.append
    steps = RunningMedian(NOISE_MEMORY)  # |dx| of consecutive valid samples
    jumps = RunningMedian(NOISE_MEMORY)  # |D| of every split
    history: deque[float] = deque(maxlen=2 * w)  # values of the last 2w samples, as D sees them
    i = -1
    last_x: float | None = None  # the last valid value (held through a dropout)
    gap = 0  # invalid samples since the last valid one (0: the last sample was valid)
    gap_start = -1  # sample index of the current gap's first invalid sample
    d_prev2 = 0.0  # |D| at splits s-2 and s-1 (s: the split whose D was just computed)
    d_prev1 = 0.0
    s_prev1 = -1
    edges: dict[int, str] = {}  # validity edges by sample index, emitted once sized
    lobe_at, lobe_cost = -(1 << 62), 0.0  # the last peak emitted
    while True:
        try:
            v = yield max(0, i + 1 - w)
        except Finish:
            # The last computed split can still be a peak: nothing after it to compare.
            if _is_peak(
                s_prev1, d_prev2, d_prev1, 0.0, steps, jumps, sd_unit, significance, min_change
            ) and not (s_prev1 - lobe_at < w and d_prev1 < lobe_cost):
                emit((name, s_prev1, PEAK, d_prev1))
            if 0 < gap <= longest_dropout:  # a dropout the recording ended in: a disappearance
                ends[-1] = gap_start - 1
                edges[gap_start] = DISAPPEAR
            elif starts and ends[-1] == -1:
                ends[-1] = i
            for k in sorted(edges):  # their right window never filled: unsized
                emit((name, k, edges[k], 0.0))
            return
        i += 1
        if v is not None and -math.inf < v < math.inf:
            x = (v - low) / span
            x = 0.0 if x < 0.0 else 1.0 if x > 1.0 else x
            if last_x is not None and gap == 0:
                steps.add(abs(x - last_x))
            elif last_x is None or gap > longest_dropout:  # a run starts
                starts.append(i)
                ends.append(-1)
                if i > 0:
                    edges[i] = APPEAR
            # else: a dropout of at most longest_dropout samples ends; it was bridged.
            last_x = x
            gap = 0
        else:
            if last_x is None:  # invalid since the start (or since a disappearance)
                x = 1.0
            else:
                gap += 1
                if gap == 1:
                    gap_start = i
                if gap <= longest_dropout:
                    x = last_x  # held: shorter than a window, it may be a dropout
                else:
                    x = 1.0
                    if gap == longest_dropout + 1:
                        # Not a dropout: the feature has nothing within reach since the
                        # gap started. Rewrite the held values and mark the edge there.
                        for k in range(gap - 1):
                            filled[gap_start + k] = 1.0
                            history[-1 - k] = 1.0
                        ends[-1] = gap_start - 1
                        edges[gap_start] = DISAPPEAR
                    last_x = None
                    gap = 0
        keep(x)
        history.append(x)
        if len(history) < 2 * w:
            # An edge in the first window never gets a split of its own (the first is
            # at sample w): it goes out unsized once the bound passes it, as any other.
            for k in [k for k in edges if k < w and k <= i + 1 - w]:
                emit((name, k, edges.pop(k), 0.0))
            continue
        # Split s = i - w + 1: the left window is history[:w], the right history[w:].
        xs = list(history)
        d = abs(_line_end(xs[w:], w, False) - _line_end(xs[:w], w, True))
        s = i - w + 1
        for k in [k for k in edges if k <= s]:
            # A validity edge, sized by the jump of the filled values across it (0 before
            # the first full pair of windows).
            emit((name, k, edges.pop(k), d if k == s else 0.0))
        # The split before this one is now a local maximum or not.
        if _is_peak(
            s_prev1, d_prev2, d_prev1, d, steps, jumps, sd_unit, significance, min_change
        ) and not (s_prev1 - lobe_at < w and d_prev1 < lobe_cost):
            # (A weaker peak within a window after a stronger one is its side lobe.)
            emit((name, s_prev1, PEAK, d_prev1))
            lobe_at, lobe_cost = s_prev1, d_prev1
        jumps.add(d)
        d_prev2, d_prev1, s_prev1 = d_prev1, d, s


class RunningMedian:
    """The median of the last ``size`` values added (a sorted list: O(size) per value)."""

    def __init__(self, size: int) -> None:
        self._size = size
        self._recent: deque[float] = deque()  # arrival order
        self._sorted: list[float] = []

    def __len__(self) -> int:
        return len(self._recent)

    def add(self, value: float) -> None:
        """Add a value, forgetting the oldest beyond ``size``."""
        self._recent.append(value)
        insort(self._sorted, value)
        if len(self._recent) > self._size:
            del self._sorted[bisect_left(self._sorted, self._recent.popleft())]

    @property
    def median(self) -> float:
        """The median (upper middle), 0 when empty."""
        return self._sorted[len(self._sorted) // 2] if self._sorted else 0.0


def _is_peak(
    s: int,
    before: float,
    d: float,
    after: float,
    steps: RunningMedian,
    jumps: RunningMedian,
    sd_unit: float,
    significance: float,
    min_change: float,
) -> bool:
    """Whether ``d`` at split ``s`` is a significant, meaningful local maximum.

    The statistic's spread is estimated twice: from the noise of first differences (white
    sensor noise) and from the statistic itself (whatever moves it routinely: a periodic
    or wandering signal); the larger one counts.
    """
    if s < 0 or d < min_change or not (d >= before and d > after):
        return False
    if len(steps) < NOISE_WARMUP:
        return False
    sigma = max(NOISE_FLOOR, MAD_TO_SD * steps.median / math.sqrt(2.0))
    spread = max(sigma * sd_unit, MAD_TO_SD * jumps.median)
    return d >= significance * spread


__all__ = ["NO_BOUND", "RunningMedian", "jump_sd", "robust_stream"]
