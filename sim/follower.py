"""Path following on the wheels: pure pursuit with speed limits for turns and stops.

The follower steers towards a point one lookahead distance further along the path,
turns on the spot when that point is far off the heading, slows for sharp corners and
for the final stop (so the robot stops on its goal instead of overshooting), and limits
acceleration like a real motor controller would. It knows nothing of MuJoCo: it maps a
pose and a path to the body velocity ``(v, omega)`` the wheels should produce.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sim.robot import MAX_SPEED

XY = tuple[float, float]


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
        p = np.asarray(self.points, dtype=float).reshape(-1, 2)
        seg = np.hypot(*np.diff(p, axis=0).T) if len(p) > 1 else np.zeros(0)
        self._xy = p
        self.s = np.concatenate([[0.0], np.cumsum(seg)])
        self.corner_speed = self._corner_speeds()

    @property
    def length(self) -> float:
        """Total arc length, metres."""
        return float(self.s[-1])

    def extend(self, points: list[XY]) -> float:
        """Append ``points`` (the first equals the current end) and return the new end's s."""
        self.points = [*self.points, *points[1:]]
        self._recompute()
        return self.length

    def _corner_speeds(self) -> np.ndarray:
        """Speed allowed at each vertex: slow for sharp turns, stop at the end."""
        p, n = self._xy, len(self._xy)
        speeds = np.full(n, np.inf)
        for i in range(1, n - 1):
            a = math.atan2(p[i, 1] - p[i - 1, 1], p[i, 0] - p[i - 1, 0])
            b = math.atan2(p[i + 1, 1] - p[i, 1], p[i + 1, 0] - p[i, 0])
            turn = abs(wrap(b - a))
            speeds[i] = max(0.08, math.cos(min(turn, math.pi / 2)) * 1.2 - 0.1)
        speeds[-1] = 0.0
        return speeds

    def point_at(self, s: float) -> XY:
        """The point at arc length ``s`` (clamped to the ends)."""
        s = min(max(s, 0.0), self.length)
        i = int(np.searchsorted(self.s, s, side="right") - 1)
        i = min(i, len(self.s) - 2) if len(self.s) > 1 else 0
        if len(self.s) == 1:
            return (float(self._xy[0, 0]), float(self._xy[0, 1]))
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
            s = s0 + f * (s1 - s0)
            s = min(max(s, s_from), s_from + window)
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

    def reset(self) -> None:
        """Forget the last command (after the robot stopped)."""
        self.speed = self.omega = 0.0

    def brake(self, dt: float) -> tuple[float, float]:
        """Slow down to a standstill at the deceleration limit."""
        return self._limit(0.0, 0.0, dt)

    def command(
        self, pose: tuple[float, float, float], route: Route, s: float, dt: float
    ) -> tuple[float, float, bool]:
        """``(v, omega, arrived)`` for the robot at ``pose``, ``s`` metres along ``route``."""
        lim = self.limits
        x, y, theta = pose
        wanted = -1.0 if route.reverse else 1.0
        if self.speed < 1e-3:
            self.direction = wanted
        elif wanted != self.direction:  # change of direction: brake straight first
            return (*self._limit(0.0, 0.0, dt), False)
        # Reversing is pure pursuit for a robot facing backwards; omega keeps its sign.
        heading = wrap(theta + math.pi) if self.direction < 0 else theta
        end = route.point_at(route.length)
        to_end = math.hypot(end[0] - x, end[1] - y)
        remaining = route.length - s
        if to_end < self.goal_tolerance and remaining < 0.2:
            return (*self._limit(0.0, 0.0, dt), True)
        # Overshot by a little after driving the route (the goal is now just behind):
        # stop rather than turn back.
        behind = abs(wrap(math.atan2(end[1] - y, end[0] - x) - heading)) > math.pi / 2
        if behind and s > 0.0 and remaining < 0.2 and to_end < 0.1:
            return (*self._limit(0.0, 0.0, dt), True)
        look = min(0.3 + 0.5 * self.speed, 0.9)
        tx, ty = end if remaining < look else route.point_at(s + look)
        dist = max(math.hypot(tx - x, ty - y), 1e-6)
        alpha = wrap(math.atan2(ty - y, tx - x) - heading)
        if abs(alpha) > math.radians(50):
            # Far off the heading: stop and turn on the spot towards the path.
            w = math.copysign(min(lim.max_omega, 2.5 * abs(alpha)), alpha)
            return (*self._limit(0.0, w, dt, turning=True), False)
        curvature = 2.0 * math.sin(alpha) / dist
        speed = min(lim.cruise, lim.max_speed, route.speed_limit(s, lim.decel * 0.5))
        # The last stretch is braked on the straight-line distance left, for an exact stop.
        speed = min(speed, math.sqrt(lim.decel * to_end) + lim.creep)
        if abs(curvature) > 1e-6:
            speed = min(speed, math.sqrt(lim.lateral_accel / abs(curvature)))
            speed = min(speed, lim.max_omega / abs(curvature))
        return (*self._limit(speed, speed * curvature, dt), False)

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
