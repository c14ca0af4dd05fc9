"""Export one stored demonstration as MCAP, for Foxglove, Lichtblick and the ``mcap`` tools.

Log and publish times are wall clock: the demonstration's start (``wall_start`` of its
track, from the bus timestamp of its start; for an older track, its file's time less its
length) plus the simulation offset, so a viewer shows the day it was recorded. The
simulation time stays in the payloads (``t``, and ``sim_time`` in the metadata).
Channels, all JSON:

- ``/robot/pose`` (``foxglove.PoseInFrame``, frame ``map``) and ``/tf``
  (``foxglove.FrameTransform``, ``map`` -> ``base_link``): the robot's pose;
- ``/robot/motion`` (``apprentice.Motion``): ``t``, ``v``, ``omega``;
- ``/gripper`` (``apprentice.Gripper``): ``t``, ``holding`` (a box id or null),
  ``open``, ``raised``;
- ``/features/<name>`` (``apprentice.FeatureValue``): ``t``, ``value`` (null: no data);
- ``/segments`` (``apprentice.Segment``): one message per segment at its end (index,
  times, behavior, name), and the same as a line on ``/log`` (``foxglove.Log``).

A metadata record ``apprentice`` names the robot, demonstration, world and task.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mcap.writer import Writer

from services.skills import foxglove
from services.skills.export import load_demos
from services.skills.repertoire import DemoRecord, Repertoire
from services.skills.track import Track

MAP_FRAME = "map"
ROBOT_FRAME = "base_link"


def wall_start(track: Track, path: Path) -> tuple[float, float]:
    """``(wall clock, sim time)`` of the same instant: where the log times are anchored."""
    header, samples = track.header, track.samples
    first = samples[0].t if samples else 0.0
    if header.wall_start is not None:
        sim = header.sim_start if header.sim_start is not None else first
        return header.wall_start, sim
    # An older track: it was written when its demonstration ended.
    last = samples[-1].t if samples else 0.0
    return path.stat().st_mtime - (last - first), first


def _custom(properties: dict[str, Any]) -> bytes:
    return json.dumps({"type": "object", "properties": properties}).encode()


_NUMBER = {"type": "number"}
_CUSTOM: dict[str, dict[str, Any]] = {
    "apprentice.FeatureValue": {"t": _NUMBER, "value": {"type": ["number", "null"]}},
    "apprentice.Motion": {"t": _NUMBER, "v": _NUMBER, "omega": _NUMBER},
    "apprentice.Gripper": {
        "t": _NUMBER,
        "holding": {"type": ["string", "null"]},
        "open": {"type": "boolean"},
        "raised": {"type": "boolean"},
    },
    "apprentice.Segment": {
        "index": {"type": "integer"},
        "t_start": _NUMBER,
        "t_end": _NUMBER,
        "behavior": {"type": "string"},
        "name": {"type": "string"},
    },
}


class _Out:
    """A writer with one JSON channel per topic and a message counter."""

    def __init__(self, writer: Writer, wall: float, sim: float) -> None:
        self.writer, self.count = writer, 0
        self.schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self._offset_ns = round((wall - sim) * 1e9)

    def ns(self, t: float) -> int:
        """Wall-clock nanoseconds of sim time ``t``."""
        return max(0, self._offset_ns + round(t * 1e9))

    def channel(self, topic: str, schema: str, metadata: dict[str, str] | None = None) -> None:
        if schema not in self.schemas:
            data = (
                json.dumps(foxglove.SCHEMAS[schema]).encode()
                if schema in foxglove.SCHEMAS
                else _custom(_CUSTOM[schema])
            )
            self.schemas[schema] = self.writer.register_schema(schema, "jsonschema", data)
        self.channels[topic] = self.writer.register_channel(
            topic, "json", self.schemas[schema], metadata or {}
        )

    def put(self, topic: str, t: float, body: dict[str, Any], sequence: int) -> None:
        stamp = self.ns(t)
        data = json.dumps(body).encode()
        self.writer.add_message(self.channels[topic], stamp, data, stamp, sequence)
        self.count += 1


def export_mcap(repertoire: Repertoire, demo_id: str, out: Path, *, store: Path) -> int:
    """Write demonstration ``demo_id`` as an MCAP file at ``out``; return the message count."""
    ((record, track),) = load_demos(repertoire, [demo_id], store)
    names = {b.id: b.name for b in repertoire.behaviors}
    wall, sim = wall_start(track, store / record.track)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "wb") as handle:
        writer = Writer(handle)
        writer.start(profile="", library="apprentice")
        mcap = _Out(writer, wall, sim)
        features = _channels(mcap, track)
        _samples(mcap, track, features)
        _segments(mcap, record, names)
        writer.add_metadata(
            "apprentice",
            {
                "robot": record.robot,
                "demo": record.demo,
                "id": record.id,
                "world": record.world,
                "task": record.name,
                "salient": ",".join(record.salient),
                "rate": str(track.header.rate),
                "wall_start": repr(wall),
                "sim_time": repr(sim),
            },
        )
        writer.finish()
    return mcap.count


def _channels(mcap: _Out, track: Track) -> list[str]:
    mcap.channel("/robot/pose", foxglove.POSE_IN_FRAME)
    mcap.channel("/tf", foxglove.FRAME_TRANSFORM)
    mcap.channel("/robot/motion", "apprentice.Motion")
    mcap.channel("/gripper", "apprentice.Gripper")
    mcap.channel("/segments", "apprentice.Segment")
    mcap.channel("/log", foxglove.LOG)
    specs = {spec.name: spec for spec in track.header.specs}
    features = sorted({k for s in track.samples for k in s.values})
    for name in features:
        spec = specs.get(name)
        meta = {"unit": spec.unit, "low": str(spec.low), "high": str(spec.high)} if spec else {}
        mcap.channel(f"/features/{name}", "apprentice.FeatureValue", meta)
    return features


def _samples(mcap: _Out, track: Track, features: list[str]) -> None:
    for seq, s in enumerate(track.samples):
        ns = mcap.ns(s.t)
        mcap.put("/robot/pose", s.t, foxglove.pose_in_frame(ns, s.x, s.y, s.theta, MAP_FRAME), seq)
        transform = foxglove.frame_transform(ns, MAP_FRAME, ROBOT_FRAME, s.x, s.y, s.theta)
        mcap.put("/tf", s.t, transform, seq)
        mcap.put("/robot/motion", s.t, {"t": s.t, "v": s.v, "omega": s.omega}, seq)
        gripper = {"t": s.t, "holding": s.holding, "open": s.open, "raised": s.raised}
        mcap.put("/gripper", s.t, gripper, seq)
        for name in features:
            mcap.put(f"/features/{name}", s.t, {"t": s.t, "value": s.values.get(name)}, seq)


def _segments(mcap: _Out, record: DemoRecord, names: dict[str, str]) -> None:
    for seg in record.segments:
        name = names.get(seg.behavior, seg.behavior)
        body = {
            "index": seg.index,
            "t_start": seg.t_start,
            "t_end": seg.t_end,
            "behavior": seg.behavior,
            "name": name,
        }
        mcap.put("/segments", seg.t_end, body, seg.index)
        text = (
            f"segment {seg.index} ({seg.t_start:.1f}-{seg.t_end:.1f} s sim time): "
            f"{name} [{seg.behavior}]"
        )
        line = foxglove.log_line(mcap.ns(seg.t_end), text, f"skills/{record.robot}")
        mcap.put("/log", seg.t_end, line, seg.index)
