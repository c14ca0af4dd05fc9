"""How long the feature service takes per frame, against decoding the scan alone.

Run: ``python benchmarks/features.py``. A frame is: decode a 181-beam scan and a state,
evaluate every feature of a four-box world, encode the frame. The baseline is the
unavoidable part, decoding the scan, measured in the same run.
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

import numpy as np

from protocol.messages import (
    Bounds,
    Detection,
    Detections,
    GripperState,
    MapObject,
    Pose2D,
    RobotState,
    Scan,
    WorldMap,
    decode,
    encode,
)
from services.features.engine import FeatureEngine

FRAMES = 5000


def main() -> None:
    """Print microseconds per frame and per scan decode, and their ratio."""
    rng = np.random.default_rng(0)
    world = WorldMap(
        robot="r1",
        world="bench",
        bounds=Bounds(-5, -5, 5, 5),
        start=Pose2D(0, 0, 0),
        objects=[
            MapObject(object_id=f"{c}-{n}", color=c, x=1, y=1, size=0.2)
            for c in ("red", "blue")
            for n in (1, 2)
        ],
    )
    scans, states, dets = [], [], []
    for i in range(FRAMES):
        t = round((i + 1) * 0.1, 6)
        ranges = np.clip(2.0 + rng.normal(0, 0.5, 181), 0.1, 8.0).tolist()
        scan = Scan(
            robot="r1",
            t=t,
            angle_min=-math.pi / 2,
            angle_increment=math.pi / 180,
            range_max=8.0,
            ranges=ranges,
        )
        scans.append(encode(scan))
        state = RobotState(
            robot="r1", t=t, pose=Pose2D(0, 0, 0), v=0.4, omega=0.0, gripper=GripperState()
        )
        states.append(encode(state))
        seen = [Detection(object_id="red-1", color="red", bearing=0.1, distance=1.5)]
        dets.append(encode(Detections(robot="r1", t=t, objects=seen)))
    with tempfile.TemporaryDirectory() as tmp:
        engine = FeatureEngine(robot="r1", rate=10.0, log_dir=Path(tmp))
        engine.set_map(world)
        began = time.perf_counter()
        for raw_scan, raw_state, raw_det in zip(scans, states, dets, strict=True):
            engine.on_state(decode(raw_state, RobotState))
            engine.on_detections(decode(raw_det, Detections))
            for out in engine.on_scan(decode(raw_scan, Scan)):
                encode(out)
        per_frame = (time.perf_counter() - began) / FRAMES
    began = time.perf_counter()
    for raw_scan in scans:
        decode(raw_scan, Scan)
    per_decode = (time.perf_counter() - began) / FRAMES
    print(f"features per frame ({len(engine.selected)} features): {per_frame * 1e6:8.1f} us")
    print(f"baseline, scan decode alone:          {per_decode * 1e6:8.1f} us")
    print(f"ratio: {per_frame / per_decode:.1f}x; frames/s: {1 / per_frame:,.0f}")


if __name__ == "__main__":
    main()
