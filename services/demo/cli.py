"""``apprentice demo``: run the paper's demonstrations headless, end to end, and score them."""

from __future__ import annotations

import argparse
import logging
import shlex
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from protocol.errors import ApprenticeError
from protocol.session import stop_event
from services.demo import figures, orchestrate, report, scenarios
from services.demo.evaluate import Outcome, evaluate, live_params
from services.demo.score import DEFAULT_MARGIN
from services.demo.teacher import Progress, TeacherConfig, run_teacher
from services.demo.worlds import places as world_places
from services.logs import add_log_level_argument, setup_logging

log = logging.getLogger("apprentice.demo")


@dataclass(frozen=True)
class DemoConfig:
    """What ``apprentice demo`` was asked to do."""

    scenarios: tuple[str, ...]
    out: Path
    in_process: bool = False
    realtime: bool = False
    seed: int = 0
    margin: float = DEFAULT_MARGIN
    robot: str = "r1"
    mirror: bool = True
    service_log_level: str = "WARNING"
    command: str = "apprentice demo"
    #: Named segmenter option the live service runs (None: the paper's parameters).
    option: str | None = None


def parse(argv: Sequence[str]) -> DemoConfig:
    """Parse ``apprentice demo`` arguments into a :class:`DemoConfig`."""
    names = list(scenarios.SCENARIOS)
    parser = argparse.ArgumentParser(
        prog="apprentice demo",
        description="Run the paper's demonstrations (Koenig & Mataric 2006) headless: start the "
        "robot, feature, segmenter and mirror services over loopback Zenoh, drive each scenario "
        "with the scripted teacher, and write the feature log, boundaries, ground truth, Rerun "
        "recording, figures and a scored report to OUT/<scenario>/ (and OUT/summary.md).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "scenario", nargs="?", default="all", help=f"one of {', '.join(names)}, or all"
    )
    parser.add_argument("--out", type=Path, default=Path("demo-out"), help="output folder")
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
        "--step-floor",
        action="store_true",
        help="run the live segmenter with the named option 'step-floor' (apprentice "
        "segmenter --step-floor); the paper's parameters, the default, are then evaluated "
        "offline beside it",
    )
    parser.add_argument(
        "--no-mirror", action="store_true", help="do not start the Rerun mirror (no .rrd)"
    )
    parser.add_argument(
        "--service-log-level",
        default="WARNING",
        choices=("DEBUG", "INFO", "WARNING", "ERROR"),
        help="log level of the started services (their logs go to OUT/<scenario>/logs)",
    )
    add_log_level_argument(parser)
    args = parser.parse_args(list(argv))
    setup_logging(args.log_level)
    if args.scenario != "all" and args.scenario not in names:
        parser.error(
            f"unknown scenario {args.scenario!r}: expected one of {', '.join(names)} or all"
        )
    if not args.margin > 0:
        parser.error(f"--margin must be a positive number of seconds, got {args.margin}")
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
        option="step-floor" if args.step_floor else None,
        command="apprentice demo " + shlex.join(list(argv)),
    )


class _ProgressLine:
    """One progress line on stderr, redrawn at most every half second."""

    def __init__(self) -> None:
        self._last = 0.0
        self._tty = sys.stderr.isatty()

    def __call__(self, p: Progress) -> None:
        now = time.monotonic()
        if now - self._last < (0.5 if self._tty else 5.0):
            return
        self._last = now
        text = (
            f"[{p.scenario}] sim t={p.t:7.1f} s  tasks {p.tasks_done}/{p.tasks_total}  "
            f"boundaries {p.boundaries}  now: {p.label}"
        )
        if self._tty:
            print("\r" + text.ljust(100), end="", file=sys.stderr, flush=True)
        else:
            print(text, file=sys.stderr, flush=True)

    def done(self) -> None:
        """End the line."""
        if self._tty:
            print(file=sys.stderr)


def segmenter_flags(option: str | None) -> tuple[str, ...]:
    """The segmenter service flags that run the named option ``option`` (None: the paper)."""
    if option is None:
        return ()
    params = live_params(option)  # refuses an unknown name, listing the valid ones
    if option == "step-floor":
        return ("--step-floor", repr(params.min_step))
    raise ApprenticeError(f"option {option!r} has no segmenter service flag")


def run_scenario(config: DemoConfig, name: str, stop: threading.Event) -> Outcome:
    """Run one scenario end to end and write its folder; return what was measured."""
    scenario = scenarios.get(name)
    out_dir = config.out / name
    started = time.monotonic()
    launch = orchestrate.Launch(
        world=scenario.world,
        out_dir=out_dir,
        robot=config.robot,
        seed=config.seed,
        realtime=config.realtime,
        mirror=config.mirror,
        log_level=config.service_log_level,
        segmenter_args=segmenter_flags(config.option),
    )
    services = launch.services
    progress = _ProgressLine()
    with orchestrate.start(launch, in_process=config.in_process) as running:
        teacher = TeacherConfig(robot=config.robot, services=services)
        try:
            result = run_teacher(
                running.session,
                scenario,
                world_places(scenario.world),
                teacher,
                progress,
                stop,
                check=running.check,
            )
        finally:
            progress.done()
    if result.log_path is None:
        raise ApprenticeError(f"the feature service wrote no log for demo {result.demo!r}")
    log_path = Path(result.log_path)
    if not log_path.is_absolute():
        log_path = out_dir / log_path
    outcome = evaluate(
        scenario,
        result,
        log_path,
        margin=config.margin,
        seed=config.seed,
        wall_seconds=time.monotonic() - started,
        command=config.command,
        option=config.option,
    )
    title = f"{name}: {scenario.world}" + (
        f" (live: {outcome.live_method})" if config.option is not None else ""
    )
    figures.path_figure(
        out_dir / "path.png",
        result.world_map,
        result.path,
        outcome.live_times,
        outcome.truth_times,
        title,
    )
    figures.features_figure(
        out_dir / "features.png",
        list(outcome.header.features),
        outcome.frames,
        outcome.candidates,
        outcome.live_times,
        outcome.truth_times,
        config.margin,
        title,
    )
    report.write_json(outcome, out_dir)
    (out_dir / "report.md").write_text(report.scenario_markdown(outcome))
    paper = outcome.methods[0].score  # the live method
    log.info(
        "%s: %d boundaries (%s), %d ground truth, F1 %.2f (P %.2f R %.2f), online==offline %s, "
        "%.1f s",
        name,
        paper.found,
        outcome.live_method,
        paper.truth,
        paper.f1,
        paper.precision,
        paper.recall,
        "yes" if outcome.online_equals_offline else "NO",
        outcome.wall_seconds,
    )
    return outcome


def run(config: DemoConfig, stop: threading.Event) -> list[Outcome]:
    """Run every chosen scenario; for more than one, write ``summary.md``."""
    started = time.monotonic()
    outcomes = []
    for name in config.scenarios:
        if stop.is_set():
            break
        outcomes.append(run_scenario(config, name, stop))
    if len(outcomes) > 1:
        text = report.summary_markdown(outcomes, time.monotonic() - started, config.command)
        (config.out / "summary.md").write_text(text)
        print(text)
    return outcomes


def main(argv: Sequence[str]) -> int:
    """Entry point of ``apprentice demo``."""
    config = parse(argv)
    outcomes = run(config, stop_event())
    return 0 if outcomes else 1
