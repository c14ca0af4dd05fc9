"""What the skills service decides, without Zenoh: segments in, labels and learning out.

:class:`Labeler` follows one robot's demonstrations. The robot's messages go to a
:class:`~services.skills.recorder.ContextRecorder`; each boundary closes a segment,
which is labeled (:meth:`Repertoire.assign`) once the track covers it; the summary
closes the last one. When the demonstration is complete its track is written to the
store, the demonstration is added to the repertoire (which re-clusters), and the file is
saved. A labeler serves one robot; the service holds one per robot id.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import msgspec

from protocol.messages import (
    Boundary,
    DemoEnded,
    DemoStarted,
    DemoSummary,
    SegmentLabel,
)
from services.skills.recorder import ContextRecorder
from services.skills.repertoire import DemoRecord, Repertoire, SegmentRecord
from services.skills.signature import signature
from services.skills.track import TrackHeader, write_track

log = logging.getLogger("apprentice.skills")

#: Wall seconds a closed segment waits for the track to cover it before it is labeled anyway.
COVER_WAIT = 2.0


@dataclass
class _Pending:
    index: int
    t_start: float
    t_end: float
    since: float


@dataclass
class _Open:
    """A demonstration being followed."""

    demo: str
    t_start: float
    salient: list[str]
    name: str = ""
    last_t: float = 0.0
    next_index: int = 1
    pending: list[_Pending] = field(default_factory=list)
    labels: dict[int, SegmentLabel] = field(default_factory=dict)
    summary: DemoSummary | None = None
    summary_since: float = 0.0


class Labeler:
    """Labels one robot's segments online and learns from each finished demonstration."""

    def __init__(
        self,
        robot: str,
        repertoire: Repertoire,
        store: Path,
        rate: float = 10.0,
        *,
        learn: bool = True,
    ) -> None:
        self.learn = learn  # False: label only (a performance), keep the repertoire as it is
        self.robot = robot
        self.repertoire = repertoire
        self.store = store
        self.recorder = ContextRecorder(rate=rate)
        self.open: dict[str, _Open] = {}
        self.done: set[str] = set()
        self.learned: list[DemoRecord] = []
        #: Names of demonstrations to label without learning from (performances, issue 19).
        self.performances: set[str] = set()

    def label_only(self, name: str) -> None:
        """Label, but do not learn from, the demonstration that starts as ``name`` (a
        performance the service runs itself)."""
        self.performances.add(name)

    # --- inputs ----------------------------------------------------------------------------

    def on_started(self, event: DemoStarted) -> None:
        """A demonstration began: follow it."""
        if event.demo in self.open or event.demo in self.done:
            return
        self.open[event.demo] = _Open(
            event.demo, event.t, [f.name for f in event.features], event.name, event.t
        )

    def on_boundary(self, boundary: Boundary, now: float) -> None:
        """A boundary closes the segment since the previous one (labeled once covered)."""
        demo = self._demo(boundary.demo, boundary.t)
        if demo is None or boundary.index < demo.next_index:
            return  # a repeat (history replay), or a demonstration already learned
        demo.pending.append(_Pending(boundary.index, demo.last_t, boundary.t, now))
        demo.last_t, demo.next_index = boundary.t, boundary.index + 1

    def on_ended(self, event: DemoEnded) -> None:
        """The feature service ended a demonstration (the summary still has to come)."""

    def on_summary(self, summary: DemoSummary, now: float) -> None:
        """The segmenter's account: its segments are authoritative for learning."""
        demo = self._demo(summary.demo, summary.t_start)
        if demo is None:
            return
        # The summary can overtake the last boundaries (Zenoh orders per key only): label
        # every segment no boundary has closed yet from the summary itself.
        for segment in summary.segments:
            if segment.index >= demo.next_index:
                demo.pending.append(_Pending(segment.index, segment.t_start, segment.t_end, now))
                demo.next_index = segment.index + 1
        demo.summary, demo.summary_since = summary, now

    def poll(self, now: float) -> list[SegmentLabel]:
        """Label every closed segment the track now covers; learn finished demonstrations."""
        out: list[SegmentLabel] = []
        latest = self.recorder.latest_t
        for demo in list(self.open.values()):
            keep: list[_Pending] = []
            for p in demo.pending:
                covered = latest is not None and latest >= p.t_end - 1e-6
                if covered or now - p.since >= COVER_WAIT:
                    out.append(self._label(demo, p))
                else:
                    keep.append(p)
            demo.pending = keep
            if demo.summary is not None and not demo.pending:
                out.extend(self._learn(demo))
        return out

    # --- work --------------------------------------------------------------------------------

    def _demo(self, demo_id: str, t: float) -> _Open | None:
        if demo_id in self.done:
            return None
        found = self.open.get(demo_id)
        if found is None:  # started before we came: follow it from what we have
            found = self.open[demo_id] = _Open(demo_id, t, [], "", t)
        return found

    def _label(self, demo: _Open, p: _Pending) -> SegmentLabel:
        sig = signature(self.recorder.between(p.t_start, p.t_end))
        where = self.repertoire.assign(sig)
        label = SegmentLabel(
            robot=self.robot,
            demo=demo.demo,
            index=p.index,
            t_start=p.t_start,
            t_end=p.t_end,
            behavior=where.behavior,
            name=where.name,
            distance=where.distance,
            new=where.new,
            signature=dict(sig.values),
        )
        demo.labels[p.index] = label
        log.info(
            "%s: %s segment %d (%.1f-%.1f s): %s [%s]%s",
            self.robot,
            demo.demo,
            p.index,
            p.t_start,
            p.t_end,
            where.name,
            where.behavior,
            " (new)" if where.new else "",
        )
        return label

    def _learn(self, demo: _Open) -> list[SegmentLabel]:
        summary = demo.summary
        assert summary is not None
        del self.open[demo.demo]
        self.done.add(demo.demo)
        learn = self.learn and demo.name not in self.performances
        folder = "tracks" if learn else "performances"
        wanted = f"{self.robot}-{demo.name or demo.demo}"
        record_id = self.repertoire.unique_demo_id(wanted) if learn else wanted
        samples = self.recorder.between(summary.t_start, summary.t_end)
        closing = {
            b.index: sorted({f"{c.feature}:{c.kind}" for c in b.candidates})
            for b in summary.boundaries
        }
        segments = [
            SegmentRecord(
                s.index,
                s.t_start,
                s.t_end,
                signature(self.recorder.between(s.t_start, s.t_end)),
                ended_by=closing.get(s.index, []),
            )
            for s in summary.segments
        ]
        track_rel = f"{folder}/{record_id}.track.jsonl"
        world = self.recorder.world.world if self.recorder.world else ""
        header = TrackHeader(
            robot=self.robot,
            demo=demo.demo,
            world=world,
            rate=self.recorder.rate,
            specs=self.recorder.specs,
            salient=demo.salient,
            name=demo.name,
        )
        write_track(self.store / track_rel, header, samples)
        record = DemoRecord(
            record_id, self.robot, demo.demo, world, segments, demo.name, demo.salient, track_rel
        )
        if not learn:
            for seg in record.segments:
                label = demo.labels.get(seg.index)
                if label is not None:
                    seg.behavior, seg.name = label.behavior, label.name
                else:
                    where = self.repertoire.assign(seg.signature)
                    seg.behavior, seg.name = where.behavior, where.name
            path = self.store / folder / f"{record_id}.json"
            path.write_bytes(msgspec.json.format(msgspec.json.encode(record), indent=2))
            self.learned.append(record)
            log.info("%s: performance %s labeled (%s)", self.robot, record_id, path)
            return []
        self.repertoire.add_demo(record)
        path = self.repertoire.save()
        self.learned.append(record)
        log.info(
            "%s: learned %s (%d segments, %d samples): the repertoire has %d behaviors (%s)",
            self.robot,
            record_id,
            len(segments),
            len(samples),
            len(self.repertoire.behaviors),
            path,
        )
        return self._relabeled(demo, record)

    def _relabeled(self, demo: _Open, record: DemoRecord) -> list[SegmentLabel]:
        """The labels published live that learning changed (re-clustering can move a
        segment to another behavior, or rename its behavior): published again, so every
        view shows what the repertoire now holds (issue 19)."""
        again: list[SegmentLabel] = []
        names = {b.id: b.name for b in self.repertoire.behaviors}
        for seg in record.segments:
            live = demo.labels.get(seg.index)
            name = names.get(seg.behavior)
            if live is None or name is None or (live.behavior, live.name) == (seg.behavior, name):
                continue
            again.append(msgspec.structs.replace(live, behavior=seg.behavior, name=name, new=False))
        return again
