"""The simulator's worlds as the other rooms see them: their names and layouts.

The one door through which a scenario, ``up`` or the performer learns what a world holds
(names, start, places, boxes) without importing ``sim``: everything comes back as
protocol types, and a bad world or parameter as the project's error.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from protocol.messages import WorldLayout
from services.robot.translate import sim_errors, wire_box, wire_places, wire_pose
from sim.worlds import WORLDS, load


def world_names() -> tuple[str, ...]:
    """The names of the worlds the robot service can load."""
    return tuple(WORLDS)


def layout(world: str, params: Mapping[str, Any] | None = None) -> WorldLayout:
    """World ``world`` built with ``params``: its start, places and boxes.

    An unknown world or parameter raises :class:`~services.robot.translate.SimulationRefused`
    (an :class:`~protocol.errors.ApprenticeError`) naming the valid choices.
    """
    with sim_errors():
        built = load(world, **dict(params or {}))
    return WorldLayout(
        world=built.name,
        start=wire_pose(built.start),
        places=wire_places(built),
        objects=[wire_box(b) for b in built.objects],
    )
