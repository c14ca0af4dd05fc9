"""The named places of a world, for resolving a scenario's waypoints."""

from __future__ import annotations

from protocol.messages import Point


def places(world: str) -> dict[str, Point]:
    """The named places of ``world`` (from ``sim.worlds``, default parameters)."""
    from services.robot.translate import sim_errors, wire_places
    from sim.worlds import load

    with sim_errors():
        return wire_places(load(world))
