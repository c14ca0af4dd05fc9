"""``apprentice robot``: run one simulated robot in a world on the Zenoh bus."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from protocol.session import add_zenoh_arguments, open_session, options_from_args, stop_event
from services.logs import add_log_level_argument, setup_logging
from services.robot.config import RobotConfig
from sim.robot import MAX_SPEED
from sim.worlds import WORLDS


def parser() -> argparse.ArgumentParser:
    """The argument parser of ``apprentice robot``."""
    p = argparse.ArgumentParser(
        prog="apprentice robot",
        description=(
            "Run the MuJoCo robot service: a Pioneer-like robot with a 180-degree laser, "
            "a camera model and a gripper in one of the worlds. It publishes state (20 Hz), "
            "detections and scan (10 Hz) stamped with simulation time, serves the waypoint, "
            "stop, gripper and map queryables, and stops cleanly on SIGINT/SIGTERM."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--world", choices=list(WORLDS), default="single-room", help="world to load")
    p.add_argument("--robot", default="r1", help="robot id used in every key")
    pace = p.add_mutually_exclusive_group()
    pace.add_argument(
        "--speed", type=float, default=1.0, metavar="X", help="real-time factor (2 = twice as fast)"
    )
    pace.add_argument(
        "--max-speed",
        action="store_true",
        help="step as fast as consumers allow, only while the robot has work, in lockstep "
        "with a live feature service (deterministic scripted demonstrations)",
    )
    p.add_argument(
        "--lead",
        type=float,
        default=0.3,
        metavar="S",
        help="with --max-speed: most sim seconds ahead of the newest feature frame",
    )
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the laser noise")
    p.add_argument(
        "--cruise",
        type=float,
        default=0.5,
        metavar="V",
        help=f"driving speed between waypoints, m/s (top speed {MAX_SPEED})",
    )
    add_log_level_argument(p)
    add_zenoh_arguments(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv``, open the session and run the robot until SIGINT/SIGTERM."""
    args = parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    setup_logging(args.log_level)
    config = RobotConfig(
        world=args.world,
        robot=args.robot,
        speed=args.speed,
        max_speed=args.max_speed,
        lead=args.lead,
        seed=args.seed,
        cruise=args.cruise,
    )
    from services.robot.service import run  # MuJoCo loads only when the robot runs

    stop = stop_event()
    with open_session(options_from_args(args)) as session:
        run(session, config, stop)
    return 0
