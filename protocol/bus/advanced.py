"""Who this session sees on a key: zenoh-ext's advanced publishers and subscribers.

Part of the bus kit (:mod:`protocol.bus`): a late joiner waits for the publishers whose
history it needs (:func:`wait_for_publishers`).
"""

from __future__ import annotations

import zenoh

from protocol.bus.basics import poll
from protocol.bus.live import alive_now

#: The chunks under which zenoh-ext's advanced publishers and subscribers (declared with
#: publisher or subscriber detection) put their liveliness tokens.
ADV_PUB = "@adv/pub"
ADV_SUB = "@adv/sub"


def _advanced(session: zenoh.Session, key: str, chunk: str, timeout: float) -> set[str]:
    def entity(token: str) -> str:
        return "/".join(token.split(f"/{chunk}/", 1)[-1].split("/")[:2])

    return alive_now(session, f"{key}/{chunk}/**", parse=entity, timeout=timeout)


def advanced_publishers(session: zenoh.Session, key: str, *, timeout: float = 1.0) -> set[str]:
    """Ids (``zid/eid``) of the advanced publishers on ``key`` that ``session`` sees now.

    Only publishers declared with ``publisher_detection=True`` announce themselves (the
    project's all do). Their tokens live under a verbatim ``@adv`` chunk after the key.
    """
    return _advanced(session, key, ADV_PUB, timeout)


def advanced_subscribers(session: zenoh.Session, key: str, *, timeout: float = 1.0) -> set[str]:
    """Ids of the advanced subscribers (``subscriber_detection=True``) whose key meets ``key``."""
    return _advanced(session, key, ADV_SUB, timeout)


def wait_for_publishers(
    session: zenoh.Session, key: str, *, count: int = 1, timeout: float = 5.0
) -> bool:
    """Poll until ``session`` sees at least ``count`` advanced publishers on ``key``.

    Zenoh 1.10's advanced subscriber can miss a publisher's cached history when it is
    declared before that publisher's declarations reached its session; a subscriber that
    must see the history waits for the publisher first. Returns whether it came in time.
    """
    return poll(
        lambda: len(advanced_publishers(session, key, timeout=min(timeout, 1.0))) >= count,
        timeout,
        interval=0.02,
    )
