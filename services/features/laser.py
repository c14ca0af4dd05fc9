"""Wall clearances from one laser scan: the geometry behind ``wall.left/right/front``.

The laser sits on the robot's centreline above the axle and sweeps -90..+90 degrees in
the robot frame (0 ahead, +90 to the left). A feature looks at the beams within
:data:`SECTOR_HALF_WIDTH` (20 degrees) of its direction and reports the clearance
between the robot's body and the nearest thing those beams hit:

- left/right: the hit's lateral distance from the centreline, ``r * |sin(a)|`` plus the
  laser's lateral offset, minus the robot's half-width;
- front: the hit's distance ahead of the laser, ``r * cos(a)``, minus the distance from
  the laser to the front bumper.

A beam that reads exactly ``range_max`` hit nothing and is ignored. Beyond the laser's
span the side sectors are half sectors (70..90 degrees), which is all a 180-degree laser
sees there.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from protocol.messages import Scan

#: Half the angular width of each wall sector, radians (the sectors are +-20 degrees).
SECTOR_HALF_WIDTH = math.radians(20.0)

# Pioneer 2-DX-like body (issue [B]; ``sim/models/pioneer.xml`` and ``sim.robot``). They
# are constants here so the feature service does not load MuJoCo; a test holds them
# equal to the robot model.
#: Half the robot's width, metres (0.38 m across the wheels).
ROBOT_HALF_WIDTH = 0.19
#: Laser's sideways offset from the centreline, metres (mounted on the centreline).
LASER_LATERAL_OFFSET = 0.0
#: Distance from the laser to the front bumper, metres: the laser sits above the axle
#: centre and the chassis reaches 0.22 m ahead of it (0.44 m long).
LASER_TO_FRONT = 0.22

Side = Literal["left", "right", "front"]

_DIRECTIONS: dict[str, float] = {"left": math.pi / 2, "right": -math.pi / 2, "front": 0.0}

# Beams whose angle lies within this of a sector edge still count: angles are sums of
# float increments, and 90 degrees must not fall out of the +-20 degree left sector.
_ANGLE_SLACK = 1e-9


def beam_angles(scan: Scan) -> np.ndarray:
    """The angle of every beam of ``scan``, radians in the robot frame."""
    return scan.angle_min + scan.angle_increment * np.arange(len(scan.ranges), dtype=float)


def clearance(scan: Scan, side: Side, *, half_width: float = SECTOR_HALF_WIDTH) -> float | None:
    """Clearance in metres between the robot body and the nearest hit in ``side``'s sector.

    ``None`` when no beam of that sector hit anything. A negative raw clearance (a hit
    inside the body's outline, e.g. the front corner of a wall seen at 70 degrees) reads 0.
    """
    if side not in _DIRECTIONS:
        raise ValueError(f"unknown sector {side!r}: expected one of {', '.join(_DIRECTIONS)}")
    ranges = np.asarray(scan.ranges, dtype=float)
    if ranges.size == 0:
        return None
    angles = beam_angles(scan)
    # A 3-beam median removes single-beam spikes (a noisy beam, a grazing hit) so the
    # minimum below reads the wall, not one outlier; a no-hit beam counts as infinitely
    # far so it never pulls a hit down.
    hits = np.where(ranges >= scan.range_max, np.inf, ranges)
    smoothed = _median3(hits)
    in_sector = np.abs(_wrap(angles - _DIRECTIONS[side])) <= half_width + _ANGLE_SLACK
    valid = in_sector & np.isfinite(smoothed) & (hits < np.inf)
    if not valid.any():
        return None
    r, a = smoothed[valid], angles[valid]
    if side == "front":
        gaps = r * np.cos(a) - LASER_TO_FRONT
    else:
        gaps = r * np.abs(np.sin(a)) + LASER_LATERAL_OFFSET - ROBOT_HALF_WIDTH
    return max(0.0, float(gaps.min()))


def _median3(values: np.ndarray) -> np.ndarray:
    """Median of each value and its two neighbours (edges repeat the end value)."""
    if values.size < 3:
        return values.copy()
    padded = np.concatenate(([values[0]], values, [values[-1]]))
    stacked = np.stack((padded[:-2], padded[1:-1], padded[2:]))
    return np.median(stacked, axis=0)


def _wrap(angles: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi]."""
    return np.arctan2(np.sin(angles), np.cos(angles))
