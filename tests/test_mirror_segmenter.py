"""The mirror beside the real segmenter service: a seeded synthetic demonstration goes
through the segmenter, and the mirror's .rrd holds the boundaries it published (those
the core finds in batch for the same frames), as squares on the path and in the event
log, and the feature series."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
import zenoh
from test_mirror_service import FakeRobotSide, RunningMirror, mirror_alive, start_mirror, wait_until
from test_segmenter_service_support import (
    Collector,
    FeaturePublisher,
    batch_boundaries,
    segmenter_running,
)

from protocol import keys
from services.mirror.outputs import OutputConfig
from services.mirror.readback import latest, read_rrd, series
from services.mirror.service import MirrorConfig
from services.segmenter.service import SegmenterConfig
from services.segmenter.synthetic import make_demo

__all__ = ["start_mirror"]  # the fixture, imported for pytest


def test_the_mirror_records_the_boundaries_the_real_segmenter_publishes(
    peers: Callable[[], zenoh.Session],
    start_mirror: Callable[[zenoh.Session, MirrorConfig], RunningMirror],
    tmp_path: Path,
) -> None:
    synthetic = make_demo(7, duration=60.0)
    frames = list(synthetic.frames(demo="demo-1"))
    expected = batch_boundaries(synthetic, frames)
    assert len(expected) >= 2, "the seeded demonstration should have several boundaries"

    bus, segmenter_peer, mirror_peer, watcher = peers(), peers(), peers(), peers()
    robot = FakeRobotSide(bus, "r1", others=False)  # the real ones publish the rest
    features = FeaturePublisher(bus)
    collector = Collector(watcher)
    rrd = tmp_path / "segmented.rrd"
    try:
        with segmenter_running(segmenter_peer, SegmenterConfig(robot="r1")):
            # The segmenter subscribes to frames last: once a publisher there sees a
            # subscriber (the mirror is not up yet), all its subscriptions are known here.
            probe = bus.declare_publisher(keys.features_key("r1"))
            wait_until(lambda: probe.matching_status, what="the segmenter's subscriptions")
            probe.undeclare()
            mirror = start_mirror(
                mirror_peer,
                MirrorConfig(robot="r1", outputs=OutputConfig(save=rrd), map_retry=0.1),
            )
            wait_until(lambda: mirror_alive(bus, "r1"), what="the mirror")
            wait_until(robot.matched, what="the mirror's subscribers")
            wait_until(lambda: mirror.drew("r1", maps=1), what="the map")
            features.specs(synthetic.specs, synthetic.rate, "demo-1")
            features.start("demo-1", synthetic.specs, synthetic.rate, frames[0].t)
            for frame in frames:
                robot.state(frame.t)  # the robot's state of each tick comes before its frame
                features.frame(frame)
            features.end("demo-1", frames[-1].t, len(frames))
            summary = collector.wait_summary("demo-1")
            # The summary can overtake the last boundaries (each key has its own thread).
            wait_until(
                lambda: (
                    len({b.index for b in collector.boundary_list("demo-1")})
                    >= len(summary.boundaries)
                ),
                what="every boundary at the collector",
            )
            published = sorted(
                {b.index: b for b in collector.boundary_list("demo-1")}.values(),
                key=lambda b: b.index,
            )
            wait_until(
                lambda: mirror.drew(
                    "r1", frames=len(frames), boundaries=len(published), demo_events=3
                ),
                what="the mirror to draw the whole demonstration",
            )
        mirror.join()
    finally:
        features.close()
        collector.close()
        robot.close()

    assert published == expected == summary.boundaries
    rec = read_rrd(rrd)
    squares = rec["/r1/boundaries"]
    assert latest(squares, "Boxes2D:labels") == [str(b.index) for b in published]
    # FakeRobotSide drives along y = 1 at 0.5 m/s: each square where the robot was at t.
    assert latest(squares, "Boxes2D:centers") == [
        pytest.approx([0.5 * b.t, 1.0], abs=1e-4) for b in published
    ]
    texts = [r.get("TextLog:text")[0] for r in rec["/r1/events"]]
    assert [x.split(":")[0] for x in texts if x.startswith("boundary")] == [
        f"boundary {b.index} of demo demo-1 at t={b.t:.2f} s" for b in published
    ]
    assert any(x.startswith(f"demo demo-1 segmented: {len(published)} boundaries") for x in texts)
    for spec in synthetic.specs:
        got = series(rec[f"/r1/features/{spec.name}"])
        want = [(f.t, f.values[spec.name]) for f in frames]
        assert [t for t, _ in got] == pytest.approx([t for t, _ in want])
        assert [v for _, v in got] == [pytest.approx(v) if v is not None else None for _, v in want]
        marks = series(rec[f"/r1/boundary_marks/{spec.name}"])
        assert {round(t, 6) for t, _ in marks} <= {round(b.t, 6) for b in published}
