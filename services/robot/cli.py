"""``apprentice robot``: run one simulated robot in a world on the Zenoh bus."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from typing import Any

from protocol.session import add_zenoh_arguments
from services.logs import add_log_level_argument
from services.robot.config import RobotConfig
from services.robot.translate import sim_errors
from services.serve import serve
from sim.robot import MAX_SPEED
from sim.sensors import CameraNoise
from sim.worlds import WORLDS


def build_parser() -> argparse.ArgumentParser:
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
    p.add_argument(
        "--world-param",
        action="append",
        default=[],
        type=world_param,
        metavar="KEY=VALUE",
        help="a world layout parameter (repeatable), e.g. hallway_length=5 or "
        "red_1=[2.0,2.4]; VALUE is a number or JSON; see sim/worlds/*.py for the names",
    )
    p.add_argument(
        "--start",
        type=start_pose,
        default=None,
        metavar="X,Y,THETA",
        help="start pose (m, m, degrees) instead of the world's",
    )
    p.add_argument(
        "--laser-noise",
        type=float,
        default=0.01,
        metavar="M",
        help="standard deviation of the laser's range noise, m",
    )
    p.add_argument(
        "--camera-noise",
        type=float,
        default=0.0,
        metavar="M",
        help="standard deviation of the camera's distance noise, m",
    )
    p.add_argument(
        "--camera-miss",
        type=float,
        default=0.0,
        metavar="P",
        help="probability that a box in view is not reported on one tick",
    )
    p.add_argument(
        "--camera-dropout",
        type=float,
        default=0.0,
        metavar="P",
        help="per tick and box in view, probability that a short dropout starts",
    )
    p.add_argument(
        "--camera-dropout-ticks",
        type=int,
        default=5,
        metavar="N",
        help="longest dropout, ticks of 0.1 s (a dropout lasts 2..N ticks)",
    )
    p.add_argument(
        "--taught-map",
        default=None,
        metavar="FILE",
        help="serve this map of boxes (JSON list, a performance's taught layout) instead of "
        "where they are now",
    )
    p.add_argument(
        "--truth-out",
        default=None,
        metavar="FILE",
        help="on stopping, write the ground truth (boxes, gripper, true path) to FILE",
    )
    add_log_level_argument(p)
    add_zenoh_arguments(p)
    return p


def world_param(text: str) -> tuple[str, Any]:
    """Parse ``KEY=VALUE`` (VALUE a number or JSON) for ``--world-param``."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        parsed = json.loads(value)
    except json.JSONDecodeError:
        raise argparse.ArgumentTypeError(
            f"{key}: expected a number or JSON value (e.g. 4.5 or [2.0, 2.4]), got {value!r}"
        ) from None
    if isinstance(parsed, list):
        parsed = tuple(parsed)
    return key.strip(), parsed


def start_pose(text: str) -> tuple[float, float, float]:
    """Parse ``X,Y,THETA`` (theta in degrees) for ``--start``; radians out."""
    bits = text.split(",")
    try:
        x, y, theta = (float(b) for b in bits)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected X,Y,THETA (three numbers, theta in degrees), got {text!r}"
        ) from None
    return x, y, math.radians(theta)


def config_from_args(args: argparse.Namespace) -> RobotConfig:
    """The :class:`RobotConfig` of parsed ``apprentice robot`` arguments."""
    with sim_errors():  # a bad camera noise value, as the project's error
        camera_noise = CameraNoise(
            distance_sigma=args.camera_noise,
            miss=args.camera_miss,
            dropout=args.camera_dropout,
            dropout_ticks=args.camera_dropout_ticks,
        )
    return RobotConfig(
        world=args.world,
        robot=args.robot,
        speed=args.speed,
        max_speed=args.max_speed,
        lead=args.lead,
        seed=args.seed,
        cruise=args.cruise,
        world_params=dict(args.world_param),
        start=args.start,
        laser_noise=args.laser_noise,
        camera_noise=camera_noise,
        taught_map=args.taught_map,
        truth_out=args.truth_out,
    )


def run(session: Any, config: RobotConfig, stop: Any) -> None:
    """Run the robot of ``config`` on ``session`` until ``stop`` is set (MuJoCo loads here)."""
    # Imported here: the service loads MuJoCo, not needed for --help or a bad flag.
    from services.robot.service import run as run_service

    run_service(session, config, stop)


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv``, open the session and run the robot until SIGINT/SIGTERM."""
    return serve(argv, build_parser, config_from_args, run)
