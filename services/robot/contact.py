"""Report boxes the robot moved by contact (not held) on ``box_moved_key``.

The simulation says where every box is; :class:`sim.contact.ContactWatch` decides when
a box not held was pushed; this turns each :class:`~sim.contact.Push` into a
:class:`~protocol.messages.BoxMoved`, logs it and publishes it (10 Hz ticks).
"""

from __future__ import annotations

import logging

from protocol.boxes import box_name
from protocol.messages import BoxMoved, Point
from sim.contact import ContactWatch, Push
from sim.simulation import Simulation

log = logging.getLogger("apprentice.robot")


def box_moved(robot: str, push: Push) -> BoxMoved:
    """The wire message of ``push``, with a line for the teacher."""
    (x0, y0), (x1, y1) = push.start, push.end
    text = (
        f"{box_name(push.object_id)} pushed {push.distance:.2f} m by contact (not held), "
        f"from ({x0:.2f}, {y0:.2f}) to ({x1:.2f}, {y1:.2f})"
    )
    return BoxMoved(
        robot=robot,
        t=push.t,
        object_id=push.object_id,
        start=Point(x0, y0),
        end=Point(x1, y1),
        distance=push.distance,
        message=text,
    )


def pushes(sim: Simulation, watch: ContactWatch, robot: str) -> list[BoxMoved]:
    """The boxes ``watch`` sees moved by contact now, as messages (each logged)."""
    where = {k: (x, y) for k, (x, y, _) in sim.object_positions().items()}
    out = [box_moved(robot, p) for p in watch.update(sim.t, where, sim.gripper.holding)]
    for message in out:
        log.warning("%s: %s", robot, message.message)
    return out
