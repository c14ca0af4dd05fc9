"""The robust method's detector: level jumps significant against each feature's noise.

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
   ``D = 0``; a level jump gives its height. ``D_s`` is computed when its last sample
   ``s + w - 1`` arrives, from the values as they read then (a gap still short enough to
   be a dropout is held).
3. **spread**: what ``|D|`` routinely is, estimated two ways, the larger counting: from
   the feature's noise, ``sigma = 1.4826 * median|dx| / sqrt(2)`` over the last
   :data:`NOISE_MEMORY` first differences of consecutive valid samples (differencing
   removes slow trends; a level jump moves one difference, which the median ignores;
   never below :data:`NOISE_FLOOR`) times the ``sd`` of ``D`` under unit white noise
   (:func:`jump_sd`); and from the statistic itself, ``1.4826 * median|D|`` over the last
   :data:`NOISE_MEMORY` splits (a periodic or wandering signal moves ``D`` routinely).
   Both medians are taken at fixed *checkpoints* (:func:`checkpoints`: every 2 samples
   for the first 128, every 16 until the memory is full, then every 64) over what had
   arrived before the checkpoint; a split judged at sample ``i`` uses the last
   checkpoint at or before ``i``. The noise is trusted once :data:`NOISE_WARMUP`
   differences are in.
4. **candidates**: a split is a ``peak`` candidate where ``|D_s|`` is a local maximum
   (``>=`` the split before, ``>`` the split after; judged at sample ``s + w``), at
   least ``significance`` spreads and at least ``min_change`` (a fraction of the declared
   range), and not a weaker one within a window after the last peak (its side lobe). Its
   cost is ``|D_s|``. A frame valid after an invalid one is an ``appear`` candidate,
   invalid after valid (not a dropout) a ``disappear``, whatever their size; their cost is
   the ``|D|`` at that split too (a wall lost from 0.5 m is a bigger change than one lost
   at the edge of reach); unsized (cost 0) in a recording's first and last window.

A candidate at split ``s`` is final once sample ``s + w`` has arrived, so this detector
adds at most ``w`` samples of latency. :class:`RobustDetector` computes all of this for
every feature at once over *blocks* of frames (numpy); every rule above is stated per
sample at fixed indices, so the result does not depend on where blocks start or end, and
the core processes a block no later than a candidate in it could be needed
(:meth:`RobustDetector.push`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from itertools import pairwise

import numpy as np
import numpy.typing as npt

from protocol.messages import FeatureSpec
from services.segmenter.noise import NOISE_FLOOR, NOISE_MEMORY, NOISE_WARMUP, Spread
from services.segmenter.pipeline import APPEAR, DISAPPEAR, NO_BOUND, PEAK, RawCandidate

Array = npt.NDArray[np.float64]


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


def jump_weights(window: int) -> Array:
    """Weights ``c`` with ``D_s = sum_k c_k x[s - w + k]`` over the ``2w`` samples around ``s``."""
    w = window
    k = np.arange(w, dtype=float)
    centred = k - (w - 1) / 2.0
    ss = w * (w * w - 1) / 12.0
    left_end = 1.0 / w + centred * (w - 0.5 - (w - 1) / 2.0) / ss  # left line at w - 1/2
    right_start = 1.0 / w + centred * (-0.5 - (w - 1) / 2.0) / ss  # right line at -1/2
    return np.concatenate([-left_end, right_start])


def jumps_of(values: Array, weights: Array) -> Array:
    """``|D|`` of every split whose ``2w`` samples lie in ``values`` (rows: samples).

    One weighted sum per split and feature over its own ``2w`` samples (a matrix product
    per split): a split's value is the same float whatever block it is computed in.
    """
    rows, features = values.shape
    values = np.ascontiguousarray(values)
    step = values.strides[0]
    windows: Array = np.ndarray(  # a view: (splits, features, 2w), sample k of split s at s + k
        (rows - len(weights) + 1, features, len(weights)),
        dtype=values.dtype,
        buffer=values,
        strides=(step, values.strides[1], step),
    )
    return np.abs(windows @ weights)


class _Fill:
    """One feature's filling state between blocks (see :meth:`RobustDetector._fill`)."""

    __slots__ = ("gap", "gap_start", "last_x")

    def __init__(self) -> None:
        self.last_x: float | None = None  # the last valid value (held through a dropout)
        self.gap = 0  # invalid samples since the last valid one, while it may be a dropout
        self.gap_start = -1


class RobustDetector:
    """The robust detector for every feature of a demonstration at once.

    ``push(values)`` takes one frame's values by feature name; the detector works on the
    frames pushed so far when asked (``process``). Candidates go to ``out`` as
    :data:`RawCandidate` tuples, each feature's valid runs to ``runs`` and its filled,
    normalized value of every processed frame to ``filled`` (the fusion reads levels
    from it).
    """

    lazy = True

    def __init__(
        self,
        specs: Sequence[FeatureSpec],
        window: int,
        significance: float,
        min_change: float,
        out: list[RawCandidate],
        runs: Sequence[tuple[list[int], list[int]]],
        filled: Sequence[list[float]],
    ) -> None:
        self._names = [spec.name for spec in specs]
        self._low = np.array([spec.low for spec in specs], dtype=float)
        self._span = np.array([spec.high - spec.low for spec in specs], dtype=float)
        self._w = window
        self.reach = window
        self._dropout = longest_dropout_of(window)
        self._weights = jump_weights(window)
        self._sd_unit = jump_sd(window)
        self._significance = significance
        self._min_change = min_change
        self._out = out
        self._runs = runs
        self._filled = filled
        n_features = len(self._names)
        self._rows: list[float | None] = []  # pushed values, frame after frame
        # The last 2w - 1 filled values as the next split reads them (rows: samples).
        self._recent: Array = np.empty((0, n_features))
        #: Frames processed so far; candidates below ``bound`` are all out.
        self.processed = 0
        self._fills = [_Fill() for _ in range(n_features)]
        self._prev_x = np.zeros(n_features)  # last processed sample, normalized, as read
        self._prev_valid = np.zeros(n_features, dtype=bool)
        self._spread = Spread(n_features, self._sd_unit)
        self._tail: Array = np.empty(0)  # |D| of the last two splits, not yet judged, per feature
        self._last_split = -1
        self._lobes = [(-(1 << 62), 0.0) for _ in range(n_features)]
        self._edges: list[list[tuple[int, str]]] = [[] for _ in range(n_features)]

    @property
    def bound(self) -> int:
        """Sample index below which no candidate can still come."""
        return max(0, self.processed - self._w)

    @property
    def backlog(self) -> int:
        """Frames pushed but not processed yet."""
        return len(self._rows) // len(self._names)

    def push(self, values: Mapping[str, float | None]) -> None:
        """Take one frame's values (a feature left out or None: invalid)."""
        self._rows.extend(map(values.get, self._names))

    def process(self) -> int:
        """Work through every frame pushed so far; return the new :attr:`bound`."""
        if not self._rows:
            return self.bound
        raw = np.array(self._rows, dtype=float).reshape(-1, len(self._names))  # None: NaN
        self._rows.clear()
        n0 = self.processed
        valid = np.isfinite(raw)
        x = (raw - self._low) / self._span
        np.minimum(np.maximum(x, 0.0, out=x), 1.0, out=x)  # (NaN stays NaN)
        held: list[tuple[int, int, int, float]] = []
        block = x.copy()
        plain = valid.all(axis=0).tolist()
        for f, fill in enumerate(self._fills):
            if plain[f] and fill.gap == 0 and fill.last_x is not None:
                fill.last_x = float(x[-1, f])  # the usual block: valid throughout a run
            else:
                self._fill(f, block[:, f], valid[:, f], n0, held)
        for column, values in zip(self._filled, block.T.tolist(), strict=True):
            column.extend(values)
        steps = self._noise(x, valid)
        self.processed = n0 + len(raw)
        self._splits(n0, held, steps, block)
        return self.bound

    def _fill(
        self,
        f: int,
        x: Array,
        valid: npt.NDArray[np.bool_],
        n0: int,
        held: list[tuple[int, int, int, float]],
    ) -> None:
        """Fill feature ``f``'s values ``x`` of a block starting at frame ``n0`` in place.

        Gaps resolved as disappearances here are noted in ``held`` as ``(feature, first
        sample, sample of resolution, held value)``: the splits computed before the
        resolution read the held value.
        """
        st = self._fills[f]
        starts, ends = self._runs[f]
        dropout = self._dropout
        change = (np.flatnonzero(valid[1:] != valid[:-1]) + 1).tolist()
        for a, b in pairwise([0, *change, len(x)]):
            if valid[a]:
                if st.last_x is None:  # a run starts
                    starts.append(n0 + a)
                    ends.append(-1)
                    if n0 + a > 0:
                        self._edges[f].append((n0 + a, APPEAR))
                st.gap = 0  # (else a dropout ended: it was bridged)
                st.last_x = float(x[b - 1])
                continue
            if st.last_x is None:  # invalid since the start or since a disappearance
                x[a:b] = 1.0
                continue
            if st.gap == 0:
                st.gap_start = n0 + a
            if st.gap + (b - a) <= dropout:  # may still be a dropout: held
                x[a:b] = st.last_x
                st.gap += b - a
                continue
            # Not a dropout: nothing within reach since the gap started.
            g0 = st.gap_start
            x[a:b] = 1.0
            column = self._filled[f]
            first = n0 - len(self._recent)
            for j in range(g0, n0 + a):  # held values of earlier blocks
                column[j] = 1.0
                self._recent[j - first, f] = 1.0
            ends[-1] = g0 - 1
            self._edges[f].append((g0, DISAPPEAR))
            held.append((f, g0, g0 + dropout, st.last_x))
            st.last_x = None
            st.gap = 0

    def _noise(self, x: Array, valid: npt.NDArray[np.bool_]) -> tuple[Array, npt.NDArray[np.bool_]]:
        """The block's first differences, and where both samples are valid."""
        both = valid.copy()
        both[0] &= self._prev_valid
        both[1:] &= valid[:-1]
        dx = np.empty_like(x)
        dx[0] = x[0] - self._prev_x
        np.subtract(x[1:], x[:-1], out=dx[1:])
        np.abs(dx, out=dx)
        self._prev_x = x[-1].copy()
        self._prev_valid = valid[-1].copy()
        return dx, both

    def _splits(
        self,
        n0: int,
        held: Sequence[tuple[int, int, int, float]],
        steps: tuple[Array, npt.NDArray[np.bool_]],
        block: Array,
    ) -> None:
        """Compute the block's splits, judge the ones now final, emit candidates
        (``block``: the block's filled values)."""
        w = self._w
        n1 = self.processed
        i_first = max(n0, 2 * w - 1)  # first sample (in this block) that completes a split
        s_first = i_first - w + 1
        values = np.concatenate([self._recent, block])
        jumps: Array = np.empty((0, len(self._names)))
        if i_first < n1:
            base = s_first - w  # the first row of values
            jumps = jumps_of(values, self._weights)
            for f, g0, r, v in held:
                for i in range(max(g0, i_first), min(r, n1)):
                    # Computed before the gap was known to be no dropout: held values.
                    window = values[i - 2 * w + 1 - base : i + 1 - base].copy()
                    window[g0 - (i - 2 * w + 1) :, f] = v
                    jumps[i - i_first, f] = jumps_of(window, self._weights)[0, f]
        self._recent = values[-(2 * w - 1) :]
        spreads = self._spread.block(n0, steps[0], steps[1], i_first, jumps)
        if len(jumps):
            self._judge(s_first, jumps, spreads)
            self._last_split = n1 - w
        self._emit_edges(s_first, jumps)

    def _judge(self, s_first: int, jumps: Array, spreads: Array) -> None:
        """Emit the peaks among splits ``s_first - 1 .. s_first + len(jumps) - 2``."""
        tail = self._tail if len(self._tail) else np.zeros((2, len(self._names)))
        seq = np.concatenate([tail, jumps])
        self._tail = seq[-2:]
        d, before, after = seq[1:-1], seq[:-2], seq[2:]
        peak = (
            (d >= before)
            & (d > after)
            & (d >= self._min_change)
            & (d >= self._significance * spreads[: len(d)])
        )
        if s_first - 1 < self._w:
            peak[0] = False  # no split there: the first computed one is at w
        self._emit_peaks(s_first - 1, d, peak)

    def _emit_peaks(self, s0: int, d: Array, peak: npt.NDArray[np.bool_]) -> None:
        """Emit the marked peaks (row r: split ``s0 + r``) but side lobes of a stronger one."""
        if not peak.any():
            return
        rows, features = np.nonzero(peak)
        order = np.lexsort((rows, features))
        emit = self._out.append
        w = self._w
        for r, f in zip(rows[order].tolist(), features[order].tolist(), strict=True):
            s, cost = s0 + r, float(d[r, f])
            lobe_at, lobe_cost = self._lobes[f]
            if s - lobe_at < w and cost < lobe_cost:
                continue  # a weaker peak within a window after a stronger one
            emit((self._names[f], s, PEAK, cost))
            self._lobes[f] = (s, cost)

    def _emit_edges(self, s_first: int, jumps: Array) -> None:
        """Emit the validity edges whose split is now computed, sized by its ``|D|``
        (rows of ``jumps``: splits from ``s_first``), or unsized in the first window."""
        w = self._w
        limit = self.processed - w
        for f, edges in enumerate(self._edges):
            if not edges or edges[0][0] > limit:
                continue
            keep = []
            for k, kind in edges:
                if k > limit:
                    keep.append((k, kind))
                    continue
                r = k - s_first
                cost = float(jumps[r, f]) if k >= w and 0 <= r < len(jumps) else 0.0
                self._out.append((self._names[f], k, kind, cost))
            self._edges[f] = keep

    def finish(self) -> None:
        """End the demonstration: judge the last split, close runs, emit the rest unsized."""
        self.process()
        n = self.processed
        if len(self._tail):
            d, before = self._tail[1], self._tail[0]
            peak = (d >= before) & (d > 0.0) & (d >= self._min_change)
            peak &= d >= self._significance * self._spread.current
            if self._last_split >= self._w:
                self._emit_peaks(self._last_split, d[None, :], peak[None, :])
        for f, st in enumerate(self._fills):
            starts, ends = self._runs[f]
            if 0 < st.gap <= self._dropout:  # a dropout the recording ended in
                ends[-1] = st.gap_start - 1
                self._edges[f].append((st.gap_start, DISAPPEAR))
            elif starts and ends[-1] == -1:
                ends[-1] = n - 1
            for k, kind in sorted(self._edges[f]):
                self._out.append((self._names[f], k, kind, 0.0))
            self._edges[f] = []


__all__ = [
    "NOISE_FLOOR",
    "NOISE_MEMORY",
    "NOISE_WARMUP",
    "NO_BOUND",
    "RobustDetector",
    "jump_sd",
    "jumps_of",
    "longest_dropout_of",
]
