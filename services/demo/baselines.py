"""Change-point baselines from ruptures on the same feature logs the segmenter sees.

Both baselines get one signal built by a fixed rule, the same for every scenario:

* **signal**: each feature normalized by its declared range to [0, 1] (as the segmenter
  does), clipped; a null ("no valid data": no wall within range, object not in view) is
  replaced by 1.0, the far end of the range, which is what the raw sensor would say.
* **scale**: each channel divided by its noise level, estimated robustly as
  ``MAD(diff(x)) * 1.4826 / sqrt(2)`` (differencing removes the slow trend; a channel
  that never moves gets a floor of 1e-3, a tenth of a percent of its range).
* **penalty**: BIC for a Gaussian mean change of unit variance, ``pen = (d + 1) * log(n)``
  with ``d`` channels and ``n`` samples (d means plus one location per change).
* **Pelt** with the ``l2`` cost, ``min_size`` = the segmenter's window (5 samples),
  ``jump`` = 1; **Window** with the ``l2`` cost, width = the paper's tolerance (4 s) in
  samples rounded to an even number, same ``min_size`` and ``jump``.

Nothing here is tuned per scenario; the rule is printed in every report.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import ruptures

from protocol.messages import FeatureFrame, FeatureSpec

#: Stated once so reports can quote it.
RULE = (
    "features normalized to [0, 1] by declared range, null -> 1.0 (far end), each channel "
    "divided by MAD(diff)*1.4826/sqrt(2) (floor 1e-3); pen = (d+1)*log(n) (BIC); "
    "Pelt l2, min_size 5, jump 1; Window l2, width = 4 s in samples (even), min_size 5, jump 1"
)

NOISE_FLOOR = 1e-3
MIN_SIZE = 5
WINDOW_SECONDS = 4.0


@dataclass(frozen=True)
class BaselineResult:
    """Boundary times (seconds) one baseline found, and the penalty it used."""

    name: str
    times: list[float]
    penalty: float


def signal(
    specs: Sequence[FeatureSpec], frames: Sequence[FeatureFrame]
) -> tuple[np.ndarray, np.ndarray]:
    """The ``(times, signal)`` the baselines see: shape ``(n,)`` and ``(n, d)``, noise-scaled."""
    times = np.array([frame.t for frame in frames], dtype=float)
    columns = []
    for spec in specs:
        raw = np.array(
            [
                np.nan if frame.values.get(spec.name) is None else frame.values[spec.name]
                for frame in frames
            ],
            dtype=float,
        )
        norm = np.clip((raw - spec.low) / (spec.high - spec.low), 0.0, 1.0)
        norm[np.isnan(raw)] = 1.0
        columns.append(norm / noise_level(norm))
    data = np.column_stack(columns) if columns else np.zeros((len(frames), 0))
    return times, data


def noise_level(x: np.ndarray) -> float:
    """Robust noise standard deviation of ``x`` from the MAD of its first differences."""
    if len(x) < 3:
        return 1.0
    diff = np.diff(x)
    mad = float(np.median(np.abs(diff - np.median(diff))))
    return max(mad * 1.4826 / math.sqrt(2.0), NOISE_FLOOR)


def penalty(n: int, d: int) -> float:
    """The BIC-like penalty of the stated rule."""
    return (d + 1) * math.log(max(n, 2))


def _times(breakpoints: Sequence[int], times: np.ndarray) -> list[float]:
    # ruptures returns segment ends; the last is always n. A break at b starts a new
    # segment at sample b, so the boundary is that sample's time.
    return [round(float(times[b]), 6) for b in breakpoints if b < len(times)]


def pelt(specs: Sequence[FeatureSpec], frames: Sequence[FeatureFrame]) -> BaselineResult:
    """ruptures Pelt (l2) with the stated penalty rule."""
    times, data = signal(specs, frames)
    pen = penalty(len(times), data.shape[1])
    if len(times) < 2 * MIN_SIZE:
        return BaselineResult("pelt", [], pen)
    algo = ruptures.Pelt(model="l2", min_size=MIN_SIZE, jump=1).fit(data)
    return BaselineResult("pelt", _times(algo.predict(pen=pen), times), pen)


def window(
    specs: Sequence[FeatureSpec], frames: Sequence[FeatureFrame], rate: float
) -> BaselineResult:
    """ruptures Window (l2), width the paper's tolerance in samples, stated penalty rule."""
    times, data = signal(specs, frames)
    pen = penalty(len(times), data.shape[1])
    width = max(2 * MIN_SIZE, 2 * round(WINDOW_SECONDS * rate / 2))
    if len(times) < 2 * width:
        return BaselineResult("window", [], pen)
    algo = ruptures.Window(width=width, model="l2", min_size=MIN_SIZE, jump=1).fit(data)
    return BaselineResult("window", _times(algo.predict(pen=pen), times), pen)


def run_all(
    specs: Sequence[FeatureSpec], frames: Sequence[FeatureFrame], rate: float
) -> list[BaselineResult]:
    """Every baseline on one log, in report order."""
    return [pelt(specs, frames), window(specs, frames, rate)]
