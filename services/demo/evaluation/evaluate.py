"""What a recorded demonstration is worth: every method and baseline on its log, scored.

The feature log is segmented offline by every segmentation method (the default first,
then ``paper`` and the other named methods, all the same streaming code the live
service runs) and by every baseline of :data:`services.demo.evaluation.baselines.BASELINES`; each
result is scored against the ground truth within the margin, don't-care events
excluded. The method the live segmenter ran is also compared with what it published:
offline equals online.

:func:`score_log` needs only the log and the ground truth, so a recorded suite can be
scored again with new methods without simulating (``apprentice demo --rescore``).
"""

from __future__ import annotations

import logging
import math
import statistics
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from protocol.errors import ApprenticeError
from protocol.featurelog import read_log
from protocol.messages import FeatureFrame, FeatureLogHeader, FeatureSpec, SegmenterParams
from services.demo.evaluation import baselines
from services.demo.evaluation.figures import CandidateMark
from services.demo.evaluation.score import Score, score
from services.demo.scenario.model import Scenario
from services.demo.truth import TeacherResult, TruthEvent
from services.segmenter import methods
from services.segmenter.core import Segmenter

log = logging.getLogger("apprentice.demo")


@dataclass(frozen=True)
class Found:
    """One method's boundaries on one log: times, and the frame time each was emitted at."""

    times: list[float]
    emitted: list[float]
    candidates: list[CandidateMark] = field(default_factory=list)


Runner = Callable[[Sequence[FeatureSpec], Sequence[FeatureFrame]], Found]


@dataclass(frozen=True)
class Contender:
    """A named way of segmenting a log: a segmentation method or a baseline."""

    name: str
    run: Runner
    note: str
    baseline: bool = False


@dataclass(frozen=True)
class MethodScore:
    """One method's boundaries on one log, their score and their detection delays."""

    method: str
    times: list[float]
    score: Score
    note: str = ""
    #: For each matched boundary: emitted-at time minus the true change time, s.
    delays: list[float] = field(default_factory=list)
    baseline: bool = False


@dataclass
class RunReport:
    """Everything the report of one recorded demonstration says."""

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
    #: The method whose boundaries were published live.
    live_method: str = "paper"

    @property
    def truth_times(self) -> list[float]:
        """Ground-truth boundary times (label changes; don't-cares left out)."""
        return [event.t for event in self.run.truth if not event.dont_care]

    @property
    def dont_care_times(self) -> list[float]:
        """Times of the don't-care events."""
        return [event.t for event in self.run.truth if event.dont_care]

    @property
    def live_times(self) -> list[float]:
        """Boundary times the live segmenter published."""
        return [b.t for b in self.run.boundaries]

    def method(self, name: str) -> MethodScore:
        """The result of the method called ``name``."""
        return next(m for m in self.methods if m.method == name)


# --- the methods -------------------------------------------------------------------------


def default_method() -> str:
    """The name of the segmenter's default method."""
    return methods.DEFAULT


def method_names() -> list[str]:
    """Every segmentation method's name, the default first, then ``paper``."""
    names = [methods.DEFAULT, "paper"]
    return names + [n for n in methods.METHODS if n not in names]


def params_for(name: str) -> SegmenterParams:
    """The :class:`SegmenterParams` that run method ``name``; unknown names list the valid."""
    return methods.get(name).params


def segment(
    specs: Sequence[FeatureSpec], frames: Sequence[FeatureFrame], params: SegmenterParams
) -> Found:
    """Run the streaming segmenter with ``params`` over ``frames`` (as the live service)."""
    result = Segmenter.from_params(list(specs), params).run(list(frames))
    times = [float(b.t) for b in result.boundaries]
    emitted = _known_at(getattr(result, "emitted", None), times, frames)
    marks = [(str(c.feature), float(c.t), str(c.kind)) for c in result.candidates]
    return Found(times, emitted, marks)


def _known_at(
    emitted: Sequence[float] | None, times: Sequence[float], frames: Sequence[FeatureFrame]
) -> list[float]:
    """When each boundary was known: ``emitted``, a boundary only settled by the end of the
    log (reported as infinite or missing) at the last frame's time."""
    end = float(frames[-1].t) if frames else 0.0
    if not emitted:
        return list(times)
    return [float(e) if math.isfinite(e) else end for e in emitted]


def _segmenter_runner(params: SegmenterParams) -> Runner:
    return lambda specs, frames: segment(specs, frames, params)


def _baseline_runner(baseline: Any) -> Runner:
    def run(specs: Sequence[FeatureSpec], frames: Sequence[FeatureFrame]) -> Found:
        out = baseline.run(list(specs), list(frames))
        times = [float(t) for t in (out.times if hasattr(out, "times") else out)]
        return Found(times, _known_at(getattr(out, "emitted", None), times, frames))

    return run


def baseline_registry() -> dict[str, Any]:
    """``BASELINES`` of :mod:`services.demo.evaluation.baselines` (name -> object with ``.run``)."""
    return dict(baselines.BASELINES)


def warm_up() -> threading.Thread:
    """Run every baseline once on a small synthetic log, in a background thread.

    Some baselines compile their numeric core on first use (ClaSS: numba, about 20 s on
    a loaded 2-core machine). Started before the first scenario, the compile overlaps the
    simulation instead of adding to the wall time; the real results are unaffected.
    """

    def body() -> None:
        spec = FeatureSpec(name="warm", unit="m", low=0.0, high=1.0)
        frames = [
            FeatureFrame(robot="r1", t=i / 10, seq=i, values={"warm": 0.2 if i < 300 else 0.8})
            for i in range(600)
        ]
        for name, baseline in baseline_registry().items():
            try:
                baseline.run([spec], frames)
            except Exception as exc:  # a warm-up must never fail the demo; the real run reports
                log.debug("warming up %s failed: %s", name, exc)

    thread = threading.Thread(target=body, name="baseline-warm-up", daemon=True)
    thread.start()
    return thread


def all_methods(names: Sequence[str] | None = None) -> list[Contender]:
    """The methods to compare, in report order: segmentation methods, then baselines.

    ``names`` picks a subset (by name, methods or baselines; unknown names are an error
    listing the valid ones); None: every one.
    """
    default = default_method()
    out = [
        Contender(
            name,
            _segmenter_runner(params_for(name)),
            "default" if name == default else "segmenter method",
        )
        for name in method_names()
    ]
    for name, baseline in baseline_registry().items():
        note = str(getattr(baseline, "rule", "") or "baseline")
        out.append(Contender(name, _baseline_runner(baseline), note, baseline=True))
    if names is None:
        return out
    known = {m.name: m for m in out}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ApprenticeError(
            f"unknown method(s) {', '.join(unknown)}: expected some of {', '.join(known)}"
        )
    return [known[n] for n in names]


# --- scoring -----------------------------------------------------------------------------


def delays(sc: Score, found: Found) -> list[float]:
    """Detection delay of each matched boundary: the time it was emitted minus the change."""
    emitted = dict(zip(found.times, found.emitted, strict=True))
    return [emitted.get(f, f) - t for t, f in sc.matched]


def score_log(
    header: FeatureLogHeader,
    frames: Sequence[FeatureFrame],
    truth: Sequence[TruthEvent],
    margin: float,
    methods: Sequence[Contender],
) -> tuple[list[MethodScore], dict[str, Found]]:
    """Run every method on one log and score it against ``truth``."""
    boundaries = [e.t for e in truth if not e.dont_care]
    dont_care = [e.t for e in truth if e.dont_care]
    scores, found_by = [], {}
    for method in methods:
        found = method.run(list(header.features), list(frames))
        sc = score(boundaries, found.times, margin, dont_care)
        found_by[method.name] = found
        scores.append(
            MethodScore(
                method.name, found.times, sc, method.note, delays(sc, found), method.baseline
            )
        )
    return scores, found_by


def evaluate(
    scenario: Scenario,
    run: TeacherResult,
    log_path: Path,
    *,
    margin: float,
    seed: int,
    wall_seconds: float,
    command: str,
    live_method: str,
    methods: Sequence[Contender] | None = None,
    live_params: SegmenterParams | None = None,
) -> RunReport:
    """Score the written log with every method; check the live method offline == online.

    ``live_params`` are what the live segmenter ran (default: method ``live_method``'s)."""
    log = read_log(log_path)
    frames = list(log.frames)
    live = [b.t for b in run.boundaries]
    warnings = list(run.warnings)
    params = live_params or params_for(live_method)
    if run.summary is not None and run.summary.params != params:
        warnings.append(
            f"the live segmenter reports parameters {run.summary.params} but the demo asked "
            f"for {params}"
        )
    chosen = list(methods) if methods is not None else all_methods()
    if live_method not in [m.name for m in chosen]:
        chosen.insert(0, Contender(live_method, _segmenter_runner(params), "live method"))
    scores, found_by = score_log(log.header, frames, run.truth, margin, chosen)
    offline = found_by[live_method]
    same = len(offline.times) == len(live) and all(
        abs(a - b) < 1e-9 for a, b in zip(offline.times, live, strict=True)
    )
    if not same:
        warnings.append(f"offline boundaries {offline.times} differ from the live ones {live}")
    return RunReport(
        scenario=scenario,
        run=run,
        header=log.header,
        frames=frames,
        offline_times=offline.times,
        online_equals_offline=same,
        methods=scores,
        candidates=offline.candidates,
        margin=margin,
        seed=seed,
        wall_seconds=wall_seconds,
        command=command,
        warnings=warnings,
        live_method=live_method,
    )


def percentile(values: Sequence[float], q: float) -> float | None:
    """The ``q``-th percentile (0..100, nearest rank) of ``values``; None when empty."""
    if not values:
        return None
    ordered = sorted(values)
    rank = max(1, min(len(ordered), math.ceil(q / 100 * len(ordered) - 1e-9)))
    return ordered[rank - 1]


def median(values: Sequence[float]) -> float | None:
    """The median of ``values``; None when empty."""
    return statistics.median(values) if values else None
