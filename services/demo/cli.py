"""``apprentice demo``: run scripted demonstrations headless, end to end, and score them.

Three ways in: the paper's four built-in scenarios by name (``apprentice demo all``),
scenario files a user wrote (``--scenario FILE...``), or the whole suite of shipped
files with several seeds each (``--suite``). ``--rescore DIR`` scores a recorded suite
again, with every method and baseline, without simulating.
"""

from __future__ import annotations

import argparse
import logging
import shlex
from collections.abc import Sequence
from pathlib import Path

from protocol import cli_flags
from protocol.errors import ApprenticeError
from protocol.session import stop_event
from services.demo.config import DemoConfig
from services.demo.evaluation import evaluate as evaluation
from services.demo.evaluation.score import DEFAULT_MARGIN
from services.demo.runner import preview, suite
from services.demo.runner.scenario import chosen_scenarios, run
from services.demo.scenario import builtin, shipped
from services.logs import add_log_level_argument, setup_logging
from services.segmenter.params import add_param_arguments, params_from_args

log = logging.getLogger("apprentice.demo")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``apprentice demo``."""
    parser = argparse.ArgumentParser(
        prog="apprentice demo",
        description="Run scripted demonstrations headless: start the robot, feature, "
        "segmenter and mirror services over loopback Zenoh, drive each scenario with the "
        "scripted teacher, and write the feature log, boundaries, ground truth, Rerun "
        "recording, figures and a scored report to OUT/<scenario>/ (and OUT/summary.md). "
        "--suite runs every shipped suite scenario with its seeds into OUT/<scenario>/seed-<k>/; "
        "--rescore DIR scores such a folder again with every method, without simulating.",
        formatter_class=cli_flags.HelpFormatter,
    )
    parser.add_argument(
        "scenario", nargs="?", default="all", help=f"one of {', '.join(builtin.PAPER)}, or all"
    )
    parser.add_argument(
        "--scenario",
        dest="files",
        nargs="+",
        type=Path,
        default=[],
        metavar="FILE",
        help="scenario files (TOML, see services/demo/schema.py) to run instead",
    )
    parser.add_argument(
        "--suite",
        action="store_true",
        help="run the suite: every shipped suite scenario file (or the --scenario files), "
        "each with its seeds, --jobs at a time, into OUT/<scenario>/seed-<k>/",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="with --suite: keep the runs already recorded in OUT and record only the missing",
    )
    parser.add_argument(
        "--rescore",
        type=Path,
        default=None,
        metavar="DIR",
        help="score a recorded suite folder again with every method, without simulating",
    )
    parser.add_argument(
        "--print-scenario",
        default=None,
        metavar="NAME",
        help="print the file of a built-in scenario (to copy and edit) and exit",
    )
    parser.add_argument(
        "--dry-run",
        action="store_true",
        help="drive the scenarios in-process without services and print each one's ground "
        "truth (when every trigger fires) and any problem (a blocked robot, a part that "
        "never began); nothing is segmented or written",
    )
    parser.add_argument("--out", type=Path, default=Path("out"), help="output folder")
    parser.add_argument(
        "--jobs",
        type=int,
        default=2,
        metavar="N",
        help="worker processes of --suite (runs recorded at once) and --rescore",
    )
    parser.add_argument(
        "--in-process",
        action="store_true",
        help="run the services as threads of this process instead of processes",
    )
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="run the simulation in real time instead of as fast as possible",
    )
    parser.add_argument("--seed", type=int, default=0, help="simulation seed (sensor noise)")
    parser.add_argument(
        "--margin",
        type=float,
        default=DEFAULT_MARGIN,
        help="seconds within which a boundary matches the ground truth",
    )
    parser.add_argument("--robot", default="r1", help="robot id")
    parser.add_argument(
        "--methods",
        default=None,
        metavar="A,B",
        help="compare only these methods and baselines (comma-separated; default: all)",
    )
    parser.add_argument(
        "--no-mirror", action="store_true", help="do not start the Rerun mirror (no .rrd)"
    )
    parser.add_argument(
        "--no-figures", action="store_true", help="do not draw path.png and features.png"
    )
    parser.add_argument(
        "--service-log-level",
        default="WARNING",
        choices=("DEBUG", "INFO", "WARNING", "ERROR"),
        help="log level of the started services (their logs go to OUT/<scenario>/logs)",
    )
    add_param_arguments(parser)  # --method NAME and its parameters, as up and segment
    add_log_level_argument(parser)
    cli_flags.normalize(parser)  # --robot ID, --version, the project's help style
    return parser


def parse(argv: Sequence[str]) -> DemoConfig:
    """Parse ``apprentice demo`` arguments into a :class:`DemoConfig`."""
    names = list(builtin.PAPER)
    parser = build_parser()
    args = parser.parse_args(list(argv))
    setup_logging(args.log_level)
    if args.scenario != "all" and args.scenario not in names:
        parser.error(
            f"unknown scenario {args.scenario!r}: expected one of {', '.join(names)} or all"
        )
    if args.print_scenario is not None and args.print_scenario not in names:
        parser.error(
            f"--print-scenario: unknown scenario {args.print_scenario!r}, expected one of "
            f"{', '.join(names)}"
        )
    if not args.margin > 0:
        parser.error(f"--margin must be a positive number of seconds, got {args.margin}")
    if not 1 <= args.jobs <= 64:
        parser.error(f"--jobs must be 1..64, got {args.jobs}")
    if args.resume and not args.suite:
        parser.error("--resume goes with --suite")
    if args.rescore is not None and (args.files or args.suite):
        parser.error("--rescore scores a recorded folder: it takes no --scenario or --suite")
    params = params_from_args(args, parser)  # the live segmenter's: a method, then overrides
    methods = tuple(m.strip() for m in args.methods.split(",")) if args.methods else None
    if methods is not None:
        try:
            evaluation.all_methods(methods)
        except ApprenticeError as exc:
            parser.error(str(exc))
    for path in args.files:
        if not path.is_file():
            parser.error(f"--scenario: no such file {str(path)!r}")
    chosen = tuple(names) if args.scenario == "all" else (args.scenario,)
    return DemoConfig(
        scenarios=chosen,
        out=args.out,
        in_process=args.in_process,
        realtime=args.realtime,
        seed=args.seed,
        margin=args.margin,
        robot=args.robot,
        mirror=not args.no_mirror,
        service_log_level=args.service_log_level,
        params=params,
        files=tuple(args.files),
        suite=args.suite,
        rescore=args.rescore,
        jobs=args.jobs,
        figures=not args.no_figures,
        methods=methods,
        resume=args.resume,
        print_scenario=args.print_scenario,
        dry_run=args.dry_run,
        command="apprentice demo " + shlex.join(list(argv)),
    )


def dry_run(config: DemoConfig) -> int:
    """``--dry-run``: drive each scenario in-process and print its ground truth."""
    problems = 0
    for scenario in chosen_scenarios(config):
        run = preview.dry_run(scenario, seed=config.seed)
        print(f"{scenario.name} ({scenario.world}): {run.t_end:.1f} s of sim time")
        for e in run.truth:
            kind = "don't-care" if e.dont_care else "boundary  "
            print(f"  {e.t:7.2f} s  {kind}  {e.before} -> {e.after}  ({e.trigger})")
        for warning in run.warnings:
            print(f"  problem: {warning}")
        problems += len(run.warnings)
    return 1 if problems else 0


def main(argv: Sequence[str]) -> int:
    """Entry point of ``apprentice demo``."""
    config = parse(argv)
    if config.print_scenario is not None:
        print(shipped.builtin_path(config.print_scenario).read_text(), end="")
        return 0
    if config.dry_run:
        return dry_run(config)
    if config.rescore is not None or config.suite:
        if config.rescore is not None:
            summary = suite.rescore(
                config.rescore,
                methods=config.methods,
                command=config.command,
                workers=config.jobs,
            )
        else:
            summary = suite.run_suite(config, stop_event())
        print(summary.markdown)
        return 0 if summary.runs and not summary.failures else 1
    outcomes = run(config, stop_event())
    return 0 if outcomes else 1
