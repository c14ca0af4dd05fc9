"""What the mirror draws of the segmentation: markers on the series, boundary squares,
the demonstration's events, and each segment's behavior label (issue 19).

A mixin of :class:`services.mirror.scene.RobotScene` (the scene's state is declared on
:class:`SceneState`). A label goes three places: the events log at the segment's end, a
``labels`` text log at its start (so the timeline shows each behavior where it began),
and beside the boundary square that closed the segment on the map. A rename, or a
segment labeled again, redraws the squares once and logs one line.
"""

from __future__ import annotations

import logging
from collections import Counter
from dataclasses import dataclass

import rerun as rr

from protocol.bus import Throttle
from protocol.labelbook import LabelBook, Shown
from protocol.messages import (
    BehaviorRenamed,
    Boundary,
    Candidate,
    DemoEnded,
    DemoStarted,
    DemoSummary,
    FeatureSpec,
    SegmentLabel,
)
from services.mirror.history import PoseHistory, SeriesHistory
from services.mirror.paths import TIMELINE, RobotPaths
from services.mirror.squares import BoundarySquares

log = logging.getLogger("apprentice.mirror")

#: How far (s) a marker may sit from the nearest valid feature value it is drawn at.
VALUE_GAP = 1.0
#: Markers waiting for the frames of their time, at most (the oldest give way first).
MAX_WAITING_MARKS = 1000
#: Demonstration ids remembered per robot (for duplicate starts and frame counts).
MAX_DEMO_IDS = 256
#: Segments a summary's line in the event log lists at most.
SUMMARY_SEGMENTS = 50


def _bump(counts: dict[str | None, int], key: str | None) -> None:
    """Count ``key``, forgetting the oldest key past :data:`MAX_DEMO_IDS`."""
    counts[key] = counts.pop(key, 0) + 1  # the newest last
    if len(counts) > MAX_DEMO_IDS:
        del counts[next(iter(counts))]


@dataclass(frozen=True)
class _SeriesMark:
    """A marker waiting for the feature values around its time (``feature`` None: every one)."""

    t: float
    feature: str | None
    boundary: bool


class SceneState:
    """What the segmentation drawing reads and keeps of its scene (set by the scene)."""

    rec: rr.RecordingStream
    robot: str
    paths: RobotPaths
    features: dict[str, FeatureSpec | None]
    layout_changed: bool
    counts: Counter[str]
    labels: LabelBook
    #: Sim time the current demonstration began: the map's path is drawn from then on.
    path_from: float | None
    _warn: Throttle
    _poses: PoseHistory
    _series: dict[str, SeriesHistory]
    _series_marks: list[_SeriesMark]
    _last_frame_t: float | None
    _squares: BoundarySquares
    _demos_started: dict[str | None, int]
    _frames: dict[str | None, int]

    def _at(self, t: float) -> None:
        self.rec.set_time(TIMELINE, duration=t)

    def _event(self, t: float, text: str, level: str = "INFO") -> None:
        self._at(t)
        self.rec.log(self.paths.events, rr.TextLog(text, level=level))

    def _announce(self, specs: list[FeatureSpec]) -> None:
        raise NotImplementedError  # the scene's

    def _known_feature(self, name: str) -> bool:
        raise NotImplementedError  # the scene's


class Segmentation(SceneState):
    """Markers, squares, lifecycle events and labels of one robot's demonstrations."""

    def _draw_series_marks(self, *, final: bool) -> None:
        """Draw markers whose time the frames have reached (or all of them, when final).

        Each subscription has its own callback thread, so a candidate or boundary can be
        drawn before the frames of its time: its marker waits for them.
        """
        waiting: list[_SeriesMark] = []
        for mark in self._series_marks:
            if not final and (self._last_frame_t is None or self._last_frame_t < mark.t):
                waiting.append(mark)
                continue
            names = list(self.features) if mark.feature is None else [mark.feature]
            for name in names:
                series = self._series.get(name)  # None: given way to another since
                value = None if series is None else series.nearest(mark.t, VALUE_GAP)
                if value is None:
                    log.debug("no value of %s near t=%.2f: marker not drawn", name, mark.t)
                    continue
                entity = (
                    self.paths.boundary_marks(name)
                    if mark.boundary
                    else self.paths.candidates(name)
                )
                self._at(mark.t)
                self.rec.log(entity, rr.Scalars(value))
        self._series_marks = waiting

    # --- segmenter ---------------------------------------------------------------------------

    def on_candidate(self, candidate: Candidate) -> None:
        """A marker on the candidate's feature series at the value it had then."""
        self.counts["candidates"] += 1
        if not self._known_feature(candidate.feature):
            return
        self._mark(_SeriesMark(candidate.t, candidate.feature, boundary=False))

    def _mark(self, mark: _SeriesMark) -> None:
        """Keep ``mark`` until the frames of its time arrive (at most
        :data:`MAX_WAITING_MARKS` wait: one far in the future must not pile up)."""
        if len(self._series_marks) >= MAX_WAITING_MARKS:
            del self._series_marks[0]
            self._warn.warn(
                f"marks/{self.robot}",
                f"robot {self.robot}: {MAX_WAITING_MARKS} markers wait for frames of their "
                "time; the oldest is dropped",
            )
        self._series_marks.append(mark)
        self._draw_series_marks(final=False)

    def on_boundary(self, boundary: Boundary, *, place: bool = True) -> None:
        """Log the event, mark every feature series, and draw the square once placed
        (``place`` False: the caller places the squares once, after several)."""
        if not self._squares.add(boundary):
            return
        b = boundary
        self._event(
            b.t,
            f"boundary {b.index} of demo {b.demo} at t={b.t:.2f} s: "
            f"{', '.join(b.features) or 'no features'} (quorum {b.quorum}, score {b.score:.2f})",
        )
        log.info(
            "boundary %d of demo %s of robot %s at t=%.2f s (%s)",
            b.index,
            b.demo,
            self.robot,
            b.t,
            ", ".join(b.features),
        )
        self.counts["boundaries"] += 1
        self._mark(_SeriesMark(b.t, None, boundary=True))
        if place:
            self._squares.place(self._poses, final=False)

    # --- demonstration lifecycle -------------------------------------------------------------

    def on_demo_started(self, started: DemoStarted) -> None:
        """Note the demonstration, its features and ranges; clear the previous squares."""
        self.counts["demo events"] += 1
        if started.demo in self._demos_started:
            return  # the same announcement from history and live
        _bump(self._demos_started, started.demo)
        self._announce(list(started.features))
        self._at(started.t)
        self.rec.log(self.paths.boundaries, rr.Clear(recursive=False))
        # The map draws this demonstration's path only (a blueprint bound, see blueprint.py).
        if self.path_from is None or started.t > self.path_from:
            self.path_from, self.layout_changed = started.t, True
        name = f" ({started.name})" if started.name else ""
        self._event(
            started.t,
            f"demo {started.demo}{name} started at t={started.t:.2f} s: "
            f"{', '.join(s.name for s in started.features)} at {started.rate:g} Hz",
        )
        log.info("demo %s of robot %s started at t=%.2f s", started.demo, self.robot, started.t)

    def on_demo_ended(self, ended: DemoEnded) -> None:
        """Log the end of a demonstration (its last boundaries may still follow)."""
        self.counts["demo events"] += 1
        count = self._squares.count(ended.demo)
        self._event(
            ended.t,
            f"demo {ended.demo} ended at t={ended.t:.2f} s after {ended.frames} frames, "
            f"{count} boundaries so far" + (f"; log {ended.log}" if ended.log else ""),
        )
        log.info(
            "demo %s of robot %s ended at t=%.2f s after %d frames "
            "(mirrored %d frames and %d boundaries so far)",
            ended.demo,
            self.robot,
            ended.t,
            ended.frames,
            self._frames.get(ended.demo, 0),
            count,
        )

    def on_demo_summary(self, summary: DemoSummary) -> None:
        """Log the segmentation of a finished demonstration, segment by segment."""
        self.counts["demo events"] += 1
        for boundary in summary.boundaries:  # a late mirror may have missed some live
            self.on_boundary(boundary, place=False)
        self._squares.place(self._poses, final=False)
        segments = "; ".join(
            f"{s.index} [{s.t_start:.1f}-{s.t_end:.1f} s]"
            + (f" {', '.join(s.features)}" if s.features else "")
            for s in summary.segments[:SUMMARY_SEGMENTS]
        )
        if len(summary.segments) > SUMMARY_SEGMENTS:
            segments += f"; ... ({len(summary.segments) - SUMMARY_SEGMENTS} more)"
        # An interrupted summary is provisional: the recording cannot take it back, so it
        # says so, and the final summary (if the demonstration resumes) follows it.
        provisional = summary.reason.startswith("interrupted")
        self._event(
            summary.t_end,
            f"demo {summary.demo} "
            + ("interrupted, segmented so far (may resume)" if provisional else "segmented")
            + f": {len(summary.boundaries)} boundaries, {len(summary.segments)} segments: "
            + segments,
            "WARN" if provisional else "INFO",
        )

    # --- skills service ----------------------------------------------------------------------

    def on_label(self, message: SegmentLabel | BehaviorRenamed) -> None:
        """A segment's behavior, or a rename: drawn where it changed what is shown, once."""
        self.counts["labels"] += 1
        shown = self.labels.add(message)
        for change in shown:
            self._draw_label(change)
        if isinstance(message, BehaviorRenamed) and shown:
            t = max(s.label.t_end for s in shown)
            was = f" (was {message.old})" if message.old else ""
            self._event(t, f"behavior {message.behavior} renamed {message.name}{was}")

    def _draw_label(self, shown: Shown) -> None:
        label = shown.label
        self._squares.set_label(label.demo, label.index, shown.name)
        if not shown.first:
            return  # the timeline keeps the name it had then; the squares show the new one
        new = ", new behavior" if label.new else ""
        self._at(label.t_start)
        self.rec.log(
            self.paths.labels,
            rr.TextLog(f"segment {label.index}: {shown.name} [{label.behavior}{new}]"),
        )
        self._event(
            label.t_end,
            f"segment {label.index} of demo {label.demo} "
            f"({label.t_start:.1f}-{label.t_end:.1f} s): {shown.name} [{label.behavior}{new}]",
        )
