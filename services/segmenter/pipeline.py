"""One feature's sequence to candidate points (Algorithm 1 of Koenig & Matarić, made precise).

For a feature with declared range ``[low, high]``, sampled once per frame:

1. **normalize**: ``x = clip((v - low) / (high - low), 0, 1)``; a missing, null or
   non-finite value is *invalid*.
2. **cost**: at sample ``i`` whose ``window`` samples ``i-w+1 .. i`` all lie in one
   unbroken valid run, ``c_i`` is their population variance; its time is the window
   centre ``tau_i = t[i - (w-1)//2]``. No cost is computed across a gap.
3. **threshold**: ``m_i`` is the mean of every cost of this feature so far in the
   demonstration (``c_i`` included, across gaps); ``h_i = c_i if c_i >= m_i else 0``.
4. **peaks**: within a run's cost sequence (values outside the run count as 0) a peak is
   a maximal plateau ``h_a == ... == h_b > 0`` with ``h_{a-1} < h_a`` and
   ``h_{b+1} < h_b``; its candidate sits at index ``(a+b)//2`` (time ``tau``), with the
   plateau's cost. A run that ends (gap or end of demonstration) closes its last plateau.
   **validity edges**: a frame ``k > 0`` valid after an invalid one is an ``appear``
   candidate at ``t_k``; invalid after a valid one a ``disappear`` candidate (cost 0).

:func:`feature_stream` runs it as a coroutine fed one value per frame; a recording is
segmented by feeding it every frame, so there is one implementation. Candidates here
are raw tuples of sample indices; the core turns indices into times.
"""

from __future__ import annotations

import contextlib
from collections import deque
from collections.abc import Generator, Mapping

#: Candidate kinds, in the order fusion sorts them (alphabetical, as their names).
APPEAR, DISAPPEAR, PEAK = "appear", "disappear", "peak"
KINDS = (APPEAR, DISAPPEAR, PEAK)

_INF = float("inf")

#: What :func:`feature_stream` yields while no cost plateau is open (above any index).
NO_BOUND = 1 << 62

#: What :func:`feature_stream` appends: (feature, sample index of the candidate's time,
#: kind, cost).
RawCandidate = tuple[str, int, str, float]


class Finish(Exception):
    """Thrown into a :func:`feature_stream` coroutine: the demonstration ended."""


def step_cost(window: int, step: float) -> float:
    """The window variance of a clean step of ``step`` (normalized units), best split.

    A window of ``w`` samples straddling a step has ``lo = w // 2`` samples on one side
    and ``hi = w - lo`` on the other: its variance is ``lo * hi / w**2 * step**2``.
    """
    lo, hi = window // 2, window - window // 2
    return lo * hi / window**2 * step**2


def centre_offset(window: int) -> int:
    """How many samples a cost's time lies before its window's last sample."""
    return (window - 1) // 2


# --- streaming ------------------------------------------------------------------------------


def feature_stream(
    name: str,
    low: float,
    high: float,
    window: int,
    out: list[RawCandidate],
    runs: tuple[list[int], list[int]],
) -> Generator[int, float | None, None]:
    """A coroutine running one feature's pipeline, one value per frame.

    Prime it with ``next()``, then ``send`` each frame's value (``None``: invalid). It
    appends candidates to ``out`` once they are final and yields a *bound*: while a
    rising plateau of cost is open, no later peak of this feature has a sample index
    below it; :data:`NO_BOUND` otherwise (then the only limit is the next sample: a
    later peak's index is at least ``i + 1 - (window-1)//2`` and an edge's ``i + 1``,
    for the current sample ``i``). Valid runs are recorded in
    ``runs`` (start indices, end indices; -1 while open). Throw :class:`Finish` at the
    end of the demonstration to close the last run. State lives in the coroutine's
    locals because this is the per-sample hot loop.
    """
    span = high - low
    w = window
    wf = float(w)
    five = w == 5
    c = centre_offset(w)
    starts, ends = runs
    emit = out.append
    win: deque[float] = deque(maxlen=w)
    push = win.append
    inf = _INF
    i = -1  # index of the current sample
    in_run = False  # the previous sample was valid
    full_at = NO_BOUND  # index where the current run's first window is full
    total = 0.0  # running sum of every cost so far
    count = 0.0  # how many costs so far (a float: the division is float / float)
    prev_h = 0.0  # h of the previous sample (0 outside a run's cost sequence)
    a = 0  # start index of the current plateau of h
    rising = False  # the current plateau started above its left neighbour: may be a peak
    bound = NO_BOUND  # a - c while rising, else NO_BOUND; changes only with `rising`
    x0 = x1 = x2 = x3 = x4 = 0.0  # the paper's window of 5, oldest first
    while True:
        try:
            v = yield bound
        except Finish:
            if rising:
                emit((name, (a + i) // 2 - c, PEAK, prev_h))
            return
        i += 1
        if v is not None and -inf < v < inf:
            x = (v - low) / span
            if x < 0.0:
                x = 0.0
            elif x > 1.0:
                x = 1.0
            # The window of 5 is kept in locals, which is a third faster than a deque;
            # any other window uses the deque. Same operations, same order, either way.
            if five:
                x0 = x1
                x1 = x2
                x2 = x3
                x3 = x4
                x4 = x
            else:
                push(x)
            if i < full_at:
                if not in_run:  # a run starts
                    in_run = True
                    full_at = i + w - 1
                    starts.append(i)
                    ends.append(-1)
                    if i > 0:
                        emit((name, i, APPEAR, 0.0))
                continue
            if five:
                mean = (x0 + x1 + x2 + x3 + x4) / 5.0
                d0 = x0 - mean
                d1 = x1 - mean
                d2 = x2 - mean
                d3 = x3 - mean
                d4 = x4 - mean
                cost = (d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3 + d4 * d4) / 5.0
            else:
                s = 0.0
                for x in win:
                    s += x
                mean = s / wf
                acc = 0.0
                for x in win:
                    d = x - mean
                    acc += d * d
                cost = acc / wf
            total += cost
            count += 1.0
            h = cost if cost >= total / count else 0.0
            if h != prev_h:
                if h < prev_h:
                    if rising:
                        emit((name, (a + i - 1) // 2 - c, PEAK, prev_h))
                        rising = False
                        bound = NO_BOUND
                else:
                    rising = True
                    bound = i - c
                a = i
                prev_h = h
        elif in_run:
            # The run ended at i-1: its last plateau is closed by the zero after it.
            if rising:
                emit((name, (a + i - 1) // 2 - c, PEAK, prev_h))
                rising = False
                bound = NO_BOUND
            prev_h = 0.0
            ends[-1] = i - 1
            emit((name, i, DISAPPEAR, 0.0))
            in_run = False
            full_at = NO_BOUND
            win.clear()


class PaperDetector:
    """Algorithm 1's detector for every feature: one :func:`feature_stream` each, run with
    every push (its bound is exact at once), cost peaks below ``floor`` dropped (the
    method ``step-floor``; 0 for ``paper``)."""

    lazy = False

    def __init__(
        self,
        names: list[str],
        ranges: list[tuple[float, float]],
        window: int,
        floor: float,
        out: list[RawCandidate],
        runs: list[tuple[list[int], list[int]]],
    ) -> None:
        self.reach = centre_offset(window)
        self._floor = floor
        self._kept = out
        self._raw: list[RawCandidate] = [] if floor > 0.0 else out
        streams = [
            feature_stream(name, low, high, window, self._raw, run)
            for name, (low, high), run in zip(names, ranges, runs, strict=True)
        ]
        for stream in streams:
            next(stream)
        self._streams = streams
        self._sends = [(name, s.send) for name, s in zip(names, streams, strict=True)]
        self._n = 0
        self._bound = 0

    @property
    def backlog(self) -> int:
        """Always 0: every push is processed at once."""
        return 0

    def push(self, values: Mapping[str, float | None]) -> None:
        """Send one frame's values through every feature's stream."""
        get = values.get
        bound = self._n + 1 - self.reach
        self._n += 1
        for name, send in self._sends:
            b = send(get(name))
            if b < bound:
                bound = b
        self._bound = bound
        if self._raw is not self._kept and self._raw:
            self._drop_small()

    def process(self) -> int:
        """The bound of the last push."""
        return self._bound

    def finish(self) -> None:
        """Close every stream's last run and plateau."""
        for stream in self._streams:
            with contextlib.suppress(StopIteration):
                stream.throw(Finish())
        self._drop_small()

    def _drop_small(self) -> None:
        if self._raw is self._kept:
            return  # no floor: the streams write the candidates out directly
        floor = self._floor
        self._kept.extend(c for c in self._raw if c[2] != PEAK or c[3] >= floor)
        self._raw.clear()
