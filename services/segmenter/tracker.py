"""Demonstration bookkeeping of the segmenter service, one :class:`RobotTracker` per robot.

The feature service's features key carries each demonstration in band, in order:
``DemoStarted`` (with the sequence number of its first frame), its ``FeatureFrame`` s
numbered ``seq``, ``seq + 1``, ..., then ``DemoEnded``. The tracker turns that stream
into calls on one core :class:`~services.segmenter.core.Segmenter` per demonstration and
hands every candidate, boundary and summary to an :class:`Outbox`. No Zenoh here: the
service feeds it decoded messages and a monotonic wall clock.

The rules (each broken one is a throttled warning, never an exception):

- a demonstration's frames are accepted only after its ``DemoStarted``, and then by the
  sequence rule of :mod:`services.segmenter.sequence`: sequence is truth, time is checked
  against it and against the wall time that passed; numbers that skip ahead become a gap
  (listed in the summary) only once later frames confirm them, so neither a stall nor a
  lone spoofed frame (``t=1e9``, ``seq + 1_000_000``) ends or corrupts a demonstration;
- frames of a demonstration never started here are dropped, and the service is asked
  (once per id, off the worker thread) to replay the feature service's cache, which
  holds the start: a segmenter that joined late recovers the demonstration from it;
- ``DemoEnded`` finishes the demonstration (frames it announces that never came are a
  gap at the end); one whose numbers contradict what was received is refused;
- the feature service's liveliness gone (:meth:`RobotTracker.source_lost`) and no frame
  for ``end_grace``: the demonstration is finished as interrupted with what was seen;
  frames or the end of it that come back later (a stalled service, or a restarted one
  replaying its log) resume it, and its final summary follows at its end;
- a ``DemoStarted`` of another demonstration while one is open only *proposes* a new one:
  it is opened, and the old one finished as interrupted, once the old one's frames have
  stopped for ``end_grace``; a frame of the old one in sequence meanwhile discards it;
- no frame of an open demonstration for ``idle_timeout`` wall seconds: finished,
  summary published, logged as timed out;
- frames or events of a demonstration that already finished: dropped.
"""

from __future__ import annotations

import logging
import math
from collections import OrderedDict
from dataclasses import dataclass, field

from protocol.errors import ApprenticeError
from protocol.messages import (
    DemoEnded,
    DemoStarted,
    FeatureFrame,
)
from services.segmenter.bookkeeping import (
    DemoState,
    History,
    Outbox,
    Throttle,
    TrackerSettings,
)
from services.segmenter.core import (
    Segmenter,
)
from services.segmenter.feeding import Feeder
from services.segmenter.sequence import SequenceRule

log = logging.getLogger("apprentice.segmenter")

#: How many finished demonstration ids a tracker remembers, to drop their late frames.
FINISHED_MEMORY = 4096
#: How many unknown demonstration ids a tracker remembers having asked a replay for.
ASKED_MEMORY = 1024
#: Frames of a proposed (not yet opened) demonstration kept until it opens.
MAX_PROPOSED_FRAMES = 2_000


@dataclass
class _Proposal:
    """A ``DemoStarted`` that came while another demonstration was open."""

    started: DemoStarted
    wall: float
    frames: list[FeatureFrame] = field(default_factory=list)
    ended: DemoEnded | None = None


class RobotTracker(Feeder):
    """The demonstrations of one robot's feature stream: the open one, its output."""

    def __init__(
        self,
        robot: str,
        settings: TrackerSettings,
        outbox: Outbox,
        throttle: Throttle,
        history: History | None = None,
    ) -> None:
        super().__init__(robot, outbox, throttle)
        self.settings = settings
        self._history = history
        self._open: DemoState | None = None
        self._proposal: _Proposal | None = None
        self._finished: OrderedDict[str, str] = OrderedDict()
        self._asked: OrderedDict[str, None] = OrderedDict()
        self._source_seen = False  # the feature service's token was seen
        self._source_lost: float | None = None  # wall time the feature service went away
        self._resumable: DemoState | None = None  # interrupted, may go on (see _resume)

    @property
    def open_demos(self) -> list[str]:
        """Ids of the demonstrations open (at most one) or proposed."""
        out = [self._open.demo] if self._open is not None else []
        return out + ([self._proposal.started.demo] if self._proposal is not None else [])

    def finished_reason(self, demo: str) -> str | None:
        """Why ``demo`` finished (``ended``, ``timed out`` ...), or None if it has not."""
        return self._finished.get(demo)

    # --- input -----------------------------------------------------------------------------

    def on_started(self, event: DemoStarted, now: float) -> None:
        """Open ``event.demo`` (or propose it while another one is open)."""
        if event.demo in self._finished:
            log.debug("%s: DemoStarted of finished %s ignored (history)", self.robot, event.demo)
            return
        current = self._open
        if current is not None and current.demo == event.demo:
            log.debug("%s: repeated DemoStarted of %s ignored", self.robot, event.demo)
            return
        if current is None:
            self._start(event, now)
            return
        if self._proposal is None or self._proposal.started.demo != event.demo:
            self._proposal = _Proposal(event, now)
            self._warn(
                "proposed",
                f"{self.robot}: DemoStarted of {event.demo} while {current.demo} is open: "
                f"{event.demo} opens only if {current.demo}'s frames stop for "
                f"{self.settings.end_grace:g} s",
                now,
            )

    def on_frame(self, frame: FeatureFrame, now: float) -> None:
        """Accept one frame of the open demonstration, in sequence (see the module rules)."""
        if frame.demo is None:
            return  # between demonstrations: nothing to segment
        demo = self._open
        if demo is not None and frame.demo == demo.demo:
            if self._accept(demo, frame, now) and self._proposal is not None:
                self._warn(
                    "proposal-dropped",
                    f"{self.robot}: {demo.demo} goes on in sequence: the DemoStarted of "
                    f"{self._proposal.started.demo} was spurious: ignored",
                    now,
                )
                self._proposal = None
            return
        if self._resume(frame.demo, now):
            self.on_frame(frame, now)
            return
        proposal = self._proposal
        if proposal is not None and frame.demo == proposal.started.demo:
            if len(proposal.frames) < MAX_PROPOSED_FRAMES:
                proposal.frames.append(frame)
            return
        if frame.demo in self._finished:
            self._warn(
                f"late/{frame.demo}",
                f"{self.robot}: frame at t={frame.t:.2f} of {frame.demo}, which already "
                f"finished ({self._finished[frame.demo]}): dropped",
                now,
            )
            return
        self._warn(
            "unstarted",
            f"{self.robot}: frame (seq {frame.seq}) of demonstration {frame.demo}, whose "
            "DemoStarted did not come: dropped (asking for the feature service's history)",
            now,
        )
        self._ask_replay(frame.demo)

    def on_ended(self, event: DemoEnded, now: float) -> None:
        """Finish ``event.demo`` if the numbers fit what was received."""
        demo = self._open
        proposal = self._proposal
        if proposal is not None and event.demo == proposal.started.demo:
            proposal.ended = event
            return
        if self._resume(event.demo, now):
            demo = self._open
        if demo is None or event.demo != demo.demo:
            log.debug("%s: DemoEnded of %s (not open) ignored", self.robot, event.demo)
            return
        self._apply(demo, demo.rule.end(event.seq, event.t, now), now)
        if event.seq < demo.expected or (demo.kept_t is not None and event.t < demo.kept_t):
            self._warn(
                "bad-end",
                f"{self.robot}: DemoEnded of {demo.demo} (seq {event.seq}, t={event.t:.2f}) "
                f"is before frames already received (next seq {demo.expected}, last "
                f"t={demo.kept_t}): refused",
                now,
            )
            return
        if event.seq > demo.expected:
            self._gap(demo, demo.expected, event.seq - demo.expected, event.t, now)
        self._finish(demo, "ended", now, event)

    def source_lost(self, now: float) -> None:
        """The feature service's liveliness token went away (a death, or a long stall).

        Only a token seen before can go away: a stream from a source that never declared
        one (a test peer, a replayed file) keeps the idle timeout alone.
        """
        if self._source_seen and self._source_lost is None:
            self._source_lost = now

    def source_back(self) -> None:
        """The feature service's liveliness token is there (again)."""
        self._source_lost = None
        self._source_seen = True

    def _lost_for(self, demo: DemoState, now: float) -> float:
        """Seconds since the source went away and ``demo``'s last frame (-inf: not gone)."""
        if self._source_lost is None:
            return -math.inf
        return now - max(self._source_lost, demo.last_frame_wall)

    def tick(self, now: float) -> None:
        """Apply the wall-clock rules: a lost source, a proposal whose rival stopped, idling."""
        demo, proposal = self._open, self._proposal
        if demo is not None and self._lost_for(demo, now) >= self.settings.end_grace:
            self._finish(
                demo,
                "interrupted: the feature service went away (its liveliness token is gone)",
                now,
                resumable=True,
            )
            demo = None
        if proposal is not None and demo is not None:
            quiet = now - max(demo.last_frame_wall, proposal.wall)
            if quiet >= self.settings.end_grace:
                self._finish(
                    demo,
                    f"interrupted: {proposal.started.demo} started and {demo.demo}'s frames "
                    "stopped (the feature service restarted?)",
                    now,
                )
        idle = demo is not None and now - demo.last_frame_wall >= self.settings.idle_timeout
        if demo is not None and self._open is demo and idle:
            self._finish(demo, f"timed out: no frame for {self.settings.idle_timeout:g} s", now)
        if self._open is None and self._proposal is not None:
            self._open_proposal(now)

    # --- lifecycle ---------------------------------------------------------------------------

    def _start(self, event: DemoStarted, now: float) -> DemoState | None:
        try:
            segmenter = Segmenter.from_params(list(event.features), self.settings.params)
        except (ApprenticeError, ValueError) as exc:
            self._warn(
                "spec",
                f"{self.robot}: demonstration {event.demo} has an unusable feature spec "
                f"({exc}): ignored",
                now,
            )
            self._remember(event.demo, "unusable spec")
            return None
        demo = DemoState(
            started=event,
            segmenter=segmenter,
            names=frozenset(spec.name for spec in event.features),
            opened_wall=now,
            rule=SequenceRule(seq=event.seq, t_start=event.t, period=1.0 / event.rate, wall=now),
            last_frame_wall=now,
        )
        self._open = demo
        log.info(
            "%s: demonstration %s started at t=%.2f (seq %d) with %s",
            self.robot,
            event.demo,
            event.t,
            event.seq,
            ", ".join(sorted(demo.names)) or "no features",
        )
        return demo

    def _open_proposal(self, now: float) -> None:
        proposal, self._proposal = self._proposal, None
        assert proposal is not None
        demo = self._start(proposal.started, now)
        if demo is None:
            return
        for frame in proposal.frames:
            self._accept(demo, frame, now)
        if proposal.ended is not None:
            self.on_ended(proposal.ended, now)

    def _finish(
        self,
        demo: DemoState,
        reason: str,
        now: float,
        ended: DemoEnded | None = None,
        *,
        resumable: bool = False,
    ) -> None:
        """Publish ``demo``'s summary and close it.

        ``resumable``: the source went away, so the demonstration may yet go on. The
        summary says what was seen up to now (the boundaries already certain, the frames,
        the gaps); the core is not finished, and frames of the demonstration that come
        back resume it (:meth:`_resume`): its final summary follows at its end.
        """
        if resumable:  # the core goes on: finishing it would end the demonstration
            summary = demo.summary(self.robot, self.settings.params, reason, ended)
            self._resumable = demo
        else:
            self._emit(demo, demo.segmenter.finish())
            summary = demo.summary(self.robot, self.settings.params, reason, ended)
            self._resumable = None
        self._outbox.summary(self.robot, summary)
        dropped = ", ".join(f"{n} {why}" for why, n in sorted(demo.dropped.items()))
        logger = log.warning if reason != "ended" or summary.missed or dropped else log.info
        logger(
            "%s: demonstration %s finished (%s): %d boundaries, %d segments, %d frames used%s%s",
            self.robot,
            demo.demo,
            reason,
            len(summary.boundaries),
            len(summary.segments),
            demo.pushed,
            f"; {summary.missed} frames missed in {len(demo.gaps)} gap(s)"
            if summary.missed
            else "",
            f"; dropped {dropped}" if dropped else "",
        )
        self._open = None
        self._remember(demo.demo, reason.split(":")[0])

    def _resume(self, demo_id: str, now: float) -> bool:
        """Reopen ``demo_id`` if it is the interrupted one and nothing else is open."""
        demo = self._resumable
        if demo is None or demo.demo != demo_id or self._open is not None:
            return False
        self._resumable = None
        self._finished.pop(demo_id, None)
        self._open = demo
        demo.last_frame_wall = now
        log.warning(
            "%s: demonstration %s goes on after its interruption: resumed (a new summary "
            "follows at its end)",
            self.robot,
            demo_id,
        )
        return True

    def _remember(self, demo: str, reason: str) -> None:
        self._finished[demo] = reason
        self._finished.move_to_end(demo)
        while len(self._finished) > FINISHED_MEMORY:
            self._finished.popitem(last=False)

    def _ask_replay(self, demo: str) -> None:
        if self._history is None or demo in self._asked:
            return
        self._asked[demo] = None
        while len(self._asked) > ASKED_MEMORY:
            self._asked.popitem(last=False)
        self._history.replay(self.robot)
