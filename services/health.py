"""``apprentice health``: exit 0 when a service's liveliness token is on the bus, else 1.

Made for container healthchecks (``healthcheck: test: [CMD, apprentice, health,
--service, robot]``): it joins the bus with the shared Zenoh flags (so, in a container,
with the same ``APPRENTICE_ZENOH_*`` environment as the service it checks), waits up to
``--timeout`` seconds for the token ``alive_key(robot, service)`` and says what it found.
The robot defaults to ``APPRENTICE_ROBOT`` so one healthcheck line fits every robot's
service block.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass

import zenoh

from protocol import keys
from protocol.bus import Presence
from protocol.errors import ApprenticeError
from protocol.session import ZenohOptions, add_zenoh_arguments, open_session, options_from_args
from services.logs import add_log_level_argument, setup_logging
from services.segmenter import shards

log = logging.getLogger("apprentice.health")

ROBOT_ENV = "APPRENTICE_ROBOT"


@dataclass(frozen=True)
class HealthConfig:
    """Which token to look for, and for how long."""

    service: str
    robot: str = "r1"
    timeout: float = 5.0

    def __post_init__(self) -> None:
        keys.alive_key(self.robot, self.service)  # raises naming the valid robots/services
        if not self.timeout > 0:
            raise ApprenticeError(
                f"--timeout must be a positive number of seconds, got {self.timeout}"
            )

    @property
    def key(self) -> str:
        """The liveliness key this check waits for."""
        return keys.alive_key(self.robot, self.service)


def wait_alive(session: zenoh.Session, config: HealthConfig, timeout: float) -> bool:
    """Whether a token matching ``config.key`` is (or appears) on the bus within ``timeout`` s."""
    # The watcher's history reports tokens already declared, so a live service answers at once.
    with Presence(session, config.key) as presence:
        return presence.wait_for(lambda alive: bool(alive), timeout)


def bounded(options: ZenohOptions, timeout: float) -> ZenohOptions:
    """``options`` whose connection attempt gives up within ``timeout`` instead of retrying.

    A deployment's client config may retry the router forever (services should wait for
    it); a healthcheck must answer, so it fails fast when the router cannot be reached.
    """
    millis = max(1, int(timeout * 1000))
    extra = {
        **options.extra,
        "connect/timeout_ms": {"router": millis, "peer": millis, "client": millis},
        "connect/exit_on_failure": {"router": False, "peer": False, "client": True},
    }
    return dataclasses.replace(options, extra=extra)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``apprentice health``."""
    p = argparse.ArgumentParser(
        prog="apprentice health",
        description="Exit 0 when the liveliness token of a service is on the Zenoh bus within "
        "the timeout, else 1 with a message saying what is missing. Meant for container "
        "healthchecks: run it with the same APPRENTICE_ZENOH_* environment as the service.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "--service",
        required=True,
        choices=keys.SERVICES,
        help="the service whose token to look for",
    )
    p.add_argument(
        "--robot",
        default=os.environ.get(ROBOT_ENV, "r1"),
        metavar="ID|*",
        help=f"robot id, or '*' for any robot [env {ROBOT_ENV}]",
    )
    p.add_argument(
        "--timeout",
        type=float,
        default=5.0,
        metavar="S",
        help="seconds to wait, joining the bus included",
    )
    add_log_level_argument(p, default="WARNING")
    add_zenoh_arguments(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Check one service's liveliness; 0 when alive, 1 (with a message) when not."""
    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    setup_logging(args.log_level)
    config = HealthConfig(service=args.service, robot=args.robot, timeout=args.timeout)
    options = options_from_args(args)
    deadline = time.monotonic() + config.timeout
    who = f"the {config.service} service of robot {config.robot}"
    with open_session(bounded(options, config.timeout)) as session:
        alive = wait_alive(session, config, deadline - time.monotonic())
        if alive and config.service == "segmenter":  # which shard serves which robot
            left = max(0.2, deadline - time.monotonic())
            who += f" ({shards.describe(shards.served_by(session, config.robot, left))})"
    if alive:
        print(f"{who} is alive ({config.key})")
        return 0
    where = ", ".join(options.connect or options.listen) or "the default endpoints"
    print(
        f"apprentice health: {who} is not alive: no liveliness token on {config.key} within "
        f"{config.timeout:g} s (bus: {options.mode} via {where}); is the service running and "
        "connected to the same bus?",
        file=sys.stderr,
    )
    return 1


if __name__ == "__main__":
    raise SystemExit(main())
