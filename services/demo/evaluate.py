"""What a finished run is worth: offline re-segmentation, named options, baselines, scores.

After the teacher is done, the written feature log is segmented again offline with the
paper's parameters (it must give exactly the live boundaries), with each named
improvement option, and with the ruptures baselines; every result is scored against
the teacher's ground truth within the margin.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from protocol.featurelog import read_log
from protocol.messages import FeatureFrame, FeatureLogHeader
from services.demo import baselines
from services.demo.figures import CandidateMark
from services.demo.scenarios import Scenario
from services.demo.score import Score, score
from services.demo.teacher import TeacherResult
from services.segmenter.core import Segmenter

PAPER = "ours (paper: window 5, tolerance 4 s, min_agree 2)"


@dataclass(frozen=True)
class MethodScore:
    """One method's boundaries on one scenario and their score."""

    method: str
    times: list[float]
    score: Score
    note: str = ""


@dataclass
class Outcome:
    """Everything the report of one scenario says."""

    scenario: Scenario
    run: TeacherResult
    header: FeatureLogHeader
    frames: list[FeatureFrame]
    offline_times: list[float]
    online_equals_offline: bool
    methods: list[MethodScore]
    candidates: list[CandidateMark]
    margin: float
    seed: int
    wall_seconds: float
    command: str
    warnings: list[str] = field(default_factory=list)

    @property
    def truth_times(self) -> list[float]:
        """Ground-truth boundary times."""
        return [event.t for event in self.run.truth]

    @property
    def live_times(self) -> list[float]:
        """Boundary times the live segmenter published."""
        return [b.t for b in self.run.boundaries]

    def method(self, name: str) -> MethodScore:
        """The result of the method called ``name``."""
        return next(m for m in self.methods if m.method == name)


def named_options() -> Mapping[str, Any]:
    """The segmenter's named improvement options (name -> object with ``run``), if any."""
    try:
        options = importlib.import_module("services.segmenter.options")
    except ImportError:  # no options module: only the paper's parameters are reported
        return {}
    return dict(getattr(options, "NAMED", {}))


def segment_offline(
    header: FeatureLogHeader, frames: Sequence[FeatureFrame], **kwargs: Any
) -> tuple[list[float], list[CandidateMark]]:
    """Batch-segment a log with the core; boundary times and candidate marks."""
    result = Segmenter(list(header.features), **kwargs).run(list(frames))
    times = [float(b.t) for b in result.boundaries]
    marks = [(str(c.feature), float(c.t), str(c.kind)) for c in result.candidates]
    return times, marks


def evaluate(
    scenario: Scenario,
    run: TeacherResult,
    log_path: Path,
    *,
    margin: float,
    seed: int,
    wall_seconds: float,
    command: str,
) -> Outcome:
    """Re-segment the written log, run options and baselines, score everything."""
    log = read_log(log_path)
    frames = list(log.frames)
    truth = [event.t for event in run.truth]
    live = [b.t for b in run.boundaries]
    offline, marks = segment_offline(log.header, frames)
    same = len(offline) == len(live) and all(
        abs(a - b) < 1e-9 for a, b in zip(offline, live, strict=True)
    )
    methods = [MethodScore(PAPER, live, score(truth, live, margin), "live, on the bus")]
    for name, option in named_options().items():
        found = option.run(list(log.header.features), frames)
        times = [float(b.t) for b in found.boundaries]
        methods.append(
            MethodScore(f"option {name}", times, score(truth, times, margin), option.description)
        )
    for result in baselines.run_all(list(log.header.features), frames, log.header.rate):
        methods.append(
            MethodScore(
                f"ruptures {result.name}",
                result.times,
                score(truth, result.times, margin),
                f"pen {result.penalty:.1f}",
            )
        )
    warnings = list(run.warnings)
    if not same:
        warnings.append(f"offline boundaries {offline} differ from the live ones {live}")
    return Outcome(
        scenario=scenario,
        run=run,
        header=log.header,
        frames=frames,
        offline_times=offline,
        online_equals_offline=same,
        methods=methods,
        candidates=marks,
        margin=margin,
        seed=seed,
        wall_seconds=wall_seconds,
        command=command,
        warnings=warnings,
    )
