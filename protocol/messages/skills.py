"""The skills service's messages: behavior labels, the repertoire, a rename."""

from __future__ import annotations

from typing import Annotated

from msgspec import Meta, Struct

from protocol.messages.base import (
    MAX_FEATURES,
    MAX_LIST,
    Count,
    Finite,
    Message,
    Name,
    NonNegative,
    Text,
)

# === skills (issue 15): behavior labels, the repertoire, rename ==============================
# Appended as one section so the skills service adds messages without touching the ones
# above. Published by services/skills; read by the console, watch and the viewer.

Signature = Annotated[dict[Name, Finite], Meta(max_length=MAX_FEATURES)]


class SegmentLabel(Message, tag="segment-label"):
    """The behavior of one closed segment of a demonstration (or a performance).

    Published on ``labels_key`` after the boundary that closed segment ``index`` (the
    last one after the demonstration's summary). ``behavior`` is the repertoire's id,
    ``name`` its current name (proposed from the signature, or the teacher's rename);
    ``distance`` how far the segment's signature lies from the behavior's centre
    (0: typical; a new behavior is founded above the repertoire's threshold);
    ``signature`` the numbers it was judged by.
    """

    robot: Name
    demo: Name
    index: Annotated[int, Meta(ge=1)]
    t_start: NonNegative
    t_end: NonNegative
    behavior: Name
    name: Name
    distance: NonNegative = 0.0
    new: bool = False
    signature: Signature = {}


class RenameBehavior(Message, tag="rename-behavior"):
    """The teacher's name for a behavior of the repertoire (answered with a CommandReply)."""

    behavior: Name
    name: Annotated[str, Meta(pattern=r"^[a-z0-9][a-z0-9_.-]{0,63}$")]


class BehaviorInfo(Struct, frozen=True):
    """One behavior of the repertoire: its id, name, how many segments, a typical signature."""

    behavior: Name
    name: Name
    proposed: Name
    segments: Count
    centre: Signature = {}


class TaskInfo(Struct, frozen=True):
    """A saved task model the skills service can perform: its name, world and steps."""

    name: Name
    world: Name
    steps: Count
    behaviors: Annotated[list[Name], Meta(max_length=MAX_LIST)] = []


class RepertoireView(Message, tag="repertoire"):
    """The skills service's repertoire, as the ``repertoire_key`` queryable answers it
    (``tasks``: the saved task models it can perform, issue 19)."""

    robot: Name
    demos: Count
    behaviors: Annotated[list[BehaviorInfo], Meta(max_length=MAX_LIST)] = []
    path: Text = ""
    tasks: Annotated[list[TaskInfo], Meta(max_length=MAX_LIST)] = []
