"""The ground truth of a scripted run: the events its part triggers fire, and the record.

:class:`Truth` fires a scenario's part triggers, in order, from the robot's state stream
(the same rule live, over the bus, and in the in-process preview); a
:class:`TruthEvent` is one labeled behavior change; a :class:`TeacherResult` is
everything one run recorded (truth, path, what the segmenter said).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from protocol.errors import ApprenticeError
from protocol.messages import Boundary, DemoSummary, Point, RobotState, WorldMap
from services.demo.scenario.model import Done, Enters, Near, Scenario, Sees


@dataclass
class TruthEvent:
    """A ground-truth event at sim time ``t``: the labeled behavior changes.

    With ``dont_care`` the label stays the same (``before == after``, say a corner turned
    while following the same wall): not a boundary, and a boundary found near it is
    neither a hit nor a false positive.
    """

    t: float
    before: str
    after: str
    trigger: str
    dont_care: bool = False


@dataclass
class TeacherResult:
    """Everything one scripted run produced."""

    scenario: str
    demo: str
    t_start: float
    t_end: float
    truth: list[TruthEvent]
    parts: list[tuple[str, float, float]]
    path: list[tuple[float, float, float, float]]  # (t, x, y, theta)
    boundaries: list[Boundary]
    summary: DemoSummary | None
    log_path: str | None
    world_map: WorldMap
    warnings: list[str] = field(default_factory=list)


class Truth:
    """Fires the scenario's part triggers, in order, from the state stream."""

    def __init__(
        self, scenario: Scenario, base_tasks: int, places: Mapping[str, Point] | None = None
    ) -> None:
        self.scenario = scenario
        self.places = dict(places or {})
        self.ends = scenario.step_task_ends()
        self.base = base_tasks
        self.next = 1
        self.events: list[TruthEvent] = []

    @property
    def label(self) -> str:
        return self.scenario.parts[self.next - 1].label

    def feed(self, state: RobotState) -> None:
        # One state can fire several triggers in a row (a step that ends where a region starts).
        parts = self.scenario.parts
        while self.next < len(parts):
            trigger = parts[self.next].begins
            if isinstance(trigger, Done):
                fired = state.tasks_done - self.base >= self.ends[trigger.step]
                what = f"step {trigger.step!r} done"
            elif isinstance(trigger, Enters):
                fired = trigger.contains(state.pose.x, state.pose.y)
                what = "entered " + _region_text(trigger)
            elif isinstance(trigger, Near):
                p = self.places[trigger.place]
                fired = math.hypot(state.pose.x - p.x, state.pose.y - p.y) <= trigger.radius
                if trigger.after is not None:
                    fired = fired and state.tasks_done - self.base >= self.ends[trigger.after]
                what = f"within {trigger.radius:g} m of {trigger.place}"
            elif isinstance(trigger, Sees):
                fired = _in_view(state, self.places[trigger.box], trigger)
                if trigger.after is not None:
                    fired = fired and state.tasks_done - self.base >= self.ends[trigger.after]
                what = f"{trigger.box} in view"
            else:  # pragma: no cover - Scenario.check refuses this
                raise ApprenticeError(f"part {parts[self.next].label!r} has no trigger")
            if not fired:
                return
            before, after = parts[self.next - 1].label, parts[self.next].label
            self.events.append(TruthEvent(state.t, before, after, what, before == after))
            self.next += 1


def _in_view(state: RobotState, box: Point, trigger: Sees) -> bool:
    """Whether ``box`` lies within the camera's range and field of view from the pose."""
    dx, dy = box.x - state.pose.x, box.y - state.pose.y
    if math.hypot(dx, dy) > trigger.range:
        return False
    bearing = math.atan2(dy, dx) - state.pose.theta
    bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
    return abs(bearing) <= math.radians(trigger.fov) / 2


def _region_text(region: Enters) -> str:
    bits = []
    for name in ("xmin", "xmax", "ymin", "ymax"):
        value = getattr(region, name)
        if value is not None:
            bits.append(f"{name[0]} {'>=' if name.endswith('min') else '<='} {value:g}")
    return " and ".join(bits) or "anywhere"
