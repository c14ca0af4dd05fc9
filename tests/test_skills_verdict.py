"""The world's verdict on a performance, the taught layout, and when steps start and end."""

from __future__ import annotations

import math

from protocol.messages import MapObject
from services.skills.controllers import (
    MAX_TURN,
    NEAR_PLACE,
    SEARCH_SPIN,
    Context,
    Controller,
    Search,
)
from services.skills.repertoire import DemoRecord, SegmentRecord
from services.skills.signature import Signature
from services.skills.stepping import ARRIVE_RADIUS, Ending, Situate
from services.skills.task import EndEvent, Step
from services.skills.taught import TaughtLayout, landmarks_of, taught_layout
from services.skills.track import Track, TrackHeader, TrackSample
from services.skills.verdict import (
    LANDMARK_RADIUS,
    SPACING_TOLERANCE,
    Truth,
    judge,
    judge_boxes,
    judge_route,
)


def at(
    t: float, x: float, y: float, theta: float = 0.0, holding: str | None = None, **values: float
) -> TrackSample:
    return TrackSample(t, x, y, theta, 0.3, 0.0, holding, holding is None, False, dict(values))


def truth(
    boxes: dict[str, list[float]], *, holding: str | None = None, open_: bool = True
) -> Truth:
    return Truth(10.0, boxes, {b: 0.1 for b in boxes}, holding, open_, False, [])


LAYOUT = TaughtLayout(spacing={"red": 0.3})


def test_boxes_pass_only_resting_apart_as_taught_with_the_gripper_open() -> None:
    done = truth({"red-1": [2.0, 2.0, 0.1], "red-2": [2.3, 2.0, 0.1]})
    assert judge_boxes(done, LAYOUT).passed
    # The final put-down left out: the box is held in the air, the gripper closed.
    held = truth(
        {"red-1": [2.0, 2.0, 0.35], "red-2": [2.3, 2.0, 0.1]}, holding="red-1", open_=False
    )
    verdict = judge_boxes(held, LAYOUT)
    assert not verdict.passed
    assert "red-1 is held" in verdict.failed and "the gripper is closed" in verdict.failed
    lifted = truth({"red-1": [2.0, 2.0, 0.3], "red-2": [2.3, 2.0, 0.1]})
    assert "not on the floor" in judge_boxes(lifted, LAYOUT).text()
    far = truth({"red-1": [2.0, 2.0, 0.1], "red-2": [2.3 + SPACING_TOLERANCE + 0.05, 2.0, 0.1]})
    assert "apart, taught 0.30" in judge_boxes(far, LAYOUT).text()
    lone = truth({"red-1": [2.0, 2.0, 0.1]})
    assert "expected a pair" in judge_boxes(lone, LAYOUT).text()


def test_a_route_passes_its_landmarks_in_order_and_a_cut_short_one_fails() -> None:
    marks = [(2.0, 0.0), (4.0, 0.0), (4.0, 2.0)]
    layout = TaughtLayout(landmarks={"demo": marks})
    full = [(t, x, 0.0) for t, x in enumerate([0.0, 1.0, 2.0, 3.0, 4.0])] + [(5, 4.0, 2.0)]
    assert judge_route(Truth(5, {}, {}, None, True, False, full), layout).passed
    short = full[:3]
    verdict = judge(Truth(5, {}, {}, None, True, False, short), layout)
    assert not verdict.passed and "landmark 2 of 3 (4.00, 0.00)" in verdict.text()
    backwards = list(reversed(full))
    assert not judge_route(Truth(5, {}, {}, None, True, False, backwards), layout).passed
    near = [(0, 2.0, LANDMARK_RADIUS - 0.05), (1, 4.0, 0.0), (2, 4.0, 2.0)]
    assert judge_route(Truth(5, {}, {}, None, True, False, near), layout).passed


def test_the_taught_layout_comes_from_the_gripper_track_and_the_published_map() -> None:
    world = [MapObject("red-1", "red", 2.0, 2.0, 0.2), MapObject("red-2", "red", 5.0, 2.0, 0.2)]
    samples = [at(0.0, 1.5, 2.0), at(0.1, 1.66, 2.0, holding="red-1")]
    samples += [at(1.0 + i * 0.1, 1.66 + i * 0.3, 2.0, holding="red-1") for i in range(10)]
    samples += [at(3.0, 4.2, 2.0)]  # let go at 4.36, 0.34 ahead of the axle: at 4.70
    track = Track(TrackHeader("r1", "d", "w", 10.0, []), samples)
    segment = SegmentRecord(1, 0.0, 3.0, Signature({}), "b1")
    record = DemoRecord("d", "r1", "d", "w", [segment])
    layout = taught_layout(world, [record], [track])
    assert layout.place("red-1") == (2.0, 2.0) and layout.place("red-2") == (5.0, 2.0)
    assert math.isclose(layout.spacing["red"], 0.3, abs_tol=0.01)
    assert layout.landmarks["d"][-1] == (4.2, 2.0)
    # Seen by the camera just after the release, 0.44 ahead: it slid on being lowered.
    seen = Track(track.header, [*samples, at(3.1, 4.2, 2.0, **{"object.red.1": 0.44})])
    slid = taught_layout(world, [record], [seen])
    assert math.isclose(slid.spacing["red"], 5.0 - 4.2 - 0.44, abs_tol=0.01)
    turn = [at(0.1 * i, i * 0.1, 0.0) for i in range(10)]
    turn += [at(1.0 + 0.1 * i, 1.0, 0.1 * i, theta=math.pi / 2) for i in range(10)]
    assert (1.0, 0.0) in landmarks_of(record, Track(track.header, turn))  # the corner


def route_step(**params: float | str) -> Step:
    base: dict[str, float | str] = {"duration": 10.0, "length": 4.0, "end.x": 4.0, "end.y": 0.0}
    return Step("b1", "wall-follow-right", {**base, **params}, EndEvent("wall.left", "disappear"))


def test_a_route_step_ends_where_it_was_taught_and_its_event_only_as_a_change_near_it() -> None:
    ending = Ending(route_step(), 0.0)
    assert not ending.update(at(0.0, 0.0, 0.0))
    assert not ending.update(at(1.0, 1.0, 0.0))  # wall.left absent, never present: no change
    assert not ending.update(at(2.0, 3.5, 0.0, **{"wall.left": 1.0}))
    assert ending.update(at(2.1, 3.6, 0.0)) and "near where taught" in ending.why
    far = Ending(route_step(), 0.0)
    far.update(at(0.0, -3.0, 0.0, **{"wall.left": 1.0}))
    assert not far.update(at(1.0, -2.9, 0.0))  # the change, but far from where taught
    arrive = Ending(route_step(), 0.0)
    for x in (0.0, 1.0, 2.0, 3.0):
        assert not arrive.update(at(x, x, 0.0))
    assert arrive.update(at(4.0, 4.0 - ARRIVE_RADIUS / 2, 0.0)) and "arrived" in arrive.why


def test_a_step_situates_by_turning_to_its_taught_heading_and_walls() -> None:
    step = route_step(**{"start.cos": 1.0, "start.sin": 0.0, "start.walls": "left,right"})
    situate = Situate(step)
    v, w = situate.update(at(0.0, 0.0, 0.0, theta=math.pi * 0.9))
    assert v == 0.0 and w < 0 and situate.phase == "turn"  # turn back toward east (right)
    situate.update(at(1.0, 0.0, 0.0, theta=0.1, **{"wall.left": 0.5, "wall.right": 0.5}))
    assert situate.phase == "done"
    lost = Situate(step)
    theta = 0.0
    for i in range(200):
        lost.update(at(i * 0.1, 0.0, 0.0, theta=theta))  # no wall anywhere
        theta += SEARCH_SPIN * 0.1
        if lost.phase == "failed":
            break
    assert lost.phase == "failed" and "wall.left, wall.right" in lost.describe()
    wedged = Situate(step)  # facing a wall it touches: the turn makes no headway
    outs = [
        wedged.update(at(i * 0.1, 0.3, 1.8, theta=math.pi, **{"wall.front": 0.0}))
        for i in range(12)
    ]
    assert (
        outs[0][0] == 0.0
        and abs(outs[0][1]) == MAX_TURN
        and any(v < 0 and w == 0.0 for v, w in outs)
    )  # backs off


def test_a_box_not_at_its_taught_place_is_searched_for_with_the_camera() -> None:
    search = Search((3.0, 0.0))
    v, _ = search.update(at(0.0, 0.0, 0.0), 0.4)
    assert v > 0  # going to the place
    v, w = search.update(at(1.0, 3.0 - NEAR_PLACE / 2, 0.0), 0.4)
    assert v == 0.0 and w == SEARCH_SPIN  # there: turning a full circle
    theta = 0.0
    for i in range(120):
        theta += SEARCH_SPIN * 0.1
        search.update(at(2.0 + i * 0.1, 3.0 - NEAR_PLACE / 2, 0.0, theta=theta), 0.4)
    assert search.vantage >= 0 and math.dist(search.goal(), (3.0, 0.0)) > 1.0  # on to a vantage
    step = Step(
        "b2", "approach-red", {"target": "object.red.1", "closest": 0.4}, EndEvent("x", "end")
    )
    ctrl = Controller(step)
    for i in range(150):
        ctrl.update(Context(at(i * 0.1, 2.5, 0.0, theta=i * 0.06), [], {"red-1": (3.0, 0.0)}))
    assert any("not in view at its place" in n for n in ctrl.notes)


def test_a_box_the_camera_placed_in_the_way_is_passed_round() -> None:
    step = Step("b4", "search", {"speed": 0.4}, EndEvent("object.blue.1", "appear"))
    ctrl = Controller(step, next_target="object.blue.1")
    ctrl.estimates = {"red-1": (1.0, 0.2), "blue-1": (3.0, 0.0)}  # red-1 just left of the way
    v, w, _ = ctrl.update(Context(at(0.0, 0.0, 0.0), [], {"blue-1": (3.0, 0.0)}))
    assert w < 0 and v <= 0.2  # turns right, slowly, round red-1
    ctrl.estimates["red-1"] = (1.0, 1.0)  # well clear of the way: straight on to blue-1
    v, w, _ = ctrl.update(Context(at(0.1, 0.0, 0.0), [], {"blue-1": (3.0, 0.0)}))
    assert v > 0.2 and abs(w) < 0.1
    ctrl.estimates["red-1"] = (1.0, 0.2)  # the box held is never in the way
    v, w, _ = ctrl.update(Context(at(0.2, 0.0, 0.0, holding="red-1"), [], {"blue-1": (3.0, 0.0)}))
    assert abs(w) < 0.1
