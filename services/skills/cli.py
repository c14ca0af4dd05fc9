"""``apprentice skills``: the skills service, the repertoire, purity, renaming.

Subcommands:

- ``serve``: the skills service on the bus (labels after each boundary, the repertoire);
- ``teach SCENARIO...``: drive scripted demonstrations with the skills service
  listening (robot, features, segmenter in-process), and report purity;
- ``purity``: purity of a store's repertoire against the taught ground truth;
- ``show``: the behaviors of a repertoire, and the demonstrations it refused (why);
- ``task DEMO...``: a task model from stored demonstrations, merged by their longest
  common subsequence (``--out FILE`` writes it, ``--show FILE`` prints one);
- ``export DEMO...``: LeRobot v3 dataset (``--lerobot DIR``) and MCAP (``--mcap DIR``);
- ``rename BEHAVIOR NAME``: rename a behavior, through the running service (or in a
  store's file with ``--store`` when none runs).

Each subcommand imports its modules inside its function (marked "start-up"): measured
``import services.skills.cli`` alone 0.10-0.15 s CPU, with every subcommand's modules
imported at the top 0.34-0.46 s (numpy, Zenoh, the segmenter, the exporters), paid by
``--help`` and by every bad flag.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from protocol import cli_flags, keys
from protocol.errors import ApprenticeError
from protocol.messages import RenameBehavior
from protocol.session import (
    add_zenoh_arguments,
    open_session,
    options_from_args,
    request,
    stop_event,
)
from services.logs import add_log_level_argument, setup_logging

DEFAULT_STORE = Path("out/skills")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``apprentice skills``."""
    fmt = argparse.ArgumentDefaultsHelpFormatter
    parser = argparse.ArgumentParser(
        prog="apprentice skills",
        description="Behavior labels for segments, a repertoire learned across "
        "demonstrations, and renaming.",
        formatter_class=fmt,
    )
    add_log_level_argument(parser, default="WARNING")
    sub = parser.add_subparsers(dest="action", required=True, metavar="ACTION")

    serve = sub.add_parser("serve", help="run the skills service", formatter_class=fmt)
    serve.add_argument("--robot", default="r1", help="robot id")
    serve.add_argument("--store", type=Path, default=DEFAULT_STORE, help="repertoire folder")
    serve.add_argument("--rate", type=float, default=10.0, help="track rate, Hz")
    from services.skills.repertoire import THRESHOLD  # start-up: numpy, for one default

    serve.add_argument(
        "--threshold",
        type=float,
        default=THRESHOLD,
        help="average-linkage distance above which behaviors stay apart (new stores only)",
    )
    add_zenoh_arguments(serve)

    teach = sub.add_parser(
        "teach", help="teach scripted scenarios with the skills service", formatter_class=fmt
    )
    teach.add_argument(
        "scenarios",
        nargs="+",
        metavar="SCENARIO",
        help="built-in scenario names, scenario files (*.toml), or all (the built-ins)",
    )
    teach.add_argument("--store", type=Path, default=DEFAULT_STORE, help="repertoire folder")
    teach.add_argument("--seed", type=int, default=0, help="simulation seed")
    teach.add_argument(
        "--method", default=None, help="segmentation method of the live segmenter (default: its)"
    )

    purity = sub.add_parser("purity", help="purity against the ground truth", formatter_class=fmt)
    purity.add_argument("--store", type=Path, default=DEFAULT_STORE, help="repertoire folder")

    show = sub.add_parser("show", help="list the behaviors", formatter_class=fmt)
    show.add_argument("--store", type=Path, default=DEFAULT_STORE, help="repertoire folder")

    task = sub.add_parser(
        "task", help="build a task model from stored demonstrations", formatter_class=fmt
    )
    task.add_argument(
        "demos", nargs="*", metavar="DEMO", help="stored demonstration ids (see show); all if none"
    )
    task.add_argument("--store", type=Path, default=DEFAULT_STORE, help="repertoire folder")
    task.add_argument("--name", default="", help="task name (default: the first demo's)")
    task.add_argument("--out", type=Path, default=None, help="write the model here (JSON)")
    task.add_argument("--show", type=Path, default=None, help="print a task model file and exit")

    export = sub.add_parser(
        "export", help="write demonstrations as LeRobot v3 and MCAP", formatter_class=fmt
    )
    export.add_argument(
        "demos", nargs="*", metavar="DEMO", help="stored demonstration ids; all if none"
    )
    export.add_argument("--store", type=Path, default=DEFAULT_STORE, help="repertoire folder")
    export.add_argument("--lerobot", type=Path, default=None, help="LeRobot dataset folder")
    export.add_argument(
        "--mcap", type=Path, default=None, help="MCAP folder (one DEMO.mcap per demonstration)"
    )
    export.add_argument("--task", default="", help="task name (default: each demo's name)")

    rename = sub.add_parser("rename", help="rename a behavior", formatter_class=fmt)
    rename.add_argument("behavior", help="behavior id (b3) or current name")
    rename.add_argument("name", help="new name: a-z, 0-9, '.', '_', '-'")
    rename.add_argument("--robot", default="r1", help="robot id (over the bus)")
    rename.add_argument(
        "--store", type=Path, default=None, help="edit this store's file instead of the bus"
    )
    rename.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for a reply")
    add_zenoh_arguments(rename)
    cli_flags.normalize(parser)  # the project's help and --version, on every subcommand
    return parser


def main(argv: Sequence[str]) -> int:
    """Entry point of ``apprentice skills``."""
    args = build_parser().parse_args(list(argv))
    setup_logging(args.log_level)
    action = args.action
    if action == "serve":
        return _serve(args)
    if action == "teach":
        return _teach(args)
    if action == "purity":
        return _purity(args.store)
    if action == "show":
        return _show(args.store)
    if action == "task":
        return _task(args)
    if action == "export":
        return _export(args)
    return _rename(args)


def _serve(args: argparse.Namespace) -> int:
    # start-up (module docstring): only this subcommand's modules load
    from services.skills.service import SkillsConfig, run

    config = SkillsConfig(
        robot=args.robot, store=args.store, rate=args.rate, threshold=args.threshold
    )
    stop = stop_event()
    with open_session(options_from_args(args)) as session:
        run(session, config, stop)
    return 0


def _teach(args: argparse.Namespace) -> int:
    # start-up (module docstring): only this subcommand's modules load
    from services.demo.scenario import builtin
    from services.segmenter.methods import METHODS
    from services.skills.teach import resolve, teach

    names = list(builtin.SCENARIOS) if args.scenarios == ["all"] else args.scenarios
    chosen = [resolve(name) for name in names]  # an unknown name lists the valid ones
    if args.method is not None and args.method not in METHODS:
        raise ApprenticeError(
            f"unknown method {args.method!r}: expected one of {', '.join(METHODS)}"
        )
    flags = ("--method", args.method) if args.method else ()
    stop = stop_event()
    failed: list[str] = []
    for scenario in chosen:  # one failing scenario does not lose the others' teaching
        try:
            teach([scenario], args.store, seed=args.seed, segmenter_args=flags, stop=stop)
        except ApprenticeError as exc:
            print(f"apprentice skills teach: {scenario.name}: {exc}", file=sys.stderr)
            failed.append(scenario.name)
    code = _purity(args.store)
    if failed:
        print(f"{len(failed)} scenario(s) failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return code


def _purity(store: Path) -> int:
    # start-up (module docstring): only this subcommand's modules load
    from services.skills.purity import purity
    from services.skills.repertoire import Repertoire
    from services.skills.teach import load_truth

    repertoire = Repertoire.load(store / "repertoire.json")
    truth = load_truth(store)
    if not truth:
        raise ApprenticeError(f"no ground truth in {store / 'truth'}: teach scenarios first")
    report = purity(repertoire, truth)
    print(
        f"purity {report.purity:.3f} by time, {report.segment_purity:.3f} by segment: "
        f"{report.behaviors} behaviors for {report.labels} ground-truth labels, "
        f"{report.segments} segments, {report.seconds:.1f} s"
    )
    print(f"{'behavior':<9} {'name':<22} {'majority label':<20} {'s on it':>8} {'s':>8}")
    for bid, (name, label, good, total) in report.table.items():
        print(f"{bid:<9} {name:<22} {label:<20} {good:8.1f} {total:8.1f}")
    return 0


def _show(store: Path) -> int:
    # start-up (module docstring): only this subcommand's modules load
    from services.skills.coverage import read_refusals
    from services.skills.repertoire import Repertoire

    repertoire = Repertoire.load(store / "repertoire.json")
    print(f"{len(repertoire.data.demos)} demonstrations, {len(repertoire.behaviors)} behaviors")
    for b in repertoire.behaviors:
        renamed = f" (proposed {b.proposed})" if b.renamed else ""
        print(f"{b.id:<6} {b.name:<24} {len(b.members):3d} segments{renamed}")
    for refusal in read_refusals(store / "refused"):
        print(f"not learned: {refusal.get('id')}: {refusal.get('reason')}")
    return 0


def _task(args: argparse.Namespace) -> int:
    # start-up (module docstring): only this subcommand's modules load
    from services.skills.repertoire import Repertoire
    from services.skills.task import build_task, load_task, save_task

    if args.show is not None:
        model = load_task(args.show)
    else:
        repertoire = Repertoire.load(args.store / "repertoire.json")
        demos = args.demos or repertoire.demo_ids()
        model = build_task(repertoire, demos, args.name, args.store)
        if args.out is not None:
            save_task(model, args.out)
    print(f"task {model.name!r} in {model.world}, from {', '.join(model.demonstrations)}:")
    for n, step in enumerate(model.steps, start=1):
        print(f"{n:2d}. [{step.behavior} {step.name}] {step.text} (in {step.support} demos)")
    if args.show is None and args.out is not None:
        print(f"written to {args.out}")
    return 0


def _export(args: argparse.Namespace) -> int:
    # start-up (module docstring): only this subcommand's modules load
    from services.skills.export import export_lerobot
    from services.skills.export_mcap import export_mcap
    from services.skills.repertoire import Repertoire

    if args.lerobot is None and args.mcap is None:
        raise ApprenticeError("nothing to write: give --lerobot DIR, --mcap DIR or both")
    repertoire = Repertoire.load(args.store / "repertoire.json")
    demos = args.demos or repertoire.demo_ids()
    if args.lerobot is not None:
        info = export_lerobot(repertoire, demos, args.lerobot, task=args.task, store=args.store)
        print(
            f"LeRobot {info['codebase_version']} dataset {args.lerobot}: "
            f"{info['total_episodes']} episodes, {info['total_frames']} frames"
        )
    if args.mcap is not None:
        for demo in demos:
            path = args.mcap / f"{demo}.mcap"
            count = export_mcap(repertoire, demo, path, store=args.store)
            print(f"MCAP {path}: {count} messages")
    return 0


def _rename(args: argparse.Namespace) -> int:
    if args.store is not None:
        from services.skills.repertoire import Repertoire  # start-up (module docstring)

        repertoire = Repertoire.load(args.store / "repertoire.json")
        if not repertoire.path or not repertoire.path.exists():
            raise ApprenticeError(f"no repertoire in {args.store}")
        behavior = repertoire.rename(args.behavior, args.name)
        repertoire.save()
        print(f"{behavior.id} is now {behavior.name!r}")
        return 0
    command = RenameBehavior(behavior=args.behavior, name=args.name)
    with open_session(options_from_args(args)) as session:
        reply = request(
            session, keys.skills_cmd_key(args.robot, "rename"), command, timeout=args.timeout
        )
    if not reply.accepted:
        print(f"apprentice skills rename: refused: {reply.reason}", file=sys.stderr)
        return 1
    print(f"{args.behavior} is now {args.name!r}")
    return 0
