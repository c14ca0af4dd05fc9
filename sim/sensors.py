"""The laser range finder and the camera model, both ray casts against the world's geoms.

Both look only at geom groups 0 (walls, obstacles) and 1 (boxes): the robot's own geoms
are in groups 2 and 3, so no ray ever stops on the robot (``bodyexclude`` could skip just
one body, and the robot has several).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import mujoco
import numpy as np
import numpy.typing as npt

from sim.errors import SimError
from sim.robot import GROUP_OBJECTS, GROUP_WORLD
from sim.types import Detection

#: Ray filter: 1 for each geom group a sensor sees (mjNGROUP = 6 groups).
WORLD_GROUPS = np.zeros(6, dtype=np.uint8)
WORLD_GROUPS[[GROUP_WORLD, GROUP_OBJECTS]] = 1


class Laser:
    """A planar laser: ``beams`` rays over ``fov`` radians centred ahead, noisy ranges."""

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        *,
        site: str = "laser",
        beams: int = 181,
        fov: float = math.pi,
        range_max: float = 8.0,
        noise: float = 0.01,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.model, self.data = model, data
        self.site = model.site(site).id
        self.beams, self.range_max, self.noise = beams, range_max, noise
        self.angle_min = -fov / 2
        self.angle_increment = fov / (beams - 1) if beams > 1 else 0.0
        angles = self.angle_min + self.angle_increment * np.arange(beams)
        # Beam directions in the sensor frame; rotated into the world frame per scan so a
        # tilting chassis tilts the scan plane, as on a real robot.
        self._local = np.stack([np.cos(angles), np.sin(angles), np.zeros(beams)], axis=1)
        self._rng = rng if rng is not None else np.random.default_rng(0)
        self._geomid = np.zeros(beams, dtype=np.int32)
        self._dist = np.zeros(beams, dtype=np.float64)

    def scan(self) -> npt.NDArray[np.float64]:
        """One scan: ``beams`` ranges in metres; a beam that hits nothing reads ``range_max``."""
        d = self.data
        origin = d.site_xpos[self.site].copy()
        rot = d.site_xmat[self.site].reshape(3, 3)
        vec = (self._local @ rot.T).reshape(-1)
        # One C call for every beam; flg_static=1 so the walls (static, on the world body)
        # count, bodyexclude=-1 because the group filter already hides the robot, and the
        # cutoff stops the search at the sensor's range.
        mujoco.mj_multiRay(
            self.model,
            d,
            origin,
            vec,
            WORLD_GROUPS,
            1,
            -1,
            self._geomid,
            self._dist,
            None,
            self.beams,
            self.range_max,
        )
        hit = (self._geomid >= 0) & (self._dist >= 0) & (self._dist <= self.range_max)
        ranges = np.full(self.beams, self.range_max)
        noisy = self._dist[hit] + self._rng.normal(0.0, self.noise, int(hit.sum()))
        ranges[hit] = np.clip(noisy, 0.0, self.range_max)
        return ranges


@dataclass(frozen=True)
class CameraNoise:
    """A seeded model of an imperfect box detector (all zero: the exact geometric camera).

    Each tick, for each box that is geometrically in view: its distance gets Gaussian
    noise of ``distance_sigma`` metres; with probability ``miss`` it is not reported on
    that tick alone (an isolated missed detection); with probability ``dropout`` a short
    dropout starts, and the box is not reported for 2 to ``dropout_ticks`` ticks in a row
    (the detector losing a track for a moment). Bearings are left exact.
    """

    distance_sigma: float = 0.0
    miss: float = 0.0
    dropout: float = 0.0
    dropout_ticks: int = 5

    def __post_init__(self) -> None:
        if not 0.0 <= self.distance_sigma <= 1.0:
            raise SimError(f"camera distance_sigma must be in [0, 1] m, got {self.distance_sigma}")
        for name in ("miss", "dropout"):
            value = getattr(self, name)
            if not 0.0 <= value < 1.0:
                raise SimError(f"camera {name} must be a probability in [0, 1), got {value}")
        if not 2 <= self.dropout_ticks <= 100:
            raise SimError(f"camera dropout_ticks must be in [2, 100], got {self.dropout_ticks}")

    @property
    def exact(self) -> bool:
        """True when the model changes nothing."""
        return self.distance_sigma == 0.0 and self.miss == 0.0 and self.dropout == 0.0


class Camera:
    """Reports the colored boxes in view: inside the field of view, in range, not occluded.

    With a :class:`CameraNoise` the reports are degraded by it, seeded by ``rng``.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        boxes: Iterable[tuple[str, str]],
        *,
        site: str = "camera",
        fov: float = math.radians(60),
        range_max: float = 4.0,
        noise: CameraNoise | None = None,
        rng: np.random.Generator | None = None,
    ) -> None:
        self.model, self.data = model, data
        self.site = model.site(site).id
        self.fov, self.range_max = fov, range_max
        self.noise = noise or CameraNoise()
        self._rng = rng if rng is not None else np.random.default_rng(0)
        self._dropped: dict[str, int] = {}  # box -> ticks of its dropout still to run
        self._recovered: set[str] = set()  # boxes whose dropout ended on the last tick
        self._boxes = [
            (object_id, color, model.body(object_id).id, model.geom(object_id).id)
            for object_id, color in boxes
        ]
        self._geomid = np.zeros(1, dtype=np.int32)

    def detections(
        self, pose: tuple[float, float, float], exclude: str | None = None
    ) -> list[Detection]:
        """Boxes seen from the robot at ``pose``; ``exclude`` (the held box) is not reported.

        Bearing (robot frame, radians) and distance (metres, horizontal) are measured from
        the robot's pose; the field of view and the occlusion rays from the camera.
        """
        d = self.data
        cam = d.site_xpos[self.site]
        cam_heading = pose[2]
        # The held box hangs right under the camera: it neither counts nor hides anything.
        skip = next((body for oid, _, body, _ in self._boxes if oid == exclude), -1)
        out: list[Detection] = []
        for object_id, color, body, geom in self._boxes:
            if object_id == exclude:
                continue
            bx, by, bz = d.xpos[body]
            distance = math.hypot(bx - pose[0], by - pose[1])
            if distance > self.range_max:
                continue
            view = math.atan2(by - cam[1], bx - cam[0]) - cam_heading
            view = (view + math.pi) % (2 * math.pi) - math.pi
            if abs(view) > self.fov / 2:
                continue
            if not self._visible(cam, np.array([bx, by, bz]), geom, skip):
                continue
            bearing = math.atan2(by - pose[1], bx - pose[0]) - pose[2]
            bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
            out.append(Detection(object_id, color, bearing, distance))
        return out if self.noise.exact else self._degrade(out)

    def _degrade(self, seen: list[Detection]) -> list[Detection]:
        """Apply the noise model to one tick's exact detections (draws in a fixed order)."""
        noise, rng = self.noise, self._rng
        kept: list[Detection] = []
        for det in seen:
            left = self._dropped.get(det.object_id, 0)
            # Draw every number for every box each tick, so one box's dropout does not
            # shift the random stream of the others.
            u_drop, u_miss = rng.random(), rng.random()
            length = int(rng.integers(2, noise.dropout_ticks + 1))
            err = rng.normal(0.0, noise.distance_sigma) if noise.distance_sigma > 0 else 0.0
            if left > 0:
                self._dropped[det.object_id] = left - 1
                if left == 1:
                    self._recovered.add(det.object_id)
                continue
            if det.object_id in self._recovered:
                # The tick after a dropout the track is back: a dropout is one short gap,
                # never two run together.
                self._recovered.discard(det.object_id)
            elif u_drop < noise.dropout:
                self._dropped[det.object_id] = length - 1
                continue
            elif u_miss < noise.miss:
                continue
            distance = min(max(det.distance + err, 0.0), self.range_max)
            kept.append(Detection(det.object_id, det.color, det.bearing, distance))
        return kept

    def _visible(self, cam: np.ndarray, center: np.ndarray, geom: int, skip: int) -> bool:
        """True when a ray from the camera to the box centre or one of its sides hits it first."""
        size = float(self.model.geom_size[geom][0])
        los = center - cam
        side = np.array([-los[1], los[0], 0.0])
        norm = np.linalg.norm(side)
        side = side / norm * size * 0.8 if norm > 0 else side
        for target in (center, center + side, center - side):
            vec = target - cam
            length = float(np.linalg.norm(vec))
            if length <= 0:
                return True
            # mj_ray returns the distance in units of |vec|: normalise to read metres.
            # bodyexclude=skip lets the ray pass through the held box.
            dist = mujoco.mj_ray(
                self.model, self.data, cam, vec / length, WORLD_GROUPS, 1, skip, self._geomid
            )
            if self._geomid[0] == geom and 0 <= dist <= length + size:
                return True
        return False
