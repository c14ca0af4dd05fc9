"""Path following on the wheels: pure pursuit with speed limits for turns and stops.

The follower steers towards a point one lookahead distance further along the path. At a
sharp corner (more than :data:`SHARP_TURN`) it stops on the corner and turns on the spot,
as a careful teacher would, instead of cutting across; gentler bends are driven through,
slower the sharper they are. It brakes on the distance left so the robot stops on its
goal, and limits acceleration like a motor controller. It knows nothing of MuJoCo: it
maps a pose and a path to the body velocity ``(v, omega)`` the wheels should produce.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim.robot import MAX_SPEED

XY = tuple[float, float]

#: Corners turning more than this are stopped at and turned on the spot, radians.
SHARP_TURN = math.radians(45)
#: A target further off the heading than this is turned to on the spot, radians.
TURN_ON_SPOT = math.radians(50)


def wrap(angle: float) -> float:
    """``angle`` wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


@dataclass
class Limits:
    """Speed and acceleration limits of the base (SI units)."""

    cruise: float = 0.5
    max_speed: float = MAX_SPEED
    max_omega: float = 1.5
    accel: float = 0.8
    decel: float = 1.0
    alpha: float = 4.0
    lateral_accel: float = 0.6
    creep: float = 0.04


@dataclass
class Route:
    """A polyline to drive, with arc lengths, and where along it each waypoint lies."""

    points: list[XY]
    markers: list[float] = field(default_factory=list)
    reverse: bool = False

    def __post_init__(self) -> None:
        self._recompute()

    def _recompute(self) -> None:
        kept = [self.points[0]]
        for q in self.points[1:]:  # zero-length segments have no direction
            if math.hypot(q[0] - kept[-1][0], q[1] - kept[-1][1]) > 1e-6:
                kept.append(q)
        self.points = kept
        p = np.asarray(kept, dtype=float).reshape(-1, 2)
        seg = np.hypot(*np.diff(p, axis=0).T) if len(p) > 1 else np.zeros(0)
        self._xy = p
        self.s = np.concatenate([[0.0], np.cumsum(seg)])
        self.corner_speed, self.stops = self._corners()

    @property
    def length(self) -> float:
        """Total arc length, metres."""
        return float(self.s[-1])

    def extend(self, points: list[XY]) -> float:
        """Append ``points`` (the first equals the current end) and return the new end's s."""
        self.points = [*self.points, *points[1:]]
        self._recompute()
        return self.length

    def _corners(self) -> tuple[np.ndarray, np.ndarray]:
        """Speed allowed at each vertex, and the arc lengths where the robot must stop."""
        p, n = self._xy, len(self._xy)
        speeds = np.full(n, np.inf)
        stops = []
        for i in range(1, n - 1):
            a = math.atan2(p[i, 1] - p[i - 1, 1], p[i, 0] - p[i - 1, 0])
            b = math.atan2(p[i + 1, 1] - p[i, 1], p[i + 1, 0] - p[i, 0])
            turn = abs(wrap(b - a))
            if turn > SHARP_TURN:
                speeds[i] = 0.0
                stops.append(self.s[i])
            else:  # 0.6 m/s straight on, 0.29 at a 20 degree bend, 0.1 from 38 degrees
                speeds[i] = max(0.1, 0.6 - 0.9 * turn)
        speeds[-1] = 0.0
        stops.append(self.s[-1])
        return speeds, np.asarray(stops)

    def next_stop(self, s: float) -> float:
        """Arc length of the first stop (sharp corner or the end) after ``s``."""
        later = self.stops[self.stops > s + 1e-9]
        return float(later[0]) if len(later) else self.length

    def point_at(self, s: float) -> XY:
        """The point at arc length ``s`` (clamped to the ends)."""
        if len(self.s) == 1:
            return (float(self._xy[0, 0]), float(self._xy[0, 1]))
        s = min(max(s, 0.0), self.length)
        i = min(int(np.searchsorted(self.s, s, side="right") - 1), len(self.s) - 2)
        seg = self.s[i + 1] - self.s[i]
        f = 0.0 if seg <= 0 else (s - self.s[i]) / seg
        a, b = self._xy[i], self._xy[i + 1]
        return (float(a[0] + f * (b[0] - a[0])), float(a[1] + f * (b[1] - a[1])))

    def project(self, p: XY, s_from: float, window: float) -> float:
        """Arc length of the path point nearest ``p``, searched in ``[s_from, s_from + window]``."""
        best_s, best_d = s_from, math.inf
        xy = self._xy
        for i in range(len(xy) - 1):
            s0, s1 = self.s[i], self.s[i + 1]
            if s1 < s_from or s0 > s_from + window:
                continue
            a, b = xy[i], xy[i + 1]
            ab = b - a
            denom = float(ab @ ab)
            f = 0.0 if denom == 0 else float(np.clip((np.asarray(p) - a) @ ab / denom, 0, 1))
            s = min(max(s0 + f * (s1 - s0), s_from), s_from + window)
            q = self.point_at(s)
            d = math.hypot(q[0] - p[0], q[1] - p[1])
            if d < best_d:
                best_s, best_d = s, d
        return best_s

    def remaining(self, s: float, max_points: int) -> list[XY]:
        """The path still ahead of arc length ``s``, at most ``max_points`` vertices."""
        ahead = [self.point_at(s)] + [
            (float(x), float(y)) for (x, y), si in zip(self._xy, self.s, strict=True) if si > s
        ]
        if len(ahead) > max_points:  # keep the ends, thin the middle evenly
            idx = np.linspace(0, len(ahead) - 1, max_points).round().astype(int)
            ahead = [ahead[i] for i in idx]
        return ahead

    def speed_limit(self, s: float, decel: float) -> float:
        """Fastest speed at ``s`` from which every later vertex's limit can still be met."""
        ahead = self.s > s
        if not ahead.any():
            return 0.0
        d = self.s[ahead] - s
        return float(np.min(np.sqrt(self.corner_speed[ahead] ** 2 + 2 * decel * d)))


class PurePursuit:
    """Turns a pose and a :class:`Route` into a body velocity command, with limits."""

    def __init__(self, limits: Limits | None = None, goal_tolerance: float = 0.03) -> None:
        self.limits = limits or Limits()
        self.goal_tolerance = goal_tolerance
        self.speed = 0.0  # along the driving direction, >= 0
        self.direction = 1.0  # -1 while reversing
        self.omega = 0.0

    @property
    def v(self) -> float:
        """The last commanded forward speed (negative when reversing), m/s."""
        return self.direction * self.speed

    def brake(self, dt: float) -> tuple[float, float]:
        """Slow down to a standstill at the deceleration limit."""
        return self._limit(0.0, 0.0, dt)

    def turn(self, omega: float, dt: float) -> tuple[float, float]:
        """Turn on the spot at ``omega`` (rad/s), within the acceleration limits."""
        return self._limit(0.0, omega, dt, turning=True)

    def command(
        self, pose: tuple[float, float, float], route: Route, s: float, dt: float
    ) -> tuple[float, float, float, bool]:
        """``(v, omega, s, arrived)`` for the robot at ``pose``, ``s`` metres along ``route``.

        The returned ``s`` has moved past a stop corner the robot has reached.
        """
        lim = self.limits
        x, y, theta = pose
        wanted = -1.0 if route.reverse else 1.0
        if self.speed < 1e-3:
            self.direction = wanted
        elif wanted != self.direction:  # change of direction: brake straight first
            return (*self._limit(0.0, 0.0, dt), s, False)
        # Reversing is pure pursuit for a robot facing backwards; omega keeps its sign.
        heading = wrap(theta + math.pi) if self.direction < 0 else theta
        while True:
            stop = route.next_stop(s)
            sx, sy = route.point_at(stop)
            to_stop = math.hypot(sx - x, sy - y)
            # Reached, or passed by a little after driving up to it (now just behind):
            # either way it is done; do not turn back for a few centimetres.
            behind = abs(wrap(math.atan2(sy - y, sx - x) - heading)) > math.pi / 2
            near = stop - s < 0.2 and (
                to_stop < self.goal_tolerance or (behind and s > 0.0 and to_stop < 0.1)
            )
            if not near:
                break
            if stop >= route.length - 1e-9:
                return (*self._limit(0.0, 0.0, dt), route.length, True)
            if self.speed > 0.05:  # a corner stop: come to rest on it first
                return (*self._limit(0.0, 0.0, dt), s, False)
            s = stop + 1e-6
        look = min(0.3 + 0.5 * self.speed, 0.9)
        tx, ty = (sx, sy) if stop - s < look else route.point_at(s + look)
        dist = max(math.hypot(tx - x, ty - y), 1e-6)
        alpha = wrap(math.atan2(ty - y, tx - x) - heading)
        if abs(alpha) > TURN_ON_SPOT:
            w = math.copysign(min(lim.max_omega, 2.5 * abs(alpha)), alpha)
            return (*self._limit(0.0, w, dt, turning=True), s, False)
        curvature = 2.0 * math.sin(alpha) / dist
        speed = min(lim.cruise, lim.max_speed, route.speed_limit(s, lim.decel * 0.5))
        # Braked on the straight-line distance to the stop, so it ends on the point.
        speed = min(speed, math.sqrt(lim.decel * to_stop) + lim.creep)
        if abs(curvature) > 1e-6:
            speed = min(speed, math.sqrt(lim.lateral_accel / abs(curvature)))
            speed = min(speed, lim.max_omega / abs(curvature))
        return (*self._limit(speed, speed * curvature, dt), s, False)

    def _limit(
        self, speed: float, w: float, dt: float, turning: bool = False
    ) -> tuple[float, float]:
        """Apply acceleration limits to the wanted ``(speed, w)``; return ``(v, omega)``."""
        lim = self.limits
        dv = speed - self.speed
        step = lim.accel * dt if dv > 0 else lim.decel * dt
        self.speed += max(-step, min(step, dv))
        if turning and self.speed > 1e-3:
            w *= 0.3  # still rolling: arc gently while the speed bleeds off
        dw = w - self.omega
        self.omega += max(-lim.alpha * dt, min(lim.alpha * dt, dw))
        return self.v, self.omega
