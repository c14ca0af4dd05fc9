"""A robot run for a performance: a taught map, and the ground truth written at the end.

A performing robot knows only what it could know. With ``--taught-map FILE`` the map it
serves carries the boxes where the demonstrations left them (the layout recorded in the
task model), not where the simulation has them now: a box moved since is found by the
camera or not at all.

With ``--truth-out FILE`` the robot writes, when it stops, what really happened: every
box's centre ``(x, y, z)`` and its resting height, the held box, the gripper, and the
true path at 10 Hz. It is written once, after the fact, for judging a performance (the
one place the simulator's object positions are read by anyone but the simulator).
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import msgspec

from protocol.errors import ApprenticeError
from protocol.messages import MapObject
from services.robot.translate import sim_errors
from sim.robot import HALF_LENGTH, HALF_WIDTH
from sim.worlds import load

if TYPE_CHECKING:  # the simulation (MuJoCo) loads only where a robot runs
    from sim.simulation import Simulation

log = logging.getLogger("apprentice.robot")

__all__ = ["BODY_RADIUS", "Truth", "load_taught_map", "save_taught_map", "start_clearance"]

#: True path samples kept at most (an hour at 10 Hz).
MAX_PATH = 36_000


#: The robot's body reaches this far from its axle centre (the chassis' half diagonal), m.
BODY_RADIUS = math.hypot(HALF_LENGTH, HALF_WIDTH)


def start_clearance(
    world: str, x: float, y: float, boxes: Sequence[MapObject] | None = None
) -> float:
    """How far the robot's body at ``(x, y)`` (any heading) stays off every wall and pillar
    of ``world`` and every box of ``boxes`` (default: the world's own), m (negative: it
    would overlap one)."""
    with sim_errors():  # an unknown world, as the project's error
        built = load(world)
    gaps = []
    for w in built.walls:
        dx, dy = w.x2 - w.x1, w.y2 - w.y1
        u = max(0.0, min(1.0, ((x - w.x1) * dx + (y - w.y1) * dy) / ((dx * dx + dy * dy) or 1.0)))
        gaps.append(math.dist((x, y), (w.x1 + u * dx, w.y1 + u * dy)) - w.thickness / 2)
    gaps += [math.dist((x, y), (o.x, o.y)) - o.radius for o in built.obstacles]
    placed = [(b.x, b.y, b.size) for b in built.objects] if boxes is None else []
    placed += [(b.x, b.y, b.size) for b in boxes or []]
    gaps += [math.dist((x, y), (bx, by)) - size / math.sqrt(2) for bx, by, size in placed]
    return min(gaps, default=math.inf) - BODY_RADIUS


def load_taught_map(path: Path) -> tuple[MapObject, ...]:
    """The boxes of a taught-map file: a JSON list of ``{object_id, color, x, y, size}``."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise ApprenticeError(f"cannot read taught map {path}: {exc}") from None
    try:
        return tuple(msgspec.json.decode(data, type=list[MapObject]))
    except (msgspec.ValidationError, msgspec.DecodeError) as exc:
        raise ApprenticeError(
            f"{path}: expected a JSON list of boxes {{object_id, color, x, y, size}}: {exc}"
        ) from None


def save_taught_map(objects: list[MapObject], path: Path) -> None:
    """Write a taught-map file (what :func:`load_taught_map` reads)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(msgspec.json.encode(objects))


def check_taught_map(objects: tuple[MapObject, ...], sim: Simulation) -> None:
    """Refuse a taught map naming a box this world does not have."""
    known = {b.object_id for b in sim.world.objects}
    unknown = [o.object_id for o in objects if o.object_id not in known]
    if unknown:
        raise ApprenticeError(
            f"taught map names boxes this world does not have: {', '.join(unknown)} "
            f"(world {sim.world.name} has {', '.join(sorted(known)) or 'none'})"
        )


class Truth:
    """Keeps the true path; writes the world's final state when the robot stops."""

    def __init__(self, sim: Simulation, path: Path) -> None:
        self.path = Path(path)
        self.rest = {k: v[2] for k, v in sim.object_positions().items()}
        self.poses: list[tuple[float, float, float]] = []

    def tick(self, sim: Simulation) -> None:
        """Keep the true position at this tick."""
        if len(self.poses) < MAX_PATH:
            pose = sim.pose_tuple()
            self.poses.append((round(sim.t, 3), round(pose[0], 4), round(pose[1], 4)))

    def write(self, sim: Simulation) -> None:
        """Write the ground truth (never raises: a failed write is logged)."""
        gripper = sim.gripper.status()
        truth: dict[str, Any] = {
            "t": sim.t,
            "boxes": {k: [round(c, 4) for c in v] for k, v in sim.object_positions().items()},
            "rest_z": {k: round(z, 4) for k, z in self.rest.items()},
            "holding": gripper.holding,
            "open": gripper.open,
            "raised": gripper.raised,
            "path": self.poses,
        }
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.write_text(json.dumps(truth) + "\n")
        except OSError as exc:
            log.error("could not write the ground truth to %s: %s", self.path, exc)
