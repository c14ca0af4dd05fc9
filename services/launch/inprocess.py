"""Build a service's ``run`` from its command-line arguments, to run it in a thread.

Every service module follows CONTRIBUTING.md's shape: an argument parser (``build_parser``
or ``parser``), ``config_from_args(args) -> Config`` and ``run(session, config, stop)``.
Reusing them means the in-process demo runs each service with exactly the flags the
process demo passes, and the same validation.
"""

from __future__ import annotations

import argparse
import importlib
import threading
from collections.abc import Callable, Sequence
from typing import Any

import zenoh

from protocol.errors import ApprenticeError
from protocol.session import ZenohOptions, options_from_args
from services.commands import SUBCOMMANDS

RunFn = Callable[[zenoh.Session, threading.Event], Any]


def prepare(name: str, argv: Sequence[str]) -> tuple[ZenohOptions, RunFn]:
    """Zenoh options and a ``run(session, stop)`` for service ``name`` given ``argv``."""
    if name not in SUBCOMMANDS:
        raise ApprenticeError(f"unknown service {name!r}: expected one of {', '.join(SUBCOMMANDS)}")
    module = importlib.import_module(SUBCOMMANDS[name][0])
    make_parser = getattr(module, "build_parser", None)
    config_from_args = getattr(module, "config_from_args", None)
    run = getattr(module, "run", None)
    if make_parser is None or config_from_args is None or run is None:
        raise ApprenticeError(
            f"{module.__name__} cannot run in-process: expected build_parser(), "
            "config_from_args(args) and run(session, config, stop) (CONTRIBUTING.md)"
        )
    args: argparse.Namespace = make_parser().parse_args(list(argv))
    config = config_from_args(args)
    return options_from_args(args), lambda session, stop: run(session, config, stop)
