"""How long the console takes to redraw its map and to take in one robot state.

The console redraws at 10 Hz (a 100 ms budget) and decodes every state message on
Zenoh's dispatch thread (20 Hz in real time, far more with ``--max-speed``). This
measures, in the same run: painting the single-room map with a long driven path, a
planned path and boundary marks, at 80x24 and at 200x60; and decoding one RobotState,
the baseline every console pays per message anyway.

    python benchmarks/console_paint.py
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from protocol.messages import (
    GripperState,
    Point,
    Pose2D,
    RobotState,
    WorldMap,
    decode,
    encode,
)
from services.robot.translate import wire_map
from sim.worlds import load
from tui.geometry import CellFrame, Track
from tui.mapdraw import (
    BoundaryMark,
    Canvas,
    paint_boundaries,
    paint_boxes,
    paint_path,
    paint_robot,
    paint_waypoints,
    paint_world,
)


def per_call(fn: Callable[[], object], seconds: float = 1.0) -> float:
    """Mean seconds per call of ``fn`` over about ``seconds`` of calls."""
    fn()
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        fn()
        n += 1
    return (time.perf_counter() - start) / n


def main() -> None:
    """Print the measurements."""
    world = wire_map("r1", load("single-room"))
    track = Track()
    for i in range(5000):  # a long demonstration: 5000 kept poses round the room
        a = i / 5000 * 2 * math.pi
        track.add(i * 0.1, 8.5 + 3.5 * math.cos(a), 3.5 + 3.0 * math.sin(a))
    path = [Point(x=8.5 + 3 * math.cos(a / 10), y=3.5 + 2 * math.sin(a / 10)) for a in range(60)]
    state = RobotState(
        robot="r1",
        t=500.0,
        pose=Pose2D(x=8.5, y=3.5, theta=1.0),
        v=0.5,
        omega=0.1,
        gripper=GripperState(),
        nav="driving",
        waypoints=path[::10],
        path=path,
    )
    marks = [BoundaryMark(i, 8.5 + 3 * math.cos(i), 3.5 + 3 * math.sin(i)) for i in range(1, 13)]
    payload = encode(state)
    decode_s = per_call(lambda: decode(payload, RobotState))
    print(f"decode one RobotState ({len(payload)} bytes, 60-point path): {decode_s * 1e6:.1f} us")
    for width, height in ((44, 17), (160, 55)):
        static_s, repaint_s = measure(world, track, state, marks, width, height)
        print(
            f"map {width}x{height} cells: static layer {static_s * 1e3:.2f} ms (once per "
            f"resize), repaint {repaint_s * 1e3:.2f} ms = {repaint_s / 0.1:.1%} of the "
            f"10 Hz budget = {repaint_s / decode_s:.0f}x one state decode"
        )


def measure(
    world: WorldMap,
    track: Track,
    state: RobotState,
    marks: list[BoundaryMark],
    width: int,
    height: int,
) -> tuple[float, float]:
    """Seconds to paint the static layer, and to repaint everything on top of it."""
    frame = CellFrame.fit(world.bounds, width, height)
    static = paint_world(frame, world)

    def repaint() -> None:
        canvas = Canvas(frame.width, frame.height, (" ", "outside"))
        canvas.rows = [list(row) for row in static.rows]  # what MapView.canvas() does
        paint_boxes(canvas, frame, world)
        paint_path(canvas, frame, track.since(0.0), "·", "driven")
        paint_path(canvas, frame, [(p.x, p.y) for p in state.path], "•", "planned")
        paint_waypoints(canvas, frame, state.waypoints)
        paint_boundaries(canvas, frame, marks)
        paint_robot(canvas, frame, state)

    return per_call(lambda: paint_world(frame, world)), per_call(repaint)


if __name__ == "__main__":
    main()
