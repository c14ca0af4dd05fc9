"""Demonstration bookkeeping of the segmenter service, one :class:`RobotTracker` per robot.

Turns the feature service's messages (``DemoStarted``, ``FeatureFrame``, ``DemoEnded``,
``FeatureSpecs``) into calls on one core :class:`~services.segmenter.core.Segmenter` per
demonstration, and hands every candidate, boundary and summary to an :class:`Outbox`.
No Zenoh here: the service feeds it decoded messages and a monotonic wall clock.

Bad input, each handled with one (throttled) warning, never an exception:

- a frame whose time is not after the previous frame of its demonstration: dropped
  (``duplicate`` when the time is equal, ``out of order`` when it is earlier);
- a frame naming a feature that the demonstration's spec does not announce: the unknown
  values are dropped, the announced ones are kept (they are still valid measurements);
  a feature of the spec missing from a frame counts as "no valid data", as ``None`` does;
- a frame the core still refuses: dropped;
- the first frames of a demonstration missing (the subscription can lose history that a
  live frame overtook): fetched again from the feature service's cache before any
  boundary of it goes out, so the numbering stays that of a complete run;
- frames of a demonstration whose ``DemoStarted`` has not arrived (history delivered out
  of order): held until it arrives; after ``start_grace`` it (and its ``DemoEnded``) is
  looked up in the feature service's cache, else the latest ``FeatureSpecs`` naming that
  demonstration stands in for it, else the frames are dropped;
- no frame of an open demonstration for ``idle_timeout`` wall seconds: finished,
  summary published, logged as timed out;
- the feature service restarted mid-demonstration (its frame ``seq`` went back), or frames
  of another demonstration (or of none) arrive while one is open and its ``DemoEnded``
  does not follow within ``end_grace``: the open one is finished as interrupted;
- frames or events of a demonstration that already finished: dropped.
"""

from __future__ import annotations

import logging
from collections import Counter, OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field

import msgspec

from protocol.errors import ApprenticeError
from protocol.messages import (
    Boundary,
    DemoEnded,
    DemoStarted,
    DemoSummary,
    FeatureFrame,
    FeatureSpec,
    FeatureSpecs,
    SegmenterParams,
)
from services.segmenter.bookkeeping import History, Outbox, Throttle, TrackerSettings
from services.segmenter.core import (
    BoundaryPoint,
    Segmenter,
    Update,
    boundary_message,
    candidate_message,
    segments_of,
)

log = logging.getLogger("apprentice.segmenter")

#: How many times a tracker asks for the cached frames a subscription missed.
HISTORY_ATTEMPTS = 3
#: How many finished demonstration ids a tracker remembers, to drop their late frames.
FINISHED_MEMORY = 4096
#: How many starts of already-finished ids are kept in case the feature service restarted.
STASHED_STARTS = 16


@dataclass
class _Demo:
    """One demonstration of one robot, from its first message to its summary."""

    demo: str
    seen_wall: float
    started: DemoStarted | None = None
    segmenter: Segmenter | None = None
    names: frozenset[str] = frozenset()
    pending: list[FeatureFrame] = field(default_factory=list)
    points: list[BoundaryPoint] = field(default_factory=list)
    boundaries: list[Boundary] = field(default_factory=list)
    received: int = 0
    pushed: int = 0
    first_t: float | None = None
    last_t: float | None = None
    last_frame_wall: float = 0.0
    ended: DemoEnded | None = None
    ended_wall: float = 0.0
    over_wall: float | None = None  # when this robot's frames moved on to something else
    dropped: Counter[str] = field(default_factory=Counter)


class RobotTracker:
    """Every demonstration of one robot: which are open, their segmenters, their output."""

    def __init__(
        self,
        robot: str,
        settings: TrackerSettings,
        outbox: Outbox,
        throttle: Throttle,
        history: History | None = None,
    ) -> None:
        self.robot = robot
        self._history = history
        self.settings = settings
        self._outbox = outbox
        self._throttle = throttle
        self._demos: dict[str, _Demo] = {}
        self._finished: OrderedDict[str, str] = OrderedDict()
        self._specs: FeatureSpecs | None = None
        self._stashed: dict[str, DemoStarted] = {}
        self._last_seq: int | None = None

    @property
    def open_demos(self) -> list[str]:
        """Ids of the demonstrations seen and not finished yet."""
        return list(self._demos)

    def finished_reason(self, demo: str) -> str | None:
        """Why ``demo`` finished (``ended``, ``timed out`` ...), or None if it has not."""
        return self._finished.get(demo)

    # --- input -----------------------------------------------------------------------------

    def on_specs(self, specs: FeatureSpecs, now: float) -> None:
        """Remember the latest announcement (stands in for a lost ``DemoStarted``)."""
        self._specs = specs

    def on_started(self, event: DemoStarted, now: float) -> None:
        """Open ``event.demo`` with a fresh core segmenter and feed it the frames held so far."""
        if event.demo in self._finished:
            # Either history delivered twice, or a restarted feature service reusing the id:
            # keep it aside until frames show which (see on_frame).
            self._stashed[event.demo] = event
            while len(self._stashed) > STASHED_STARTS:
                self._stashed.pop(next(iter(self._stashed)))
            log.debug(
                "%s: DemoStarted of finished demonstration %s set aside", self.robot, event.demo
            )
            return
        demo = self._demos.get(event.demo)
        if demo is not None and demo.started is not None:
            log.debug("%s: repeated DemoStarted of %s ignored", self.robot, event.demo)
            return
        # Only frames tell that another demonstration's frames are over: events come on
        # another key, and history may deliver them well before the frames.
        if demo is None:
            demo = self._demos[event.demo] = _Demo(event.demo, seen_wall=now)
        self._open(demo, event, now)

    def on_ended(self, event: DemoEnded, now: float) -> None:
        """Note the end of ``event.demo``; it finishes once its last frame is in."""
        if event.demo in self._finished:
            log.debug("%s: DemoEnded of finished demonstration %s ignored", self.robot, event.demo)
            return
        demo = self._demos.get(event.demo)
        if demo is None:
            log.info(
                "%s: demonstration %s ended but neither its start nor any of its frames reached "
                "the segmenter (no longer in the feature service's history); no summary",
                self.robot,
                event.demo,
            )
            self._remember(event.demo, "never seen")
            return
        demo.ended, demo.ended_wall = event, now
        self._check(demo, now)

    def on_frame(self, frame: FeatureFrame, now: float) -> None:
        """Route one frame to its demonstration (frames outside one only mark others over)."""
        if self._last_seq is None or frame.seq > self._last_seq:
            self._last_seq = frame.seq
        elif frame.seq < self._last_seq and frame.demo not in self._demos:
            # seq counts one feature-service run; a stray old frame of an open
            # demonstration is only out of order, but seq going back outside one is a restart.
            self._restarted(frame, now)
            self._last_seq = frame.seq
        for other in list(self._demos.values()):
            if other.demo != frame.demo and other.over_wall is None:
                other.over_wall = now
                self._check(other, now)
        if frame.demo is None:
            return
        if frame.demo in self._finished and frame.demo in self._stashed:
            log.warning(
                "%s: demonstration id %s started again after it finished: a new demonstration",
                self.robot,
                frame.demo,
            )
            del self._finished[frame.demo]
        if frame.demo in self._finished:
            self._throttle.warn(
                f"{self.robot}/{frame.demo}/late",
                f"{self.robot}: frame at t={frame.t:.2f} of demonstration {frame.demo}, which "
                f"already finished ({self._finished[frame.demo]}): dropped",
                now,
            )
            return
        demo = self._demos.get(frame.demo)
        if demo is None:
            demo = self._demos[frame.demo] = _Demo(frame.demo, seen_wall=now)
            stashed = self._stashed.pop(frame.demo, None)
            if stashed is not None:
                self._open(demo, stashed, now)
            else:
                log.debug(
                    "%s: frames of %s came before its DemoStarted: held", self.robot, demo.demo
                )
        demo.over_wall = None  # its frames did not move on after all
        demo.received += 1
        demo.last_frame_wall = now
        if demo.segmenter is None:
            if len(demo.pending) < self.settings.max_pending_frames:
                demo.pending.append(frame)
            else:
                self._drop(
                    demo, "held too long", frame, "too many frames held before DemoStarted", now
                )
            return
        self._push(demo, frame, now)
        if demo.ended is not None:
            self._check(demo, now)  # this may have been its last frame

    def tick(self, now: float) -> None:
        """Apply the wall-clock rules: lost starts, late ends, interrupted and idle demos."""
        for demo in list(self._demos.values()):
            if demo.segmenter is None:
                if now - demo.seen_wall >= self.settings.start_grace:
                    self._start_without_event(demo, now)
            else:
                self._check(demo, now)

    # --- demonstration lifecycle --------------------------------------------------------------

    def _open(self, demo: _Demo, event: DemoStarted, now: float) -> None:
        try:
            demo.segmenter = _make_segmenter(event.features, self.settings.params)
        except (ApprenticeError, ValueError) as exc:
            log.warning(
                "%s: demonstration %s has an unusable feature spec (%s): ignored, "
                "%d frames dropped",
                self.robot,
                demo.demo,
                exc,
                len(demo.pending),
            )
            del self._demos[demo.demo]
            self._remember(demo.demo, "unusable spec")
            return
        demo.started = event
        demo.names = frozenset(spec.name for spec in event.features)
        demo.last_frame_wall = max(demo.last_frame_wall, now)
        log.info(
            "%s: demonstration %s started at t=%.2f with %s",
            self.robot,
            demo.demo,
            event.t,
            ", ".join(sorted(demo.names)) or "no features",
        )
        held, demo.pending = demo.pending, []
        for frame in held:
            self._push(demo, frame, now)
        self._check(demo, now)

    def _start_without_event(self, demo: _Demo, now: float) -> None:
        cached = self._history.events(self.robot) if self._history is not None else []
        mine = [event for event in cached if event.demo == demo.demo]
        started = next((e for e in mine if isinstance(e, DemoStarted)), None)
        if started is not None:
            log.info(
                "%s: the DemoStarted of %s did not come through the subscription; found it in "
                "the feature service's cache",
                self.robot,
                demo.demo,
            )
            ended = next((e for e in mine if isinstance(e, DemoEnded)), None)
            if ended is not None and demo.ended is None:
                demo.ended, demo.ended_wall = ended, now
            self._open(demo, started, now)
            return
        specs = self._specs
        if specs is not None and specs.demo == demo.demo and demo.pending:
            log.warning(
                "%s: no DemoStarted for %s within %.1f s; starting it from the announced feature "
                "specs",
                self.robot,
                demo.demo,
                self.settings.start_grace,
            )
            start = DemoStarted(
                robot=self.robot,
                demo=demo.demo,
                t=demo.pending[0].t,
                rate=specs.rate,
                features=list(specs.selected),
            )
            self._open(demo, start, now)
            return
        log.warning(
            "%s: frames of demonstration %s but neither its DemoStarted nor feature specs naming "
            "it arrived within %.1f s: %d frames dropped, demonstration ignored",
            self.robot,
            demo.demo,
            self.settings.start_grace,
            len(demo.pending),
        )
        del self._demos[demo.demo]
        self._remember(demo.demo, "never started")

    def _check(self, demo: _Demo, now: float) -> None:
        """Finish ``demo`` if one of the end rules holds."""
        if demo.segmenter is None:
            return
        grace = self.settings.end_grace
        if demo.ended is not None:
            if (
                demo.received >= demo.ended.frames
                or demo.over_wall is not None
                or now - demo.ended_wall >= grace
            ):
                self._finish(demo, "ended", now)
        elif demo.over_wall is not None and now - demo.over_wall >= grace:
            self._finish(demo, "interrupted: frames moved on and no DemoEnded came", now)
        elif now - demo.last_frame_wall >= self.settings.idle_timeout:
            self._finish(demo, f"timed out: no frame for {self.settings.idle_timeout:g} s", now)

    def _restarted(self, frame: FeatureFrame, now: float) -> None:
        """The feature service started over: demonstrations it had open will never end.

        Its demonstrations are new even if an id reads like an old one: a DemoStarted for
        a finished id is set aside and opens it again when its frames come (see on_frame).
        """
        log.warning(
            "%s: feature frame seq went back from %s to %d: the feature service restarted",
            self.robot,
            self._last_seq,
            frame.seq,
        )
        for demo in list(self._demos.values()):
            if demo.demo != frame.demo and demo.ended is None and demo.segmenter is not None:
                self._finish(
                    demo,
                    f"interrupted: the feature service restarted (frame seq went back from "
                    f"{self._last_seq} to {frame.seq})",
                    now,
                )

    def _finish(self, demo: _Demo, reason: str, now: float) -> None:
        assert demo.segmenter is not None and demo.started is not None
        self._emit(demo, demo.segmenter.finish())
        t_start = demo.started.t
        t_end = demo.ended.t if demo.ended is not None else (demo.last_t or t_start)
        t_end = max(t_end, t_start, *(b.t for b in demo.boundaries))
        summary = DemoSummary(
            robot=self.robot,
            demo=demo.demo,
            t_start=t_start,
            t_end=t_end,
            boundaries=list(demo.boundaries),
            segments=segments_of(demo.points, t_start, t_end),
            params=self.settings.params,
        )
        missing = demo.ended.frames - demo.received if demo.ended is not None else 0
        if demo.received == 0 and missing > 0:
            log.info(
                "%s: demonstration %s ended, none of its %d frames reached the segmenter; "
                "no summary",
                self.robot,
                demo.demo,
                demo.ended.frames if demo.ended else 0,
            )
        else:
            self._outbox.summary(self.robot, summary)
        dropped = ", ".join(f"{n} {why}" for why, n in sorted(demo.dropped.items()))
        logger = log.warning if reason != "ended" or missing > 0 else log.info
        logger(
            "%s: demonstration %s finished (%s): %d boundaries, %d segments, %d of %s frames "
            "used%s%s",
            self.robot,
            demo.demo,
            reason,
            len(demo.boundaries),
            len(summary.segments),
            demo.pushed,
            demo.ended.frames if demo.ended is not None else demo.received,
            f"; dropped {dropped}" if dropped else "",
            f"; {missing} frames never arrived" if missing > 0 else "",
        )
        del self._demos[demo.demo]
        self._remember(demo.demo, reason.split(":")[0])

    def _remember(self, demo: str, reason: str) -> None:
        self._finished[demo] = reason
        while len(self._finished) > FINISHED_MEMORY:
            self._finished.popitem(last=False)

    # --- frames ------------------------------------------------------------------------------

    def _push(self, demo: _Demo, frame: FeatureFrame, now: float) -> None:
        if demo.first_t is None:
            demo.first_t = frame.t
            if self._late(demo, frame.t):
                self._recover(demo, frame, now)
        self._feed(demo, frame, now)

    def _feed(self, demo: _Demo, frame: FeatureFrame, now: float) -> None:
        """Check one frame and hand it to the core."""
        assert demo.segmenter is not None and demo.started is not None
        if demo.last_t is not None and frame.t <= demo.last_t:
            why = "duplicate" if frame.t == demo.last_t else "out of order"
            self._drop(demo, why, frame, f"time is not after the previous {demo.last_t:.3f}", now)
            return
        unknown = frame.values.keys() - demo.names
        if unknown:
            self._drop(
                demo,
                "unknown feature values",
                frame,
                f"feature(s) {', '.join(sorted(unknown))} not in the announced spec "
                f"(expected {', '.join(sorted(demo.names))}): those values dropped, "
                "the frame kept",
                now,
                whole=False,
            )
            # The core reads a feature missing from a frame as invalid, like None.
            values = {k: v for k, v in frame.values.items() if k in demo.names}
            frame = msgspec.structs.replace(frame, values=values)
        try:
            update = demo.segmenter.push(frame)
        except ApprenticeError as exc:
            self._drop(demo, "refused", frame, str(exc), now)
            return
        demo.last_t = frame.t
        demo.pushed += 1
        self._emit(demo, update)

    def _late(self, demo: _Demo, t: float) -> bool:
        """Whether a first frame at ``t`` leaves out the start of ``demo``."""
        assert demo.started is not None
        return t > demo.started.t + 1.5 / demo.started.rate + 1e-6

    def _recover(self, demo: _Demo, frame: FeatureFrame, now: float) -> None:
        """The demonstration's first frames did not come: fetch them from the cache.

        A subscription can miss them (the advanced subscriber of zenoh 1.10 drops history
        older than a live sample that overtook it). They are fed before ``frame``, before
        any boundary went out, so the numbering is that of a complete run.
        """
        assert demo.started is not None
        earlier: list[FeatureFrame] = []
        for _ in range(HISTORY_ATTEMPTS if self._history is not None else 0):
            assert self._history is not None
            cached = self._history.frames(self.robot, demo.demo, frame.t)
            by_time = {f.t: f for f in cached if f.demo == demo.demo and f.t < frame.t}
            earlier = [by_time[t] for t in sorted(by_time)]
            if earlier and not self._late(demo, earlier[0].t):
                break
        if earlier and not self._late(demo, earlier[0].t):
            log.info(
                "%s: the first %d frames of demonstration %s (t=%.2f..%.2f) did not come "
                "through the subscription; recovered them from the feature service's cache",
                self.robot,
                len(earlier),
                demo.demo,
                earlier[0].t,
                earlier[-1].t,
            )
            for old in earlier:
                demo.received += 1
                self._feed(demo, old, now)
            return
        log.warning(
            "%s: demonstration %s started at t=%.2f but its first frame here is at t=%.2f "
            "(older frames are gone from the feature service's history): segmenting the "
            "rest, boundary numbers may differ from a complete run",
            self.robot,
            demo.demo,
            demo.started.t,
            frame.t,
        )

    def _drop(
        self,
        demo: _Demo,
        why: str,
        frame: FeatureFrame,
        detail: str,
        now: float,
        *,
        whole: bool = True,
    ) -> None:
        demo.dropped[why] += 1
        self._throttle.warn(
            f"{self.robot}/{demo.demo}/{why}",
            f"{self.robot}: {why} frame at t={frame.t:.3f} (seq {frame.seq}) of demonstration "
            f"{demo.demo}: {detail}{': dropped' if whole else ''}",
            now,
        )

    def _emit(self, demo: _Demo, update: Update) -> None:
        for candidate in update.candidates:
            self._outbox.candidate(self.robot, candidate_message(self.robot, demo.demo, candidate))
        for point in update.boundaries:
            message = boundary_message(self.robot, demo.demo, point)
            demo.points.append(point)
            demo.boundaries.append(message)
            self._outbox.boundary(self.robot, message)


def _make_segmenter(specs: Sequence[FeatureSpec], params: SegmenterParams) -> Segmenter:
    """The core segmenter for one demonstration, exactly as ``apprentice segment`` builds it."""
    return Segmenter.from_params(list(specs), params)
