"""Console pieces without a screen: cell geometry, map drawing, coordinates, command rules."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol.errors import ApprenticeError
from protocol.messages import (
    Bounds,
    DemoCommand,
    FeatureSpec,
    GripperState,
    Obstacle,
    Point,
    Pose2D,
    RobotState,
    StopCommand,
    Wall,
    WaypointsCommand,
    WorldMap,
)
from tui.geometry import CELL_ASPECT, CellFrame, Track, heading_glyph
from tui.mapdraw import BoundaryMark, paint_boundaries, paint_path, paint_robot, paint_world
from tui.teaching import Refuse, Send, Teaching
from tui.widgets.goto import parse_point
from tui.widgets.gripper import describe
from tui.widgets.meters import meter_line

ROOM = Bounds(xmin=0.0, ymin=0.0, xmax=10.0, ymax=5.0)


def test_fit_keeps_the_world_shape_and_centres_it() -> None:
    frame = CellFrame.fit(ROOM, 41, 40)
    # 10 m over 40 columns: 0.25 m per column, rows 0.5 m; 5 m take 10 of 40 rows.
    assert frame.scale == pytest.approx(0.25)
    assert frame.cell(0.0, 5.0) == (0, 15)
    assert frame.cell(10.0, 0.0) == (40, 25)
    assert frame.contains_cell(40, 25) and not frame.contains_cell(41, 0)


@given(
    width=st.integers(min_value=5, max_value=200),
    height=st.integers(min_value=3, max_value=80),
    x=st.floats(min_value=0.0, max_value=10.0),
    y=st.floats(min_value=0.0, max_value=5.0),
)
def test_every_map_point_lands_in_the_area_and_back_within_a_cell(
    width: int, height: int, x: float, y: float
) -> None:
    frame = CellFrame.fit(ROOM, width, height)
    col, row = frame.cell(x, y)
    assert frame.contains_cell(col, row)
    back = frame.point(col, row)
    assert abs(back.x - x) <= frame.scale / 2 + 1e-3
    assert abs(back.y - y) <= frame.scale * CELL_ASPECT / 2 + 1e-3


def test_heading_glyph_points_the_way_the_robot_heads() -> None:
    assert heading_glyph(0.0) == "→"
    assert heading_glyph(math.pi / 2) == "↑"
    assert heading_glyph(-math.pi / 2) == "↓"
    assert heading_glyph(math.pi) == "←"
    assert heading_glyph(math.radians(40)) == "↗"


def test_track_thins_and_answers_where_the_robot_was() -> None:
    track = Track(min_step=0.125)
    for i in range(100):
        track.add(i * 0.1, i * 0.0625, 0.0)  # 1/16 m per step: every other one is kept
    assert len(track.t) == 50
    assert track.at(5.05) == (50 * 0.0625, 0.0)
    assert track.at(5.15) == (50 * 0.0625, 0.0)  # the robot is where it was last seen
    assert track.at(-10.0) is None  # before the console saw anything
    assert track.since(5.0)[0] == (50 * 0.0625, 0.0)
    track.add(0.0, 3.0, 3.0)  # time went back: the robot restarted
    assert track.xy == [(3.0, 3.0)]


def world() -> WorldMap:
    return WorldMap(
        robot="r1",
        world="box",
        bounds=ROOM,
        start=Pose2D(x=1.0, y=1.0, theta=0.0),
        walls=[Wall(x1=0, y1=0, x2=10, y2=0), Wall(x1=5, y1=0, x2=5, y2=3)],
        obstacles=[Obstacle(x=8.0, y=4.0, radius=0.6)],
    )


def test_paint_draws_walls_obstacles_paths_boundaries_and_the_robot() -> None:
    frame = CellFrame.fit(ROOM, 41, 11)
    canvas = paint_world(frame, world())
    text = canvas.text()
    bottom = frame.cell(2.0, 0.0)[1]
    assert set(text[bottom][0:41]) == {"█"}  # the south wall, end to end
    col, _ = frame.cell(5.0, 1.5)
    assert text[frame.cell(5.0, 1.5)[1]][col] == "█"  # the inner wall
    ox, oy = frame.cell(8.0, 4.0)
    assert text[oy][ox] == "O"
    paint_path(canvas, frame, [(1.0, 2.0), (4.0, 2.0)], "·", "driven")
    paint_boundaries(canvas, frame, [BoundaryMark(12, 2.0, 2.0)])
    state = RobotState(
        robot="r1",
        t=1.0,
        pose=Pose2D(x=4.0, y=2.0, theta=math.pi / 2),
        v=0.0,
        omega=0.0,
        gripper=GripperState(),
    )
    paint_robot(canvas, frame, state)
    text = canvas.text()
    row = frame.cell(1.0, 2.0)[1]
    c1, c4 = frame.cell(1.0, 2.0)[0], frame.cell(4.0, 2.0)[0]
    bc = frame.cell(2.0, 2.0)[0]
    assert text[row][bc : bc + 2] == "12"
    assert text[row][c4] == "↑"
    assert set(text[row][c1:bc]) == {"·"}
    assert canvas.rows[row][c4][1] == "robot"


@pytest.mark.parametrize(
    ("text", "point"),
    [("2.5 1", Point(x=2.5, y=1.0)), ("(3, -0.5)", Point(x=3.0, y=-0.5)), (" 4;4 ", Point(4, 4))],
)
def test_typed_coordinates_parse(text: str, point: Point) -> None:
    assert parse_point(text) == point


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "expected two numbers 'x y'"),
        ("abc", "expected two numbers 'x y'"),
        ("1 2 3", "expected two numbers 'x y'"),
        ("1 nan", "finite"),
        ("11 2", "outside the map: x must be within 0..10"),
    ],
)
def test_bad_coordinates_say_what_was_expected(text: str, message: str) -> None:
    with pytest.raises(ApprenticeError, match=message):
        parse_point(text, ROOM)


def test_teaching_refuses_without_the_service_and_builds_commands_with_it() -> None:
    alive: set[str] = set()
    teaching = Teaching("r1", lambda: alive)
    refused = teaching.waypoint(Point(1, 2))
    assert isinstance(refused, Refuse) and "apprentice robot --robot r1" in refused.reason
    assert isinstance(teaching.demo(None, ["wall.left"]), Refuse)
    alive.update({"robot", "features"})
    sent = teaching.waypoint(Point(1, 2), replace=True)
    assert sent == Send(
        "waypoints", WaypointsCommand(action="replace", points=[Point(1, 2)]), "go to (1.0, 2.0)"
    )
    assert teaching.stop() == Send("stop", StopCommand(), "stop")
    nothing = teaching.demo(None, [])
    assert isinstance(nothing, Refuse) and "at least one" in nothing.reason
    start = teaching.demo(None, ["wall.left", "wall.right"])
    assert isinstance(start, Send)
    assert start.command == DemoCommand(action="start", features=["wall.left", "wall.right"])
    stop = teaching.demo("demo-3", ["wall.left"])
    assert isinstance(stop, Send) and stop.command == DemoCommand(action="stop")


def test_meter_shows_value_against_range_and_no_data() -> None:
    spec = FeatureSpec(name="wall.left", unit="m", low=0.0, high=4.0)
    full = meter_line(spec, 4.0, 30, 10).plain
    half = meter_line(spec, 2.0, 30, 10).plain
    assert full.endswith("4.00 m") and "░" not in full
    assert half.count("█") == half.count("░") or abs(half.count("█") - half.count("░")) == 1
    assert meter_line(spec, None, 30, 10).plain.endswith("no data")
    assert len(meter_line(spec, 99.0, 30, 10).plain) == 30  # out of range: clamped, same width


def test_gripper_state_reads_in_words() -> None:
    assert describe(GripperState(open=False, raised=True, holding="red-1")) == (
        "closed · raised · object.red.1"
    )
    assert describe(None) == "gripper: no data yet"


def test_message_line_keeps_refusals_and_presence_changes_in_sight(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from types import SimpleNamespace

    from tui.widgets import status

    now = [100.0]
    monkeypatch.setattr(status, "time", SimpleNamespace(monotonic=lambda: now[0]))
    line = status.MessageLine()

    def shown() -> str:
        return line.render().plain

    assert line.show("waypoint refused: inside an obstacle", "error")
    now[0] += 1
    assert not line.show("boundary #1 at 2.0 s")  # background news waits
    assert line.show("the segmenter service went away", "warning", important=True)
    assert shown() == " ! the segmenter service went away"  # newest important wins
    now[0] += 1
    assert not line.show("boundary #2 at 4.0 s")
    assert line.show("gripper open: accepted", force=True)  # the teacher's own answer
    assert shown() == " ! the segmenter service went away │ gripper open: accepted"
    now[0] += 1
    assert line.show("the segmenter service is back", important=True)
    assert shown() == " the segmenter service is back"  # the departure is over
    now[0] += status.STICKY_SECONDS
    assert line.show("boundary #3 at 9.0 s")  # stale: news shows again
    assert line.notice is None and shown() == " boundary #3 at 9.0 s"
