"""Boundaries as numbered black hollow squares on the path (the paper's Figure 1).

A boundary arrives seconds after its time ``t``, and its robot state may arrive later
still (each key has its own callback thread), so :class:`BoundarySquares` keeps each
boundary until the poses cover ``t`` and then draws it where the robot was. At the time
of each boundary it logs the set of that demonstration's squares up to that time, so a
viewer at any time cursor shows exactly the boundaries found up to then.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import rerun as rr

from protocol.bus import Throttle
from protocol.messages import Boundary
from services.mirror import drawing
from services.mirror.history import PoseHistory
from services.mirror.paths import TIMELINE

log = logging.getLogger("apprentice.mirror")


#: How far (s) outside the poses seen a boundary may be and still be drawn at the nearest.
POSE_GAP = 1.0
#: Boundaries drawn per demonstration at most (a real one has tens): redrawing a
#: demonstration's squares costs the square of their number, so made-up indices must
#: not grow it.
MAX_SQUARES = 64
#: Demonstrations whose squares are kept per robot (the newest; older ones stay drawn).
MAX_DEMOS = 32


@dataclass
class _Square:
    boundary: Boundary
    xy: tuple[float, float] | None = None
    settled: bool = False  # placed, or given up on (no pose near its time)


class BoundarySquares:
    """The squares of one robot's demonstrations, logged to ``entity``."""

    def __init__(self, recording: rr.RecordingStream, entity: str, robot: str) -> None:
        self.rec = recording
        self.entity = entity
        self.robot = robot
        self._warn = Throttle(log)
        self._demos: dict[str, dict[int, _Square]] = {}
        #: (demo, index) -> the behavior of the segment the boundary closed, shown beside it.
        self._labels: dict[tuple[str, int], str] = {}
        self._unsettled = 0  # squares waiting for a pose: place() returns at once when 0

    def count(self, demo: str) -> int:
        """How many boundaries of ``demo`` have arrived."""
        return len(self._demos.get(demo, {}))

    def add(self, boundary: Boundary) -> bool:
        """Keep ``boundary`` for placing; False when it is one already kept (a duplicate)
        or one past :data:`MAX_SQUARES` of its demonstration."""
        squares = self._demos.get(boundary.demo)
        if squares is None:
            if len(self._demos) >= MAX_DEMOS:  # forget the oldest demonstration
                oldest = self._demos.pop(next(iter(self._demos)))
                self._unsettled -= sum(not s.settled for s in oldest.values())
            squares = self._demos[boundary.demo] = {}
        old = squares.get(boundary.index)
        if old is None and len(squares) >= MAX_SQUARES:
            self._warn.warn(
                f"squares/{self.robot}",
                f"boundary {boundary.index} of demo {boundary.demo} of robot {self.robot}: "
                f"already {MAX_SQUARES} boundaries in that demonstration, the most drawn",
            )
            return False
        if old is not None and old.boundary == boundary:
            log.debug(
                "boundary %d of demo %s again (history and live overlap): ignored",
                boundary.index,
                boundary.demo,
            )
            return False
        if old is not None:
            self._warn.warn(
                f"changed/{self.robot}",
                f"boundary {boundary.index} of demo {boundary.demo} changed from "
                f"t={old.boundary.t:.2f} to t={boundary.t:.2f}: redrawn",
            )
        if old is None or old.settled:
            self._unsettled += 1
        squares[boundary.index] = _Square(boundary)
        if old is not None and old.xy is not None:
            self._draw(squares, since=old.boundary.t)  # take the old square away
        return True

    def set_label(self, demo: str, index: int, name: str) -> None:
        """Name the segment boundary ``index`` of ``demo`` closed; its square is drawn
        again with the name (from its time on) if it is placed."""
        if self._labels.get((demo, index)) == name:
            return
        if len(self._labels) >= MAX_DEMOS * MAX_SQUARES:
            del self._labels[next(iter(self._labels))]
        self._labels[(demo, index)] = name
        squares = self._demos.get(demo, {})
        square = squares.get(index)
        if square is not None and square.xy is not None:
            self._draw(squares, since=square.boundary.t)

    def place(self, poses: PoseHistory, *, final: bool) -> None:
        """Place the squares whose time ``poses`` now cover; redraw each affected demo.

        A boundary before the first pose (the mirror joined late) is drawn at the nearest
        pose within ``POSE_GAP`` or not at all; ``final`` (the mirror is stopping) does
        the same for boundaries after the last pose.
        """
        if not self._unsettled:
            return
        first, last = poses.first_t, poses.last_t
        for demo, squares in self._demos.items():
            changed: float | None = None
            for square in squares.values():
                if square.settled:
                    continue
                t = square.boundary.t
                xy = poses.at(t)
                if xy is None and (final or (last is not None and first is not None and t < first)):
                    near = poses.nearest(t, POSE_GAP)
                    xy = None if near is None else near[:2]
                    if xy is None:
                        square.settled = True
                        self._unsettled -= 1
                        self._warn.warn(
                            f"no-pose/{self.robot}",
                            f"boundary {square.boundary.index} of demo {demo} at t={t:.2f} s: "
                            f"the mirror saw no pose of robot {self.robot} near that time, "
                            "so it is not drawn on the map",
                        )
                        continue
                if xy is None:
                    continue  # the robot's state for that time has not arrived yet
                square.xy, square.settled = xy, True
                self._unsettled -= 1
                changed = t if changed is None else min(changed, t)
            if changed is not None:
                self._draw(squares, since=changed)

    def _draw(self, squares: dict[int, _Square], *, since: float) -> None:
        """From ``since`` on, at each placed boundary's time, the squares up to that time."""
        placed = sorted(
            (
                s.boundary.t,
                s.boundary.index,
                s.xy,
                self._labels.get((s.boundary.demo, s.boundary.index), ""),
            )
            for s in squares.values()
            if s.xy is not None
        )
        for t in sorted({since} | {tb for tb, _, _, _ in placed if tb >= since}):
            drawn = [(index, xy[0], xy[1], name) for tb, index, xy, name in placed if tb <= t]
            self.rec.set_time(TIMELINE, duration=t)
            self.rec.log(self.entity, drawing.boundary_squares(drawn))
