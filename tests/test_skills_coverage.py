"""Never learn from nothing: tracks that miss a demonstration are refused, restarts repeat nothing.

Pure: a :class:`Labeler` fed boundaries and summaries by hand, its recorder's samples
set directly (what the robot's messages would have made).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_skills_labels import samples

from protocol.messages import Boundary, DemoStarted, DemoSummary, Segment
from services.skills.coverage import check_cover
from services.skills.labeler import Labeler
from services.skills.repertoire import Repertoire
from services.skills.track import TrackSample, read_track

RATE = 10.0


def test_cover_needs_samples_over_the_whole_stretch() -> None:
    full = samples(100)  # 0.0 .. 9.9 s
    assert check_cover(full, 0.0, 9.9, RATE) is None
    assert check_cover([], 0.0, 9.9, RATE) == "no context samples between 0.0 and 9.9 s"
    late = check_cover(full[40:], 0.0, 9.9, RATE)
    assert late is not None and "starts at 4.0 s, 4.0 s after 0.0 s" in late
    early = check_cover(full[:50], 0.0, 9.9, RATE)
    assert early is not None and "ends at 4.9 s" in early
    gap = check_cover(full[:30] + full[60:], 0.0, 9.9, RATE)
    assert gap is not None and "gap of 3.1 s after 2.9 s" in gap
    # Every other tick lost: no gap is long, but the gaps add up to half of it.
    sparse = check_cover(full[::3], 0.0, 9.9, RATE)
    assert sparse is not None and "misses" in sparse
    # A lost tick here and there is no hole.
    assert check_cover([s for i, s in enumerate(full) if i % 7], 0.0, 9.9, RATE) is None


def _summary(demo: str = "demo-1") -> DemoSummary:
    cuts = [(0.0, 4.0), (4.0, 8.0), (8.0, 11.9)]
    segments = [Segment(i + 1, a, b) for i, (a, b) in enumerate(cuts)]
    bounds = [
        Boundary(
            robot="r1", demo=demo, index=i + 1, t=b, features=[], candidates=[], score=1.0, quorum=1
        )
        for i, (_, b) in enumerate(cuts)
    ]
    return DemoSummary(
        robot="r1", demo=demo, t_start=0.0, t_end=11.9, boundaries=bounds[:-1], segments=segments
    )


def _track() -> list[TrackSample]:
    return (
        samples(40, left=0.5, right=0.5)
        + samples(40, right=0.6, t0=4.0)
        + samples(40, boxes={"object.red.1": 3.0}, box_rate=-0.5, t0=8.0)
    )


def _teach(labeler: Labeler, track: list[TrackSample], source: str) -> list[str]:
    """Feed one demonstration (its track, boundaries, summary); the labels' demo:index."""
    labeler.recorder.samples.extend(track)
    if track:
        labeler.recorder._last_t = track[-1].t
    start = DemoStarted(robot="r1", demo="demo-1", t=0.0, rate=RATE, features=[])
    labeler.on_started(start, wall=1.8e9)
    summary = _summary()
    for boundary in summary.boundaries:
        labeler.on_boundary(boundary, 0.0, source)
    labeler.on_summary(summary, 0.0, source, wall=1.8e9 + 12.0)
    return [f"{label.demo}:{label.index}" for label in labeler.poll(100.0)]


def _labeler(store: Path) -> Labeler:
    rep = Repertoire.load(store / "repertoire.json")
    rep.path = store / "repertoire.json"
    return Labeler("r1", rep, store, RATE)


def test_a_demonstration_without_a_track_is_refused_and_labeled_nowhere(tmp_path: Path) -> None:
    labeler = _labeler(tmp_path)
    assert _teach(labeler, [], "aa") == []
    assert not (tmp_path / "repertoire.json").exists()
    (refusal,) = [json.loads(p.read_text()) for p in (tmp_path / "refused").glob("*.json")]
    assert refusal["demo"] == "demo-1" and refusal["source"] == "aa"
    assert "no context samples between 0.0 and 11.9 s" in refusal["reason"]
    assert "not learned" in refusal["reason"]
    # Restarted, it knows it refused that one already: nothing again.
    assert _teach(_labeler(tmp_path), [], "aa") == []
    assert len(list((tmp_path / "refused").glob("*.json"))) == 1


def test_a_partial_track_labels_only_what_it_covers_and_is_not_learned(tmp_path: Path) -> None:
    labeler = _labeler(tmp_path)
    labels = _teach(labeler, _track()[55:], "aa")  # the service came at 5.5 s
    assert labels == ["demo-1:3"]
    assert labeler.refused == ["r1-demo-1"] and not labeler.learned
    assert Repertoire.load(tmp_path / "repertoire.json").data.demos == []


def test_a_restart_publishes_each_label_once(tmp_path: Path) -> None:
    first = _labeler(tmp_path)
    assert _teach(first, _track(), "aa") == ["demo-1:1", "demo-1:2", "demo-1:3"]
    (record,) = Repertoire.load(tmp_path / "repertoire.json").data.demos
    assert record.source == "aa" and len(record.segments) == 3
    header = read_track(tmp_path / record.track).header
    assert header.wall_start == pytest.approx(1.8e9) and header.sim_start == 0.0
    # The restarted service hears the same segmenter's history again: no label, no relearning.
    again = _labeler(tmp_path)
    assert _teach(again, _track(), "aa") == []
    assert len(Repertoire.load(tmp_path / "repertoire.json").data.demos) == 1
    # A new run's demo-1 (another segmenter session) is a new demonstration.
    assert len(_teach(_labeler(tmp_path), _track(), "bb")) == 3
    assert len(Repertoire.load(tmp_path / "repertoire.json").data.demos) == 2


def test_labels_the_reclustering_changed_are_sent_again_once(tmp_path: Path) -> None:
    labeler = _labeler(tmp_path)
    _teach(labeler, _track(), "aa")
    # A second demonstration like the first: its live labels are the behaviors' own.
    again = _labeler(tmp_path)
    labels = _teach(again, _track(), "bb")
    assert labels[:3] == ["demo-1:1", "demo-1:2", "demo-1:3"]
    assert len(labels) == len(set(labels[3:])) + 3  # updates only, each once
    # A performance (label only) is labeled, never learned.
    perform = _labeler(tmp_path)
    perform.label_only("")
    assert len(_teach(perform, _track(), "cc")) == 3
    assert len(Repertoire.load(tmp_path / "repertoire.json").data.demos) == 2
    assert list((tmp_path / "performances").glob("*.json"))
