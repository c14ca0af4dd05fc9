"""A demonstration's context track: the robot and every registry feature, once per tick.

The feature log holds only the teacher's salient features, which need not say how
the robot moved or whether it held a box. A segment's signature needs both, so the
skills service rebuilds, from the robot's own state, scan and detections, one
:class:`TrackSample` per tick of the feature rate: the pose, speed, turn rate, gripper,
and the value of *every* feature of :class:`services.features.registry.Registry` (walls,
each box, gripper, motion), computed by the same functions the feature service uses.

A track file is JSON lines: a :class:`TrackHeader`, then one sample per line.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import msgspec

from protocol.errors import ApprenticeError
from protocol.messages import FeatureSpec

TRACK_FORMAT = "apprentice-skills-track"


class TrackHeader(msgspec.Struct, tag="skills-track", tag_field="type"):
    """First line of a track file: whose demonstration, which world, which features."""

    robot: str
    demo: str
    world: str
    rate: float
    specs: list[FeatureSpec]
    salient: list[str] = []
    name: str = ""
    format: str = TRACK_FORMAT
    #: Wall clock (Unix seconds) at sim time ``sim_start``, the demonstration's start.
    wall_start: float | None = None
    sim_start: float | None = None


class TrackSample(msgspec.Struct, tag="sample", tag_field="type", array_like=False):
    """The robot at sim time ``t``; ``values`` holds every registry feature (None: no data)."""

    t: float
    x: float
    y: float
    theta: float
    v: float
    omega: float
    holding: str | None
    open: bool
    raised: bool
    values: dict[str, float | None]


@dataclass
class Track:
    """A whole track in memory, samples in time order."""

    header: TrackHeader
    samples: list[TrackSample]

    def between(self, t_start: float, t_end: float) -> list[TrackSample]:
        """The samples with ``t_start <= t <= t_end`` (a segment's stretch)."""
        return [s for s in self.samples if t_start - 1e-6 <= s.t <= t_end + 1e-6]


_encoder = msgspec.json.Encoder()
_header_decoder = msgspec.json.Decoder(TrackHeader)
_sample_decoder = msgspec.json.Decoder(TrackSample)


def write_track(path: Path, header: TrackHeader, samples: Iterable[TrackSample]) -> None:
    """Write a track file (header line, then one sample per line)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as out:
        out.write(_encoder.encode(header) + b"\n")
        for sample in samples:
            out.write(_encoder.encode(sample) + b"\n")


def read_track(path: Path) -> Track:
    """Read a track file; a bad line raises an error naming the file and line number."""
    try:
        lines = Path(path).read_bytes().splitlines()
    except OSError as exc:
        raise ApprenticeError(f"cannot read track {path}: {exc}") from None
    if not lines:
        raise ApprenticeError(f"{path}:1: empty file, expected a {TRACK_FORMAT} header")
    try:
        header = _header_decoder.decode(lines[0])
    except (msgspec.ValidationError, msgspec.DecodeError) as exc:
        raise ApprenticeError(f"{path}:1: expected a {TRACK_FORMAT} header: {exc}") from None
    samples = []
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        try:
            samples.append(_sample_decoder.decode(line))
        except (msgspec.ValidationError, msgspec.DecodeError) as exc:
            raise ApprenticeError(f"{path}:{number}: expected a track sample: {exc}") from None
    return Track(header, samples)


def feature_color(name: str) -> str | None:
    """The colour a box feature names (``object.red.1`` -> ``red``); None for other features."""
    parts = name.split(".")
    if len(parts) == 3 and parts[0] == "object":
        return parts[1]
    return None
