"""The ``--log-level`` flag and stderr logging set-up shared by every command."""

from __future__ import annotations

import argparse
import logging
import sys

LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")
LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


def add_log_level_argument(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup, default: str = "INFO"
) -> None:
    """Add ``--log-level`` (case-insensitive, one of :data:`LOG_LEVELS`) to ``parser``."""
    parser.add_argument(
        "--log-level",
        default=default,
        type=str.upper,
        choices=LOG_LEVELS,
        help="logging threshold; logs go to stderr, one line per event",
    )


def setup_logging(level: str) -> None:
    """Log to stderr at ``level`` with the project's one-line format."""
    logging.basicConfig(level=level, stream=sys.stderr, format=LOG_FORMAT)
