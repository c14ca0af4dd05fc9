"""Messages of the views (issue 19): renames in band with the labels, performances
started from the console and their progress."""

from __future__ import annotations

from typing import Annotated, Literal

from msgspec import Meta

from protocol.messages.base import Count, Message, Name, Text
from protocol.messages.skills import SegmentLabel


class BehaviorRenamed(Message, tag="behavior-renamed"):
    """The teacher renamed behavior ``behavior`` (was ``old``) to ``name``.

    Published on ``labels_key`` after the rename, in band with the labels, so a view
    that replays the key's history ends with every behavior's current name.
    """

    robot: Name
    behavior: Name
    name: Name
    old: Annotated[str, Meta(max_length=64)] = ""


#: What the labels key carries: each segment's label, and renames, in order.
LabelStream = SegmentLabel | BehaviorRenamed

PerformAction = Literal["start", "stop"]


class PerformCommand(Message, tag="perform"):
    """Start performing the saved task ``task`` on the live robot, or stop the one running
    (served on ``skills_cmd_key(robot, "perform")``, answered with a CommandReply)."""

    action: PerformAction
    task: Annotated[str, Meta(max_length=64)] = ""


PerformPhase = Literal["started", "step", "done", "failed", "stopped"]


class PerformanceStatus(Message, tag="performance"):
    """How a performance goes: started, each step as it begins, then done, failed or stopped.

    ``run`` numbers the performances of one service, so a view tells one from the next;
    ``step`` (1-based) of ``steps`` is the step under way (or the last done), ``behavior``
    its behavior's name, ``text`` what it does; ``demo`` the demonstration that records it.
    """

    robot: Name
    run: Annotated[int, Meta(ge=1)]
    task: Name
    phase: PerformPhase
    steps: Count = 0
    step: Count = 0
    behavior: Annotated[str, Meta(max_length=64)] = ""
    text: Text = ""
    demo: Annotated[str, Meta(max_length=64)] = ""
    reason: Text = ""
