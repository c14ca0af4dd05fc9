"""``apprentice mirror``: mirror a robot's run into the Rerun viewer."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from protocol import keys
from protocol.errors import KeyFormatError
from protocol.session import add_zenoh_arguments
from services.logs import add_log_level_argument
from services.mirror.outputs import DEFAULT_KEEP, DEFAULT_MAX_MB, OutputConfig
from services.mirror.service import MirrorConfig, run
from services.serve import serve

DESCRIPTION = """\
Mirror a robot's run into Rerun, on a sim_time timeline: the map (walls, obstacles,
boxes), the robot's pose, driven path, plan and waypoints, boundaries as numbered
squares on the path, each salient feature as a time series with its candidates and
boundaries marked, the laser scan, detections, the gripper, and a text log of
demonstration and boundary events. Choose at least one output: --save, --serve,
--connect-viewer or --spawn (they combine)."""

EPILOG = """\
A saved recording is split into files of --record-max-mb: run.rrd, then run.0001.rrd,
run.0002.rrd, ... Each opens on its own (it begins with the map and the layout); only
the newest --record-keep files are kept, and 'rerun run*.rrd' joins them into one timeline.

examples:
  apprentice mirror --save run.rrd            # then: rerun run.rrd (or run*.rrd)
  apprentice mirror --serve                   # prints the web viewer URL to open
  apprentice mirror --robot '*' --connect-viewer rerun+http://127.0.0.1:9876/proxy
"""


def _robot(text: str) -> str:
    try:
        return keys.validate_robot(text, wildcard=True)
    except KeyFormatError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a TCP port number, got {text!r}") from None
    if not 0 < port < 65536:
        raise argparse.ArgumentTypeError(f"expected a TCP port 1-65535, got {port}")
    return port


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not 0.05 <= value <= 600:
        raise argparse.ArgumentTypeError(f"expected 0.05 to 600 seconds, got {value:g}")
    return value


def _megabytes(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a size in MB, got {text!r}") from None
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a size in MB >= 0 (0: no cap), got {text}")
    return value


def _files(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of files, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected 1 or more files, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``apprentice mirror``."""
    p = argparse.ArgumentParser(
        prog="apprentice mirror",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=lambda prog: argparse.RawDescriptionHelpFormatter(prog, width=96),
    )
    p.add_argument(
        "--robot",
        type=_robot,
        default="r1",
        metavar="ID|*",
        help="robot to mirror, or '*' for every robot on the bus (default: r1)",
    )
    out = p.add_argument_group("outputs (at least one)")
    out.add_argument(
        "--save",
        type=Path,
        metavar="FILE.rrd",
        help="write the recording to FILE.rrd (complete once the mirror stops)",
    )
    out.add_argument(
        "--record-max-mb",
        type=_megabytes,
        default=DEFAULT_MAX_MB,
        metavar="MB",
        help="with --save: continue in FILE.0001.rrd, FILE.0002.rrd, ... each time the "
        f"file reaches MB megabytes; 0: one file, no cap (default: {DEFAULT_MAX_MB:g})",
    )
    out.add_argument(
        "--record-keep",
        type=_files,
        default=DEFAULT_KEEP,
        metavar="N",
        help=f"with --save: keep the newest N files, delete older ones (default: {DEFAULT_KEEP})",
    )
    out.add_argument(
        "--serve",
        action="store_true",
        help="serve a web viewer and a gRPC server for viewers; prints the URL to open",
    )
    out.add_argument(
        "--bind",
        default="0.0.0.0",
        metavar="IP",
        help="address --serve's gRPC server binds (default: 0.0.0.0)",
    )
    out.add_argument(
        "--web-port",
        type=_port,
        default=9090,
        metavar="P",
        help="web viewer port of --serve (default: 9090)",
    )
    out.add_argument(
        "--grpc-port",
        type=_port,
        default=9876,
        metavar="P",
        help="gRPC port of --serve, or of the viewer --spawn starts (default: 9876)",
    )
    out.add_argument(
        "--connect-viewer",
        metavar="URL",
        help="stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy "
        "(named so because --connect is the Zenoh endpoint flag)",
    )
    out.add_argument(
        "--spawn",
        action="store_true",
        help="start a native Rerun viewer window (needs a display) and stream to it",
    )
    p.add_argument(
        "--map-retry",
        type=_seconds,
        default=1.0,
        metavar="S",
        help="seconds between asks for a robot's map until it answers (default: 1)",
    )
    add_log_level_argument(p)
    add_zenoh_arguments(p)
    return p


def config_from_args(args: argparse.Namespace) -> MirrorConfig:
    """The typed config of parsed arguments (outputs checked)."""
    outputs = OutputConfig(
        save=args.save,
        serve=args.serve,
        bind=args.bind,
        web_port=args.web_port,
        grpc_port=args.grpc_port,
        viewer_url=args.connect_viewer,
        spawn=args.spawn,
        max_mb=args.record_max_mb,
        keep=args.record_keep,
    )
    outputs.check()
    return MirrorConfig(robot=args.robot, outputs=outputs, map_retry=args.map_retry)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the mirror until SIGINT or SIGTERM; 0 on a clean stop."""
    return serve(argv, build_parser, config_from_args, run)
