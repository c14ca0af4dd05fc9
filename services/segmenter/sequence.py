"""Which frames of a demonstration's stream the segmenter keeps: sequence is truth.

The feature service numbers its frames ``seq``, ``seq + 1``, ... and publishes a frame
only once it is in the log, so the numbers say what the stream is; a frame's time is
only checked against them. :class:`SequenceRule` holds the next expected number, the
last kept frame's time and the wall time it was kept, and decides for each frame:

- numbered below the next expected: a duplicate, dropped;
- numbered as expected, with a time after the last kept frame's and at most
  :data:`PERIODS_PER_FRAME` periods (plus :data:`TIME_SLACK`) and :data:`SIM_PER_WALL`
  times the wall time that passed since it ahead: kept. A stall or an outage (a router
  restart, a stopped process) is a gap in wall time, so the frames after it are kept;
- anything else (a number that skips ahead, a time too far ahead for the wall time that
  passed) opens a *run*: it is held, and the frames that follow it in sequence extend it.
  A run of :data:`CONFIRM` frames is the new truth: the numbers it skipped become a gap
  and its frames are kept. A frame that fits the stream first discards every run, so a
  lone forged number (``seq + 1_000_000``) or time (``t = 1e9``) consumes nothing;
- a time not after the last kept frame's: dropped (the log's times increase).

The end of a demonstration (``DemoEnded``, numbered like the frame that would follow its
last) confirms a run it continues.

No Zenoh, no clock of its own: the caller passes a monotonic wall time.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from protocol.messages import FeatureFrame

#: Frame periods of sim time one number may span, and the slack on top, in periods.
PERIODS_PER_FRAME = 3.0
TIME_SLACK = 2.0
#: Sim seconds per wall second a stream may have moved on through a stall before its
#: next frame waits for confirmation (a robot at --speed up to this, or a held one).
SIM_PER_WALL = 10.0
#: Frames in sequence that confirm a run (the one that opened it included).
CONFIRM = 3
#: Runs held at once (a forged frame amid a real run must not discard the real one).
MAX_RUNS = 4


@dataclass
class Run:
    """Frames in sequence with each other that do not (yet) continue the stream."""

    frames: list[FeatureFrame]
    wall: float  # when its last frame came

    @property
    def next_seq(self) -> int:
        return self.frames[-1].seq + 1

    @property
    def last_t(self) -> float:
        return self.frames[-1].t


@dataclass
class Decision:
    """What to do with one frame: drop some, open a gap, keep some (in this order)."""

    keep: list[FeatureFrame] = field(default_factory=list)
    #: ``(first missed number, how many, sim time after)`` of a gap before ``keep``.
    gap: tuple[int, int, float] | None = None
    #: ``(why, frame, detail)`` for each frame dropped now.
    drops: list[tuple[str, FeatureFrame, str]] = field(default_factory=list)


class SequenceRule:
    """The next expected number and time of one demonstration's stream (see the module)."""

    def __init__(self, *, seq: int, t_start: float, period: float, wall: float) -> None:
        self.expected = seq
        self.t_start = t_start
        self.period = period
        self.last_t: float | None = None
        self.last_wall = wall
        self.runs: list[Run] = []

    @property
    def reference(self) -> float:
        """The time the next frame is judged against: the last kept one's, or the start."""
        return self.t_start if self.last_t is None else self.last_t

    def offer(self, frame: FeatureFrame, now: float) -> Decision:
        """Judge ``frame`` arriving at wall time ``now``."""
        decision = Decision()
        if frame.seq < self.expected:
            decision.drops.append(("duplicate", frame, f"next expected seq {self.expected}"))
            return decision
        if not self._after(frame.t):
            decision.drops.append(
                ("time not after", frame, f"time is not after {self.reference:.3f}")
            )
            return decision
        if frame.seq == self.expected and self._plausible(
            self.reference, frame.t, now - self.last_wall
        ):
            self._discard_runs(decision, "the stream went on in sequence")
            self._keep(decision, [frame], now)
            return decision
        run = self._run_for(frame, now)
        if run is None:
            run = Run([frame], now)
            self.runs.append(run)
            if len(self.runs) > MAX_RUNS:
                self._drop_run(decision, self.runs.pop(0), "too many unconfirmed runs")
        else:
            run.frames.append(frame)
            run.wall = now
        if len(run.frames) >= CONFIRM:
            self._adopt(decision, run, now)
        return decision

    def end(self, seq: int, t: float, now: float) -> Decision:
        """The stream ends before number ``seq`` at time ``t``: a run it continues is kept."""
        decision = Decision()
        for run in self.runs:
            if run.next_seq == seq and t >= run.last_t:
                self._adopt(decision, run, now)
                break
        self._discard_runs(decision, "unconfirmed at the end")
        return decision

    # --- internals -------------------------------------------------------------------------

    def _after(self, t: float) -> bool:
        if self.last_t is None:
            return t >= self.t_start - 0.5 * self.period  # the first frame is at the start
        return t > self.last_t

    def _plausible(self, reference: float, t: float, wall: float) -> bool:
        """Whether one number's step from ``reference`` to ``t`` fits ``wall`` seconds."""
        wall = max(0.0, wall)
        most = reference + self.period * (PERIODS_PER_FRAME + TIME_SLACK) + SIM_PER_WALL * wall
        return t <= most

    def _run_for(self, frame: FeatureFrame, now: float) -> Run | None:
        for run in self.runs:
            if (
                frame.seq == run.next_seq
                and frame.t > run.last_t
                and self._plausible(run.last_t, frame.t, now - run.wall)
            ):
                return run
        return None

    def _keep(self, decision: Decision, frames: list[FeatureFrame], now: float) -> None:
        decision.keep.extend(frames)
        self.expected = frames[-1].seq + 1
        self.last_t = frames[-1].t
        self.last_wall = now

    def _adopt(self, decision: Decision, run: Run, now: float) -> None:
        self.runs.remove(run)
        first = run.frames[0]
        if first.seq > self.expected:
            decision.gap = (self.expected, first.seq - self.expected, first.t)
        self._keep(decision, run.frames, now)
        self._discard_runs(decision, f"a run from seq {first.seq} was confirmed")

    def _discard_runs(self, decision: Decision, why: str) -> None:
        for run in self.runs:
            self._drop_run(decision, run, why)
        self.runs.clear()

    def _drop_run(self, decision: Decision, run: Run, why: str) -> None:
        for frame in run.frames:
            if frame.seq >= self.expected:  # those below were kept from another source
                decision.drops.append(
                    ("unconfirmed", frame, f"out of sequence and never confirmed ({why})")
                )
