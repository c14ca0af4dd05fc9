"""The worlds, by name: ``WORLDS[name](**params)`` or :func:`load`.

Each world is one module with a ``build(**params) -> World`` function whose keyword
arguments (with the paper-like defaults) change its layout.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from sim.errors import SimError
from sim.worlds import multi_room, pick_and_place, single_room
from sim.worlds.base import World

WORLDS: dict[str, Callable[..., World]] = {
    "single-room": single_room.build,
    "multi-room": multi_room.build,
    "pick-and-place": pick_and_place.build,
}


def load(name: str, **params: Any) -> World:
    """Build the world called ``name``; an unknown name or parameter is a :class:`SimError`."""
    if name not in WORLDS:
        raise SimError(f"unknown world {name!r}: expected one of {', '.join(WORLDS)}")
    try:
        return WORLDS[name](**params)
    except TypeError as exc:
        raise SimError(f"world {name!r}: {exc}") from None


__all__ = ["WORLDS", "World", "load"]
