"""``apprentice up``'s command line: its flags, and the typed config they give."""

from __future__ import annotations

import argparse
from pathlib import Path

from protocol import cli_flags
from services.launch import launcher
from services.launch.up_config import DEFAULT_LISTEN, UpConfig
from services.logs import add_log_level_argument
from services.segmenter.params import add_param_arguments, params_from_args


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``apprentice up``."""
    # Imported here: the robot's door to the worlds loads MuJoCo, only when up really runs.
    from services.robot.worlds import world_names

    p = argparse.ArgumentParser(
        prog="apprentice up",
        description="Start the robot, feature, segmenter, mirror and skills services on this "
        "machine as supervised child processes on one local Zenoh bus: print where to connect "
        "(console, watch, the Rerun web viewer), restart a service that dies, stop them all "
        "on Ctrl-C or SIGTERM.",
        formatter_class=cli_flags.HelpFormatter,
    )
    p.add_argument(
        "--world", choices=list(world_names()), default="single-room", help="world to load"
    )
    p.add_argument("--robot", default="r1", metavar="ID", help="robot id")
    p.add_argument(
        "-l",
        "--listen",
        default=DEFAULT_LISTEN,
        metavar="ENDPOINT",
        help="where up's Zenoh router listens; the services, the console and watch connect "
        "here (tcp/0.0.0.0:7447 lets other machines join)",
    )
    p.add_argument(
        "-e",
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="another Zenoh router for up's router to connect to (repeatable); up hosts the "
        "bus, so it takes no --mode",
    )
    p.add_argument(
        "-c",
        "--config",
        "--zenoh-config",
        dest="zenoh_config",
        type=Path,
        default=None,
        metavar="FILE",
        help="a Zenoh config file (JSON5) up's router starts from; its mode, listen "
        "endpoints and scouting are up's own (a router, --listen, no multicast)",
    )
    p.add_argument(
        "--segmenters",
        type=int,
        default=1,
        metavar="N",
        help="segmenter processes: 1 serves this robot; N > 1 start N shards that share every "
        "robot on the bus with any other shards (a robot moves within seconds when one dies)",
    )
    p.add_argument(
        "--max-restarts",
        type=int,
        default=5,
        metavar="N",
        help="restarts of one service (backoff 0.5 s doubling to 10 s) before up gives up; the "
        "count resets once a service has run for 60 s",
    )
    pace = p.add_mutually_exclusive_group()
    pace.add_argument("--speed", type=float, default=1.0, metavar="X", help="real-time factor")
    pace.add_argument(
        "--max-speed",
        action="store_true",
        help="simulate as fast as the feature service keeps up (scripted demonstrations)",
    )
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the laser noise")
    p.add_argument(
        "--out",
        type=Path,
        default=Path("out"),
        metavar="DIR",
        help="where feature logs (DIR/logs) and Rerun recordings (DIR/recordings) go",
    )
    p.add_argument("--no-viewer", action="store_true", help="do not serve the Rerun web viewer")
    p.add_argument(
        "--no-skills",
        action="store_true",
        help="do not run the skills service (behavior labels, the repertoire in OUT/skills)",
    )
    p.add_argument("--web-port", type=int, default=9090, metavar="P", help="web viewer port")
    p.add_argument("--grpc-port", type=int, default=9876, metavar="P", help="viewer gRPC port")
    p.add_argument(
        "--grace",
        type=float,
        default=5.0,
        metavar="S",
        help="seconds a stopping service gets after SIGTERM before SIGKILL",
    )
    p.add_argument(
        "--ready-timeout",
        type=float,
        default=60.0,
        metavar="S",
        help="seconds after which a warning names the services not alive yet",
    )
    bus = p.add_argument_group(
        "security",
        "who may use the bus: on by default when --listen leaves loopback (see README)",
    )
    secure = bus.add_mutually_exclusive_group()
    secure.add_argument(
        "--secure",
        action="store_true",
        default=None,
        help="require user/password and enforce the access-control list even on loopback",
    )
    secure.add_argument(
        "--insecure",
        dest="secure",
        action="store_false",
        default=None,
        help="an open bus even off loopback: anyone who reaches it can drive the robot",
    )
    bus.add_argument(
        "--credentials",
        type=Path,
        metavar="DIR",
        default=None,
        help="credentials folder (made on first use: users.txt, <identity>.password) "
        "[default: OUT/secrets]",
    )
    bus.add_argument(
        "--tls",
        type=Path,
        metavar="DIR",
        default=None,
        help="TLS on the bus: DIR holds ca.pem, router.pem, router-key.pem "
        "(make them with deploy/make-certs.sh DIR); the router listens on tls/",
    )
    bus.add_argument(
        "--viewer-bind",
        metavar="HOST",
        default=None,
        help="where the Rerun viewer binds; it has no authentication [default: the --listen "
        "host on an open bus, 127.0.0.1 on a secured one]",
    )
    add_param_arguments(p)
    add_log_level_argument(p)
    cli_flags.normalize(p)  # --version, --robot ID
    return p


def config_from_args(args: argparse.Namespace) -> UpConfig:
    """The typed config of parsed arguments; bad values raise :class:`ApprenticeError`."""
    return UpConfig(
        world=args.world,
        robot=args.robot,
        listen=args.listen,
        routers=tuple(cli_flags.check_endpoint(e, "--connect") for e in args.connect),
        zenoh_config=args.zenoh_config,
        max_restarts=args.max_restarts,
        speed=args.speed,
        max_speed=args.max_speed,
        seed=args.seed,
        out=args.out,
        serve=not args.no_viewer,
        web_port=args.web_port,
        grpc_port=args.grpc_port,
        grace=args.grace,
        ready_timeout=args.ready_timeout,
        log_level=args.log_level,
        segmenter_args=launcher.segmenter_flags(params_from_args(args)),
        segmenters=args.segmenters,
        secure=args.secure,
        credentials=args.credentials,
        tls=args.tls,
        viewer_bind=args.viewer_bind,
        skills=not args.no_skills,
    )
