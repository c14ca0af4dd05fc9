"""When a step may start and when it has ended, from the robot's own pose and senses.

**Situating.** A step can begin from a pose it was not taught from. Before a route step
(one that follows walls or open space, not a box) runs, the robot turns on the spot to
the heading the step began with when taught, and checks the walls it began with (within
the laser's side reach). If they do not hold there, it turns a full circle and starts at
the first heading within a quarter turn of the taught one where they do. A turn that a
wall blocks (the body touching it) is freed by moving off that wall first. A step whose
situation is not found in that circle ends the performance, saying so. A step that
goes to a box situates itself: its controller turns and searches until the camera sees
the box (:class:`services.skills.controllers.Search`).

**Ending.** A step ends on its taught end event (:func:`~services.skills.controllers.fired`).
A route step's sensed event counts only as a change seen during the step (a wall that
disappears was there first) and only within :data:`EVENT_RADIUS` of where it was taught
(the robot knows its pose); and a route step also ends once the robot arrives at the place
it ended at when taught, after covering at least :data:`ARRIVE_FRACTION` of its taught
length: within :data:`ARRIVE_RADIUS`, or at the closest pass within :data:`PASS_RADIUS`.
The last step (taught event: the demonstration ends) ends only by arriving. Pure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from services.skills.controllers import K_BEARING, MAX_TURN, SEARCH_SPIN, clip, fired, wrap
from services.skills.task import Step
from services.skills.track import TrackSample

ARRIVE_RADIUS = 0.3
PASS_RADIUS = 0.6
ARRIVE_FRACTION = 0.5
EVENT_RADIUS = 1.0
#: Situated: the heading within this of the taught start heading (rad).
HEADING_TOL = 0.25
#: A turn on the spot that came less than BLOCKED_TURN (rad) nearer its heading in
#: BLOCKED_TICKS ticks is blocked by a wall the body touches: the robot moves FREE_TICKS
#: ticks at FREE_SPEED (m/s) away from it (backwards if a wall is nearer ahead than
#: FREE_FRONT m), then turns again.
BLOCKED_TICKS = 10
BLOCKED_TURN = 0.05
FREE_TICKS = 6
FREE_SPEED = 0.15
FREE_FRONT = 0.4


def place(step: Step, prefix: str) -> tuple[float, float] | None:
    """The step's taught ``start`` or ``end`` place (None: an old model without it)."""
    x, y = step.params.get(f"{prefix}.x"), step.params.get(f"{prefix}.y")
    return (float(x), float(y)) if isinstance(x, float) and isinstance(y, float) else None


def is_route_step(step: Step) -> bool:
    """A step that follows walls or open space (not a box, not the gripper)."""
    feature = step.until.feature
    return "target" not in step.params and not feature.startswith(("object.", "gripper."))


def start_heading(step: Step) -> float | None:
    """The heading the step began with when taught (rad)."""
    c, s = step.params.get("start.cos"), step.params.get("start.sin")
    if not isinstance(c, float) or not isinstance(s, float):
        return None
    return math.atan2(s, c)


def start_walls(step: Step) -> list[str]:
    """The wall features within reach when the step began (``wall.left``, ...)."""
    walls = str(step.params.get("start.walls", "none"))
    return [] if walls == "none" else [f"wall.{w}" for w in walls.split(",")]


@dataclass
class Situate:
    """Turn until the step's taught start situation holds (module docstring)."""

    step: Step
    phase: str = "turn"  # turn -> sweep -> done | failed
    spun: float = 0.0
    last_theta: float | None = None
    #: Heading errors of the last ticks spent turning; ticks left of freeing a blocked turn.
    recent: list[float] = field(default_factory=list)
    freeing: int = 0

    def holds(self, s: TrackSample) -> bool:
        """Whether the walls the step began with are within reach now."""
        return all(s.values.get(w) is not None for w in start_walls(self.step))

    def describe(self) -> str:
        """The situation in words, for a failure."""
        h0 = start_heading(self.step) or 0.0
        walls = ", ".join(start_walls(self.step)) or "no wall"
        return f"heading {math.degrees(h0):.0f} degrees with {walls} within reach"

    def update(self, s: TrackSample) -> tuple[float, float]:
        """``(v, omega)`` this tick; ``phase`` says when done or failed."""
        h0 = start_heading(self.step)
        if h0 is None or not is_route_step(self.step):
            self.phase = "done"
            return 0.0, 0.0
        err = wrap(h0 - s.theta)
        if self.freeing > 0 or (self.phase == "turn" and self._blocked(abs(err))):
            return self._free(s)
        if self.phase == "turn":
            if abs(err) > HEADING_TOL:
                return 0.0, clip(K_BEARING * err, MAX_TURN)
            if self.holds(s):
                self.phase = "done"
                return 0.0, 0.0
            self.phase, self.last_theta = "sweep", s.theta
        if self.last_theta is not None:
            self.spun += abs(wrap(s.theta - self.last_theta))
        self.last_theta = s.theta
        if abs(err) <= math.pi / 2 and self.holds(s):
            self.phase = "done"
            return 0.0, 0.0
        if self.spun >= 2 * math.pi:
            self.phase = "failed"
            return 0.0, 0.0
        return 0.0, SEARCH_SPIN

    def _blocked(self, err: float) -> bool:
        """Whether turning on the spot has made no headway for a second (a wall touches)."""
        self.recent = [*self.recent[-(BLOCKED_TICKS - 1) :], err]
        if len(self.recent) < BLOCKED_TICKS or err <= HEADING_TOL:
            return False
        if self.recent[0] - self.recent[-1] >= BLOCKED_TURN:
            return False
        self.freeing, self.recent = FREE_TICKS, []
        return True

    def _free(self, s: TrackSample) -> tuple[float, float]:
        """Move off the wall that blocks the turn: back away from one just ahead, else on."""
        self.freeing -= 1
        front = s.values.get("wall.front")
        return (-FREE_SPEED if front is not None and front < FREE_FRONT else FREE_SPEED), 0.0


@dataclass
class Ending:
    """Whether a step has ended (module docstring); ``why`` says how it did."""

    step: Step
    t0: float
    travelled: float = 0.0
    closest: float = math.inf
    why: str = ""
    seen: set[bool] = field(default_factory=set)
    _last: tuple[float, float] | None = None

    def update(self, s: TrackSample) -> bool:
        """Take in one tick; True once the step has ended."""
        if self._last is not None:
            self.travelled += math.dist(self._last, (s.x, s.y))
        self._last = (s.x, s.y)
        step, until = self.step, self.step.until
        duration = float(step.params.get("duration", 10.0))
        end = place(step, "end")
        if not is_route_step(step) or end is None:
            if until.kind == "end" and "target" in step.params:
                return False  # the last put-down: it ends when its controller reaches the box
            if fired(until, s, self.t0, duration):
                self.why = until.text()
                return True
            return False
        near = math.dist((s.x, s.y), end)
        if until.kind != "end" and near <= EVENT_RADIUS and self._event(s, duration):
            self.why = f"{until.text()} (near where taught)"
            return True
        length = float(step.params.get("length", 0.0))
        if self.travelled < ARRIVE_FRACTION * length:
            return False
        if near <= ARRIVE_RADIUS or (self.closest <= PASS_RADIUS and near > self.closest + 0.1):
            self.why = f"arrived where it ended when taught ({end[0]:.2f}, {end[1]:.2f})"
            return True
        self.closest = min(self.closest, near)
        return False

    def _event(self, s: TrackSample, duration: float) -> bool:
        until = self.step.until
        present = s.values.get(until.feature) is not None
        before = set(self.seen)
        self.seen.add(present)
        if until.kind == "appear":
            return present and False in before
        if until.kind == "disappear":
            return not present and True in before
        return fired(until, s, self.t0, duration)
