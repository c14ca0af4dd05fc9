"""The robust detector's spread: what a feature's jump statistic routinely is, online.

Step 3 of :mod:`services.segmenter.robust`: from the noise of first differences of
consecutive valid samples and from the statistic itself, each a median over the last
:data:`NOISE_MEMORY` values, taken at fixed checkpoints (:func:`checkpoints`) so that the
result does not depend on how the frames were split into blocks.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

#: How many recent first differences (and splits) the spread estimate uses (60 s at 10 Hz).
NOISE_MEMORY = 600
#: Fewest differences before the estimate is trusted; until then no peak is a candidate.
NOISE_WARMUP = 10
#: The smallest noise level assumed, as a fraction of the range: a noise-free signal
#: still has its float resolution, and steps below a thousandth of the range are not news.
NOISE_FLOOR = 1e-3
#: 1 / Phi^-1(3/4): turns a median absolute deviation into a standard deviation.
MAD_TO_SD = 1.4826
#: Checkpoints of the spread estimate: ``(every, until)``, from the start: every 2
#: samples while the first estimates settle, every 64 once the memory is full.
CHECKPOINTS = ((2, 128), (16, NOISE_MEMORY + 48), (64, 1 << 62))

Array = npt.NDArray[np.float64]
Mask = npt.NDArray[np.bool_]


def checkpoints(a: int, b: int) -> list[int]:
    """The spread checkpoints in ``[a, b)`` (:data:`CHECKPOINTS`)."""
    found: list[int] = []
    since = 0
    for every, until in CHECKPOINTS:
        first = max(a, since)
        found += range(every * -(-first // every), min(b, until), every)
        since = until
    return found


def upper_median(values: Array) -> float:
    """The upper middle value (0 when empty), as :func:`numpy.partition` finds it."""
    n = len(values)
    if n == 0:
        return 0.0
    return float(np.partition(values, n // 2)[n // 2])


class Spread:
    """Every feature's spread of ``|D|`` at the checkpoints, fed block by block.

    ``sd_unit`` is the standard deviation of ``D`` under unit white noise
    (:func:`services.segmenter.robust.jump_sd`).
    """

    def __init__(self, n_features: int, sd_unit: float) -> None:
        self._n = n_features
        self._sd_unit = sd_unit
        # The last differences of consecutive valid samples, per feature, as of the last
        # checkpoint; then the blocks' differences since (NaN: not both valid), and |D|.
        self._memory: list[Array] = [np.empty(0) for _ in range(n_features)]
        self._steps: list[Array] = []
        self._jumps: list[Array] = [np.empty((0, n_features))]
        self._count = np.zeros(n_features, dtype=np.int64)  # differences ever seen
        #: The spread at the last checkpoint (inf: not trusted yet).
        self.current: Array = np.full(n_features, np.inf)

    def block(self, n0: int, dx: Array, both: Mask, i_first: int, jumps: Array) -> Array:
        """Spreads for the splits judged at samples ``i_first ..`` of a block of samples
        ``n0 ..`` (rows of ``dx``: first differences; ``both``: both samples valid;
        ``jumps``: ``|D|`` of the splits completed at samples ``i_first ..``)."""
        n1 = n0 + len(dx)
        spreads = np.empty((len(jumps), self._n))
        spreads[:] = self.current
        done = 0  # rows of this block folded in so far
        for c in checkpoints(n0, n1):
            self._fold(dx[done : c - n0], both[done : c - n0], jumps, i_first, done, c - n0, n0)
            done = c - n0
            self.current = self._at_checkpoint()
            spreads[max(0, c - i_first) :] = self.current
        self._fold(dx[done:], both[done:], jumps, i_first, done, len(dx), n0)
        return spreads

    def _fold(
        self, dx: Array, both: Mask, jumps: Array, i_first: int, a: int, b: int, n0: int
    ) -> None:
        """Take the differences of rows ``[a, b)`` of a block and the ``|D|`` completed there."""
        if len(dx):
            self._steps.append(np.where(both, dx, np.nan))
            self._count += both.sum(axis=0)
        lo, hi = max(0, n0 + a - i_first), max(0, n0 + b - i_first)
        if hi > lo:
            self._jumps.append(jumps[lo:hi])

    def _at_checkpoint(self) -> Array:
        """The spread from the memories as they stand (and trim them)."""
        med_steps = np.empty(self._n)
        new = np.concatenate(self._steps) if self._steps else np.empty((0, self._n))
        self._steps = []
        for f in range(self._n):
            column = new[:, f]
            recent = np.concatenate([self._memory[f], column[~np.isnan(column)]])
            self._memory[f] = recent = recent[-NOISE_MEMORY:]
            med_steps[f] = upper_median(recent)
        recent_jumps = np.concatenate(self._jumps)[-NOISE_MEMORY:]
        self._jumps = [recent_jumps]
        k = len(recent_jumps) // 2
        med_jumps = (
            np.partition(recent_jumps, k, axis=0)[k] if len(recent_jumps) else np.zeros(self._n)
        )
        sigma = np.maximum(NOISE_FLOOR, MAD_TO_SD * med_steps / math.sqrt(2.0))
        spread = np.maximum(sigma * self._sd_unit, MAD_TO_SD * med_jumps)
        return np.where(self._count >= NOISE_WARMUP, spread, np.inf)
