"""ClaSS (streaming ClaSP, Ermshaus et al. 2024, from ``claspy``) as a baseline.

The rule, the same for every log:

* **signal**: the noise-scaled channels the ruptures baselines see
  (:func:`services.demo.evaluation.baselines.signal`: normalized by declared range, null -> 1.0,
  divided by the channel's noise level);
* **per channel**: ``claspy.streaming.segmentation.StreamingClaSPSegmentation`` with its
  sliding window one whole demonstration long (``n_timepoints`` = 300 s of samples) and
  its warm-up cut from 10 000 samples to 10 s of samples (the warm-up is replayed, so its
  samples are segmented too); three settings fitted to one demonstration instead of a
  10 000-sample stream, each for a stated reason:

  - subsequence width 1 s of samples, not SuSS on the warm-up: on a 10 s warm-up of a
    steady hallway (noise only) SuSS picks 20 to 90 samples, and ClaSS's minimum segment
    is 5 widths, so it could not see behaviors of 5 to 30 s;
  - Euclidean distance, not z-normalized: our features are levels (a distance to a
    wall) and z-normalizing each subsequence erases a step;
  - significance test at the p-value of a perfect split with one tolerance (4 s) of
    samples on each side (about 1e-14 at 10 Hz), not 1e-50: a rank-sum z of a perfect
    split of m samples a side is about sqrt(1.5 m), so 1e-50 (z = 15) needs 150 samples
    on each side, more than most behaviors last;

  every other setting at claspy's default (3 neighbours, F1 score, a split tried every 5
  samples, exclusion radius 5 widths);
* **channels**: the union of every channel's change points, sorted; one within the
  fusion tolerance (4 s) of the last one kept is dropped.

claspy pulls numba (and aeon, scikit-learn, statsmodels, pandas), so it is the optional
extra ``bench``; without it this baseline reports that it is not installed.
"""

from __future__ import annotations

import importlib.util
import math
import warnings
from collections.abc import Sequence

import numpy as np
from scipy import stats

#: What the report says when claspy is missing.
NOT_INSTALLED = "not installed (pip install 'apprentice-teach[bench]')"

#: The sliding window: one whole demonstration (30-300 s) fits.
WINDOW_SECONDS = 300.0
#: The warm-up (SuSS picks the subsequence width from it).
WARMUP_SECONDS = 10.0
#: Change points of different channels closer than this are one; also the stretch on
#: each side of a perfect split that the significance threshold is set by.
MERGE_SECONDS = 4.0
#: The subsequence width.
WIDTH_SECONDS = 1.0

RULE = (
    "per noise-scaled channel, claspy StreamingClaSPSegmentation with n_timepoints = 300 s "
    "of samples, n_warmup = 10 s, width 1 s, Euclidean distance, significance p of a "
    "perfect split with 4 s a side, other settings default; union of channels' change "
    "points, one within 4 s of the last kept dropped"
)


def split_threshold(rate: float, side_seconds: float = MERGE_SECONDS) -> float:
    """Two-sided p of claspy's rank-sum test for a perfect split, ``side_seconds`` a side.

    With ``m`` samples on each side, ranks 1..m against m+1..2m: ``U = m^2 / 2`` off its
    mean, variance ``m^2 (2m + 1) / 12``.
    """
    m = max(2, round(side_seconds * rate))
    z = (m * m / 2.0) / math.sqrt(m * m * (2 * m + 1) / 12.0)
    return float(2.0 * stats.norm.sf(z))


def available() -> bool:
    """Whether claspy can be imported here."""
    return importlib.util.find_spec("claspy") is not None


def channel_changes(x: np.ndarray, rate: float) -> list[tuple[int, int]]:
    """ClaSS change points of one channel, streamed sample by sample.

    Each is ``(change sample, sample at which ClaSS reported it)``.
    """
    from claspy.streaming.segmentation import StreamingClaSPSegmentation

    warmup = max(1, round(WARMUP_SECONDS * rate))
    if len(x) <= warmup:
        return []
    segmenter = StreamingClaSPSegmentation(
        n_timepoints=max(round(WINDOW_SECONDS * rate), 2 * warmup),
        n_warmup=warmup,
        window_size=max(2, round(WIDTH_SECONDS * rate)),
        distance="euclidean_distance",
        threshold=split_threshold(rate),
        log_cps=True,
    )
    found: list[tuple[int, int]] = []
    seen = 0
    with warnings.catch_warnings():
        # claspy warns about constant stretches (a feature that stays null): that is fine.
        warnings.simplefilter("ignore")
        for i, value in enumerate(x):
            segmenter.update(float(value))
            # Before the warm-up ends nothing is logged; its replay reports at sample i.
            for cp in segmenter.change_points[seen:]:
                if 0 < int(cp) < len(x) and all(int(cp) != c for c, _ in found):
                    found.append((int(cp), i))
            seen = len(segmenter.change_points)
    return sorted(found)


def merge(times: Sequence[float], within: float = MERGE_SECONDS) -> list[float]:
    """Sorted times with each one closer than ``within`` to the last kept one dropped."""
    kept: list[float] = []
    for t in sorted(times):
        if not kept or t - kept[-1] >= within:
            kept.append(t)
    return kept


def class_times(
    times: np.ndarray, data: np.ndarray, rate: float
) -> tuple[list[float], list[float]]:
    """The stated ClaSS rule on a noise-scaled ``(n, d)`` signal with frame ``times``.

    Returns the change-point times and, for each, the frame time at which ClaSS had found
    it (for a merged change point, the earliest channel's).
    """
    found: list[tuple[float, float]] = []
    for column in data.T:
        found.extend((float(times[i]), float(times[at])) for i, at in channel_changes(column, rate))
    kept = merge([t for t, _ in found])
    first: dict[float, float] = {}
    for t, at in sorted(found):
        key = max(k for k in kept if k <= t)
        first[key] = min(first.get(key, at), at)
    return [round(t, 6) for t in kept], [first[t] for t in kept]
