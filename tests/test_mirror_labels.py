"""The viewer (issue 19): labels beside the squares and on the timeline, once; panels; boxes."""

from __future__ import annotations

from pathlib import Path

import pytest
import rerun as rr
from test_mirror_scene import Recorded, boundary, recorded, state  # noqa: F401  (the fixture)

from protocol.messages import (
    BehaviorRenamed,
    DemoStarted,
    FeatureSpec,
    GripperState,
    Pose2D,
    RobotState,
    SegmentLabel,
)
from services.mirror.blueprint import build_blueprint, robot_layout
from services.mirror.core import Mirror
from services.mirror.readback import latest, read_rrd


def label(index: int, behavior: str, name: str) -> SegmentLabel:
    return SegmentLabel(
        robot="r1",
        demo="d1",
        index=index,
        t_start=2.0 * (index - 1),
        t_end=2.0 * index,
        behavior=behavior,
        name=name,
    )


def test_labels_beside_the_squares_on_the_timeline_and_a_rename_redraws_once(
    tmp_path: Path,
) -> None:
    path = tmp_path / "labels.rrd"
    rec = rr.RecordingStream("apprentice-test")
    rec.set_sinks(rr.FileSink(path))
    mirror = Mirror(rec, ("r1",))
    spec = FeatureSpec(name="a", unit="m", low=0.0, high=2.0)
    mirror.handle("r1", DemoStarted(robot="r1", demo="d1", t=0.0, rate=10.0, features=[spec]))
    for i in range(9):
        mirror.handle("r1", state(0.5 * i, 0.5 * i))
    mirror.handle("r1", boundary(1, 2.0))
    mirror.handle("r1", boundary(2, 4.0))
    mirror.handle("r1", label(1, "b1", "corridor-follow"))
    mirror.handle("r1", label(1, "b1", "corridor-follow"))  # from history again
    mirror.handle("r1", label(2, "b2", "open-space"))
    mirror.handle("r1", label(3, "b1", "corridor-follow"))  # the last: no square closes it
    mirror.handle("r1", BehaviorRenamed(robot="r1", behavior="b1", name="hallway", old="x"))
    assert mirror.scene("r1").path_from == 0.0
    mirror.finish()
    rec.flush()
    rec.disconnect()
    rows = read_rrd(path)
    squares = rows["/r1/boundaries"]
    assert latest(squares, "Boxes2D:labels") == ["1 hallway", "2 open-space"]
    assert latest(squares, "Boxes2D:labels", at=3.0) == ["1 hallway"]
    texts = [r for r in rows["/r1/labels"] if r.t is not None]
    assert [(r.t, latest([r], "TextLog:text")) for r in texts] == [
        (0.0, ["segment 1: corridor-follow [b1]"]),
        (2.0, ["segment 2: open-space [b2]"]),
        (4.0, ["segment 3: corridor-follow [b1]"]),
    ]
    events = [latest([r], "TextLog:text") for r in rows["/r1/events"] if r.t is not None]
    assert sum("renamed hallway" in str(e) for e in events) == 1


def test_the_path_starts_with_each_demonstration_and_no_legend_covers_a_plot() -> None:
    spec = FeatureSpec(name="wall.left", unit="m", low=0.0, high=2.5)
    other = FeatureSpec(name="wall.right", unit="m", low=0.0, high=2.5)
    layout = robot_layout("r1", {"wall.left": spec, "wall.right": other}, path_from=12.5)
    map_view, right = layout.contents
    ranges = str(map_view.visualizer_overrides["/r1/path"])
    assert "'start': 12500000000" in ranges  # the path from the demonstration's start (ns)
    series = right.contents[0]
    assert series.name == "wall.* (left, right) [m]"  # the title names what the legend did
    assert "visible=[False]" in str(series.properties["PlotLegend"])
    assert build_blueprint({"r1": {}}, {"r1": 12.5}) is not None
    mirror = Mirror(rr.RecordingStream("apprentice-test-2"), ("r1",))
    scene = mirror.scene("r1")
    for demo, t in (("d1", 3.0), ("d2", 40.0)):
        mirror.handle(
            "r1", DemoStarted(robot="r1", demo=demo, t=t, rate=10.0, features=[spec, other])
        )
        assert scene.path_from == t


def test_ten_features_make_five_panels_one_per_family_and_range() -> None:
    from services.mirror.blueprint import feature_groups

    def spec(name: str, unit: str, high: float) -> FeatureSpec:
        return FeatureSpec(name=name, unit=unit, low=0.0, high=high)

    walls = [spec(f"wall.{s}", "m", 2.5) for s in ("left", "right", "front")]
    boxes = [spec(f"object.{c}.{n}", "m", 4.5) for c in ("red", "blue") for n in (1, 2)]
    others = [spec("gripper.holding", "", 1.0), spec("robot.speed", "m/s", 1.2)]
    others.append(FeatureSpec(name="robot.turn-rate", unit="rad/s", low=-3.0, high=3.0))
    features = {s.name: s for s in [*walls, *others[:1], *boxes, *others[1:]]}
    groups = feature_groups(features)
    assert [(family, len(names)) for family, names, _ in groups] == [
        ("wall", 3),
        ("gripper", 1),
        ("object", 4),
        ("robot", 1),
        ("robot", 1),  # speed and turn rate: other units, other panels
    ]
    assert feature_groups({"x": None, "y": None}) == [("x", ["x"], None), ("y", ["y"], None)]


def test_a_box_taken_and_put_down_moves_on_the_map(recorded: Recorded) -> None:  # noqa: F811
    from protocol.messages import Bounds, MapObject, WorldMap

    world = WorldMap(
        robot="r1",
        world="boxes",
        bounds=Bounds(0.0, 0.0, 10.0, 8.0),
        start=Pose2D(1.0, 1.0, 0.0),
        objects=[
            MapObject("red-1", "red", 2.0, 2.0, 0.22),
            MapObject("blue-1", "blue", 8, 2, 0.22),
        ],
    )
    mirror, close = recorded()
    mirror.handle("r1", world)
    mirror.handle("r1", state(1.0, 1.66, 2.0))

    def holding(t: float, x: float, y: float, box: str | None) -> RobotState:
        s = state(t, x, y)
        return RobotState(**{**{f: getattr(s, f) for f in s.__struct_fields__},
                             "gripper": GripperState(open=box is None, holding=box)})  # fmt: skip

    mirror.handle("r1", holding(2.0, 1.66, 2.0, "red-1"))  # taken
    mirror.handle("r1", holding(5.0, 5.0, 4.0, "red-1"))  # carried east
    mirror.handle("r1", holding(6.0, 5.0, 4.0, None))  # let go, 0.34 m ahead of the axle
    rows = close()["/r1/map/objects"]
    assert latest(rows, "Boxes2D:labels", at=1.5) == ["object.red.1", "object.blue.1"]
    assert latest(rows, "Boxes2D:labels", at=3.0) == ["object.blue.1"]  # in the gripper
    centers = dict(
        zip(latest(rows, "Boxes2D:labels"), latest(rows, "Boxes2D:centers"), strict=True)
    )
    assert centers["object.red.1"] == pytest.approx([5.34, 4.0])
    assert centers["object.blue.1"] == pytest.approx([8.0, 2.0])
