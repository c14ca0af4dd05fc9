"""The one ``main`` of a service: parse, set up logging, join the bus, run until stopped.

Every service module follows CONTRIBUTING.md's shape (a parser builder,
``config_from_args(args)`` and ``run(session, config, stop)``); :func:`serve` is the
``main(argv)`` they share, so each service's command line behaves the same way.
"""

from __future__ import annotations

import argparse
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any

import zenoh

from protocol.session import open_session, options_from_args, stop_event
from services.logs import setup_logging


def serve(
    argv: Sequence[str] | None,
    build_parser: Callable[[], argparse.ArgumentParser],
    config_from_args: Callable[[argparse.Namespace], Any],
    run: Callable[[zenoh.Session, Any, threading.Event], Any],
    *,
    joined: Callable[[zenoh.Session], Any] | None = None,
) -> int:
    """Parse ``argv`` (default: the process's), open the session and ``run`` the service
    until SIGINT or SIGTERM; ``joined(session)`` runs first, once the session is open."""
    args = build_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    setup_logging(args.log_level)
    config = config_from_args(args)
    stop = stop_event()
    with open_session(options_from_args(args)) as session:
        if joined is not None:
            joined(session)
        run(session, config, stop)
    return 0
