"""A mirror recording stays small while the robot stands still, and misses nothing moving.

Real sensor messages from the MuJoCo robot (pick-and-place, laser noise on) go through
the real :class:`Mirror` into a real ``.rrd``; the same minute is recorded with and
without the idle thinning, so the bound is a ratio measured here, not a size guessed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from protocol.messages import FeatureFrame, Point, WaypointsCommand
from services.mirror import scene
from services.mirror.core import Mirror
from services.mirror.readback import read_rrd
from services.robot import translate
from sim.simulation import Simulation
from sim.worlds import load

NAMES = ["wall.left", "wall.right", "wall.front", "robot.speed", "robot.turn-rate"]
NAMES += ["gripper.holding", "object.red.1", "object.red.2", "object.blue.1", "object.blue.2"]


def record(path: Path, seconds: float, *, drive: bool = False, demo: str | None = None) -> Path:
    """``seconds`` of the robot's messages (20 Hz state, 10 Hz scan, detections, frames)."""
    sim = Simulation(load("pick-and-place"), seed=3)
    rng = np.random.default_rng(0)
    rec = rr.RecordingStream("apprentice-test")
    rec.set_sinks(rr.FileSink(path))
    mirror = Mirror(rec, ("r1",))
    mirror.handle("r1", translate.map_message(sim, "r1"))
    if drive:
        translate.command(sim, WaypointsCommand(action="append", points=[Point(x=3.0, y=4.0)]))
    for tick in range(round(seconds / 0.05)):
        sim.step(2)
        mirror.handle("r1", translate.state_message(sim, "r1"))
        if tick % 2:
            mirror.handle("r1", translate.scan_message(sim, "r1"))
            mirror.handle("r1", translate.detections_message(sim, "r1"))
            values = {n: float(1.0 + 0.01 * rng.standard_normal()) for n in NAMES}
            frame = FeatureFrame(robot="r1", t=sim.t, seq=tick, values=values, demo=demo)
            mirror.handle("r1", frame)
    mirror.finish()
    rec.flush()
    rec.disconnect()
    return path


def growth(tmp_path: Path, name: str) -> float:
    """Bytes a recording grows per minute of a robot standing still (the map and layout,
    written once at the start, taken off)."""
    start = record(tmp_path / f"{name}-1.rrd", 1.0).stat().st_size
    later = record(tmp_path / f"{name}-31.rrd", 31.0).stat().st_size
    return (later - start) * 2.0


def test_an_idle_minute_is_a_fraction_of_what_it_was(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    thinned = growth(tmp_path, "thinned")
    monkeypatch.setattr(scene, "IDLE_PERIOD", 0.0)  # every sample drawn, as before
    full = growth(tmp_path, "full")
    assert thinned < full / 4, (thinned, full)
    assert thinned < 400_000, thinned  # bytes per idle minute


def test_a_moving_robot_and_a_demonstration_lose_nothing(tmp_path: Path) -> None:
    rows = read_rrd(record(tmp_path / "moving.rrd", 6.0, drive=True))
    poses = [r for r in rows["/r1/robot"] if r.t is not None and r.get("Arrows2D:origins")]
    assert len(poses) >= 6.0 / 0.05 - 25  # every state while driving (a few idle at the start)
    rows = read_rrd(record(tmp_path / "demo.rrd", 10.0, demo="demo-1"))
    values = [r for r in rows["/r1/features/wall.left"] if r.t is not None]
    assert len(values) == 100  # every frame of a demonstration, standing still or not
