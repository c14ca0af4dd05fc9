"""A client's steps on the bus: the robot's map, the services alive, a demonstration
started (what the scripted teacher, the performer and the console's tests share)."""

from __future__ import annotations

from collections.abc import Callable

import zenoh

from protocol import keys
from protocol.bus import Presence, poll, service_name, wait_for_map
from protocol.errors import ApprenticeError
from protocol.messages import CommandReply, DemoCommand, WorldMap
from protocol.session import request


def query_map(
    session: zenoh.Session, robot: str, timeout: float, check: Callable[[], None] | None = None
) -> WorldMap:
    """Ask the robot service for its map, retrying until it answers or ``timeout`` passes."""
    world = wait_for_map(session, robot, timeout=timeout, retry=0.1, check=check)
    if world is None:
        raise ApprenticeError(
            f"the robot {robot!r} did not answer its map within {timeout:g} s (an error or "
            "malformed reply, if one came, is in the log)"
        )
    return world


def wait_alive(
    session: zenoh.Session,
    robot: str,
    services: tuple[str, ...],
    timeout: float,
    check: Callable[[], None] | None = None,
) -> None:
    """Wait until every service in ``services`` has its liveliness token on the bus.

    ``check()`` runs every poll and may raise to give up (a child process died).
    """

    def ready() -> bool:
        if check is not None:
            check()
        return not presence.missing(services)

    with Presence(session, keys.alive_key(robot), parse=service_name) as presence:
        if poll(ready, timeout, interval=0.1):
            return
        missing = presence.missing(services)
    raise ApprenticeError(
        f"services not on the bus after {timeout:g} s: {', '.join(missing)} (robot {robot!r})"
    )


def start_demo(
    session: zenoh.Session,
    robot: str,
    command: DemoCommand,
    timeout: float,
    *,
    request_timeout: float = 5.0,
    what: str = "the demo command",
) -> CommandReply:
    """Send ``command`` on ``cmd/demo``, again every 0.1 s while the refusal is retryable
    (a feature service still waiting for the map, nobody serving yet), up to ``timeout`` s.

    Returns the accepting reply; raises :class:`ApprenticeError` saying why ``what`` was
    refused (at once for a refusal that is not retryable).
    """
    key = keys.cmd_key(robot, "demo")
    last = CommandReply(accepted=False, reason="not sent")

    def accepted() -> bool:
        nonlocal last
        last = request(session, key, command, timeout=request_timeout)
        if not last.accepted and not last.retryable:
            raise ApprenticeError(f"{what} was refused: {last.reason}")
        return last.accepted

    if not poll(accepted, timeout, interval=0.1):
        raise ApprenticeError(f"{what} was refused for {timeout:g} s: {last.reason}")
    return last
