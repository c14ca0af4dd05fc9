"""One scenario run end to end: start its services, drive it, score it, write its folder.

:func:`run_scenario` is what ``apprentice demo NAME`` and each suite job do; :func:`run`
runs every chosen scenario once and writes the summary of several.
"""

from __future__ import annotations

import logging
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

from protocol.errors import ApprenticeError
from services.demo.config import DemoConfig
from services.demo.evaluation import evaluate as evaluation
from services.demo.evaluation import figures, report
from services.demo.evaluation.evaluate import Contender, RunReport
from services.demo.runner.script import scenario_places
from services.demo.runner.teacher import Progress, TeacherConfig, run_teacher
from services.demo.scenario import builtin, schema
from services.demo.scenario.model import Scenario
from services.launch import launcher, orchestrate

log = logging.getLogger("apprentice.demo")


class _ProgressLine:
    """One progress line on stderr, redrawn at most every half second."""

    def __init__(self, quiet: bool = False) -> None:
        self._last = 0.0
        self._tty = sys.stderr.isatty() and not quiet
        self._quiet = quiet

    def __call__(self, p: Progress) -> None:
        if self._quiet:
            return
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


def run_scenario(
    config: DemoConfig,
    scenario: Scenario,
    out_dir: Path,
    seed: int,
    stop: threading.Event,
    methods: Sequence[Contender] | None = None,
    quiet: bool = False,
) -> RunReport:
    """Run one scenario with one seed end to end and write its folder; return the outcome."""
    started = time.monotonic()
    launch = orchestrate.DemoRun(
        world=scenario.world,
        out_dir=out_dir,
        robot=config.robot,
        seed=seed,
        realtime=config.realtime,
        mirror=config.mirror,
        log_level=config.service_log_level,
        segmenter_args=launcher.segmenter_flags(config.live_params),
        robot_args=scenario.robot_args(),
    )
    progress = _ProgressLine(quiet)
    with orchestrate.start(launch, in_process=config.in_process) as running:
        teacher = TeacherConfig(robot=config.robot, services=launch.services)
        try:
            result = run_teacher(
                running.session,
                scenario,
                scenario_places(scenario),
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
    outcome = evaluation.evaluate(
        scenario,
        result,
        log_path,
        margin=config.margin,
        seed=seed,
        wall_seconds=time.monotonic() - started,
        command=config.command,
        live_method=config.live_method,
        live_params=config.live_params,
        methods=methods,
    )
    if config.figures:
        _draw(outcome, out_dir, config.margin)
    report.write_json(outcome, out_dir)
    (out_dir / "report.md").write_text(report.scenario_markdown(outcome))
    live = outcome.method(outcome.live_method).score
    log.info(
        "%s (seed %d): %d boundaries (%s), %d ground truth, F1 %.2f (P %.2f R %.2f), "
        "online==offline %s, %.1f s",
        scenario.name,
        seed,
        live.found,
        outcome.live_method,
        live.truth,
        live.f1,
        live.precision,
        live.recall,
        "yes" if outcome.online_equals_offline else "NO",
        outcome.wall_seconds,
    )
    return outcome


def _draw(outcome: RunReport, out_dir: Path, margin: float) -> None:
    """``path.png`` and ``features.png`` of one run."""
    run, scenario = outcome.run, outcome.scenario
    title = f"{scenario.name}: {scenario.world} (seed {outcome.seed}, live: {outcome.live_method})"
    figures.path_figure(
        out_dir / "path.png",
        run.world_map,
        run.path,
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
        margin,
        title,
    )


def chosen_scenarios(config: DemoConfig) -> list[Scenario]:
    """The scenarios a (non-suite) run drives: the files given, or built-ins by name."""
    if config.files:
        loaded = [schema.load(path) for path in config.files]
        names = [s.name for s in loaded]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ApprenticeError(f"two scenario files have the same name: {', '.join(twice)}")
        return loaded
    return [builtin.get(name) for name in config.scenarios]


def run(config: DemoConfig, stop: threading.Event) -> list[RunReport]:
    """Run every chosen scenario once (seed ``config.seed``); for several, write ``summary.md``."""
    started = time.monotonic()
    methods = evaluation.all_methods(config.methods) if config.methods else None
    evaluation.warm_up()
    outcomes = []
    for scenario in chosen_scenarios(config):
        if stop.is_set():
            break
        out_dir = config.out / scenario.name
        outcomes.append(run_scenario(config, scenario, out_dir, config.seed, stop, methods))
    if len(outcomes) > 1:
        text = report.summary_markdown(outcomes, time.monotonic() - started, config.command)
        (config.out / "summary.md").write_text(text)
        print(text)
    return outcomes
