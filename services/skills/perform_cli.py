"""``apprentice perform TASK``: perform a task model, seeded trials with moved boxes.

Each trial starts robot, features, segmenter and a labeling-only skills service
in-process, with the boxes moved (``--move-boxes M``: each box by up to M metres in a
seeded direction) and the start pose shifted (``--move-start M,DEG``), performs the task,
and judges it by the world's ground truth (:mod:`services.skills.verdict`), with the
performed label sequence beside it. Every trial gets a row: one whose layout cannot be
built, or that fails to run, is a failed trial with its reason, and the run goes on.
``OUT/report.md`` shows taught and performed side by side; the exit code is 0 only if
every trial passed the verdict.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import random
from collections.abc import Sequence
from pathlib import Path

import msgspec

from protocol import cli_flags
from protocol.errors import ApprenticeError
from protocol.session import stop_event
from services.logs import add_log_level_argument, setup_logging
from services.skills.task import load_task

log = logging.getLogger("apprentice.skills")

#: A drawn start must leave the robot's body this far off everything (m); draws at most.
START_MARGIN = 0.03
START_DRAWS = 100


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``apprentice perform``."""
    parser = argparse.ArgumentParser(
        prog="apprentice perform",
        description="Perform a task model (apprentice skills task --out FILE) with reactive "
        "controllers through the robot service, from the robot's own senses and the taught map; "
        "judge each trial by the world's ground truth afterwards, with the segmented, labeled "
        "performance beside it. Exit code 0 only if every trial passed.",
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
    """Robot flags placing the boxes and the start of trial ``seed`` (seeded, reproducible).

    A start where the robot's body would touch a wall, pillar or box is no start: it is
    drawn again (up to :data:`START_DRAWS` times).
    """
    # Imported here: the robot's door to the worlds loads MuJoCo, only for a varied trial.
    from services.robot.performance import start_clearance
    from services.robot.worlds import layout

    rng = random.Random(seed)
    base = layout(world)  # an unknown world raises the project's error
    args: list[str] = []
    boxes = []
    for obj in base.objects:
        radius, angle = move_boxes * math.sqrt(rng.random()), rng.uniform(-math.pi, math.pi)
        x, y = obj.x + radius * math.cos(angle), obj.y + radius * math.sin(angle)
        boxes.append(msgspec.structs.replace(obj, x=x, y=y))
        args += ["--world-param", f"{obj.object_id.replace('-', '_')}=[{x:.3f},{y:.3f}]"]
    if move_m > 0 or move_deg > 0:
        s = base.start
        for _ in range(START_DRAWS):
            radius, angle = move_m * math.sqrt(rng.random()), rng.uniform(-math.pi, math.pi)
            theta = math.degrees(s.theta) + rng.uniform(-move_deg, move_deg)
            x, y = s.x + radius * math.cos(angle), s.y + radius * math.sin(angle)
            if start_clearance(world, x, y, boxes) >= START_MARGIN:
                break
        args += ["--start", f"{x:.3f},{y:.3f},{theta:.2f}"]
    return args if move_boxes > 0 or move_m > 0 or move_deg > 0 else []


def check_layout(world: str, robot_args: Sequence[str]) -> str:
    """Why the robot could not build this trial's layout ('' if it can)."""
    # Imported here: the robot's flags load MuJoCo, only to perform.
    from services.robot import cli as robot_cli

    try:
        robot_cli.config_from_args(
            robot_cli.build_parser().parse_args(["--world", world, *robot_args])
        )
    except ApprenticeError as exc:
        return f"the layout cannot be built: {exc}"
    return ""


def main(argv: Sequence[str]) -> int:
    """Entry point of ``apprentice perform``."""
    # Zenoh, MuJoCo and matplotlib load only to perform, not for --help or a bad flag.
    from services.skills.perform import failed_trial, perform_trial, trial_json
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
        unbuildable = check_layout(task.world, robot_args)
        if stop.is_set() or unbuildable:
            reason = unbuildable or "not run: the run was interrupted"
            trial = failed_trial(seed, robot_args, task, reason)
            trial_dir = args.out / f"trial-{seed}"
            trial_dir.mkdir(parents=True, exist_ok=True)
            (trial_dir / "trial.json").write_text(json.dumps(trial_json(trial), indent=1) + "\n")
        else:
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
            f"trial {seed}: {'PASS' if trial.passed else 'FAIL'} ({trial.verdict.text()}); "
            f"{p.steps_done}/{len(task.steps)} steps"
            f"{' (' + p.failure + ')' if p.failure else ''}; follows the taught sequence: "
            f"{'yes' if trial.follows else 'no'}",
            flush=True,
        )
    report = write_report(
        task, args.store, trials, args.out, " ".join(["apprentice perform", *argv])
    )
    print(f"report: {report}: {sum(t.passed for t in trials)} of {len(trials)} passed")
    return 0 if all(t.passed for t in trials) else 1
