"""The building blocks of every message: limits, checked scalar types, the tagged base,
and the geometry (points and poses)."""

from __future__ import annotations

from typing import Annotated

from msgspec import Meta, Struct

#: Biggest payload any decoder accepts, before parsing (a full scan is ~4 KiB).
MAX_PAYLOAD_BYTES = 1 << 20

# A finite float. The bounds reject inf (JSON 1e999 decodes to inf) and NaN, which fails
# every comparison; nothing in a simulated room is a billion metres or seconds away.
Finite = Annotated[float, Meta(ge=-1e9, le=1e9)]
NonNegative = Annotated[float, Meta(ge=0.0, le=1e9)]
Name = Annotated[str, Meta(min_length=1, max_length=64)]
Text = Annotated[str, Meta(max_length=2048)]
Count = Annotated[int, Meta(ge=0)]

MAX_POINTS = 256
MAX_BEAMS = 1081
MAX_OBJECTS = 64
MAX_FEATURES = 64
MAX_MAP_ITEMS = 4096
MAX_LIST = 10_000


class Message(Struct, tag_field="type", forbid_unknown_fields=False, omit_defaults=False):
    """Base of every tagged message; subclasses set ``tag=``."""


# --- geometry ---------------------------------------------------------------------------


class Point(Struct, frozen=True):
    """A map location in metres (world frame)."""

    x: Finite
    y: Finite


class Pose2D(Struct, frozen=True):
    """Planar pose: position in metres, heading ``theta`` in radians (counter-clockwise)."""

    x: Finite
    y: Finite
    theta: Finite
