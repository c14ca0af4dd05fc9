"""Reactive controllers for the behaviors of a task model, and their end events.

Each controller turns one tick of what the robot senses (:class:`Context`: its own pose,
laser features and camera detections, and the map as it was taught) into a body velocity
``(v, omega)`` and says when it has reached its own goal. Pure: no Zenoh.

- ``corridor-follow``: keep equal clearance left and right, omega = k (left - right),
  where both walls are about as near as taught; elsewhere head for the place the step
  ended at when taught;
- ``wall-follow-right`` / ``-left``: hold the taught clearance to that wall, turn away
  from a wall ahead; a lost wall is looked for by curving toward its side for at most a
  quarter turn (a wall that ended at a corner or doorway is regained within it), then
  the follower heads for the step's taught end place;
- ``approach-<color>``, ``carry-to-<color>``: steer to the camera bearing of the step's
  box and stop at the taught distance; out of view, go to where the camera last saw it,
  else to its taught place, and search there (:class:`Search`);
- ``back-off``: reverse;
- ``carry``, ``search``, ``open-space``: find the next step's box the same way (the step's
  end event is that box coming into view), steering round the boxes the camera has
  placed on the way (the laser passes over boxes); with no box to find, head for the
  step's taught end place (none: drive on, turning as taught); after a put-down, back
  off first.

The gains are stated constants, not fitted per run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from protocol.messages import Detection
from services.skills.task import EndEvent, Step
from services.skills.track import TrackSample

K_WALL = 1.6  # rad/s per metre of clearance error
K_CORRIDOR = 1.5
K_BEARING = 2.0  # rad/s per radian of bearing
MAX_TURN = 1.2
FRONT_STOP = 0.7  # metres: a wall this near ahead makes a wall-follower turn away
FRONT_TURN_MAX = 1.2  # ... and it turns no farther out than this (doorways stay passable)
BACK_OFF = 1.5  # seconds of reversing after a put-down
#: A lost wall is looked for by curving toward it for at most this much turn (rad).
LOST_TURN = math.pi / 2
#: Search: spin rate (rad/s), and a box's place counts as reached this near (m) — the
#: camera (60 degrees, 4 m) then sees all around the place within one turn.
SEARCH_SPIN = 0.6
NEAR_PLACE = 1.0
#: Vantage points of a widening search: this far from the place, this many around it.
VANTAGE_RADIUS = 1.5
VANTAGES = 6
#: A box seen this far from its taught place has been moved (the report says so), m.
MOVED = 0.3
#: A box out of view for less than this (s) is a camera dropout: wait, do not search.
LOST_GRACE = 1.0
#: Boxes in the way (the laser does not see them; the camera placed them): one nearer
#: than CLEAR_AHEAD ahead and within CLEAR_SIDE of the line (the body's half diagonal,
#: a box's half diagonal and a margin) is passed round at CLEAR_SPEED at most (m, m/s).
CLEAR_AHEAD = 1.2
CLEAR_SIDE = 0.7
CLEAR_SPEED = 0.2


def clip(x: float, limit: float) -> float:
    """``x`` clipped to ``[-limit, limit]``."""
    return max(-limit, min(limit, x))


def wrap(angle: float) -> float:
    """``angle`` wrapped to ``(-pi, pi]``."""
    return math.atan2(math.sin(angle), math.cos(angle))


def box_id(feature: str) -> str:
    """The box a feature names: ``object.red.1`` -> ``red-1``."""
    parts = feature.split(".")
    return f"{parts[1]}-{parts[2]}" if len(parts) == 3 else feature


@dataclass
class Context:
    """One tick: the track sample, what the camera sees, and the taught map's box places."""

    sample: TrackSample
    detections: list[Detection]
    taught: dict[str, tuple[float, float]] = field(default_factory=dict)


def heading_to(sample: TrackSample, x: float, y: float, speed: float) -> tuple[float, float]:
    """Turn toward ``(x, y)``; drive once roughly facing it."""
    bearing = wrap(math.atan2(y - sample.y, x - sample.x) - sample.theta)
    v = speed if abs(bearing) < 0.4 else 0.05
    return v, clip(K_BEARING * bearing, MAX_TURN)


def seen_at(sample: TrackSample, d: Detection) -> tuple[float, float]:
    """Where a detection puts its box on the map (from the robot's own pose)."""
    angle = sample.theta + d.bearing
    return sample.x + d.distance * math.cos(angle), sample.y + d.distance * math.sin(angle)


@dataclass
class Search:
    """Find a box that is not in view: go to its place, turn a full circle there, then
    try vantage points around it (each a full circle), ever wider. Counts its turning."""

    place: tuple[float, float]
    vantage: int = -1  # -1: the place itself
    spun: float = 0.0
    spinning: bool = False
    last_theta: float | None = None

    def goal(self) -> tuple[float, float]:
        """The point the search is going to now."""
        if self.vantage < 0:
            return self.place
        ring = 1 + self.vantage // VANTAGES
        angle = 2 * math.pi * (self.vantage % VANTAGES) / VANTAGES
        r = VANTAGE_RADIUS * ring
        return self.place[0] + r * math.cos(angle), self.place[1] + r * math.sin(angle)

    def update(self, s: TrackSample, speed: float) -> tuple[float, float]:
        """``(v, omega)`` of the search this tick."""
        gx, gy = self.goal()
        if not self.spinning and math.dist((s.x, s.y), (gx, gy)) <= NEAR_PLACE:
            self.spinning, self.spun, self.last_theta = True, 0.0, s.theta
        if not self.spinning:
            return heading_to(s, gx, gy, speed)
        if self.last_theta is not None:
            self.spun += abs(wrap(s.theta - self.last_theta))
        self.last_theta = s.theta
        if self.spun >= 2 * math.pi:
            self.vantage += 1
            self.spinning = False
        return 0.0, SEARCH_SPIN


@dataclass
class Controller:
    """The controller of one step; ``next_target`` is the box of the next step, if any."""

    step: Step
    next_target: str | None = None
    after_drop: bool = False
    t_start: float | None = None
    heading: float | None = None
    #: Where the camera last saw each box (the robot's own estimate).
    estimates: dict[str, tuple[float, float]] = field(default_factory=dict)
    search: Search | None = None
    #: Sim time each box was last seen.
    last_seen: dict[str, float] = field(default_factory=dict)
    #: What happened that a report should say (a box not where taught, a search).
    notes: list[str] = field(default_factory=list)
    lost_turn: float = 0.0
    _last_theta: float | None = None

    @property
    def speed(self) -> float:
        """The taught speed (positive; at least 0.2 m/s)."""
        value = self.step.params.get("speed", 0.4)
        return max(0.2, min(0.8, abs(float(value))))

    def end_place(self) -> tuple[float, float] | None:
        """Where the step ended when taught (None: an old model without it)."""
        p = self.step.params
        x, y = p.get("end.x"), p.get("end.y")
        return (float(x), float(y)) if isinstance(x, float) and isinstance(y, float) else None

    def update(self, ctx: Context) -> tuple[float, float, bool]:
        """``(v, omega, reached)`` for this tick."""
        s = ctx.sample
        if self.t_start is None:
            self.t_start = s.t
        for d in ctx.detections:
            self._saw(ctx, d)
        name = self.step.name
        if name.startswith("back-off") or (self.after_drop and s.t - self.t_start < BACK_OFF):
            return -0.3, 0.0, False
        if name.startswith("corridor"):
            return (*self._corridor(s), False)
        if name.startswith("wall-follow"):
            return (*self._wall(s, "right" if "right" in name else "left"), False)
        target = self.step.params.get("target")
        if isinstance(target, str) and (name.startswith("approach") or name.startswith("carry-to")):
            return self._approach(ctx, box_id(target))
        if self.next_target is not None:
            wanted = box_id(self.next_target)
            seen = next((d for d in ctx.detections if d.object_id == wanted), None)
            if seen is not None:
                v, w = self.speed, clip(K_BEARING * seen.bearing, MAX_TURN)
                return (*self._clear(s, v, w, wanted), False)
            found = self._find(ctx, wanted)
            if found is not None:
                return (*self._clear(s, *found, wanted), False)
        place = self.end_place()
        if place is not None:
            return (*heading_to(s, place[0], place[1], self.speed), False)
        turn = {"left": 0.3, "right": -0.3}.get(str(self.step.params.get("turn")), 0.0)
        return self.speed, turn, False

    def _clear(self, s: TrackSample, v: float, w: float, goal: str) -> tuple[float, float]:
        """Steer round a box the camera placed in the way (the laser passes over boxes):
        one within CLEAR_SIDE of the line ahead, nearer than CLEAR_AHEAD, turns the robot
        away from it, harder the nearer the line; the box sought and the held one do not."""
        cos, sin = math.cos(s.theta), math.sin(s.theta)
        for box, (bx, by) in self.estimates.items():
            if box in (goal, s.holding):
                continue
            ahead_m = (bx - s.x) * cos + (by - s.y) * sin
            side = -(bx - s.x) * sin + (by - s.y) * cos
            if 0.0 < ahead_m < CLEAR_AHEAD and abs(side) < CLEAR_SIDE:
                away = -1.0 if side > 0 else 1.0  # a box on the left: turn right
                turn = max(0.3, MAX_TURN * (1.0 - abs(side) / CLEAR_SIDE))
                return min(v, CLEAR_SPEED), away * turn
        return v, w

    def _saw(self, ctx: Context, d: Detection) -> None:
        place = seen_at(ctx.sample, d)
        taught = ctx.taught.get(d.object_id)
        if d.object_id not in self.estimates and taught and math.dist(place, taught) > MOVED:
            self.notes.append(
                f"{d.object_id} seen at ({place[0]:.2f}, {place[1]:.2f}), "
                f"{math.dist(place, taught):.2f} m from its taught place"
            )
        self.estimates[d.object_id] = place
        self.last_seen[d.object_id] = ctx.sample.t

    def _find(self, ctx: Context, wanted: str) -> tuple[float, float] | None:
        """Go to where ``wanted`` was last seen or taught, and search there."""
        s = ctx.sample
        if s.t - self.last_seen.get(wanted, -math.inf) < LOST_GRACE:
            return 0.0, 0.0  # just lost (a camera dropout): wait for it
        if self.search is None:
            place = self.estimates.get(wanted) or ctx.taught.get(wanted)
            if place is None:
                return None
            self.search = Search(place)
        before = self.search.vantage
        v, w = self.search.update(s, self.speed)
        if self.search.vantage != before and before == -1:
            self.notes.append(
                f"{wanted} not in view at its place ({self.search.place[0]:.2f}, "
                f"{self.search.place[1]:.2f}): searching with the camera"
            )
        return v, w

    def _corridor(self, s: TrackSample) -> tuple[float, float]:
        # Centre only between walls about as near as taught; elsewhere (the room the
        # corridor starts from) head for where the step ended when taught.
        if self.heading is None:
            self.heading = s.theta
        left, right = s.values.get("wall.left"), s.values.get("wall.right")
        taught = max(float(self.step.params.get(k, 0.6)) for k in ("wall.left", "wall.right"))
        if left is not None and right is not None and max(left, right) <= 1.5 * taught:
            self.heading = s.theta
            return self.speed, clip(K_CORRIDOR * (left - right), MAX_TURN)
        place = self.end_place()
        if place is not None:
            return heading_to(s, place[0], place[1], self.speed)
        return self.speed, clip(-K_BEARING * wrap(s.theta - self.heading), MAX_TURN)

    def _wall(self, s: TrackSample, side: str) -> tuple[float, float]:
        sign = -1.0 if side == "right" else 1.0  # omega that turns toward the wall
        target = float(self.step.params.get(f"wall.{side}", 0.5))
        clearance = s.values.get(f"wall.{side}")
        front = s.values.get("wall.front")
        turned = 0.0 if self._last_theta is None else abs(wrap(s.theta - self._last_theta))
        self._last_theta = s.theta
        # A wall ahead nearer than the taught clearance is the next wall to follow: turn
        # now, so that it ends up at that clearance once on the side.
        if front is not None and front < max(FRONT_STOP, min(target, FRONT_TURN_MAX)):
            return 0.1, -sign * MAX_TURN  # a wall ahead: turn away from the followed one
        if clearance is None:
            self.lost_turn += turned
            place = self.end_place()
            if self.lost_turn < LOST_TURN or place is None:
                return self.speed * 0.7, sign * 0.6  # lost it: curve toward that side
            return heading_to(s, place[0], place[1], self.speed)
        self.lost_turn = 0.0
        return self.speed, clip(sign * K_WALL * (clearance - target), MAX_TURN)

    def _approach(self, ctx: Context, wanted: str) -> tuple[float, float, bool]:
        stop = float(self.step.params.get("closest", 0.4))
        seen = next((d for d in ctx.detections if d.object_id == wanted), None)
        if seen is None:
            found = self._find(ctx, wanted)
            return (*found, False) if found is not None else (0.0, SEARCH_SPIN, False)
        self.search = None
        gap = seen.distance - stop
        if gap <= 0.005 and abs(seen.bearing) < 0.08:
            return 0.0, 0.0, True
        w = clip(K_BEARING * seen.bearing, MAX_TURN)
        v = 0.0 if abs(seen.bearing) > 0.35 else max(0.03, min(self.speed, 0.8 * gap))
        if gap <= 0.005:
            v = 0.0
        return v, w, False


#: A sensed end event counts only once this fraction of the step's taught duration has
#: passed: the left wall that ends a wall-follow "appears" at the doorway it was taught at,
#: not at the first alcove. Gripper events are the teacher's own actions and count at once,
#: and so does a box's: where a box comes into view depends on where it stands now.
MIN_FRACTION = 0.5


def fired(event: EndEvent, sample: TrackSample, t_start: float, duration: float) -> bool:
    """Whether ``event`` holds at ``sample`` (``end``: the taught duration has passed)."""
    if event.kind == "end":
        return sample.t - t_start >= duration
    if event.feature == "gripper.holding":
        holding = 1.0 if sample.holding else 0.0
        return event.value is not None and holding == event.value
    # A box coming into view is the event wherever it happens (the boxes may have moved).
    box_appears = event.kind == "appear" and event.feature.startswith("object.")
    if not box_appears and sample.t - t_start < MIN_FRACTION * duration:
        return False
    value = sample.values.get(event.feature)
    if event.kind == "appear":
        return value is not None
    if event.kind == "disappear":
        return value is None
    if value is None or event.value is None:
        return False
    return value <= event.value if event.kind == "below" else value >= event.value
