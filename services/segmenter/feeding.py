"""Feeding one demonstration's kept frames to its core, and reporting what was dropped.

:class:`Feeder` is the half of :class:`~services.segmenter.tracker.RobotTracker` that
applies a :class:`~services.segmenter.sequence.Decision`: the drops and gaps it names are
throttled warnings (and counts in the summary), the frames it keeps go to the core, and
what the core produces goes to the :class:`~services.segmenter.bookkeeping.Outbox`.
"""

from __future__ import annotations

import logging

import msgspec

from protocol.errors import ApprenticeError
from protocol.messages import FeatureFrame, Gap
from services.segmenter.bookkeeping import DemoState, Outbox, Throttle
from services.segmenter.core import Update, boundary_message, candidate_message
from services.segmenter.sequence import Decision

log = logging.getLogger("apprentice.segmenter")


class Feeder:
    """Applies sequence decisions to a demonstration's core; publishes what it yields."""

    def __init__(self, robot: str, outbox: Outbox, throttle: Throttle) -> None:
        self.robot = robot
        self._outbox = outbox
        self._throttle = throttle

    # --- frames ------------------------------------------------------------------------------

    def _accept(self, demo: DemoState, frame: FeatureFrame, now: float) -> bool:
        """Judge ``frame`` by the sequence rule and feed what it keeps; True if any was fed."""
        decision = demo.rule.offer(frame, now)
        return self._apply(demo, decision, now)

    def _apply(self, demo: DemoState, decision: Decision, now: float) -> bool:
        for why, dropped, detail in decision.drops:
            self._drop(demo, why, dropped, detail, now)
        if decision.gap is not None:
            seq, count, t_after = decision.gap
            self._gap(demo, seq, count, t_after, now)
        for frame in decision.keep:
            self._push(demo, frame, now)
        return bool(decision.keep)

    def _push(self, demo: DemoState, frame: FeatureFrame, now: float) -> None:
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
        demo.kept_t = frame.t
        demo.last_frame_wall = now
        try:
            update = demo.segmenter.push(frame)
        except ApprenticeError as exc:
            self._drop(demo, "refused", frame, str(exc), now)
            return
        demo.pushed += 1
        self._emit(demo, update)

    def _gap(self, demo: DemoState, seq: int, count: int, t_after: float, now: float) -> None:
        before = demo.kept_t if demo.kept_t is not None else demo.started.t
        demo.gaps.append(Gap(seq=seq, count=count, t_before=before, t_after=t_after))
        self._warn(
            f"gap/{demo.demo}",
            f"{self.robot}: {count} frame(s) of {demo.demo} from seq {seq} never arrived "
            f"(t={before:.2f}..{t_after:.2f}): a gap, listed in the summary",
            now,
        )

    def _drop(
        self,
        demo: DemoState,
        why: str,
        frame: FeatureFrame,
        detail: str,
        now: float,
        *,
        whole: bool = True,
    ) -> None:
        demo.dropped[why] += 1
        self._warn(
            f"{demo.demo}/{why}",
            f"{self.robot}: {why} frame at t={frame.t:.3f} (seq {frame.seq}) of demonstration "
            f"{demo.demo}: {detail}{': dropped' if whole else ''}",
            now,
        )

    def _warn(self, kind: str, message: str, now: float) -> None:
        self._throttle.warn(f"{self.robot}/{kind}", message, now)

    def _emit(self, demo: DemoState, update: Update) -> None:
        for candidate in update.candidates:
            self._outbox.candidate(self.robot, candidate_message(self.robot, demo.demo, candidate))
        for point in update.boundaries:
            message = boundary_message(self.robot, demo.demo, point)
            demo.points.append(point)
            demo.boundaries.append(message)
            self._outbox.boundary(self.robot, message)
