"""Each feature against hand-placed geometry: walls ray-cast into a scan, boxes into detections."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest

from protocol.messages import (
    Bounds,
    Detection,
    Detections,
    GripperState,
    MapObject,
    Pose2D,
    RobotState,
    Scan,
    WorldMap,
)
from services.features import laser
from services.features.registry import (
    STATIC_FEATURES,
    FrameInputs,
    Registry,
    UnknownFeatureError,
    object_feature_name,
)

NOISE = 0.01  # laser noise, metres (issue [B]: seeded Gaussian)
LASER_FORWARD = 0.0  # the laser's distance ahead of the axle centre (the pose)
HALF_LENGTH = LASER_FORWARD + laser.LASER_TO_FRONT
Segment = tuple[float, float, float, float]

WORLD = WorldMap(
    robot="r1",
    world="test",
    bounds=Bounds(-10, -10, 10, 10),
    start=Pose2D(0, 0, 0),
    objects=[
        MapObject(object_id="red-1", color="red", x=2, y=0, size=0.2),
        MapObject(object_id="blue-2", color="blue", x=0, y=2, size=0.2),
    ],
)
REGISTRY = Registry.for_map(WORLD)


def cast(
    walls: Sequence[Segment], pose: Pose2D, *, t: float = 1.0, seed: int = 7, range_max: float = 8.0
) -> Scan:
    """The scan a 181-beam, 180-degree laser at ``pose`` would read among ``walls``."""
    rng = np.random.default_rng(seed)
    ox = pose.x + LASER_FORWARD * math.cos(pose.theta)
    oy = pose.y + LASER_FORWARD * math.sin(pose.theta)
    angles = np.linspace(-math.pi / 2, math.pi / 2, 181)
    ranges = []
    for a in angles:
        dx, dy = math.cos(pose.theta + a), math.sin(pose.theta + a)
        best = range_max
        for x1, y1, x2, y2 in walls:
            ex, ey = x2 - x1, y2 - y1
            den = dx * ey - dy * ex
            if abs(den) < 1e-12:
                continue
            # o + s*d = p + u*e  ->  s along the beam, u along the wall segment
            s = ((x1 - ox) * ey - (y1 - oy) * ex) / den
            u = ((x1 - ox) * dy - (y1 - oy) * dx) / den
            if s > 0 and 0 <= u <= 1:
                best = min(best, s)
        if best < range_max:
            best = min(range_max - 1e-6, max(0.0, best + rng.normal(0.0, NOISE)))
        ranges.append(best)
    return Scan(
        robot="r1",
        t=t,
        angle_min=-math.pi / 2,
        angle_increment=math.pi / 180,
        range_max=range_max,
        ranges=ranges,
    )


def state(t: float = 1.0, holding: str | None = None, v: float = 0.0) -> RobotState:
    return RobotState(
        robot="r1",
        t=t,
        pose=Pose2D(0, 0, 0),
        v=v,
        omega=0.0,
        gripper=GripperState(open=holding is None, holding=holding),
    )


def values(
    *,
    scan: Scan | None = None,
    st: RobotState | None = None,
    det: Detections | None = None,
    t: float = 1.0,
) -> dict[str, float | None]:
    snap = FrameInputs(t=t, state=st, scan=scan, detections=det, world=WORLD)
    return REGISTRY.evaluate(REGISTRY.names, snap, period=0.1)


def test_wall_one_metre_on_the_right_reads_one_metre_minus_half_width() -> None:
    # A long wall along y = 0; the robot at y = 1 heading +x has it on its right.
    scan = cast([(-5, 0, 20, 0)], Pose2D(0, 1, 0))
    v = values(scan=scan)
    assert v["wall.right"] == pytest.approx(1.0 - laser.ROBOT_HALF_WIDTH, abs=4 * NOISE)
    assert v["wall.left"] is None  # nothing on the left at all
    assert v["wall.front"] is None  # the wall's far part is well beyond reach ahead


def test_the_sectors_turn_with_the_robot() -> None:
    # The same wall geometry rotated: wall along x = 0, robot at x = 1 heading +y: on its left.
    scan = cast([(0, -5, 0, 20)], Pose2D(1, 0, math.pi / 2))
    v = values(scan=scan)
    assert v["wall.left"] == pytest.approx(0.81, abs=4 * NOISE)
    assert v["wall.right"] is None


def test_corridor_reads_both_walls_and_front_wall_reads_from_the_bumper() -> None:
    corridor = [(-5, 0.6, 20, 0.6), (-5, -0.6, 20, -0.6)]
    v = values(scan=cast(corridor, Pose2D(0, 0, 0)))
    assert v["wall.left"] == pytest.approx(0.6 - 0.19, abs=4 * NOISE)
    assert v["wall.right"] == pytest.approx(0.6 - 0.19, abs=4 * NOISE)
    end = [(1.5, -5, 1.5, 5)]
    v = values(scan=cast(end, Pose2D(0, 0, 0)))
    assert v["wall.front"] == pytest.approx(1.5 - HALF_LENGTH, abs=4 * NOISE)
    # 70..90 degree beams of a half sector still see the end wall's near part obliquely:
    # it lies ahead of the robot, so the side clearance is far (or beyond reach).
    assert v["wall.left"] is None or v["wall.left"] > 2.0


def test_wall_beyond_reach_reads_null_and_touching_reads_zero() -> None:
    far = values(scan=cast([(-5, -3.0, 20, -3.0)], Pose2D(0, 0, 0)))
    assert far["wall.right"] is None  # 2.81 m of clearance: beyond the 2.5 m reach
    assert far["wall.front"] is None  # the wall's far part is beyond reach ahead
    near = values(scan=cast([(-5, -0.1, 20, -0.1)], Pose2D(0, 0, 0)))
    assert near["wall.right"] == 0.0  # inside the body outline: contact, not negative


def test_single_beam_spike_does_not_become_the_wall() -> None:
    scan = cast([(-5, -1.0, 20, -1.0)], Pose2D(0, 0, 0))
    ranges = list(scan.ranges)
    ranges[5] = 0.2  # one bad beam at -85 degrees
    spiked = Scan(
        robot="r1",
        t=1.0,
        angle_min=scan.angle_min,
        angle_increment=scan.angle_increment,
        range_max=scan.range_max,
        ranges=ranges,
    )
    assert values(scan=spiked)["wall.right"] == pytest.approx(0.81, abs=4 * NOISE)


def test_no_hits_and_no_beams_read_null() -> None:
    empty = values(scan=cast([], Pose2D(0, 0, 0)))
    assert empty["wall.left"] is None and empty["wall.right"] is None
    assert empty["wall.front"] is None
    nothing = Scan(robot="r1", t=1.0, angle_min=0, angle_increment=0.01, range_max=8, ranges=[])
    assert values(scan=nothing)["wall.front"] is None
    assert values()["wall.left"] is None  # no scan at all


def test_object_distance_from_detections_and_null_when_unseen_or_occluded() -> None:
    assert object_feature_name("red-1") == "object.red.1"
    seen = Detections(
        robot="r1",
        t=1.0,
        objects=[Detection(object_id="red-1", color="red", bearing=0.1, distance=1.7)],
    )
    v = values(det=seen)
    assert v["object.red.1"] == pytest.approx(1.7)
    assert v["object.blue.2"] is None  # not in view
    # A tick later the red box is behind a wall: the camera model drops it; the feature
    # must not keep its last distance.
    hidden = Detections(robot="r1", t=1.1, objects=[])
    assert values(det=hidden, t=1.1)["object.red.1"] is None
    beyond = Detections(
        robot="r1",
        t=1.0,
        objects=[Detection(object_id="blue-2", color="blue", bearing=0.0, distance=4.8)],
    )
    assert values(det=beyond)["object.blue.2"] is None  # past the camera's declared range


def test_gripper_holding_and_speed() -> None:
    assert values(st=state(holding="red-1"))["gripper.holding"] == 1.0
    assert values(st=state(holding=None))["gripper.holding"] == 0.0
    assert values()["gripper.holding"] is None  # no state yet
    assert values(st=state(v=0.5))["robot.speed"] == pytest.approx(0.5)
    assert values(st=state(v=1.9))["robot.speed"] == pytest.approx(1.2)  # clipped, not null


def test_stale_data_reads_null_never_the_old_value() -> None:
    # Frames 0.1 s apart: a message up to 0.15 s old is fresh, anything older is not.
    scan = cast([(-5, -1, 20, -1)], Pose2D(0, 0, 0), t=0.8)
    seen = Detections(
        robot="r1",
        t=0.8,
        objects=[Detection(object_id="red-1", color="red", bearing=0.0, distance=1.0)],
    )
    stale = values(scan=scan, st=state(t=0.8, holding="red-1"), det=seen, t=1.0)
    assert all(value is None for value in stale.values()), stale
    fresh = values(scan=scan, st=state(t=0.85, holding="red-1"), t=1.0)
    assert fresh["gripper.holding"] == 1.0
    assert fresh["wall.right"] is None  # the 0.8 s scan is still stale
    # A message from a later time (another clock: a restarted robot) is no better.
    assert values(st=state(t=5.0, holding="red-1"), t=1.0)["gripper.holding"] is None


def test_unknown_feature_is_refused_with_the_valid_names() -> None:
    with pytest.raises(UnknownFeatureError) as info:
        REGISTRY.validate(["wall.left", "wall.up", "object.green.1"])
    message = str(info.value)
    assert "'wall.up'" in message and "'object.green.1'" in message
    for name in REGISTRY.names:
        assert name in message
    assert info.value.unknown == ("wall.up", "object.green.1")


def test_registry_lists_static_and_per_box_features_in_order() -> None:
    static = [feature.name for feature in STATIC_FEATURES]
    assert list(REGISTRY.names) == [*static, "object.red.1", "object.blue.2"]
    assert REGISTRY.validate(["wall.left", "wall.left", "wall.right"]) == (
        "wall.left",
        "wall.right",
    )
    spec = REGISTRY.spec("object.red.1")
    assert (spec.unit, spec.low, spec.high) == ("m", 0.0, 4.5)
    assert "red-1" in spec.description
    with pytest.raises(ValueError, match="twice"):
        Registry([*STATIC_FEATURES, STATIC_FEATURES[0]])


def test_body_constants_match_the_robot_model() -> None:
    import xml.etree.ElementTree as ET

    robot = pytest.importorskip("sim.robot")
    site = ET.fromstring(robot.robot_xml()).find(".//site[@name='laser']")
    assert site is not None
    x, y, _ = (float(v) for v in site.attrib["pos"].split())
    model = (robot.HALF_LENGTH - x, y, robot.HALF_WIDTH)
    ours = (laser.LASER_TO_FRONT, laser.LASER_LATERAL_OFFSET, laser.ROBOT_HALF_WIDTH)
    assert model == pytest.approx(ours)
