"""The feature engine without Zenoh: frame pacing in sim time, the lifecycle, the refusals."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from protocol.featurelog import read_log
from protocol.messages import (
    Bounds,
    DemoCommand,
    DemoEnded,
    DemoStarted,
    Detection,
    Detections,
    FeatureFrame,
    FeaturesCommand,
    FeatureSpecs,
    GripperState,
    MapObject,
    Pose2D,
    RobotState,
    Scan,
    WorldMap,
)
from services.features.engine import FeatureEngine, FeatureMessage
from services.features.registry import UnknownFeatureError

WORLD = WorldMap(
    robot="r1",
    world="test",
    bounds=Bounds(-10, -10, 10, 10),
    start=Pose2D(0, 0, 0),
    objects=[MapObject(object_id="red-1", color="red", x=2, y=0, size=0.2)],
)


def scan(t: float, right: float = 1.0) -> Scan:
    """A scan whose right-hand beams (-90..-70 deg) see a wall ``right`` metres to the side."""
    angles = [-math.pi / 2 + i * math.pi / 180 for i in range(181)]
    ranges = [right / abs(math.sin(a)) if a <= math.radians(-60) else 8.0 for a in angles]
    return Scan(
        robot="r1",
        t=t,
        angle_min=-math.pi / 2,
        angle_increment=math.pi / 180,
        range_max=8.0,
        ranges=ranges,
    )


def state(t: float, holding: str | None = None) -> RobotState:
    return RobotState(
        robot="r1",
        t=t,
        pose=Pose2D(0, 0, 0),
        v=0.3,
        omega=0.0,
        gripper=GripperState(holding=holding),
    )


def frames(outputs: list[FeatureMessage]) -> list[FeatureFrame]:
    return [o for o in outputs if isinstance(o, FeatureFrame)]


def detections(t: float, *seen: tuple[str, float]) -> Detections:
    objects = [
        Detection(object_id=i, color=i.split("-")[0], bearing=0.0, distance=d) for i, d in seen
    ]
    return Detections(robot="r1", t=t, objects=objects)


def tick(engine: FeatureEngine, t: float, **kw: float) -> list[FeatureMessage]:
    """One robot tick in the robot's order: state, detections (nothing seen), scan."""
    return (
        engine.on_state(state(t))
        + engine.on_detections(detections(t))
        + engine.on_scan(scan(t, **kw))
    )


@pytest.fixture
def engine(tmp_path: Path) -> FeatureEngine:
    e = FeatureEngine(robot="r1", rate=10.0, log_dir=tmp_path, select=("wall.right", "wall.left"))
    out = e.set_map(WORLD)
    assert isinstance(out[0], FeatureSpecs)
    return e


def test_before_the_map_there_are_no_frames_and_commands_wait(tmp_path: Path) -> None:
    e = FeatureEngine(robot="r1", rate=10.0, log_dir=tmp_path)
    assert e.on_scan(scan(0.1)) == []
    for outcome in (
        e.command_demo(DemoCommand(action="start")),
        e.command_features(FeaturesCommand(select=["wall.left"])),
    ):
        assert not outcome.reply.accepted
        assert "waiting for the robot's map" in outcome.reply.reason
        assert outcome.reply.retryable  # it is about now: a teacher asks again
    e.on_state(state(0.1))
    e.on_detections(detections(0.1))
    specs, frame = e.set_map(WORLD)
    assert isinstance(specs, FeatureSpecs)
    # The scan that came before the map makes the first frame (a max-speed robot may be
    # holding back until it sees one).
    assert isinstance(frame, FeatureFrame) and frame.t == pytest.approx(0.1)
    assert [s.name for s in specs.selected] == [s.name for s in specs.available]  # default: all
    assert "object.red.1" in [s.name for s in specs.available]
    assert e.set_map(WORLD) == []  # the registry is fixed for the run


def test_start_up_selection_naming_an_absent_box_is_an_error(tmp_path: Path) -> None:
    e = FeatureEngine(robot="r1", rate=10.0, log_dir=tmp_path, select=("object.blue.1",))
    with pytest.raises(UnknownFeatureError, match=r"object\.red\.1"):
        e.set_map(WORLD)


def test_one_frame_per_tick_with_seq_and_values(engine: FeatureEngine) -> None:
    made = [f for i in range(1, 6) for f in frames(tick(engine, i * 0.1))]
    assert [f.seq for f in made] == [0, 1, 2, 3, 4]
    assert [f.t for f in made] == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5])
    assert set(made[0].values) == {"wall.right", "wall.left"}
    assert made[0].values["wall.right"] == pytest.approx(0.81)
    assert made[0].values["wall.left"] is None
    assert all(f.demo is None for f in made)
    assert tick(engine, 0.5) == []  # the same tick again has no second frame


def test_half_rate_makes_frames_on_even_ticks_only(tmp_path: Path) -> None:
    e = FeatureEngine(robot="r1", rate=5.0, log_dir=tmp_path)
    e.set_map(WORLD)
    times = [f.t for i in range(1, 10) for f in frames(tick(e, round(i * 0.1, 10)))]
    assert times == pytest.approx([0.2, 0.4, 0.6, 0.8])


def test_a_missed_scan_leaves_a_gap_not_a_made_up_frame(engine: FeatureEngine) -> None:
    times = [f.t for t in (0.1, 0.2, 0.4, 0.5) for f in frames(tick(engine, t))]
    assert times == pytest.approx([0.1, 0.2, 0.4, 0.5])


def test_stale_state_reads_null_in_frames(tmp_path: Path) -> None:
    e = FeatureEngine(robot="r1", rate=10.0, log_dir=tmp_path, select=("gripper.holding",))
    e.set_map(WORLD)
    e.on_state(state(0.1, holding="red-1"))
    e.on_detections(detections(0.1))
    assert frames(e.on_scan(scan(0.1)))[0].values == {"gripper.holding": 1.0}
    # The state stops coming while detections and scans go on: after waiting for it
    # (max_wait wall seconds) the frame is built, and 1.0 is not presented as fresh.
    values = []
    for i, t in enumerate((0.2, 0.3, 0.4)):
        e.on_detections(detections(t), now=i)
        assert e.on_scan(scan(t), now=i) == []  # waiting for the state of t
        values += [f.values["gripper.holding"] for f in frames(e.poll(now=i + 0.3))]
    assert values == [1.0, None, None]  # 0.1 s old is fresh, 0.2 s is stale


def test_demonstration_lifecycle_and_log_round_trip(engine: FeatureEngine) -> None:
    tick(engine, 0.1)
    started = engine.command_demo(DemoCommand(action="start", name="clockwise"))
    assert started.reply.accepted and started.reply.demo == "demo-1"
    specs, announced = started.outputs
    assert isinstance(specs, FeatureSpecs) and specs.demo == "demo-1"
    # Announced at once (a max-speed robot with nothing queued does not tick), stamped
    # with the tick its first frame is due at.
    assert isinstance(announced, DemoStarted)
    assert (announced.demo, announced.t, announced.name) == ("demo-1", 0.2, "clockwise")
    assert [s.name for s in announced.features] == ["wall.right", "wall.left"]
    first = tick(engine, 0.2, right=1.0)
    assert not [o for o in first if isinstance(o, DemoStarted)]
    assert frames(first)[0].demo == "demo-1" and frames(first)[0].t == announced.t
    for i, right in enumerate((1.2, 1.4, 3.5)):
        tick(engine, 0.3 + i * 0.1, right=right)
    stopped = engine.command_demo(DemoCommand(action="stop"))
    assert stopped.reply.accepted and stopped.reply.demo == "demo-1"
    ended = stopped.outputs[0]
    assert isinstance(ended, DemoEnded)
    assert (ended.frames, ended.t) == (4, pytest.approx(0.5))
    assert ended.log is not None and Path(ended.log).is_absolute()
    log = read_log(ended.log)
    assert (
        log.header.demo == "demo-1" and log.header.rate == 10.0 and log.header.name == "clockwise"
    )
    assert [f.t for f in log.frames] == pytest.approx([0.2, 0.3, 0.4, 0.5])
    walls = [f.values["wall.right"] for f in log.frames]
    assert walls[:3] == pytest.approx([0.81, 1.01, 1.21])
    assert walls[3] is None  # 3.31 m: beyond reach
    assert frames(tick(engine, 0.6))[0].demo is None  # idle again
    again = engine.command_demo(DemoCommand(action="start", features=["wall.left"]))
    assert again.reply.demo == "demo-2"
    assert engine.selected == ("wall.left",)


def test_refusals_say_why(engine: FeatureEngine) -> None:
    idle_stop = engine.command_demo(DemoCommand(action="stop"))
    assert not idle_stop.reply.accepted and "no demonstration" in idle_stop.reply.reason
    unknown = engine.command_demo(DemoCommand(action="start", features=["wall.up"]))
    assert not unknown.reply.accepted and "valid names are" in unknown.reply.reason
    assert "object.red.1" in unknown.reply.reason
    empty = engine.command_demo(DemoCommand(action="start", features=[]))
    assert not empty.reply.accepted and "at least one feature" in empty.reply.reason
    assert engine.command_demo(DemoCommand(action="start")).reply.accepted
    twice = engine.command_demo(DemoCommand(action="start"))
    assert not twice.reply.accepted and "already being recorded" in twice.reply.reason
    assert twice.reply.demo == "demo-1"
    mid = engine.command_features(FeaturesCommand(select=["wall.front"]))
    assert not mid.reply.accepted and "only between demonstrations" in mid.reply.reason
    assert engine.selected == ("wall.right", "wall.left")
    engine.command_demo(DemoCommand(action="stop"))
    bad = engine.command_features(FeaturesCommand(select=["wall.front", "nope"]))
    assert not bad.reply.accepted and "'nope'" in bad.reply.reason
    ok = engine.command_features(FeaturesCommand(select=["wall.front"]))
    assert ok.reply.accepted and isinstance(ok.outputs[0], FeatureSpecs)
    assert [s.name for s in ok.outputs[0].selected] == ["wall.front"]


def test_stop_before_any_frame_still_pairs_started_and_ended(engine: FeatureEngine) -> None:
    tick(engine, 0.1)
    (announced,) = engine.command_demo(DemoCommand(action="start")).outputs[1:]
    (ended,) = engine.command_demo(DemoCommand(action="stop")).outputs[:1]
    assert isinstance(announced, DemoStarted) and isinstance(ended, DemoEnded)
    assert ended.frames == 0 and announced.t == ended.t == pytest.approx(0.2)
    assert ended.log is not None and read_log(ended.log).frames == []


def test_before_the_robot_is_heard_from_the_start_waits_for_the_first_frame(
    engine: FeatureEngine,
) -> None:
    started = engine.command_demo(DemoCommand(action="start"))
    assert started.reply.accepted
    assert not [o for o in started.outputs if isinstance(o, DemoStarted)]
    first = tick(engine, 0.3)
    assert isinstance(first[0], DemoStarted) and first[0].t == pytest.approx(0.3)


def test_a_state_heard_before_any_scan_fixes_the_first_tick(engine: FeatureEngine) -> None:
    engine.on_state(state(0.0))
    (announced,) = engine.command_demo(DemoCommand(action="start")).outputs[1:]
    assert isinstance(announced, DemoStarted) and announced.t == 0.0
    engine.on_detections(detections(0.0))
    assert frames(engine.on_scan(scan(0.0)))[0].demo == "demo-1"


def test_each_frame_pairs_messages_of_its_own_tick_in_any_arrival_order(
    tmp_path: Path,
) -> None:
    # Zenoh keeps each key in order but not the order between keys: detections of the
    # next tick may come before this tick's scan, or after it.
    e = FeatureEngine(robot="r1", rate=10.0, log_dir=tmp_path, select=("object.red.1",))
    e.set_map(WORLD)
    out: list[FeatureMessage] = []
    out += e.on_state(state(0.1)) + e.on_detections(detections(0.1, ("red-1", 3.0)))
    out += e.on_state(state(0.2)) + e.on_detections(detections(0.2, ("red-1", 2.9)))
    out += e.on_scan(scan(0.1))  # 0.2's detections are already in: 0.1 still gets its own
    out += e.on_scan(scan(0.2)) + e.on_scan(scan(0.3))
    assert [f.t for f in frames(out)] == pytest.approx([0.1, 0.2])  # 0.3 waits
    out += e.on_state(state(0.3)) + e.on_detections(detections(0.3))
    made = frames(out)
    assert [f.values["object.red.1"] for f in made] == [3.0, 2.9, None]
    # A tick whose detections can no longer come (0.5's are in, 0.4's never were)
    # is built at once from the newest earlier ones, not left waiting.
    e.on_state(state(0.4))
    assert e.on_scan(scan(0.4)) == []
    late = frames(e.on_state(state(0.5)) + e.on_detections(detections(0.5, ("red-1", 2.5))))
    assert [(f.t, f.values["object.red.1"]) for f in late] == [(pytest.approx(0.4), None)]


def test_robot_clock_going_back_ends_the_recording(engine: FeatureEngine) -> None:
    engine.command_demo(DemoCommand(action="start"))
    for t in (5.0, 5.1, 5.2):
        tick(engine, t)
    out = tick(engine, 0.1)  # the robot restarted
    ended = [o for o in out if isinstance(o, DemoEnded)]
    assert ended and ended[0].frames == 3
    assert frames(out)[0].t == pytest.approx(0.1) and frames(out)[0].demo is None
    assert engine.demo is None


def test_ids_skip_logs_already_on_disk_and_close_ends_recording(tmp_path: Path) -> None:
    (tmp_path / "r1-demo-1.features.jsonl").write_text("an earlier run's log\n")
    e = FeatureEngine(robot="r1", rate=10.0, log_dir=tmp_path)
    e.set_map(WORLD)
    assert e.command_demo(DemoCommand(action="start")).reply.demo == "demo-2"
    tick(e, 0.1)
    (ended,) = e.close()
    assert isinstance(ended, DemoEnded) and ended.demo == "demo-2" and ended.frames == 1
    assert (tmp_path / "r1-demo-1.features.jsonl").read_text() == "an earlier run's log\n"
    assert e.close() == []


def test_unwritable_log_dir_refuses_start(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    e = FeatureEngine(robot="r1", rate=10.0, log_dir=blocker / "logs")
    e.set_map(WORLD)
    refused = e.command_demo(DemoCommand(action="start"))
    assert not refused.reply.accepted and "cannot write the feature log" in refused.reply.reason
    assert e.demo is None
    blocker.unlink()  # the teacher fixes it; the next start gets the id the refusal did not use
    assert e.command_demo(DemoCommand(action="start")).reply.demo == "demo-1"
