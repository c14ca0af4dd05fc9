"""A saved mirror recording is size-capped: it continues in new files, the oldest deleted.

Real sensor messages from the MuJoCo robot go through the real :class:`Mirror` into the
real recording of ``open_recording`` with a tiny cap, and every file left is read back
with Rerun's own reader: each is complete, carries the same recording, and opens on its
own (the static map, the styles, the layout, the boxes and the robot). One test runs the
mirror service over real Zenoh sessions to show its loop rotates the file.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import psutil
import pytest
import rerun_bindings
import zenoh
from rerun.chunk import RrdReader
from test_mirror_service import FakeRobotSide, RunningMirror, wait_until

from protocol.errors import ApprenticeError
from protocol.messages import FeatureFrame, FeatureSpec, Point, Scan, WaypointsCommand
from services.mirror import outputs
from services.mirror.blueprint import build_blueprint
from services.mirror.cli import build_parser, config_from_args
from services.mirror.core import Mirror
from services.mirror.outputs import OutputConfig, Recording, open_recording
from services.mirror.readback import latest, read_rrd
from services.mirror.service import MirrorConfig
from services.robot import translate
from sim.simulation import Simulation
from sim.worlds import load

CAP_MB = 0.15
KEEP = 3


def drive(recording: Recording, seconds: float) -> Mirror:
    """``seconds`` of a robot driving around pick-and-place, drawn by the real mirror.

    This runs far faster than real time, so sim time stands in for the mirror's wall
    clock: the cap is looked at once a second of it, and the stream is flushed each
    0.2 s of it, as Rerun's batcher does each 0.2 s of wall time live (otherwise the
    file on disk would lag far behind what was drawn)."""
    sim = Simulation(load("pick-and-place"), seed=3)
    rng = np.random.default_rng(0)
    mirror = Mirror(recording.stream, ("r1",))
    mirror.handle("r1", translate.map_message(sim, "r1"))
    route = [Point(x=3.0, y=4.0), Point(x=7.0, y=4.0), Point(x=7.0, y=2.0), Point(x=3.0, y=2.0)]
    translate.command(sim, WaypointsCommand(action="append", points=route * 3))
    for tick in range(round(seconds / 0.05)):
        sim.step(2)
        mirror.handle("r1", translate.state_message(sim, "r1"))
        if tick % 2:
            mirror.handle("r1", translate.scan_message(sim, "r1"))
            mirror.handle("r1", translate.detections_message(sim, "r1"))
            values = {"wall.left": float(1.0 + 0.01 * rng.standard_normal())}
            mirror.handle("r1", FeatureFrame(robot="r1", t=sim.t, seq=tick, values=values))
        if tick % 4 == 3:
            recording.stream.flush()
        if recording.rotate_if_full(now=tick * 0.05):
            mirror.restate()
    mirror.finish()
    return mirror


def assert_stands_alone(path: Path, recording_id: str) -> None:
    """``path`` is a finished .rrd of ``recording_id`` that a viewer can open by itself."""
    assert rerun_bindings.check_for_rrd_footer(str(path)), f"{path} is not finished"
    reader = RrdReader(path)
    assert [r.recording_id for r in reader.recordings()] == [recording_id]
    assert reader.blueprints(), f"{path} has no layout"
    rows = read_rrd(path)
    walls = [r for r in rows["/r1/map/walls"] if r.t is None]
    assert walls and walls[0].get("LineStrips2D:strips"), f"{path} lacks the static map"
    assert any(r.t is None for r in rows["/r1/robot"]), f"{path} lacks the robot's style"
    assert latest(rows["/r1/map/objects"], "Boxes2D:centers"), f"{path} lacks the boxes"
    assert latest(rows["/r1/robot"], "Arrows2D:origins"), f"{path} lacks the robot"
    name = [r for r in rows.get("/__properties", []) if r.t is None]
    assert name, f"{path} lacks the recording's name"


def test_a_long_recording_is_split_into_capped_files_that_each_open_alone(
    tmp_path: Path,
) -> None:
    save = tmp_path / "run.rrd"
    stale = tmp_path / "run.0009.rrd"  # left by an earlier, longer run to the same name
    stale.write_bytes(b"old")
    recording = open_recording(OutputConfig(save=save, max_mb=CAP_MB, keep=KEEP), name="t")
    assert not stale.exists(), "a file of an earlier recording would read as this one's"
    try:
        drive(recording, 150.0)
    finally:
        recording.close()
    files = sorted(tmp_path.glob("run*.rrd"))
    assert recording.files is not None
    made = recording.files.number + 1
    assert made >= KEEP + 2, f"only {made} files for 150 s at {CAP_MB} MB each"
    assert files == sorted(recording.files.kept) and len(files) == KEEP
    assert not save.exists() and recording.files.removed[0] == save  # the oldest went first
    cap = CAP_MB * 1e6
    sizes = [f.stat().st_size for f in files]
    # Each file stops within a tick of reaching the cap, plus its footer (the last one
    # is the rest of the run): what stays on disk is bounded by keep x cap.
    assert all(s < 1.25 * cap for s in sizes[:-1]), sizes
    assert sum(sizes) < KEEP * 1.25 * cap, sizes
    recording_id = RrdReader(files[0]).recordings()[0].recording_id
    for path in files:
        assert_stands_alone(path, recording_id)


def test_without_a_cap_there_is_one_file(tmp_path: Path) -> None:
    save = tmp_path / "one.rrd"
    recording = open_recording(OutputConfig(save=save, max_mb=0), name="t")
    try:
        drive(recording, 20.0)
    finally:
        recording.close()
    assert sorted(tmp_path.iterdir()) == [save]


def test_the_flags_choose_the_cap_and_bad_values_say_what_was_expected(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["--save", str(tmp_path / "a.rrd"), "--record-max-mb", "2.5", "--record-keep", "4"]
    config = config_from_args(build_parser().parse_args(args))
    assert (config.outputs.max_mb, config.outputs.keep) == (2.5, 4)
    default = config_from_args(build_parser().parse_args(["--save", str(tmp_path / "a.rrd")]))
    assert (default.outputs.max_mb, default.outputs.keep) == (64.0, 8)
    for flag, value, said in (
        ("--record-max-mb", "-1", "expected a size in MB >= 0"),
        ("--record-max-mb", "lots", "expected a size in MB, got 'lots'"),
        ("--record-keep", "0", "expected 1 or more files, got 0"),
    ):
        with pytest.raises(SystemExit):
            build_parser().parse_args(["--save", str(tmp_path / "a.rrd"), flag, value])
        assert said in capsys.readouterr().err
    with pytest.raises(ApprenticeError, match="--record-keep expects 1 or more"):
        OutputConfig(save=tmp_path / "a.rrd", keep=0).check()


@pytest.mark.timeout(120)
def test_the_mirror_service_rotates_its_file_while_it_runs(
    peers: Callable[[], zenoh.Session],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(outputs, "SIZE_CHECK_PERIOD", 0.05)
    bus, mirror_peer = peers(), peers()
    robot = FakeRobotSide(bus, "r1")
    save = tmp_path / "live.rrd"
    config = MirrorConfig(
        robot="r1", outputs=OutputConfig(save=save, max_mb=0.05, keep=2), map_retry=0.1
    )
    rng = np.random.default_rng(1)
    mirror = RunningMirror(mirror_peer, config)
    try:
        wait_until(lambda: mirror.drew("r1", maps=1), timeout=20, what="the map drawn")
        wait_until(robot.matched, what="the mirror's subscribers")
        sent = 0
        while not (tmp_path / "live.0003.rrd").exists():
            assert sent < 4000, "the file never reached its cap"
            for _ in range(20):
                t = round(sent * 0.05, 3)
                robot.state(t)
                ranges = rng.uniform(0.5, 4.0, 181).tolist()
                robot.put(
                    "scan",
                    Scan(
                        robot="r1",
                        t=t,
                        angle_min=-1.57,
                        angle_increment=0.01745,
                        range_max=8.0,
                        ranges=ranges,
                    ),
                )
                sent += 1
            wait_until(lambda n=sent: mirror.drew("r1", states=n - 5), what="the states drawn")
    finally:
        mirror.join()
        robot.close()
    files = sorted(tmp_path.glob("live*.rrd"))
    assert len(files) == 2 and not save.exists(), files
    recording_id = RrdReader(files[0]).recordings()[0].recording_id
    for path in files:
        assert rerun_bindings.check_for_rrd_footer(str(path))
        assert RrdReader(path).recordings()[0].recording_id == recording_id
        walls = [r for r in read_rrd(path)["/r1/map/walls"] if r.t is None]
        assert walls, f"{path} lacks the static map"


def test_sending_the_layout_again_and_again_leaves_nothing_behind(tmp_path: Path) -> None:
    # rerun-sdk's own send_blueprint left a native stream (two threads, ~2 MB) per call.
    save = tmp_path / "layouts.rrd"
    recording = open_recording(OutputConfig(save=save), name="t")
    features = {
        f"wall.f{i}": FeatureSpec(name=f"wall.f{i}", unit="m", low=0, high=1) for i in range(64)
    }
    me = psutil.Process()
    try:
        recording.stream.send_blueprint(build_blueprint({"r1": features}))
        threads = me.num_threads()
        for i in range(40):
            features[f"object.o{i}"] = None
            recording.stream.send_blueprint(build_blueprint({"r1": features}))
        assert me.num_threads() <= threads + 2
    finally:
        recording.close()
    assert RrdReader(save).blueprints(), "the layout reached the file"
