"""Change-point baselines, run on the same feature logs and signal the segmenter sees.

:data:`BASELINES` maps a name to a :class:`Baseline`: its ``rule`` (one line, quoted in
every report) and ``run(specs, frames)``. Every baseline gets one signal built by a fixed
rule, the same for every scenario:

* **signal**: each feature normalized by its declared range to [0, 1] (as the segmenter
  does), clipped; a null ("no valid data": no wall within range, object not in view) is
  replaced by 1.0, the far end of the range, which is what the raw sensor would say.
* **scale**: each channel divided by its noise level, estimated robustly as
  ``MAD(diff(x)) * 1.4826 / sqrt(2)`` (differencing removes the slow trend; a channel
  that never moves gets a floor of 1e-3, a tenth of a percent of its range).

The baselines:

* ``pelt``, ``window`` (ruptures): penalty BIC for a Gaussian mean change of unit
  variance, ``pen = (d + 1) * log(n)`` with ``d`` channels and ``n`` samples; **Pelt**
  with the ``l2`` cost, ``min_size`` = the segmenter's window (5 samples), ``jump`` = 1;
  **Window** with the ``l2`` cost, width = the paper's tolerance (4 s) in samples
  rounded to an even number, same ``min_size`` and ``jump``.
* ``class``: ClaSS, streaming ClaSP from claspy (:mod:`services.demo.evaluation.class_baseline`).
* ``bocpd``: Bayesian online change-point detection (:mod:`services.demo.evaluation.bocpd`), one
  run length over all channels.

The sample rate is read from the frame times (the median spacing). Nothing here is tuned
per scenario.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import ruptures

from protocol.messages import FeatureFrame, FeatureSpec
from services.demo.evaluation import class_baseline
from services.demo.evaluation.bocpd import BOCPD

NOISE_FLOOR = 1e-3
MIN_SIZE = 5
WINDOW_SECONDS = 4.0
#: The rate assumed when the frames cannot tell (fewer than two distinct times).
DEFAULT_RATE = 10.0

#: The signal every baseline sees, stated once.
SIGNAL_RULE = (
    "features normalized to [0, 1] by declared range, null -> 1.0 (far end), each channel "
    "divided by MAD(diff)*1.4826/sqrt(2) (floor 1e-3)"
)

#: BOCPD's stated parameters (see :mod:`services.demo.evaluation.bocpd` for the change-point rule).
BOCPD_EXPECTED_RUN_SECONDS = 20.0
BOCPD_MAX_RUNS = 100


@dataclass(frozen=True)
class BaselineResult:
    """Boundary times (seconds) one baseline found, and what the report says beside them.

    ``emitted`` holds, for each boundary, the frame time at which the baseline knew it:
    a streaming baseline's detection time, or the log's last frame for an offline one
    (it needs the whole log). ``available`` is False when the baseline could not run here
    (a missing optional package); ``note`` then says why and ``times`` is empty.
    """

    name: str
    times: list[float]
    penalty: float | None = None
    note: str = ""
    available: bool = True
    emitted: list[float] = field(default_factory=list)


class Baseline(Protocol):
    """A change-point method run on a whole recorded demonstration."""

    @property
    def name(self) -> str:
        """The name reports use."""
        ...

    @property
    def rule(self) -> str:
        """The rule, in one line, as every report states it."""
        ...

    @property
    def description(self) -> str:
        """A few words for a report's note column."""
        ...

    def run(self, specs: Sequence[FeatureSpec], frames: Sequence[FeatureFrame]) -> BaselineResult:
        """Boundary times on one demonstration."""
        ...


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


def sample_rate(frames: Sequence[FeatureFrame]) -> float:
    """Frames per second, from the median spacing of the frame times."""
    times = np.array([frame.t for frame in frames], dtype=float)
    steps = np.diff(times)
    steps = steps[steps > 0]
    return DEFAULT_RATE if steps.size == 0 else float(1.0 / np.median(steps))


def _times(breakpoints: Sequence[int], times: np.ndarray) -> list[float]:
    # ruptures returns segment ends; the last is always n. A break at b starts a new
    # segment at sample b, so the boundary is that sample's time.
    return [round(float(times[b]), 6) for b in breakpoints if b < len(times)]


def _at_end(found: Sequence[float], times: np.ndarray) -> list[float]:
    # An offline method knows its boundaries once it has the whole log.
    return [float(times[-1])] * len(found)


def pelt(specs: Sequence[FeatureSpec], frames: Sequence[FeatureFrame]) -> BaselineResult:
    """ruptures Pelt (l2) with the stated penalty rule."""
    times, data = signal(specs, frames)
    pen = penalty(len(times), data.shape[1])
    note = f"pen {pen:.1f}"
    if len(times) < 2 * MIN_SIZE or data.shape[1] == 0:
        return BaselineResult("pelt", [], pen, f"{note}; fewer than {2 * MIN_SIZE} samples")
    algo = ruptures.Pelt(model="l2", min_size=MIN_SIZE, jump=1).fit(data)
    found = _times(algo.predict(pen=pen), times)
    return BaselineResult("pelt", found, pen, note, emitted=_at_end(found, times))


def window(
    specs: Sequence[FeatureSpec], frames: Sequence[FeatureFrame], rate: float | None = None
) -> BaselineResult:
    """ruptures Window (l2), width the paper's tolerance in samples, stated penalty rule.

    ``rate`` defaults to the one the frame times give (:func:`sample_rate`).
    """
    rate = sample_rate(frames) if rate is None else rate
    times, data = signal(specs, frames)
    pen = penalty(len(times), data.shape[1])
    note = f"pen {pen:.1f}"
    width = max(2 * MIN_SIZE, 2 * round(WINDOW_SECONDS * rate / 2))
    if len(times) < 2 * width or data.shape[1] == 0:
        return BaselineResult("window", [], pen, f"{note}; fewer than {2 * width} samples")
    algo = ruptures.Window(width=width, model="l2", min_size=MIN_SIZE, jump=1).fit(data)
    found = _times(algo.predict(pen=pen), times)
    return BaselineResult("window", found, pen, note, emitted=_at_end(found, times))


def bocpd(specs: Sequence[FeatureSpec], frames: Sequence[FeatureFrame]) -> BaselineResult:
    """BOCPD over every channel at once, change points by the stated MAP-drop rule."""
    times, data = signal(specs, frames)
    rate = sample_rate(frames)
    expected = BOCPD_EXPECTED_RUN_SECONDS * rate
    note = f"hazard 1/{expected:.0f} samples"
    if len(times) == 0 or data.shape[1] == 0:
        return BaselineResult("bocpd", [], None, f"{note}; no samples")
    detector = BOCPD(
        data.shape[1], expected_run=expected, min_size=MIN_SIZE, max_runs=BOCPD_MAX_RUNS
    )
    found, emitted = [], []
    for i, row in enumerate(data):
        for change in detector.push(row):
            found.append(round(float(times[change]), 6))
            emitted.append(float(times[i]))
    return BaselineResult("bocpd", found, None, note, emitted=emitted)


def class_(specs: Sequence[FeatureSpec], frames: Sequence[FeatureFrame]) -> BaselineResult:
    """ClaSS per channel, merged by the stated rule; says so when claspy is missing."""
    if not class_baseline.available():
        return BaselineResult("class", [], None, class_baseline.NOT_INSTALLED, available=False)
    times, data = signal(specs, frames)
    rate = sample_rate(frames)
    warmup = class_baseline.WARMUP_SECONDS * rate
    note = f"warm-up {warmup:.0f} samples"
    if len(times) <= warmup:
        return BaselineResult("class", [], None, f"{note}; the log is not longer than it")
    found, emitted = class_baseline.class_times(times, data, rate)
    return BaselineResult("class", found, None, note, emitted=emitted)


@dataclass(frozen=True)
class FunctionBaseline:
    """A baseline made of a name, its stated rule and a function."""

    name: str
    rule: str
    description: str
    function: Callable[[Sequence[FeatureSpec], Sequence[FeatureFrame]], BaselineResult]

    def run(self, specs: Sequence[FeatureSpec], frames: Sequence[FeatureFrame]) -> BaselineResult:
        """Boundary times on one demonstration."""
        return self.function(specs, frames)


BOCPD_RULE = (
    f"one run length over all channels, Normal-Gamma per channel (mu0 = first sample, "
    f"kappa0 0.01, alpha0 1, beta0 1), hazard 1/({BOCPD_EXPECTED_RUN_SECONDS:g} s), at most "
    f"{BOCPD_MAX_RUNS} run lengths kept; a change where the MAP run length drops, kept if "
    f"the MAP run does not go back to the old one within {MIN_SIZE} samples"
)

_ALL: tuple[FunctionBaseline, ...] = (
    FunctionBaseline(
        "ruptures pelt",
        "Pelt l2, min_size 5, jump 1, pen = (d+1)*log(n) (BIC)",
        "offline (ruptures)",
        pelt,
    ),
    FunctionBaseline(
        "ruptures window",
        "Window l2, width = 4 s in samples (even), min_size 5, jump 1, pen = (d+1)*log(n)",
        "offline (ruptures)",
        window,
    ),
    FunctionBaseline("ClaSS", class_baseline.RULE, "streaming (claspy)", class_),
    FunctionBaseline("BOCPD", BOCPD_RULE, "streaming (Adams & MacKay 2007)", bocpd),
)

#: Every baseline that can run here, by report name, in report order. ClaSS is left
#: out when claspy is not installed, and :data:`RULE` says so.
BASELINES: Mapping[str, Baseline] = {
    b.name: b for b in _ALL if b.name != "ClaSS" or class_baseline.available()
}


def _rule_of(b: FunctionBaseline) -> str:
    return b.rule if b.name in BASELINES else class_baseline.NOT_INSTALLED


#: Stated once so reports can quote it: the shared signal, then each baseline's rule.
RULE = "; ".join([SIGNAL_RULE, *(f"{b.name}: {_rule_of(b)}" for b in _ALL)])


def run_all(
    specs: Sequence[FeatureSpec], frames: Sequence[FeatureFrame], rate: float | None = None
) -> list[BaselineResult]:
    """Every available baseline on one log, in report order (``rate`` overrides Window's)."""
    results = []
    for name, baseline in BASELINES.items():
        if name == "ruptures window" and rate is not None:
            results.append(window(specs, frames, rate))
        else:
            results.append(baseline.run(specs, frames))
    return results
