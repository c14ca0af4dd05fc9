"""Every Textual message the console passes around, in one place.

The bus posts these from Zenoh's dispatch thread (``post_message`` is thread-safe);
widgets post the interaction ones. High-rate data (state, feature frames) does not
come as messages: the bus keeps only its latest value and the app polls it.
"""

from __future__ import annotations

from typing import Any

from textual.message import Message

from protocol.messages import (
    BehaviorRenamed,
    Boundary,
    BoxMoved,
    CommandReply,
    DemoEnded,
    DemoStarted,
    DemoSummary,
    FeatureSpecs,
    PerformanceStatus,
    Point,
    RepertoireView,
    SegmentLabel,
    WorldMap,
)


class ServiceChanged(Message):
    """A service's liveliness token appeared (``alive``) or went away."""

    def __init__(self, service: str, alive: bool) -> None:
        super().__init__()
        self.service = service
        self.alive = alive


class WritersChanged(Message):
    """A writer token of ``service`` (robot, segmenter) for this robot came or went:
    the bus's :meth:`~tui.bus.ConsoleBus.writers` says who writes now."""

    def __init__(self, service: str) -> None:
        super().__init__()
        self.service = service


class SpecsReceived(Message):
    """The feature service announced its registry and current selection."""

    def __init__(self, specs: FeatureSpecs) -> None:
        super().__init__()
        self.specs = specs


class BoundaryReceived(Message):
    """The segmenter published a boundary (possibly again, from history)."""

    def __init__(self, boundary: Boundary) -> None:
        super().__init__()
        self.boundary = boundary


class DemoEventReceived(Message):
    """A demonstration started, ended, or was summarised."""

    def __init__(self, event: DemoStarted | DemoEnded | DemoSummary) -> None:
        super().__init__()
        self.event = event


class BoxMovedReceived(Message):
    """The robot pushed or dragged a box it does not hold (it is somewhere else now)."""

    def __init__(self, moved: BoxMoved) -> None:
        super().__init__()
        self.moved = moved


class MapReceived(Message):
    """The robot answered its map queryable."""

    def __init__(self, world: WorldMap) -> None:
        super().__init__()
        self.world = world


class CommandAnswered(Message):
    """A command came back accepted or refused; ``label`` says what it was, for the teacher."""

    def __init__(self, label: str, command: Any, reply: CommandReply) -> None:
        super().__init__()
        self.label = label
        self.command = command
        self.reply = reply


class BusProblem(Message):
    """Something on the bus the teacher should know about (bad payload, missed samples)."""

    def __init__(self, text: str) -> None:
        super().__init__()
        self.text = text


class WaypointPicked(Message):
    """The teacher picked a map location (click or keyboard cursor) for the robot;
    ``heading`` (radians) is the way to face there, if the teacher gave one."""

    def __init__(self, point: Point, heading: float | None = None) -> None:
        super().__init__()
        self.point = point
        self.heading = heading


class BoxPicked(Message):
    """The teacher clicked a box on the map (``object_id`` as in the world, ``red-1``)."""

    def __init__(self, object_id: str) -> None:
        super().__init__()
        self.object_id = object_id


class PickRefused(Message):
    """The teacher clicked where no waypoint can go (outside the map, map not loaded)."""

    def __init__(self, reason: str) -> None:
        super().__init__()
        self.reason = reason


class LabelReceived(Message):
    """The skills service labeled a segment, or a behavior was renamed (labels key)."""

    def __init__(self, message: SegmentLabel | BehaviorRenamed) -> None:
        super().__init__()
        self.message = message


class PerformanceReceived(Message):
    """How a performance the skills service runs goes (started, a step, the end)."""

    def __init__(self, status: PerformanceStatus) -> None:
        super().__init__()
        self.status = status


class RepertoireReceived(Message):
    """The skills service answered with its repertoire (``None``: it did not answer)."""

    def __init__(self, view: RepertoireView | None, reason: str = "") -> None:
        super().__init__()
        self.view = view
        self.reason = reason
