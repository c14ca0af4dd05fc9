"""What the skills service decides, without Zenoh: segments in, labels and learning out.

:class:`Labeler` follows one robot's demonstrations. The robot's messages go to a
:class:`~services.skills.recorder.ContextRecorder`; each boundary closes a segment,
which is labeled (:meth:`Repertoire.assign`) once the track covers it; the summary
closes the last one. When the demonstration is complete its track is written to the
store, the demonstration is added to the repertoire (which re-clusters), and the file is
saved. A labeler serves one robot; the service holds one per robot id.

Never from nothing: a segment the track does not cover (:func:`coverage.check_cover`)
gets no label, and a demonstration it does not cover is refused, with the reason
logged and written to ``refused/<id>.json`` in the store, instead of being learned.
Each demonstration is known by its *source* (the id of the segmenter publisher that
published its boundaries, from the samples' source info) and its id; one the store
already holds (learned, labeled as a performance, or refused) is skipped, so a
restarted service replaying the segmenter's history publishes no label twice.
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
from services.skills.coverage import check_cover, read_refusals, write_refusal
from services.skills.recorder import ContextRecorder
from services.skills.repertoire import DemoRecord, Repertoire, SegmentRecord
from services.skills.signature import signature
from services.skills.track import TrackHeader, write_track

log = logging.getLogger("apprentice.skills")

#: Wall seconds a closed segment waits for the track to cover it before it is labeled anyway.
COVER_WAIT = 2.0
#: Wall seconds an ``interrupted`` (provisional) summary waits for the final one that
#: follows if the demonstration resumes (a feature service restarted or back from a stall).
RESUME_WAIT = 30.0


def _provisional(summary: DemoSummary) -> bool:
    """An ``interrupted`` summary: a final one may still replace it (protocol/events.py)."""
    return summary.reason.startswith("interrupted")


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
    source: str = ""
    #: Wall clock (Unix seconds) at the demonstration's start, when known.
    wall_start: float | None = None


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
        self.done: set[tuple[str, str]] = _known(robot, repertoire, store)
        self.learned: list[DemoRecord] = []
        self.refused: list[str] = []
        self._told: set[tuple[str, str]] = set()
        #: Names of demonstrations to label without learning from (performances, issue 19).
        self.performances: set[str] = set()

    def label_only(self, name: str) -> None:
        """Label, but do not learn from, the demonstration that starts as ``name`` (a
        performance the service runs itself)."""
        self.performances.add(name)

    # --- inputs ----------------------------------------------------------------------------

    def on_started(self, event: DemoStarted, wall: float | None = None) -> None:
        """A demonstration began (at Unix time ``wall``, when known): follow it."""
        if event.demo in self.open:
            return
        self.open[event.demo] = _Open(
            event.demo, event.t, [f.name for f in event.features], event.name, event.t
        )
        self.open[event.demo].wall_start = wall

    def on_boundary(self, boundary: Boundary, now: float, source: str = "") -> None:
        """A boundary closes the segment since the previous one (labeled once covered)."""
        demo = self._demo(boundary.demo, boundary.t, source)
        if demo is None or boundary.index < demo.next_index:
            return  # a repeat (history replay), or a demonstration already learned
        demo.pending.append(_Pending(boundary.index, demo.last_t, boundary.t, now))
        demo.last_t, demo.next_index = boundary.t, boundary.index + 1

    def on_ended(self, event: DemoEnded) -> None:
        """The feature service ended a demonstration (the summary still has to come)."""

    def on_summary(
        self, summary: DemoSummary, now: float, source: str = "", wall: float | None = None
    ) -> None:
        """The segmenter's account (sent at Unix time ``wall``): authoritative for learning."""
        demo = self._demo(summary.demo, summary.t_start, source)
        if demo is None:
            return
        if demo.wall_start is None and wall is not None:  # its start was not heard
            demo.wall_start = wall - (summary.t_end - summary.t_start)
        # The summary can overtake the last boundaries (Zenoh orders per key only): label
        # every segment no boundary has closed yet from the summary itself. A provisional
        # summary's last segment is still open (see _settled): not labeled here.
        closed = summary.segments[:-1] if _provisional(summary) else summary.segments
        for segment in closed:
            if segment.index >= demo.next_index:
                demo.pending.append(_Pending(segment.index, segment.t_start, segment.t_end, now))
                demo.next_index, demo.last_t = segment.index + 1, segment.t_end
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
                    label = self._label(demo, p)
                    if label is not None:
                        out.append(label)
                else:
                    keep.append(p)
            demo.pending = keep
            if self._settled(demo, now) and not demo.pending:
                out.extend(self._learn(demo))
        return out

    def _settled(self, demo: _Open, now: float) -> bool:
        """Whether ``demo``'s summary is the one to learn from (faults2, issue 23).

        A final summary is. An ``interrupted`` one is provisional: the segmenter sends it
        when the feature service went away, and a final summary replaces it if the
        demonstration resumes (a stalled or restarted feature service), so it waits up to
        :data:`RESUME_WAIT` s for that. Past it the demonstration is over as it stands: its
        open last segment is labeled too, then it is learned or refused by the coverage
        rule like any other.
        """
        summary = demo.summary
        if summary is None or not _provisional(summary):
            return summary is not None
        if now - demo.summary_since < RESUME_WAIT:
            return False
        for last in summary.segments[-1:]:
            if last.index >= demo.next_index:
                demo.pending.append(_Pending(last.index, last.t_start, last.t_end, now))
                demo.next_index, demo.last_t = last.index + 1, last.t_end
        return True

    # --- work --------------------------------------------------------------------------------

    def _demo(self, demo_id: str, t: float, source: str) -> _Open | None:
        if (source, demo_id) in self.done:
            if self.open.pop(demo_id, None) is not None or (source, demo_id) not in self._told:
                self._told.add((source, demo_id))  # a replay of the history: say so once
                log.info("%s: %s is in the store already: skipped", self.robot, demo_id)
            return None
        found = self.open.get(demo_id)
        if found is None:  # started before we came: follow it from what we have
            found = self.open[demo_id] = _Open(demo_id, t, [], "", t)
        found.source = found.source or source
        return found

    def _label(self, demo: _Open, p: _Pending) -> SegmentLabel | None:
        samples = self.recorder.between(p.t_start, p.t_end)
        gap = check_cover(samples, p.t_start, p.t_end, self.recorder.rate)
        if gap is not None:
            log.warning("%s: %s segment %d not labeled: %s", self.robot, demo.demo, p.index, gap)
            return None
        sig = signature(samples)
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
        """Learn ``demo`` (or keep it as a performance, or refuse it); labels to send again."""
        summary = demo.summary
        assert summary is not None
        del self.open[demo.demo]
        self.done.add((demo.source, demo.demo))
        learn = self.learn and demo.name not in self.performances
        folder = "tracks" if learn else "performances"
        wanted = f"{self.robot}-{demo.name or demo.demo}"
        record_id = self.repertoire.unique_demo_id(wanted) if learn else wanted
        samples = self.recorder.between(summary.t_start, summary.t_end)
        gap = check_cover(samples, summary.t_start, summary.t_end, self.recorder.rate)
        if gap is not None:
            self._refuse(demo, record_id, gap, len(samples))
            return []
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
            wall_start=demo.wall_start,
            sim_start=summary.t_start,
        )
        write_track(self.store / track_rel, header, samples)
        record = DemoRecord(
            record_id, self.robot, demo.demo, world, segments, demo.name, demo.salient, track_rel
        )
        record.source = demo.source
        if not learn:
            self._keep_performance(demo, record, folder)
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
        """The live labels the re-clustering changed (behavior or name), as they are now."""
        names = {b.id: b.name for b in self.repertoire.behaviors}
        out = []
        for seg in record.segments:
            live = demo.labels.get(seg.index)
            name = names.get(seg.behavior, seg.behavior)
            if live is not None and (live.behavior, live.name) != (seg.behavior, name):
                out.append(
                    msgspec.structs.replace(live, behavior=seg.behavior, name=name, new=False)
                )
        return out

    def _refuse(self, demo: _Open, record_id: str, gap: str, samples: int) -> None:
        summary = demo.summary
        assert summary is not None
        reason = (
            f"{gap}: the context track does not cover the demonstration "
            f"({summary.t_start:.1f}-{summary.t_end:.1f} s, {len(summary.segments)} segments, "
            f"{samples} samples), so it is not learned; was the skills service running "
            "(and hearing the robot) for all of it?"
        )
        path = write_refusal(
            self.store / "refused",
            record_id,
            reason,
            robot=self.robot,
            demo=demo.demo,
            source=demo.source,
            t_start=summary.t_start,
            t_end=summary.t_end,
        )
        self.refused.append(record_id)
        log.warning("%s: refused %s: %s (%s)", self.robot, demo.demo, reason, path)

    def _keep_performance(self, demo: _Open, record: DemoRecord, folder: str) -> None:
        for seg in record.segments:
            label = demo.labels.get(seg.index)
            if label is not None:
                seg.behavior, seg.name = label.behavior, label.name
            else:
                where = self.repertoire.assign(seg.signature)
                seg.behavior, seg.name = where.behavior, where.name
        path = self.store / folder / f"{record.id}.json"
        path.write_bytes(msgspec.json.format(msgspec.json.encode(record), indent=2))
        self.learned.append(record)
        log.info("%s: performance %s labeled (%s)", self.robot, record.id, path)


def _known(robot: str, repertoire: Repertoire, store: Path) -> set[tuple[str, str]]:
    """``(source, demo)`` of every demonstration of ``robot`` the store already holds."""
    known = {(d.source, d.demo) for d in repertoire.data.demos if d.robot == robot and d.source}
    for body in read_refusals(store / "refused"):
        if body.get("robot") == robot and body.get("source"):
            known.add((str(body["source"]), str(body.get("demo"))))
    for path in sorted((store / "performances").glob("*.json")):
        try:
            record = msgspec.json.decode(path.read_bytes(), type=DemoRecord)
        except (OSError, msgspec.DecodeError, msgspec.ValidationError):
            continue
        if record.robot == robot and record.source:
            known.add((record.source, record.demo))
    return known
