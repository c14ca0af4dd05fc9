"""The mirror's drawing without the bus: messages in, a real .rrd out, read back."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import rerun as rr
from rerun.chunk import RrdReader

from protocol.messages import (
    Boundary,
    Candidate,
    DemoEnded,
    DemoStarted,
    DemoSummary,
    Detection,
    Detections,
    FeatureFrame,
    FeatureSpec,
    FeatureSpecs,
    GripperState,
    Point,
    Pose2D,
    RobotState,
    Scan,
    Segment,
)
from services.mirror.blueprint import build_blueprint
from services.mirror.core import Mirror
from services.mirror.history import PoseHistory, SeriesHistory
from services.mirror.inbox import EventRings
from services.mirror.readback import Row, latest, read_rrd, series

SPECS = [
    FeatureSpec(name="a", unit="m", low=0.0, high=2.0),
    FeatureSpec(name="b", unit="", low=0.0, high=1.0),
]


def state(
    t: float,
    x: float,
    y: float = 0.0,
    theta: float = 0.0,
    path: list[Point] | None = None,
    waypoints: list[Point] | None = None,
) -> RobotState:
    return RobotState(
        robot="r1",
        t=t,
        pose=Pose2D(x=x, y=y, theta=theta),
        v=0.0,
        omega=0.0,
        gripper=GripperState(),
        path=path or [],
        waypoints=waypoints or [],
    )


def boundary(index: int, t: float, demo: str = "d1") -> Boundary:
    return Boundary(
        robot="r1",
        demo=demo,
        index=index,
        t=t,
        features=["a", "b"],
        candidates=[],
        score=0.5,
        quorum=2,
    )


Recorded = Callable[[], tuple[Mirror, Callable[[], dict[str, list[Row]]]]]


@pytest.fixture
def recorded(tmp_path: Path) -> Iterator[Recorded]:
    """A Mirror writing to a file, and a function that closes it and reads it back."""
    streams: list[rr.RecordingStream] = []

    def make() -> tuple[Mirror, Callable[[], dict[str, list[Row]]]]:
        path = tmp_path / f"scene{len(streams)}.rrd"
        rec = rr.RecordingStream("apprentice-test")
        rec.set_sinks(rr.FileSink(path))
        streams.append(rec)
        mirror = Mirror(rec, ("r1",))

        def close() -> dict[str, list[Row]]:
            mirror.finish()
            rec.flush()
            rec.disconnect()
            return read_rrd(path)

        return mirror, close

    yield make
    for rec in streams:
        rec.disconnect()


def test_a_boundary_waits_for_the_pose_of_its_time(recorded: Recorded) -> None:
    mirror, close = recorded()
    mirror.handle("r1", state(0.0, 0.0))
    mirror.handle("r1", boundary(1, 1.5))  # arrives before the robot's state of that time
    mirror.handle("r1", state(1.0, 1.0))
    mirror.handle("r1", state(2.0, 3.0))
    rec = close()
    assert latest(rec["/r1/boundaries"], "Boxes2D:centers") == [pytest.approx([2.0, 0.0])]
    assert latest(rec["/r1/boundaries"], "Boxes2D:labels") == ["1"]


def test_out_of_order_boundaries_show_only_those_up_to_each_time(recorded: Recorded) -> None:
    mirror, close = recorded()
    for i in range(11):
        mirror.handle("r1", state(float(i), float(i)))
    mirror.handle("r1", boundary(3, 8.0))
    mirror.handle("r1", boundary(1, 2.0))
    mirror.handle("r1", boundary(2, 5.0))
    mirror.handle("r1", boundary(2, 5.0))  # history and live overlap: once
    mirror.handle("r1", boundary(4, 9.0))
    mirror.handle("r1", boundary(4, 9.5))  # a boundary that changed: its square moves
    rec = close()
    squares = rec["/r1/boundaries"]
    assert latest(squares, "Boxes2D:labels", at=3.0) == ["1"]
    assert latest(squares, "Boxes2D:labels", at=6.0) == ["1", "2"]
    assert latest(squares, "Boxes2D:labels", at=9.2) == ["1", "2", "3"]
    assert latest(squares, "Boxes2D:labels") == ["1", "2", "3", "4"]
    assert latest(squares, "Boxes2D:centers") == [[2.0, 0.0], [5.0, 0.0], [8.0, 0.0], [9.5, 0.0]]
    texts = [r.get("TextLog:text")[0] for r in rec["/r1/events"]]
    assert sum(x.startswith("boundary 2 ") for x in texts) == 1


def test_a_new_demonstration_clears_the_squares_of_the_last(recorded: Recorded) -> None:
    mirror, close = recorded()
    for i in range(21):
        mirror.handle("r1", state(float(i), float(i)))
    mirror.handle("r1", DemoStarted(robot="r1", demo="d1", t=0.0, rate=10.0, features=SPECS))
    mirror.handle("r1", boundary(1, 4.0, demo="d1"))
    mirror.handle("r1", DemoEnded(robot="r1", demo="d1", t=9.0, frames=90))
    mirror.handle("r1", DemoStarted(robot="r1", demo="d2", t=10.0, rate=10.0, features=SPECS))
    mirror.handle("r1", DemoStarted(robot="r1", demo="d2", t=10.0, rate=10.0, features=SPECS))
    mirror.handle("r1", boundary(1, 15.0, demo="d2"))
    rec = close()
    squares = rec["/r1/boundaries"]
    assert latest(squares, "Boxes2D:centers", at=9.0) == [[4.0, 0.0]]
    assert latest(squares, "Boxes2D:centers", at=12.0) is None
    assert latest(squares, "Boxes2D:centers") == [[15.0, 0.0]]
    texts = [r.get("TextLog:text")[0] for r in rec["/r1/events"]]
    assert sum(x.startswith("demo d2 started") for x in texts) == 1


def test_markers_sit_on_the_series_at_the_features_value(recorded: Recorded) -> None:
    mirror, close = recorded()
    mirror.handle("r1", DemoStarted(robot="r1", demo="d1", t=0.0, rate=10.0, features=SPECS))
    # A candidate that arrives before its frames is drawn once they do.
    mirror.handle("r1", Candidate(robot="r1", demo="d1", feature="a", t=0.5, kind="peak"))
    for i in range(11):
        t = 0.1 * i
        b = None if i >= 7 else 0.25
        mirror.handle("r1", FeatureFrame(robot="r1", t=t, seq=i, values={"a": 2 * t, "b": b}))
    # "b" disappears at t = 0.7: its marker goes at its last valid value, at 0.7.
    mirror.handle("r1", Candidate(robot="r1", demo="d1", feature="b", t=0.7, kind="disappear"))
    mirror.handle("r1", boundary(1, 0.7))
    rec = close()
    assert series(rec["/r1/candidates/a"]) == [(pytest.approx(0.5), pytest.approx(1.0))]
    assert series(rec["/r1/candidates/b"]) == [(pytest.approx(0.7), 0.25)]
    assert series(rec["/r1/boundary_marks/a"]) == [(pytest.approx(0.7), pytest.approx(1.4))]
    assert series(rec["/r1/boundary_marks/b"]) == [(pytest.approx(0.7), 0.25)]
    assert [v for _, v in series(rec["/r1/features/b"])] == [0.25] * 7 + [None] * 4
    names = latest(rec["/r1/features/a"], "SeriesLines:names")
    assert names == ["a [m]"]


def test_scan_and_detections_are_drawn_in_the_world_frame(recorded: Recorded) -> None:
    mirror, close = recorded()
    mirror.handle("r1", state(1.0, 1.0, 1.0, theta=math.pi / 2))
    # Beam 0 points along the robot's heading (+y in the world); beam 1 hits nothing.
    mirror.handle(
        "r1",
        Scan(
            robot="r1",
            t=1.0,
            angle_min=0.0,
            angle_increment=math.pi / 2,
            range_max=5.0,
            ranges=[2.0, 5.0, 1.0],
        ),
    )
    mirror.handle(
        "r1",
        Detections(
            robot="r1",
            t=1.0,
            objects=[
                Detection(object_id="blue-1", color="blue", bearing=-math.pi / 2, distance=3.0)
            ],
        ),
    )
    mirror.handle(
        "r1",
        Scan(robot="r1", t=9.0, angle_min=0.0, angle_increment=0.1, range_max=5.0, ranges=[1.0]),
    )  # no pose near t = 9: not drawn
    rec = close()
    assert len([row for row in rec["/r1/scan"] if row.t is not None]) == 1
    assert latest(rec["/r1/scan"], "Points2D:positions") == [
        pytest.approx([1.0, 3.0], abs=1e-6),  # beam 0: along the heading, 2 m
        pytest.approx([1.0, 0.0], abs=1e-6),  # beam 2: behind the robot, 1 m
    ]
    assert latest(rec["/r1/detections"], "Points2D:positions") == [
        pytest.approx([4.0, 1.0], abs=1e-6)
    ]
    # One label per box: the box on the map carries its name, the detection on it none.
    assert latest(rec["/r1/detections"], "Points2D:labels") is None


def test_plan_waypoints_gripper_and_summary(recorded: Recorded) -> None:
    mirror, close = recorded()
    pts = [Point(x=1.0, y=0.0), Point(x=2.0, y=1.0)]
    mirror.handle("r1", state(0.0, 0.0, path=pts, waypoints=[pts[-1]]))
    mirror.handle(
        "r1",
        RobotState(
            robot="r1",
            t=0.5,
            pose=Pose2D(x=0.0, y=0.0, theta=0.0),
            v=0.0,
            omega=0.0,
            gripper=GripperState(open=False, holding="red-1"),
        ),
    )
    mirror.handle(
        "r1",
        DemoSummary(
            robot="r1",
            demo="d1",
            t_start=0.0,
            t_end=0.5,
            boundaries=[boundary(1, 0.25)],
            segments=[
                Segment(index=1, t_start=0.0, t_end=0.25, features=["a"]),
                Segment(index=2, t_start=0.25, t_end=0.5),
            ],
        ),
    )
    rec = close()
    assert latest(rec["/r1/plan"], "LineStrips2D:strips", at=0.0) == [[[1.0, 0.0], [2.0, 1.0]]]
    assert latest(rec["/r1/plan"], "LineStrips2D:strips") == []
    assert latest(rec["/r1/waypoints"], "Points2D:labels", at=0.0) == ["1"]
    assert series(rec["/r1/gripper/open"]) == [(0.0, 1.0), (0.5, 0.0)]
    assert latest(rec["/r1/gripper/state"], "TextLog:text") == [
        "gripper closed, lowered, holding object.red.1"
    ]
    texts = [r.get("TextLog:text")[0] for r in rec["/r1/events"]]
    assert texts[0].startswith("boundary 1 of demo d1")  # a summary brings boundaries missed live
    assert (
        texts[-1] == "demo d1 segmented: 1 boundaries, 2 segments: 1 [0.0-0.2 s] a; 2 [0.2-0.5 s]"
    )
    assert latest(rec["/r1/boundaries"], "Boxes2D:centers") == [[0.0, 0.0]]


def test_a_message_naming_another_robot_is_dropped(recorded: Recorded) -> None:
    mirror, close = recorded()
    assert not mirror.handle(
        "r1",
        RobotState(
            robot="r2",
            t=0.0,
            pose=Pose2D(x=5.0, y=5.0, theta=0.0),
            v=0.0,
            omega=0.0,
            gripper=GripperState(),
        ),
    )
    assert mirror.handle("r1", state(0.0, 1.0))
    rec = close()
    assert "/r2/robot" not in rec
    assert latest(rec["/r1/robot"], "Arrows2D:origins") == [[1.0, 0.0]]


def test_a_robot_restart_starts_a_new_path(recorded: Recorded) -> None:
    mirror, close = recorded()
    for i in range(5):
        mirror.handle("r1", state(float(i), float(i)))
    mirror.handle("r1", state(0.0, 10.0))  # sim time went back: the robot restarted
    mirror.handle("r1", state(1.0, 11.0))
    rec = close()
    strips = [r.get("LineStrips2D:strips")[0] for r in rec["/r1/path"] if r.t is not None]
    assert [[4.0, 0.0], [10.0, 0.0]] not in strips
    assert [[10.0, 0.0], [11.0, 0.0]] in strips


def test_the_blueprint_has_a_map_a_series_per_feature_and_the_event_log(tmp_path: Path) -> None:
    features = {spec.name: spec for spec in SPECS}
    path = tmp_path / "bp.rrd"
    rec = rr.RecordingStream("apprentice-test")
    rec.set_sinks(rr.FileSink(path))
    rec.send_blueprint(build_blueprint({"r1": features, "r2": {"c": None}}))
    rec.disconnect()
    reader = RrdReader(path)
    [store] = reader.blueprints()
    entities = {chunk.entity_path for chunk in reader.stream(store=store).to_chunks()}
    views = {e for e in entities if e.startswith("/view/") and e.count("/") == 2}
    # Per robot: map, one series per feature, gripper, events.
    assert len(views) == (1 + 2 + 2) + (1 + 1 + 2)
    assert any("overrides/r1/path" in e for e in entities)  # the path shows all up to the cursor


def test_pose_history_interpolates_and_trims() -> None:
    poses = PoseHistory(capacity=10)
    for i in range(10):
        poses.add(float(i), 2.0 * i, 0.0, 0.1 * i)
    assert poses.at(2.5) == pytest.approx((5.0, 0.0))
    assert poses.at(-1.0) is None and poses.at(9.5) is None
    assert poses.nearest(9.04, 0.1) == pytest.approx((18.0, 0.0, 0.9))
    assert poses.nearest(9.5, 0.1) is None
    poses.add(10.0, 20.0, 0.0, 0.0)  # over capacity: the oldest half goes
    assert len(poses) == 5 and poses.first_t == 6.0 and poses.last_t == 10.0
    poses.add(7.5, -1.0, -1.0, 0.0)  # late sample inserted in place
    assert poses.at(7.5) == (-1.0, -1.0)


def test_series_history_finds_the_nearest_valid_value() -> None:
    values = SeriesHistory()
    for i, v in enumerate([1.0, 2.0, 3.0]):
        values.add(0.1 * i, v)
    assert values.nearest(0.14, 1.0) == 2.0
    assert values.nearest(0.9, 1.0) == 3.0
    assert values.nearest(5.0, 1.0) is None


def test_inbox_keeps_every_event_and_the_newest_sensor_samples() -> None:
    inbox = EventRings()
    inbox.put("boundaries", "k/b", b"1")
    for i in range(5):
        inbox.put_ring("scan", "k/scan", i)
        inbox.put_ring("state", "k/state", i)
    inbox.put("boundaries", "k/b", b"2")
    assert inbox.wait(0.0)
    items = inbox.take()
    assert [(i.kind, i.payload) for i in items] == [
        *(("state", n) for n in range(5)),
        ("scan", 4),
        ("boundaries", b"1"),
        ("boundaries", b"2"),
    ]
    assert inbox.replaced == 4 and not inbox.wait(0.0) and inbox.take() == []


def test_the_series_shown_follow_the_last_selection(recorded: Recorded) -> None:
    mirror, close = recorded()
    everything = [*SPECS, FeatureSpec(name="c", unit="m/s", low=0.0, high=1.0)]
    mirror.handle("r1", FeatureSpecs(robot="r1", rate=10.0, selected=everything))
    assert list(mirror.scenes["r1"].features) == ["a", "b", "c"]
    mirror.handle("r1", DemoStarted(robot="r1", demo="d1", t=0.0, rate=10.0, features=SPECS[:1]))
    assert list(mirror.scenes["r1"].features) == ["a"]
    mirror.handle("r1", FeatureFrame(robot="r1", t=0.0, seq=0, values={"a": 1.0, "x": 0.5}))
    assert list(mirror.scenes["r1"].features) == ["a", "x"]  # a frame's unannounced feature
    mirror.handle("r1", FeatureFrame(robot="r1", t=0.1, seq=1, values={"a": 1.0, "x": 0.5}))
    mirror.handle("r1", boundary(1, 0.1))
    rec = close()
    assert len(series(rec["/r1/boundary_marks/a"])) == 1
    assert "/r1/boundary_marks/c" not in rec or not series(rec["/r1/boundary_marks/c"])
    assert latest(rec["/r1/features/c"], "SeriesLines:names") == ["c [m/s]"]


def test_the_map_is_y_up_like_the_console_and_path_png(recorded: Recorded) -> None:
    mirror, close = recorded()
    mirror.handle("r1", state(0.0, 1.0, 2.0))
    rec = close()
    # Rerun's 2-D views are y-down; every map entity mirrors y, so world y-up shows up.
    for entity in ("/r1/map", "/r1/robot", "/r1/path", "/r1/boundaries", "/r1/scan"):
        assert latest(rec[entity], "Transform3D:scale") == [[1.0, -1.0, 1.0]], entity
    # The geometry itself stays in world metres (hovering in the viewer shows them).
    assert latest(rec["/r1/robot"], "Arrows2D:origins") == [[1.0, 2.0]]
