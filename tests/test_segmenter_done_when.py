"""Issue 11's "Done when" items *Idle* and *Single feature*, on the real simulation.

The data comes from the real components, in-process and without the bus: the MuJoCo
:class:`~sim.simulation.Simulation` (laser noise seeded by ``seed``) feeds its state,
detections and scans to the real :class:`~services.features.engine.FeatureEngine` in the
robot service's order and cadence (state at 20 Hz; on every 10 Hz tick detections, then
the scan, all stamped with the tick's time), and the engine's feature frames go through
``Segmenter(specs, params).run`` (push per frame, then finish), the same code the live
segmenter runs.

- *Idle*: 60 s of a robot standing still under laser noise (0.01 and 0.03 m) gives 0
  boundaries with the default method, in each of the three worlds at two start poses,
  monitoring ``wall.left``, ``wall.right``, ``wall.front`` (and every box's distance in
  pick-and-place, with camera distance noise). The paper's method on the same frames is
  reported beside it: it finds boundaries in that noise.
- *Single feature*: one monitored feature in steady driving (along a wall on the right,
  on the left, and drifting away from it; 0.3 to 0.8 m/s; 64 s each) gives at most one
  false boundary per minute with the default method. The world is ``single-room`` with
  its room made long enough (``room_width``) for 64 s of straight driving, and the
  obstacle moved out of reach: nothing changes, so every boundary is false.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest

from protocol.messages import FeatureFrame, FeatureSpec, Point, WaypointsCommand
from services.features.engine import FeatureEngine
from services.robot import translate
from services.segmenter.core import Segmenter
from services.segmenter.methods import METHODS
from sim.sensors import CameraNoise
from sim.simulation import Simulation
from sim.types import Pose
from sim.worlds import load

WALLS = ("wall.left", "wall.right", "wall.front")
BOXES = ("object.red.1", "object.red.2", "object.blue.1", "object.blue.2")
LASER_NOISE = (0.01, 0.03)
#: The robot service's cadence, in control periods (40 Hz): state every 2, scan every 4.
STATE_EVERY, SCAN_EVERY = 2, 4


@dataclasses.dataclass(frozen=True)
class Recording:
    """Feature frames of one simulated run, the specs of the features in them, and the
    robot's forward speed at each frame."""

    specs: tuple[FeatureSpec, ...]
    frames: list[FeatureFrame]
    speeds: list[float]


def record(
    tmp_path: Path,
    world: str,
    *,
    seconds: float,
    features: Sequence[str],
    seed: int,
    laser_noise: float,
    start: tuple[float, float, float] | None = None,
    world_params: dict[str, Any] | None = None,
    camera_noise: CameraNoise | None = None,
    cruise: float = 0.5,
    goal: tuple[float, float] | None = None,
) -> Recording:
    """Run the simulation for ``seconds`` of sim time and return the engine's frames."""
    built = load(world, **(world_params or {}))
    if start is not None:
        built = dataclasses.replace(built, start=Pose(*start))
    sim = Simulation(
        built,
        seed=seed,
        laser_noise=laser_noise,
        camera_noise=camera_noise,
        cruise=cruise,
        max_speed=max(cruise, 0.8),
    )
    engine = FeatureEngine(robot="r1", rate=10.0, log_dir=tmp_path, select=features)
    engine.set_map(translate.map_message(sim, "r1"))
    assert engine.registry is not None
    if goal is not None:
        translate.command(sim, WaypointsCommand(action="append", points=[Point(*goal)]))
    frames: list[FeatureFrame] = []
    speeds: list[float] = []
    while sim.t < seconds - 1e-9:
        sim.step()
        if sim.ticks % STATE_EVERY:
            continue
        state = translate.state_message(sim, "r1")
        out = engine.on_state(state)
        if sim.ticks % SCAN_EVERY == 0:
            out += engine.on_detections(translate.detections_message(sim, "r1"))
            out += engine.on_scan(translate.scan_message(sim, "r1"))
        made = [o for o in out if isinstance(o, FeatureFrame)]
        frames += made
        speeds += [state.v] * len(made)
    assert len(frames) == round(seconds * 10.0), len(frames)
    return Recording(tuple(engine.registry.specs(features)), frames, speeds)


def boundaries(recording: Recording, method: str) -> list[float]:
    """The boundary times ``method`` (with its default parameters) finds in a recording."""
    seg = Segmenter(recording.specs, METHODS[method].params)
    return [b.t for b in seg.run(recording.frames).boundaries]


def valid_counts(recording: Recording) -> dict[str, int]:
    """How many frames hold a valid value of each feature."""
    return {
        s.name: sum(f.values.get(s.name) is not None for f in recording.frames)
        for s in recording.specs
    }


# --- Idle ---------------------------------------------------------------------------------------

#: World -> (start poses, features, camera noise). None: the world's own start. Each pose
#: has at least one feature valid all along (checked below).
IDLE: dict[str, tuple[list[tuple[float, float, float] | None], tuple[str, ...], CameraNoise]] = {
    # The hallway (both side walls 0.56 m away, the closed end ahead), and the room's
    # north-east corner facing north (east wall on the right, north wall ahead).
    "single-room": ([None, (11.5, 6.0, math.pi / 2)], WALLS, CameraNoise()),
    # Room C facing the corridor, and room A's south-west corner facing east.
    "multi-room": ([None, (1.0, 1.0, 0.0)], WALLS, CameraNoise()),
    # The start facing red-1 and blue-2 at once (no wall in reach), and 1.5 m from blue-1
    # with the south wall on the right.
    "pick-and-place": (
        [None, (6.5, 2.4, 0.0)],
        WALLS + BOXES,
        CameraNoise(distance_sigma=0.02),
    ),
}


@pytest.mark.slow
@pytest.mark.parametrize("world", list(IDLE))
def test_idle_standing_still_under_laser_noise_gives_no_boundary(
    world: str, tmp_path: Path
) -> None:
    starts, features, camera = IDLE[world]
    paper_total = 0
    for k, start in enumerate(starts):
        for noise in LASER_NOISE:
            rec = record(
                tmp_path / f"{k}-{noise}",
                world,
                seconds=60.0,
                features=features,
                seed=11 + k,
                laser_noise=noise,
                start=start,
                camera_noise=camera,
            )
            counts = valid_counts(rec)
            assert any(n == len(rec.frames) for n in counts.values()), (
                f"{world} at {start}: no feature valid all along, the test would be empty: {counts}"
            )
            assert max(abs(v) for v in rec.speeds) < 0.01, "the robot should stand still"
            robust, paper = boundaries(rec, "robust"), boundaries(rec, "paper")
            paper_total += len(paper)
            assert robust == [], (
                f"{world} at {start or 'its start'}, laser noise {noise} m: the default "
                f"method found {len(robust)} boundaries at {robust} in 60 s of standing "
                f"still (paper: {len(paper)}); valid frames per feature: {counts}"
            )
    # The same frames are not trivially quiet: the paper's running-mean rule is fooled.
    assert paper_total > 0, f"{world}: the paper's method found no boundary in the noise either"


@pytest.mark.slow
def test_idle_with_camera_misses_and_short_dropouts_gives_no_boundary(tmp_path: Path) -> None:
    """Beyond the issue's letter (laser noise): the camera model's missed detections and
    dropouts of up to 5 ticks (half a window, bridged), robot standing still in front of
    two boxes."""
    cameras = (
        CameraNoise(distance_sigma=0.02, miss=0.05, dropout=0.01),
        CameraNoise(distance_sigma=0.03, miss=0.1, dropout=0.02, dropout_ticks=5),
    )
    for k, camera in enumerate(cameras):
        rec = record(
            tmp_path / str(k),
            "pick-and-place",
            seconds=60.0,
            features=WALLS + BOXES,
            seed=k,
            laser_noise=0.03,
            camera_noise=camera,
        )
        assert any(n < len(rec.frames) for n in valid_counts(rec).values()), "no dropout"
        robust = boundaries(rec, "robust")
        assert robust == [], f"{camera}: {robust} (paper: {len(boundaries(rec, 'paper'))})"


def test_idle_with_camera_dropouts_longer_than_half_a_window_gives_no_boundary(
    tmp_path: Path,
) -> None:
    rec = record(
        tmp_path,
        "pick-and-place",
        seconds=60.0,
        features=BOXES,
        seed=1,
        laser_noise=0.03,
        camera_noise=CameraNoise(distance_sigma=0.02, dropout=0.01, dropout_ticks=12),
    )
    assert boundaries(rec, "robust") == []


# --- Single feature ------------------------------------------------------------------------------

#: Drive name -> (start pose, goal, the features each monitored alone; :func:`_drive`
#: fits start and goal to the speed). Along the room's
#: south wall (0.66 m of clearance), eastward (wall on the right) and westward (on the
#: left), and one drifting from 0.66 m to 2 m away from it (a ramp, no level change).
#: wall.front sees that wall obliquely ahead, steady at about 2.2 m.
DRIVES: dict[str, tuple[tuple[float, float, float], tuple[float, float], tuple[str, ...]]] = {
    "wall-on-the-right": ((5.5, 0.9, 0.0), (1e3, 0.9), ("wall.right", "wall.front")),
    "wall-on-the-left": ((-1.0, 0.9, math.pi), (5.0, 0.9), ("wall.left", "wall.front")),
    "drifting-away": ((5.5, 0.9, 0.0), (0.0, 0.0), ("wall.right",)),
}
SECONDS = 64.0


def _drive(name: str, speed: float) -> tuple[dict[str, Any], tuple[float, float, float], Point]:
    """World parameters, start and goal of a drive at ``speed``: the room is long enough
    that the robot is still cruising when the recording ends."""
    start, goal, _ = DRIVES[name]
    length = speed * SECONDS + 8.0
    params = {"room_width": max(30.0, length + 2.0), "obstacle_y": 6.0}
    x1 = 4.5 + params["room_width"]
    if name == "wall-on-the-left":  # from the far east end westward
        start = (x1 - 1.0, start[1], start[2])
    elif name == "wall-on-the-right":
        goal = (x1 - 1.0, goal[1])
    elif name == "drifting-away":  # 1.5 m further from the wall by the recording's end
        slope = 1.5 / (speed * SECONDS)
        goal = (5.5 + length, 0.9 + slope * length)
        start = (start[0], start[1], math.atan(slope))
    return params, start, Point(*goal)


@pytest.mark.slow
@pytest.mark.parametrize("drive", list(DRIVES))
def test_one_feature_in_steady_driving_gives_at_most_one_false_boundary_per_minute(
    drive: str, tmp_path: Path
) -> None:
    features = DRIVES[drive][2]
    false, minutes = 0, 0.0
    paper: dict[str, int] = {}
    for speed in (0.3, 0.5, 0.8):
        params, start, goal = _drive(drive, speed)
        for noise in LASER_NOISE:
            rec = record(
                tmp_path / f"{speed}-{noise}",
                "single-room",
                seconds=SECONDS,
                features=features,
                seed=round(speed * 10) + round(noise * 100),
                laser_noise=noise,
                start=start,
                world_params=params,
                cruise=speed,
                goal=(goal.x, goal.y),
            )
            cruising = rec.speeds[30:]  # after the first 3 s of acceleration
            assert min(cruising) > 0.9 * speed, f"{drive} at {speed} m/s: not steady driving"
            counts = valid_counts(rec)
            for spec in rec.specs:
                assert counts[spec.name] == len(rec.frames), (drive, speed, counts)
                alone = Recording(
                    (spec,),
                    [
                        FeatureFrame(robot=f.robot, t=f.t, seq=f.seq, values={spec.name: v})
                        for f in rec.frames
                        for v in (f.values[spec.name],)
                    ],
                    rec.speeds,
                )
                found = boundaries(alone, "robust")
                key = f"{spec.name} {speed} m/s {noise} m"
                paper[key] = len(boundaries(alone, "paper"))
                assert len(found) <= SECONDS / 60.0, (
                    f"{drive}, {key}: {len(found)} false boundaries in {SECONDS:g} s at "
                    f"{found} (paper: {paper[key]})"
                )
                false += len(found)
                minutes += SECONDS / 60.0
    assert false / minutes <= 1.0, f"{drive}: {false} false boundaries in {minutes:.1f} min"
    assert sum(paper.values()) > 0, f"the paper's method found none either: {paper}"
