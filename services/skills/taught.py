"""What the demonstrations showed of the world: the taught layout of a task model.

A performing robot may know the map as it was taught, never where the boxes are now.
When a task is built, :func:`taught_layout` records, from the demonstrations:

- ``boxes``: the map the robot published for the demonstrations' world (walls fixed,
  boxes where the world places them), each box the teacher took placed where the track
  shows it was taken (the pose at the grasp, :data:`GRASP_OFFSET` ahead of the axle);
- ``placed`` and ``spacing``: where each carried box was put down (where the camera saw
  it just after the release), and how far it then stood from the other box of its colour
  (median over the demonstrations);
- ``landmarks``: per demonstration, the path position at each segment boundary (where a
  taught behavior ended and the next began), at each corner of its path and at its end:
  the route a verdict checks.

The performer steers by ``boxes``; the verdict (:mod:`services.skills.verdict`) reads
``spacing`` and ``landmarks``. Pure: no Zenoh.
"""

from __future__ import annotations

import itertools
import math
import statistics
from collections.abc import Sequence

import msgspec

from protocol.messages import GRASP_OFFSET, MapObject
from services.features.registry import object_feature_name
from services.skills.repertoire import DemoRecord
from services.skills.track import Track, TrackSample

#: Segments shorter than this (s) are no landmark (as the task model joins them).
MIN_SEGMENT = 1.0
#: A box let go and seen by the camera this soon after (s) is placed where it was seen.
SEEN_AFTER = 1.0
#: A turn of the taught path by this much since the last landmark is a landmark (rad).
CORNER = math.radians(80)


class TaughtLayout(msgspec.Struct):
    """The taught map's boxes, where they were put, and the taught route's landmarks."""

    boxes: list[MapObject] = []
    placed: dict[str, tuple[float, float]] = {}
    #: Per colour: centre distance of the pair after the put-down (m).
    spacing: dict[str, float] = {}
    #: Per demonstration: ``(x, y)`` at each boundary and at the end, in order.
    landmarks: dict[str, list[tuple[float, float]]] = {}

    def place(self, object_id: str) -> tuple[float, float] | None:
        """Where the taught map has box ``object_id`` (None: no such box)."""
        for box in self.boxes:
            if box.object_id == object_id:
                return box.x, box.y
        return None


def ahead(sample: TrackSample, distance: float = GRASP_OFFSET) -> tuple[float, float]:
    """The point ``distance`` ahead of the robot's axle at ``sample``."""
    return (
        sample.x + distance * math.cos(sample.theta),
        sample.y + distance * math.sin(sample.theta),
    )


def _handled(track: Track) -> tuple[dict[str, tuple[float, float]], dict[str, tuple[float, float]]]:
    """Where each box was taken and where it was put down, by the gripper's track.

    A box let go is seen again straight ahead (it stands between the open paddles): its
    place is where the camera put it within :data:`SEEN_AFTER` s of the release (it may
    have slid on being lowered); unseen, it is taken to be :data:`GRASP_OFFSET` ahead.
    """
    taken: dict[str, tuple[float, float]] = {}
    put: dict[str, tuple[float, float]] = {}
    samples = track.samples
    for i, (before, after) in enumerate(itertools.pairwise(samples)):
        if after.holding and before.holding != after.holding:
            taken.setdefault(after.holding, ahead(after))
        if before.holding and after.holding != before.holding:
            box, feature = before.holding, object_feature_name(before.holding)
            put[box] = ahead(before)
            for later in samples[i + 1 :]:
                if later.t - after.t > SEEN_AFTER:
                    break
                seen = later.values.get(feature)
                if seen is not None:
                    put[box] = ahead(later, seen)
                    break
    return taken, put


def landmarks_of(record: DemoRecord, track: Track) -> list[tuple[float, float]]:
    """The path position at each boundary between segments, at each turn of the path (a
    quarter turn since the previous landmark: a corner of the route), and at the end."""
    if not track.samples:
        return []
    ends = [s.t_end for s in record.segments if s.t_end - s.t_start >= MIN_SEGMENT]
    ends.append(track.samples[-1].t)
    points: list[tuple[float, float]] = []

    def add(sample: TrackSample) -> None:
        point = (round(sample.x, 3), round(sample.y, 3))
        if not points or math.dist(points[-1], point) > 0.05:
            points.append(point)

    heading = track.samples[0].theta
    for sample in track.samples:
        if ends and sample.t >= ends[0] - 1e-6:
            add(sample)
            heading = sample.theta
            while ends and sample.t >= ends[0] - 1e-6:
                ends.pop(0)
        elif (
            abs(math.atan2(math.sin(sample.theta - heading), math.cos(sample.theta - heading)))
            >= CORNER
        ):
            add(sample)
            heading = sample.theta
    return points


def _color(object_id: str) -> str:
    return object_id.rsplit("-", 1)[0]


def taught_layout(
    objects: Sequence[MapObject], records: Sequence[DemoRecord], tracks: Sequence[Track]
) -> TaughtLayout:
    """The layout the demonstrations ``records`` (with their ``tracks``) showed, in a world
    whose map has the boxes ``objects``."""
    taken_all: dict[str, list[tuple[float, float]]] = {}
    put_all: dict[str, list[tuple[float, float]]] = {}
    spacing_all: dict[str, list[float]] = {}
    landmarks: dict[str, list[tuple[float, float]]] = {}
    start = {o.object_id: (o.x, o.y) for o in objects}
    for record, track in zip(records, tracks, strict=True):
        taken, put = _handled(track)
        for box, place in taken.items():
            taken_all.setdefault(box, []).append(place)
        for box, place in put.items():
            put_all.setdefault(box, []).append(place)
            end = {**start, **{k: v for k, v in taken.items() if k not in put}, **put}
            partner = [k for k in end if k != box and _color(k) == _color(box)]
            if partner:
                spacing_all.setdefault(_color(box), []).append(math.dist(place, end[partner[0]]))
        landmarks[record.id] = landmarks_of(record, track)

    def median(points: list[tuple[float, float]]) -> tuple[float, float]:
        return (
            round(statistics.median(p[0] for p in points), 3),
            round(statistics.median(p[1] for p in points), 3),
        )

    boxes = []
    for obj in objects:
        if obj.object_id in taken_all:
            x, y = median(taken_all[obj.object_id])
            obj = msgspec.structs.replace(obj, x=x, y=y)
        boxes.append(obj)
    return TaughtLayout(
        boxes=boxes,
        placed={k: median(v) for k, v in put_all.items()},
        spacing={k: round(statistics.median(v), 3) for k, v in spacing_all.items()},
        landmarks=landmarks,
    )


def situation_of(samples: Sequence[TrackSample]) -> dict[str, float | str]:
    """Where a step began and ended, its start heading, its length and the walls it began
    with (step parameters: merged as medians, so the heading is kept as cos and sin)."""
    if not samples:
        return {}
    first, last = samples[0], samples[-1]
    length = sum(math.dist((a.x, a.y), (b.x, b.y)) for a, b in itertools.pairwise(samples))
    walls = [side for side in ("left", "right") if first.values.get(f"wall.{side}") is not None]
    return {
        "start.x": round(first.x, 3),
        "start.y": round(first.y, 3),
        "start.cos": round(math.cos(first.theta), 3),
        "start.sin": round(math.sin(first.theta), 3),
        "start.walls": ",".join(walls) or "none",
        "end.x": round(last.x, 3),
        "end.y": round(last.y, 3),
        "length": round(length, 3),
    }
