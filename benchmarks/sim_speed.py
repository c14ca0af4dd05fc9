"""Headless simulation speed with every sensor on, as a multiple of real time.

Run: ``/work/venv/bin/python benchmarks/sim_speed.py [--seconds 60]``

For each world the robot drives a long waypoint route while, as the robot service does,
a state message is built (translated from the sim's status) and encoded at 20 Hz and
detections and a laser scan at 10 Hz.
Printed beside it, from the same run: the physics alone (no sensors, no messages), the
time per laser scan (181 beams, ``mj_multiRay``), per camera check, and per plan
(start to the route's second-to-last point; multi-room's crosses rooms).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from protocol.messages import encode
from services.robot import translate
from sim.simulation import Simulation
from sim.types import Point, Waypoints
from sim.worlds import load

ROUTES = {
    "single-room": [(4.5, 1.8), (5.5, 0.8), (11.7, 0.8), (11.7, 6.2), (5.3, 6.2), (5.3, 3.0)],
    "multi-room": [(1.8, 6.0), (6.0, 3.0), (9.0, 2.2), (11.5, 3.5), (6.0, 1.0), (1.8, 7.0)],
    "pick-and-place": [(3.0, 2.4), (7.0, 5.6), (7.5, 2.4), (3.0, 5.6), (5.0, 4.0)],
}


def run_world(name: str, seconds: float, sensors: bool) -> tuple[float, float]:
    """Sim seconds per wall second, and sim seconds covered, driving ``name``'s route."""
    sim = Simulation(load(name), seed=0)
    route = ROUTES[name]
    sim.command(Waypoints("append", tuple(Point(x, y) for x, y in route)))
    start = time.perf_counter()
    while sim.t < seconds:
        if not sim.busy:  # route done: drive it again, backwards
            route = route[::-1]
            sim.command(Waypoints("append", tuple(Point(x, y) for x, y in route)))
        sim.step()
        if sensors and sim.ticks % 2 == 0:
            encode(translate.state_message(sim, "r1"))
            if sim.ticks % 4 == 0:
                encode(translate.detections_message(sim, "r1"))
                encode(translate.scan_message(sim, "r1"))
    wall = time.perf_counter() - start
    return sim.t / wall, sim.t


def per_call(fn: object, n: int) -> float:
    """Mean wall time of ``n`` calls of ``fn``, in microseconds."""
    start = time.perf_counter()
    for _ in range(n):
        fn()  # type: ignore[operator]
    return (time.perf_counter() - start) / n * 1e6


def main() -> int:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="sim seconds per world")
    args = parser.parse_args()
    print(
        f"{'world':16} {'all sensors':>12} {'physics only':>13} {'scan us':>8} "
        f"{'camera us':>10} {'plan ms':>8}"
    )
    for name in ROUTES:
        full, covered = run_world(name, args.seconds, sensors=True)
        bare, _ = run_world(name, args.seconds, sensors=False)
        sim = Simulation(load(name), seed=0)
        scan_us = per_call(sim.scan, 2000)
        camera_us = per_call(sim.detections, 2000)
        start = (sim.world.start.x, sim.world.start.y)
        goal = ROUTES[name][-2]
        plan_ms = per_call(lambda s=sim, a=start, g=goal: s.planner.plan(a, g), 20) / 1e3
        print(
            f"{name:16} {full:10.0f}x {bare:11.0f}x {scan_us:8.0f} {camera_us:10.0f} {plan_ms:8.1f}"
            f"   ({covered:.0f} sim s)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
