"""``apprentice segmenter``: run the online segmenter service for one robot or for all."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from protocol import cli_flags, keys
from protocol.session import (
    add_zenoh_arguments,
    wait_for_peers,
)
from services.logs import add_log_level_argument
from services.segmenter.params import add_param_arguments, params_from_args
from services.segmenter.service import SegmenterConfig, run
from services.serve import serve


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``apprentice segmenter``."""
    config = SegmenterConfig()
    parser = argparse.ArgumentParser(
        prog="apprentice segmenter",
        description="Segment demonstrations online: subscribe to a robot's feature frames, "
        "publish per-feature candidates, behavior boundaries (as soon as they are certain) and "
        "a summary when each demonstration ends. Starting or restarting mid-demonstration "
        "replays it from the feature service's history and reaches the same boundaries.",
        formatter_class=cli_flags.HelpFormatter,
    )
    parser.add_argument(
        "--robot",
        default="r1",
        metavar="ID|*",
        help="robot to serve, or '*' for every robot on the bus",
    )
    parser.add_argument(
        "--idle-timeout",
        type=float,
        default=config.idle_timeout,
        metavar="S",
        help="wall seconds without a frame after which an open demonstration is finished "
        "(summary published, logged as timed out)",
    )
    parser.add_argument(
        "--end-grace",
        type=float,
        default=config.end_grace,
        metavar="S",
        help="wall seconds to wait for late frames after DemoEnded, or for DemoEnded after the "
        "frames moved on, before finishing a demonstration",
    )
    parser.add_argument(
        "--release-after",
        type=float,
        default=config.release_after,
        metavar="S",
        help="serving '*': wall seconds without any message from a robot with no open "
        "demonstration after which its state, publishers and token are released",
    )
    parser.add_argument(
        "--shard",
        metavar="NAME",
        help="with --robot '*': run as one shard of several that share the robots of the bus "
        "(rendezvous hashing over the shards alive; a robot moves within seconds when a shard "
        "joins or dies, and its open demonstration is recovered from history)",
    )
    add_log_level_argument(parser)
    add_param_arguments(parser)
    add_zenoh_arguments(parser)
    return parser


def config_from_args(args: argparse.Namespace) -> SegmenterConfig:
    """The typed config of parsed arguments; a bad value raises ApprenticeError saying why."""
    params = params_from_args(args)
    keys.validate_robot(args.robot, wildcard=True)
    return SegmenterConfig(
        robot=args.robot,
        params=params,
        idle_timeout=args.idle_timeout,
        end_grace=args.end_grace,
        release_after=args.release_after,
        shard=args.shard,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv``, join the bus and serve until SIGINT or SIGTERM."""
    # Started mid-demonstration, it needs the feature service's history: let peers found
    # through gossip connect before subscribing.
    return serve(argv, build_parser, config_from_args, run, joined=wait_for_peers)


if __name__ == "__main__":
    raise SystemExit(main())
