"""Asking the bus: the first usable reply to a query, and the robot's map."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

from protocol import keys
from protocol.bus.basics import Throttle
from protocol.errors import ProtocolError
from protocol.messages import WorldMap, decode

log = logging.getLogger("apprentice.bus")


def get_one(
    session: zenoh.Session,
    key: str,
    kind: Any,
    *,
    payload: bytes | None = None,
    timeout: float = 2.0,
    accept: Callable[[Any], str | None] | None = None,
    throttle: Throttle | None = None,
) -> Any | None:
    """The first reply on ``key`` that decodes as ``kind`` and that ``accept`` does not refuse.

    ``accept`` returns why a decoded reply is unusable (or ``None``); refused, undecodable
    and error replies are skipped with a throttled warning, so a rogue reply cannot win
    just by being first. ``None`` when no usable reply came within ``timeout``.
    """
    warn = throttle or Throttle(log)
    # No consolidation: by default Zenoh keeps one reply per key, so a rogue reply could
    # replace the real one unseen; this way every reply comes and is judged on its own.
    replies = session.get(
        key, payload=payload, timeout=timeout, consolidation=zenoh.ConsolidationMode.NONE
    )
    for reply in replies:
        if reply.ok is None:
            warn.warn(f"err/{key}", f"the query on {key} was answered with an error: skipped")
            continue
        try:
            message = decode(reply.ok.payload.to_bytes(), kind)
        except ProtocolError as exc:
            warn.warn(f"malformed/{key}", f"a malformed reply on {key} skipped: {exc}")
            continue
        problem = accept(message) if accept is not None else None
        if problem is not None:
            warn.warn(f"refused/{key}", f"a reply on {key} refused: {problem}")
            continue
        return message
    return None


def fetch_map(
    session: zenoh.Session,
    robot: str,
    *,
    timeout: float = 2.0,
    accept: Callable[[WorldMap], str | None] | None = None,
    throttle: Throttle | None = None,
) -> WorldMap | None:
    """The robot's :class:`WorldMap`: the first reply that decodes, names ``robot`` and
    passes ``accept`` (see :func:`get_one`); ``None`` if none came within ``timeout``."""

    def check(world: WorldMap) -> str | None:
        if world.robot != robot:
            return f"the map names robot {world.robot!r}, expected {robot!r}"
        return accept(world) if accept is not None else None

    found = get_one(
        session, keys.map_key(robot), WorldMap, timeout=timeout, accept=check, throttle=throttle
    )
    return found if isinstance(found, WorldMap) else None


def wait_for_map(
    session: zenoh.Session,
    robot: str,
    *,
    timeout: float | None = None,
    retry: float = 1.0,
    query_timeout: float = 2.0,
    stop: threading.Event | None = None,
    accept: Callable[[WorldMap], str | None] | None = None,
    check: Callable[[], None] | None = None,
    on_miss: Callable[[int], None] | None = None,
    throttle: Throttle | None = None,
) -> WorldMap | None:
    """Ask for ``robot``'s map (:func:`fetch_map`) once every ``retry`` s until one comes.

    Gives up (``None``) when ``stop`` is set or ``timeout`` s pass (``None``: never).
    Before each attempt ``check()`` runs (it may raise to give up, e.g. a child process
    died); after each miss ``on_miss(attempt)`` can say whom we wait for. Blocks: call it
    from a worker thread, never from a Zenoh callback.
    """
    deadline = None if timeout is None else time.monotonic() + timeout
    stop = stop or threading.Event()
    warn = throttle or Throttle(log)
    attempt = 0
    while not stop.is_set():
        if check is not None:
            check()
        began = time.monotonic()
        left = query_timeout if deadline is None else min(query_timeout, deadline - began)
        if left <= 0:
            return None
        attempt += 1
        world = fetch_map(session, robot, timeout=left, accept=accept, throttle=warn)
        if world is not None:
            return world
        if on_miss is not None:
            on_miss(attempt)
        pause = retry - (time.monotonic() - began)
        if deadline is not None:
            pause = min(pause, deadline - time.monotonic())
        stop.wait(max(0.0, pause))
    return None
