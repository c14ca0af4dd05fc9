"""``apprentice perform TASK``: perform a task model, seeded trials with moved boxes.

Each trial starts robot, features, segmenter and a labeling-only skills service
in-process, with the boxes moved (``--move-boxes M``: each box by up to M metres in a
seeded direction) and the start pose shifted (``--move-start M,DEG``), performs the task,
and judges it: did the performance follow the taught behavior sequence (segmented and
labeled like a demonstration), and, where there are boxes, does each stand beside the
other of its colour. ``OUT/report.md`` shows taught and performed side by side.
"""

from __future__ import annotations

import argparse
import logging
import math
import random
from collections.abc import Sequence
from pathlib import Path

from protocol import cli_flags
from protocol.errors import ApprenticeError
from protocol.session import stop_event
from services.logs import add_log_level_argument, setup_logging
from services.skills.task import load_task

log = logging.getLogger("apprentice.skills")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``apprentice perform``."""
    parser = argparse.ArgumentParser(
        prog="apprentice perform",
        description="Perform a task model (apprentice skills task --out FILE) with reactive "
        "controllers through the robot service, segment and label the performance, and judge "
        "it against what was taught.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("task", type=Path, help="task model file (JSON)")
    parser.add_argument("--world", default=None, help="world to perform in (default: the task's)")
    parser.add_argument(
        "--store", type=Path, default=Path("out/skills"), help="the taught repertoire's folder"
    )
    parser.add_argument("--out", type=Path, default=Path("out/perform"), help="output folder")
    parser.add_argument("--trials", type=int, default=1, help="how many seeded trials")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first trial")
    parser.add_argument(
        "--move-boxes", type=float, default=0.0, metavar="M", help="move each box up to M metres"
    )
    parser.add_argument(
        "--move-start",
        default="0,0",
        metavar="M,DEG",
        help="shift the start pose up to M metres and turn it up to DEG degrees",
    )
    parser.add_argument("--method", default=None, help="segmentation method (default: its)")
    add_log_level_argument(parser, default="WARNING")
    cli_flags.normalize(parser)  # the project's help and --version
    return parser


def variation(
    world: str, seed: int, move_boxes: float, move_m: float, move_deg: float
) -> list[str]:
    """Robot flags placing the boxes and the start of trial ``seed`` (seeded, reproducible)."""
    # Imported here: the robot's door to the worlds loads MuJoCo, only for a varied trial.
    from services.robot.worlds import layout

    rng = random.Random(seed)
    base = layout(world)  # an unknown world raises the project's error
    args: list[str] = []
    for obj in base.objects:
        radius, angle = move_boxes * math.sqrt(rng.random()), rng.uniform(-math.pi, math.pi)
        x, y = obj.x + radius * math.cos(angle), obj.y + radius * math.sin(angle)
        args += ["--world-param", f"{obj.object_id.replace('-', '_')}=[{x:.3f},{y:.3f}]"]
    if move_m > 0 or move_deg > 0:
        s = base.start
        radius, angle = move_m * math.sqrt(rng.random()), rng.uniform(-math.pi, math.pi)
        theta = math.degrees(s.theta) + rng.uniform(-move_deg, move_deg)
        x, y = s.x + radius * math.cos(angle), s.y + radius * math.sin(angle)
        args += ["--start", f"{x:.3f},{y:.3f},{theta:.2f}"]
    return args if move_boxes > 0 or move_m > 0 or move_deg > 0 else []


def main(argv: Sequence[str]) -> int:
    """Entry point of ``apprentice perform``."""
    from services.skills.perform import perform_trial
    from services.skills.perform_report import write_report

    args = build_parser().parse_args(list(argv))
    setup_logging(args.log_level)
    task = load_task(args.task)
    if args.world is not None and args.world != task.world:
        raise ApprenticeError(
            f"task {task.name!r} was taught in world {task.world!r}, not {args.world!r}"
        )
    try:
        move_m, move_deg = (float(x) for x in args.move_start.split(","))
    except ValueError:
        raise ApprenticeError(
            f"--move-start expects M,DEG (e.g. 0.3,15), got {args.move_start!r}"
        ) from None
    if args.trials < 1 or args.move_boxes < 0 or move_m < 0 or move_deg < 0:
        raise ApprenticeError("--trials must be >= 1 and the moves >= 0")
    flags = ("--method", args.method) if args.method else ()
    stop = stop_event()
    trials = []
    for n in range(args.trials):
        seed = args.seed + n
        robot_args = variation(task.world, seed, args.move_boxes, move_m, move_deg)
        trial = perform_trial(
            task,
            args.store,
            args.out / f"trial-{seed}",
            seed=seed,
            robot_args=robot_args,
            segmenter_args=flags,
            stop=stop,
        )
        trials.append(trial)
        p = trial.performance
        print(
            f"trial {seed}: {p.steps_done}/{len(task.steps)} steps"
            f"{' (' + p.failure + ')' if p.failure else ''}, follows the taught sequence: "
            f"{'yes' if trial.follows else 'no'}"
            + ("" if trial.paired is None else f", boxes paired: {'yes' if trial.paired else 'no'}")
        )
        if stop.is_set():
            break
    report = write_report(
        task, args.store, trials, args.out, " ".join(["apprentice perform", *argv])
    )
    print(f"report: {report}")
    return 0
