"""``apprentice console``: open the Textual teaching console for one robot."""

from __future__ import annotations

import argparse
import logging
from collections.abc import Sequence
from pathlib import Path

from protocol.session import add_zenoh_arguments, open_session, options_from_args
from tui.config import ConsoleConfig

DESCRIPTION = """\
Teach a simulated robot by demonstration from the terminal. Click the map (or move the
cursor with the arrow keys and press Enter) to add a waypoint; o/k/u/d open, close, lift
and lower the gripper; tick the salient features and press t to start and stop a
demonstration; boundaries appear in the log and as numbers on the map. Press ? in the
console for every key. Works at 80x24 and larger.

The robot, features and segmenter services must run on the same Zenoh bus
(e.g. 'apprentice up', or each with --connect/--listen); the console waits for them.
"""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``apprentice console``."""
    parser = argparse.ArgumentParser(
        prog="apprentice console",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--robot", default="r1", help="robot id to teach (default: %(default)s)")
    parser.add_argument(
        "--refresh",
        type=float,
        default=10.0,
        metavar="HZ",
        help="redraw rate for robot state and feature meters, 0.5-60 (default: %(default)s)",
    )
    parser.add_argument(
        "--command-timeout",
        type=float,
        default=5.0,
        metavar="S",
        help="seconds to wait for a command's reply (default: %(default)s)",
    )
    parser.add_argument(
        "--log-level",
        default="INFO",
        choices=("DEBUG", "INFO", "WARNING", "ERROR"),
        help="log level (default: %(default)s)",
    )
    parser.add_argument(
        "--log-file",
        type=Path,
        metavar="FILE",
        help="write the log to FILE; by default it goes to Textual's devtools console "
        "('textual console'), since stderr is the screen",
    )
    add_zenoh_arguments(parser)
    return parser


def config_from_args(args: argparse.Namespace) -> ConsoleConfig:
    """The typed config for parsed arguments (raises ApprenticeError on bad values)."""
    return ConsoleConfig(
        robot=args.robot,
        zenoh=options_from_args(args),
        refresh_hz=args.refresh,
        command_timeout=args.command_timeout,
        log_file=args.log_file,
    )


def setup_logging(level: str, log_file: Path | None) -> None:
    """Log to a file, or to Textual's devtools (stderr would draw over the screen)."""
    handler: logging.Handler
    if log_file is not None:
        handler = logging.FileHandler(log_file)
    else:
        from textual.logging import TextualHandler

        handler = TextualHandler()
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger("apprentice")
    root.addHandler(handler)
    root.setLevel(level)


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv``, open the session, run the console until the teacher quits."""
    args = build_parser().parse_args(argv)
    config = config_from_args(args)
    setup_logging(args.log_level, config.log_file)
    from tui.app import create_app  # Textual loads only once the arguments are good

    with open_session(config.zenoh) as session:
        create_app(config, session).run()
    return 0
