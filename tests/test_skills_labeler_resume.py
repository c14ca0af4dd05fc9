"""An ``interrupted`` summary is provisional for the skills labeler (issue 23).

Pure, like tests/test_skills_coverage.py: the segmenter publishes an interrupted
summary when the feature service goes away, and a final one if the demonstration
resumes. The labeler learns from the final one; one that never comes leaves the
interrupted summary to be learned (or refused) after ``RESUME_WAIT``.
"""

from __future__ import annotations

from pathlib import Path

import msgspec
from test_skills_coverage import _labeler, _summary, _track

from protocol.messages import DemoStarted, DemoSummary, Segment, SegmentLabel
from services.skills.labeler import RESUME_WAIT, Labeler
from services.skills.repertoire import Repertoire

RATE = 10.0


def _interrupted() -> DemoSummary:
    """What the segmenter saw at 9.5 s when the feature service went away: boundaries 1
    and 2 certain, segment 3 still open."""
    final = _summary()
    return msgspec.structs.replace(
        final,
        t_end=9.5,
        segments=[*final.segments[:2], Segment(3, 8.0, 9.5)],
        reason="interrupted: the feature service went away (its liveliness token is gone)",
    )


def _open(labeler: Labeler, covered: bool) -> None:
    if covered:
        track = _track()
        labeler.recorder.samples.extend(track)
        labeler.recorder._last_t = track[-1].t
    labeler.on_started(DemoStarted(robot="r1", demo="demo-1", t=0.0, rate=RATE, features=[]))
    for boundary in _summary().boundaries:
        labeler.on_boundary(boundary, 0.0, "aa")


def _spans(labels: list[SegmentLabel]) -> list[tuple[int, float]]:
    return [(label.index, label.t_end) for label in labels]


def test_the_final_summary_replaces_the_interrupted_one(tmp_path: Path) -> None:
    labeler = _labeler(tmp_path)
    _open(labeler, covered=True)
    labeler.on_summary(_interrupted(), 1.0, "aa")
    # Segments closed by a boundary are labeled; the open one and the learning wait.
    assert _spans(labeler.poll(1.1)) == [(1, 4.0), (2, 8.0)]
    assert labeler.poll(1.0 + RESUME_WAIT - 0.1) == []
    assert not labeler.learned and "demo-1" in labeler.open
    labeler.on_summary(_summary(), 20.0, "aa")  # resumed: the final summary
    assert _spans(labeler.poll(20.1)) == [(3, 11.9)]
    (record,) = Repertoire.load(tmp_path / "repertoire.json").data.demos
    assert [(s.index, s.t_end) for s in record.segments] == [(1, 4.0), (2, 8.0), (3, 11.9)]
    assert labeler.poll(100.0) == [] and labeler.open == {}


def test_an_interrupted_demonstration_that_never_resumes_is_learned_as_it_stands(
    tmp_path: Path,
) -> None:
    labeler = _labeler(tmp_path)
    _open(labeler, covered=True)
    labeler.on_summary(_interrupted(), 1.0, "aa")
    labeler.poll(1.1)
    assert labeler.poll(1.0 + RESUME_WAIT) == []  # the open segment is closed now ...
    assert _spans(labeler.poll(1.1 + RESUME_WAIT)) == [(3, 9.5)]  # ... labeled, learned
    (record,) = Repertoire.load(tmp_path / "repertoire.json").data.demos
    assert [(s.index, s.t_end) for s in record.segments] == [(1, 4.0), (2, 8.0), (3, 9.5)]


def test_an_interrupted_demonstration_without_a_track_is_refused_only_after_the_wait(
    tmp_path: Path,
) -> None:
    labeler = _labeler(tmp_path)
    _open(labeler, covered=False)
    labeler.on_summary(_interrupted(), 1.0, "aa")
    labeler.poll(1.0 + RESUME_WAIT / 2)
    assert labeler.refused == [] and not (tmp_path / "refused").exists()
    labeler.poll(1.0 + RESUME_WAIT)
    labeler.poll(1.0 + RESUME_WAIT + 10.0)  # the open segment's COVER_WAIT
    assert labeler.refused == ["r1-demo-1"]
