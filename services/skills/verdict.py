"""The verdict of a performance, from what really happened in the world.

After a trial, the robot service writes the ground truth (``--truth-out``,
:mod:`services.robot.performance`): every box's centre and resting height, the gripper,
the true path. A trial is judged by that alone, never by the performer's own report:

- a task whose demonstrations put boxes down (the taught layout has a ``spacing``):
  every box rests on the floor (not held, its centre within :data:`REST_TOLERANCE` of its
  resting height), the gripper is open, and each like-coloured pair stands at the taught
  spacing within :data:`SPACING_TOLERANCE`;
- a route: the landmarks of a taught demonstration (where each of its behaviors ended,
  and its end) are passed in order, each within :data:`LANDMARK_RADIUS`. Any one of the
  task's demonstrations will do: each is a way the teacher showed.

The label sequence (the performance segmented and labeled) is reported beside it by
:mod:`services.skills.perform`, as a second, weaker figure. Pure: no Zenoh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import msgspec

from protocol.errors import ApprenticeError
from services.skills.taught import TaughtLayout

#: A box whose centre is this much above (or below) its resting height is not resting, m.
REST_TOLERANCE = 0.02
#: A like-coloured pair within the taught spacing plus or minus this stands as taught, m.
SPACING_TOLERANCE = 0.15
#: A landmark counts as visited when the true path comes this near it, m.
LANDMARK_RADIUS = 0.6


class Truth(msgspec.Struct):
    """The ground truth a robot wrote when it stopped (services/robot/performance.py)."""

    t: float
    boxes: dict[str, list[float]]
    rest_z: dict[str, float]
    holding: str | None
    open: bool
    raised: bool
    path: list[tuple[float, float, float]]


def read_truth(path: Path) -> Truth:
    """Read a ground-truth file; a missing or bad one is an error naming it."""
    try:
        return msgspec.json.decode(Path(path).read_bytes(), type=Truth)
    except OSError as exc:
        raise ApprenticeError(f"no ground truth from the robot ({path}): {exc}") from None
    except (msgspec.ValidationError, msgspec.DecodeError) as exc:
        raise ApprenticeError(f"{path}: not a ground-truth file: {exc}") from None


@dataclass
class Verdict:
    """Whether the world shows the task done, and what failed if not."""

    kind: str  # "boxes" | "route"
    passed: bool
    failed: list[str] = field(default_factory=list)
    #: Measured figures: pair distances, landmarks visited.
    measured: dict[str, float | str] = field(default_factory=dict)

    def text(self) -> str:
        """One line for the report."""
        return "done" if self.passed else "; ".join(self.failed)


def judge_boxes(truth: Truth, layout: TaughtLayout) -> Verdict:
    """Every box resting, the gripper open, each pair at the taught spacing (docstring)."""
    failed: list[str] = []
    measured: dict[str, float | str] = {}
    for box, centre in sorted(truth.boxes.items()):
        rest = truth.rest_z.get(box, centre[2])
        if truth.holding == box:
            failed.append(f"{box} is held")
        elif abs(centre[2] - rest) > REST_TOLERANCE:
            failed.append(f"{box} is not on the floor (z {centre[2]:.2f} m, rests at {rest:.2f})")
    if not truth.open:
        failed.append("the gripper is closed")
    for color, spacing in sorted(layout.spacing.items()):
        pair = [c for b, c in truth.boxes.items() if b.rsplit("-", 1)[0] == color]
        if len(pair) != 2:
            failed.append(f"{len(pair)} {color} box(es), expected a pair")
            continue
        gap = math.dist(pair[0][:2], pair[1][:2])
        measured[color] = round(gap, 3)
        if abs(gap - spacing) > SPACING_TOLERANCE:
            failed.append(
                f"the {color} pair is {gap:.2f} m apart, taught {spacing:.2f} "
                f"± {SPACING_TOLERANCE:.2f}"
            )
    return Verdict("boxes", not failed, failed, measured)


def visited(path: list[tuple[float, float, float]], landmarks: list[tuple[float, float]]) -> int:
    """How many of ``landmarks`` the path passes in order, each within the radius."""
    n = 0
    for _, x, y in path:
        if n < len(landmarks) and math.dist((x, y), landmarks[n]) <= LANDMARK_RADIUS:
            n += 1
    return n


def judge_route(truth: Truth, layout: TaughtLayout) -> Verdict:
    """The landmarks of one taught demonstration visited in order (module docstring)."""
    if not layout.landmarks:
        return Verdict("route", False, ["the task model has no taught landmarks"])
    best, best_n = "", -1
    for demo, marks in layout.landmarks.items():
        n = visited(truth.path, marks)
        if n == len(marks):
            return Verdict("route", True, [], {"landmarks": f"{n}/{n} of {demo}"})
        if n > best_n:
            best, best_n = demo, n
    marks = layout.landmarks[best]
    x, y = marks[best_n]
    return Verdict(
        "route",
        False,
        [
            f"landmark {best_n + 1} of {len(marks)} ({x:.2f}, {y:.2f}) of {best} never "
            f"within {LANDMARK_RADIUS:g} m"
        ],
        {"landmarks": f"{best_n}/{len(marks)} of {best}"},
    )


def judge(truth: Truth, layout: TaughtLayout | None) -> Verdict:
    """The world's verdict on a trial of a task with ``layout`` (module docstring)."""
    if layout is None:
        return Verdict("route", False, ["the task model has no taught layout (rebuild it)"])
    if layout.spacing:
        return judge_boxes(truth, layout)
    return judge_route(truth, layout)
