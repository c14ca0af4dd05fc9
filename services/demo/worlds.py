"""The named places of a world, for resolving a scenario's waypoints."""

from __future__ import annotations

from protocol.errors import ApprenticeError
from protocol.messages import Point


def places(world: str) -> dict[str, Point]:
    """The named places of ``world`` (from ``sim.worlds``, default parameters)."""
    from sim.errors import SimError
    from sim.worlds import load

    try:
        return dict(load(world).places)
    except SimError as exc:
        raise ApprenticeError(str(exc)) from None
