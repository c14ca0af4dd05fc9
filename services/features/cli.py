"""``apprentice features``: run the feature service for one robot."""

from __future__ import annotations

import argparse
import os
import re
from collections.abc import Sequence
from pathlib import Path

from protocol import keys
from protocol.errors import ApprenticeError
from protocol.session import add_zenoh_arguments
from services.features.registry import STATIC_FEATURES
from services.features.service import FeaturesConfig, run
from services.logs import add_log_level_argument
from services.serve import serve

#: The scan comes at 10 Hz; a frame needs a scan of its own tick, so no faster than that.
MAX_RATE = 10.0

_OBJECT_NAME_RE = re.compile(r"^object\.[a-z0-9_.-]+$")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``apprentice features``."""
    static = ", ".join(feature.name for feature in STATIC_FEATURES)
    p = argparse.ArgumentParser(
        prog="apprentice features",
        description="Compute the teacher's salient features from a robot's state, laser scan "
        "and camera detections, publish one feature frame per tick of simulation time, serve "
        "the cmd/features and cmd/demo commands, and write each demonstration's feature log "
        "for 'apprentice segment'.",
        epilog=f"Features: {static}, and object.<color>.<n> for each box of the world "
        "(e.g. object.red.1).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--robot", default="r1", metavar="ID", help="robot id to serve")
    p.add_argument(
        "--rate",
        type=float,
        default=10.0,
        metavar="HZ",
        help=f"feature frames per second of simulation time (0 < HZ <= {MAX_RATE:g}, "
        "the scan rate)",
    )
    p.add_argument(
        "--select",
        default=argparse.SUPPRESS,
        metavar="A,B,...",
        help="comma-separated features to record until the teacher chooses others "
        "(default: every feature the world has)",
    )
    p.add_argument(
        "--log-dir",
        type=Path,
        default=Path(os.environ.get("APPRENTICE_LOG_DIR", "out/logs")),
        metavar="DIR",
        help="where demonstration feature logs are written [env APPRENTICE_LOG_DIR]",
    )
    p.add_argument(
        "--demo-starts",
        type=int,
        default=FeaturesConfig.demo_starts,
        metavar="N",
        help="at most N demonstrations may start per --demo-window; more are refused "
        "(retryable), so a flood of start commands cannot fill the log directory",
    )
    p.add_argument(
        "--demo-window",
        type=float,
        default=FeaturesConfig.demo_window,
        metavar="S",
        help="the wall-clock window of --demo-starts, seconds",
    )
    add_log_level_argument(p)
    add_zenoh_arguments(p)
    return p


def config_from_args(args: argparse.Namespace) -> FeaturesConfig:
    """The typed config of parsed arguments; bad values raise :class:`ApprenticeError`."""
    keys.validate_robot(args.robot)
    if not 0.0 < args.rate <= MAX_RATE:
        raise ApprenticeError(
            f"--rate must be above 0 and at most {MAX_RATE:g} Hz (the scan rate), got {args.rate:g}"
        )
    listed = getattr(args, "select", "")
    select = tuple(name.strip() for name in listed.split(",") if name.strip())
    # Object features depend on the world, known once the robot answers; the rest can be
    # checked now so a typo fails at once.
    static = [feature.name for feature in STATIC_FEATURES]
    unknown = [n for n in select if n not in static and not _OBJECT_NAME_RE.match(n)]
    if unknown:
        raise ApprenticeError(
            f"unknown feature(s) {', '.join(unknown)} in --select: valid names are "
            f"{', '.join(static)}, and object.<color>.<n> for each box of the world"
        )
    return FeaturesConfig(
        robot=args.robot,
        rate=args.rate,
        select=select,
        log_dir=args.log_dir,
        demo_starts=getattr(args, "demo_starts", FeaturesConfig.demo_starts),
        demo_window=getattr(args, "demo_window", FeaturesConfig.demo_window),
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv``, open the Zenoh session and serve features until SIGINT/SIGTERM."""
    return serve(argv, build_parser, config_from_args, run)
