"""How long the mirror takes to draw one robot's 10 Hz tick, against decoding it alone.

Run: ``python benchmarks/mirror.py``. A tick is what the robot and feature services send
each 0.1 s of sim time: two states (20 Hz), a 181-beam scan, detections of two boxes,
and a frame of four features; one tick in 50 also brings a candidate and one in 200 a
boundary. The mirror decodes each payload and logs it to a Rerun file sink (flushed at
the end, inside the timing). The baseline, measured in the same run, is decoding the
same payloads only. From the per-tick time it prints how many robots one mirror
process could follow in real time.
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from protocol.messages import (
    Boundary,
    Candidate,
    Detection,
    Detections,
    FeatureFrame,
    FeatureSpec,
    FeatureSpecs,
    GripperState,
    Pose2D,
    RobotState,
    Scan,
    decode,
    encode,
)
from services.mirror.core import Mirror

TICKS = 3000
FEATURES = ("wall.left", "wall.right", "object.red.1", "object.blue.1")


def tick_messages(robot: str, i: int, rng: np.random.Generator, demo: str = "d") -> list[Any]:
    """The messages of tick ``i`` (0.1 s of sim time) of ``robot``, in bus order: two
    states, a scan, detections and a frame; a candidate every 50 ticks and a boundary
    of ``demo`` every 200."""
    out: list[Any] = []
    t = round(i * 0.1, 6)
    for half in (0.0, 0.05):
        pose = Pose2D(x=0.03 * (i + half * 10), y=1.0, theta=0.01 * i)
        out.append(
            RobotState(
                robot=robot, t=round(t + half, 6), pose=pose, v=0.3, omega=0.0,
                gripper=GripperState(),
            )
        )  # fmt: skip
    ranges = np.clip(2.0 + rng.normal(0, 0.5, 181), 0.1, 8.0).tolist()
    out.append(
        Scan(
            robot=robot, t=t, angle_min=-math.pi / 2, angle_increment=math.pi / 180,
            range_max=8.0, ranges=ranges,
        )
    )  # fmt: skip
    seen = [
        Detection(object_id=f"{c}-1", color=c, bearing=0.1, distance=2.0) for c in ("red", "blue")
    ]
    out.append(Detections(robot=robot, t=t, objects=seen))
    values: dict[str, float | None] = {
        n: float(v) for n, v in zip(FEATURES, rng.uniform(0.5, 4.5, 4), strict=True)
    }
    out.append(FeatureFrame(robot=robot, t=t, seq=i, values=values, demo=demo))
    if i % 50 == 49:
        out.append(
            Candidate(robot=robot, demo=demo, feature=FEATURES[i % 4], t=t - 2.0, kind="peak")
        )
    if i % 200 == 199:
        out.append(
            Boundary(
                robot=robot, demo=demo, index=i // 200 + 1, t=t - 3.0,
                features=list(FEATURES[:2]), candidates=[], score=0.5, quorum=2,
            )
        )  # fmt: skip
    return out


def payloads() -> list[tuple[type[Any], bytes]]:
    """Encoded messages of TICKS ticks, in the order the bus would bring them."""
    rng = np.random.default_rng(0)
    specs = [FeatureSpec(name=n, unit="m", low=0.0, high=5.0) for n in FEATURES]
    out: list[tuple[type[Any], bytes]] = [
        (FeatureSpecs, encode(FeatureSpecs(robot="r1", rate=10.0, selected=specs)))
    ]
    for i in range(TICKS):
        out += [(type(m), encode(m)) for m in tick_messages("r1", i, rng)]
    return out


def main() -> None:
    """Print microseconds per tick for the mirror and for decoding alone."""
    messages = payloads()
    start = time.perf_counter()
    for kind, data in messages:
        decode(data, kind)
    decode_s = time.perf_counter() - start

    with tempfile.TemporaryDirectory() as tmp:
        rec = rr.RecordingStream("apprentice-bench")
        path = Path(tmp) / "bench.rrd"
        rec.set_sinks(rr.FileSink(path))
        mirror = Mirror(rec, ("r1",))
        start = time.perf_counter()
        for kind, data in messages:
            mirror.handle("r1", decode(data, kind))
        mirror.finish()
        rec.flush()
        mirror_s = time.perf_counter() - start
        rec.disconnect()
        size = path.stat().st_size

    per_tick = mirror_s / TICKS * 1e6
    print(f"{TICKS} ticks ({len(messages)} messages), one robot, 10 Hz")
    print(f"mirror (decode + draw + file sink): {per_tick:8.1f} us/tick")
    print(f"baseline (decode only):             {decode_s / TICKS * 1e6:8.1f} us/tick")
    print(f"ratio: {mirror_s / decode_s:.1f}x; .rrd {size / TICKS / 1e3:.1f} kB/tick")
    print(f"robots one mirror follows in real time (10 ticks/s each): {1e6 / (per_tick * 10):.0f}")


if __name__ == "__main__":
    main()
