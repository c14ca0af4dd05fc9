"""The mirror's memory over a long run: its RSS must stay flat, not grow with the run.

Run: ``python benchmarks/mirror_rss.py`` (``--minutes``, ``--robots``, ``--speed``).
``apprentice mirror --robot '*' --save ...`` runs in a subprocess on loopback TCP,
multicast off; this process plays ``--robots`` robots, each with its map queryable and
the stream the robot, feature and segmenter services send at live rates in sim time:
20 Hz states of a moving robot, a 181-beam scan, detections and a 4-feature frame at
10 Hz, a candidate every 5 s, a boundary every 20 s, and a demonstration started and
ended every minute. Sim time runs ``--speed`` times faster than wall time. Every
``--every`` simulated seconds it prints the mirror's RSS, CPU and recording size.

The baseline, measured in the same run, is the RSS after the first simulated minute
(the scenes, series and Rerun's buffers warmed up); reported are the growth over it, the
slope (MB per simulated minute, least squares over the second half), the peak while
each 64 MB recording file was written (the file sink keeps a file's chunk index in
memory until the file ends: RSS falls at each new file), and the ticks the publisher
sent late.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import psutil
import zenoh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mirror import FEATURES, tick_messages
from segmenter_bus import ROOT, free_endpoint

from protocol import keys
from protocol.messages import (
    Bounds,
    DemoEnded,
    DemoStarted,
    FeatureSpec,
    MapObject,
    Pose2D,
    Wall,
    WorldMap,
    encode,
)
from protocol.session import JSON, ZenohOptions, open_session

KEY_OF = {
    "RobotState": keys.state_key,
    "Scan": keys.scan_key,
    "Detections": keys.detections_key,
    "FeatureFrame": keys.features_key,
    "Candidate": keys.candidates_key,
    "Boundary": keys.boundaries_key,
}
#: Ticks (0.1 s) per demonstration.
DEMO_TICKS = 600


def world(robot: str) -> WorldMap:
    """A corridor the robots drive along (the synthetic poses go east, 1.8 m a minute)."""
    walls = [Wall(0.0, 0.0, 100.0, 0.0), Wall(0.0, 4.0, 100.0, 4.0)]
    boxes = [
        MapObject(object_id=f"{c}-1", color=c, x=5.0, y=2.0, size=0.2) for c in ("red", "blue")
    ]
    return WorldMap(
        robot=robot,
        world="corridor",
        bounds=Bounds(0.0, 0.0, 100.0, 4.0),
        start=Pose2D(0.0, 1.0, 0.0),
        walls=walls,
        objects=boxes,
    )


def mirror_process(endpoint: str, save: Path) -> subprocess.Popen[bytes]:
    """The real ``apprentice mirror`` serving every robot, saving to ``save``."""
    argv = [sys.executable, "-m", "services.cli", "mirror", "--robot", "*", "--save", str(save)]
    argv += ["--connect", endpoint, "--no-multicast", "--log-level", "WARNING"]
    return subprocess.Popen(argv, cwd=ROOT)


def slope(minutes: list[float], mb: list[float]) -> float:
    """Least-squares MB per simulated minute over the second half of the samples."""
    half = len(minutes) // 2
    x, y = np.array(minutes[half:]), np.array(mb[half:])
    return float(np.polyfit(x, y, 1)[0]) if len(x) >= 2 else float("nan")


def main() -> None:
    """Drive the mirror for ``--minutes`` simulated minutes and print its RSS."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=5.0, help="simulated minutes (default: 5)")
    p.add_argument("--robots", type=int, default=4, help="robots mirrored (default: 4)")
    p.add_argument(
        "--speed", type=float, default=10.0, help="sim seconds per wall second (default: 10)"
    )
    p.add_argument(
        "--every", type=float, default=30.0, help="simulated seconds between samples (default: 30)"
    )
    args = p.parse_args()
    endpoint = free_endpoint()
    session = open_session(ZenohOptions(listen=(endpoint,), multicast=False))
    robots = [f"m{n}" for n in range(args.robots)]
    declared: list[Any] = []
    for robot in robots:
        reply = encode(world(robot))

        def answer(query: zenoh.Query, key: str = keys.map_key(robot), body: bytes = reply) -> None:
            query.reply(key, body, encoding=JSON)

        declared.append(session.declare_queryable(keys.map_key(robot), answer))
    publishers = {
        (kind, robot): session.declare_publisher(
            key_of(robot), encoding=JSON, congestion_control=zenoh.CongestionControl.BLOCK
        )
        for robot in robots
        for kind, key_of in {**KEY_OF, "demo": keys.demo_key}.items()
    }
    declared += publishers.values()
    specs = [FeatureSpec(name=n, unit="m", low=0.0, high=5.0) for n in FEATURES]
    with tempfile.TemporaryDirectory() as tmp:
        save = Path(tmp) / "rss.rrd"
        proc = mirror_process(endpoint, save)
        mirror = psutil.Process(proc.pid)
        rngs = {r: np.random.default_rng(n) for n, r in enumerate(robots)}
        try:
            deadline = time.monotonic() + 60
            while not all(publishers[("RobotState", r)].matching_status.matching for r in robots):
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise SystemExit("the mirror did not subscribe within 60 s")
                time.sleep(0.1)
            time.sleep(1.0)
            ticks = round(args.minutes * 600)
            every = max(1, round(args.every * 10))
            samples: list[tuple[float, float, float, float, int]] = []  # min, MB, %, MB, file
            wall0, late, cpu0 = time.perf_counter(), 0, mirror.cpu_times()
            cpu_wall = wall0
            print(f"{args.robots} robots, {args.minutes:g} simulated minutes at {args.speed:g}x")
            print(" sim min   RSS MB   CPU %   .rrd MB (all files)")
            for i in range(ticks):
                target = wall0 + i * 0.1 / args.speed
                delay = target - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                elif delay < -0.5:
                    late += 1
                demo = f"demo-{i // DEMO_TICKS + 1}"
                for robot in robots:
                    if i % DEMO_TICKS == 0:
                        start = DemoStarted(
                            robot=robot, demo=demo, t=i * 0.1, rate=10.0, features=specs
                        )
                        publishers[("demo", robot)].put(encode(start))
                    for message in tick_messages(robot, i, rngs[robot], demo=demo):
                        publishers[(type(message).__name__, robot)].put(encode(message))
                    if i % DEMO_TICKS == DEMO_TICKS - 1:
                        end = DemoEnded(
                            robot=robot, demo=demo, t=i * 0.1, frames=DEMO_TICKS, seq=i + 1
                        )
                        publishers[("demo", robot)].put(encode(end))
                if i % every == every - 1:
                    now, cpu = time.perf_counter(), mirror.cpu_times()
                    used = cpu.user + cpu.system - cpu0.user - cpu0.system
                    share = 100 * used / (now - cpu_wall)
                    cpu0, cpu_wall = cpu, now
                    rss = mirror.memory_info().rss / 1e6
                    files = list(Path(tmp).glob("rss*.rrd"))
                    size = sum(f.stat().st_size for f in files) / 1e6
                    newest = max(
                        int(f.suffixes[0][1:]) if len(f.suffixes) > 1 else 0 for f in files
                    )
                    samples.append(((i + 1) / 600, rss, share, size, newest))
                    print(f"{(i + 1) / 600:8.1f} {rss:8.1f} {share:7.1f} {size:9.1f}", flush=True)
        finally:
            proc.terminate()
            proc.wait(30)
            for entity in declared:
                entity.undeclare()
            session.close()
    minutes, rss = [s[0] for s in samples], [s[1] for s in samples]
    first = next((r for m, r in zip(minutes, rss, strict=True) if m >= 1.0), rss[0])
    print(
        f"baseline (RSS after the first simulated minute): {first:.1f} MB; last {rss[-1]:.1f} MB "
        f"({rss[-1] / first:.2f}x); peak {max(rss):.1f} MB"
    )
    print(f"slope over the second half: {slope(minutes, rss):+.2f} MB per simulated minute")
    # Rerun's file sink keeps the chunk index of the file it writes in memory until the
    # file ends: RSS saw-tooths with the recording's files, so compare file to file.
    peaks: dict[int, float] = {}
    for _, r, _, _, newest in samples:
        peaks[newest] = max(peaks.get(newest, 0.0), r)
    print(
        "peak RSS while writing each 64 MB file: " + ", ".join(f"{v:.1f}" for v in peaks.values())
    )
    print(f"ticks sent more than 0.5 s late (the publisher fell behind): {late}")


if __name__ == "__main__":
    main()
