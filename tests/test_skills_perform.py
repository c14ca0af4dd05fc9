"""Performing a task model: controllers and end events (unit), and one real performance."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from protocol.messages import Detection
from services.robot.performance import start_clearance
from services.skills.controllers import MIN_FRACTION, Context, Controller, fired
from services.skills.perform import perform_trial, taught_sequence
from services.skills.perform_cli import START_MARGIN, main, variation
from services.skills.repertoire import Repertoire
from services.skills.task import EndEvent, Step, Task, build_task, save_task
from services.skills.teach import teach
from services.skills.track import TrackSample


def sample(t: float = 0.0, holding: str | None = None, **values: float | None) -> TrackSample:
    return TrackSample(t, 0.0, 0.0, 0.0, 0.3, 0.0, holding, True, False, dict(values))


def test_end_events_fire_on_their_feature_and_not_too_early() -> None:
    appear = EndEvent("wall.left", "appear")
    assert not fired(appear, sample(1.0, **{"wall.left": 3.0}), 0.0, 10.0)  # too early
    assert fired(appear, sample(MIN_FRACTION * 10.0, **{"wall.left": 3.0}), 0.0, 10.0)
    assert not fired(appear, sample(9.0, **{"wall.left": None}), 0.0, 10.0)
    box = EndEvent("object.red.2", "appear")  # a box in view: wherever, whenever
    assert fired(box, sample(1.0, **{"object.red.2": 3.0}), 0.0, 10.0)
    assert not fired(box, sample(9.0, **{"object.red.2": None}), 0.0, 10.0)
    gone = EndEvent("wall.left", "disappear")
    assert fired(gone, sample(9.0, **{"wall.left": None}), 0.0, 10.0)
    below = EndEvent("wall.front", "below", 0.5)
    assert fired(below, sample(9.0, **{"wall.front": 0.4}), 0.0, 10.0)
    assert not fired(below, sample(9.0, **{"wall.front": 0.6}), 0.0, 10.0)
    held = EndEvent("gripper.holding", "becomes", 1.0)
    assert fired(held, sample(0.1, holding="red-1"), 0.0, 10.0)  # a gripper event: at once
    assert fired(EndEvent("demonstration", "end"), sample(10.0), 0.0, 10.0)


def step(name: str, **params: float | str) -> Step:
    return Step(name, name, dict(params), EndEvent("demonstration", "end"))


def test_controllers_steer_the_right_way() -> None:
    corridor = Controller(step("corridor-follow", speed=0.5))
    v, w, _ = corridor.update(Context(sample(**{"wall.left": 0.4, "wall.right": 0.7}), []))
    assert v == 0.5 and w < 0  # nearer the left wall: turn right
    right = Controller(step("wall-follow-right", speed=0.5, **{"wall.right": 0.5}))
    _, w, _ = right.update(Context(sample(**{"wall.right": 0.8, "wall.front": None}), []))
    assert w < 0  # too far from the right wall: turn toward it
    _, w, _ = right.update(Context(sample(**{"wall.right": 0.5, "wall.front": 0.3}), []))
    assert w > 0  # a wall ahead: turn away from the followed one
    approach = Controller(step("approach-red", target="object.red.1", closest=0.4, speed=0.5))
    seen = Detection("red-1", "red", 0.2, 2.0)
    v, w, reached = approach.update(Context(sample(), [seen]))
    assert v > 0 and w > 0 and not reached  # box ahead on the left
    near = Detection("red-1", "red", 0.0, 0.4)
    assert approach.update(Context(sample(), [near]))[2]  # at the taught distance: reached
    hidden = Controller(step("approach-red", target="object.red.1", closest=0.4, speed=0.5))
    assert hidden.update(Context(sample(), [], {"red-1": (0.0, 3.0)}))[1] > 0
    # not in view: head for its taught place (to the left)


def test_seeded_variations() -> None:
    one, two = (
        variation("pick-and-place", 3, 0.5, 0.3, 20),
        variation("pick-and-place", 3, 0.5, 0.3, 20),
    )
    assert one == two and variation("pick-and-place", 4, 0.5, 0.3, 20) != one
    red = next(a for a in one if a.startswith("red_1="))
    x, y = (float(c) for c in red.removeprefix("red_1=[").removesuffix("]").split(","))
    assert math.dist((x, y), (2.0, 2.4)) <= 0.5 + 1e-3
    assert variation("single-room", 0, 0.0, 0.0, 0.0) == []
    for seed in range(30):  # a start the body cannot turn at (inside a wall) is drawn again
        start = variation("single-room", seed, 0.0, 0.5, 180)[-1]
        x, y, _ = (float(c) for c in start.split(","))
        assert start_clearance("single-room", x, y) >= START_MARGIN
    assert taught_sequence(Task("t", "w", [], [step("a"), step("a"), step("b"), step("a")])) == [
        "a",
        "b",
        "a",
    ]


def taught_task(scenario: str, store: Path) -> Task:
    """Teach ``scenario`` into ``store``; its task model."""
    teach([scenario], store)
    rep = Repertoire.load(store / "repertoire.json")
    return build_task(rep, [f"r1-{scenario}"], store=store)


@pytest.mark.slow
def test_a_route_cut_short_fails_the_worlds_verdict(tmp_path: Path) -> None:
    store = tmp_path / "store"
    task = taught_task("clockwise", store)
    assert [s.name for s in task.steps] == ["corridor-follow", "wall-follow-right"]
    assert task.layout is not None and len(task.layout.landmarks["r1-clockwise"]) >= 4
    # Cut short: only the hallway is performed; the room's corners are never reached.
    task.steps = task.steps[:1]
    trial = perform_trial(task, store, tmp_path / "trial", robot_args=["--start", "0.9,1.6,170"])
    assert trial.performance.failure == "" and trial.performance.steps_done == 1
    xs = [x for _, x, _ in trial.performance.path]
    assert xs[-1] > 4.0  # turned round from the start and went down the hallway
    assert not trial.passed and "landmark 2 of" in trial.verdict.text()
    assert (tmp_path / "trial" / "trial.json").exists()


@pytest.mark.slow
def test_a_moved_box_is_found_by_camera_and_a_missing_put_down_fails(tmp_path: Path) -> None:
    store = tmp_path / "store"
    task = taught_task("pick-and-place", store)
    assert task.layout is not None and task.layout.spacing
    task.steps = task.steps[:3]  # take red-1, carry it, put it down by red-2
    taught = task.layout.place("red-1")
    assert taught is not None
    # red-1 stands 0.9 m from where it was taught: no map the robot can read shows it.
    moved = ["--world-param", f"red_1=[{taught[0]:.2f},{taught[1] + 0.9:.2f}]"]
    trial = perform_trial(task, store, tmp_path / "moved", robot_args=moved)
    assert trial.performance.steps_done == 3, trial.performance.failure
    assert any(n.startswith("red-1 seen at") for n in trial.performance.notes)
    failed = " ".join(trial.verdict.failed)
    assert "red-1" not in failed and "red pair" not in failed and "gripper" not in failed
    assert abs(float(trial.verdict.measured["red"]) - task.layout.spacing["red"]) <= 0.15
    # The final put-down removed: the box stays held in the air, and the verdict says so.
    task.steps[-1].then = []
    trial = perform_trial(task, store, tmp_path / "held", robot_args=moved)
    assert not trial.passed
    assert (
        "red-1 is held" in trial.verdict.failed and "the gripper is closed" in trial.verdict.failed
    )


def test_layouts_that_cannot_be_built_are_failed_trials_and_the_run_finishes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    task = Task("t", "pick-and-place", ["d"], [step("approach-red", target="object.red.1")])
    save_task(task, tmp_path / "task.json")
    out = tmp_path / "out"
    argv = [str(tmp_path / "task.json"), "--store", str(tmp_path / "store"), "--out", str(out)]
    code = main([*argv, "--trials", "3", "--move-boxes", "40"])  # boxes far outside the room
    assert code == 1
    printed = capsys.readouterr().out
    assert printed.count("FAIL (the layout cannot be built: ") == 3
    rows = [line for line in (out / "report.md").read_text().splitlines() if line.startswith("| ")]
    assert len(rows) == 1 + 3  # the header and one row per trial
    assert all((out / f"trial-{n}" / "trial.json").exists() for n in range(3))
