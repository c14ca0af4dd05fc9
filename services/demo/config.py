"""What ``apprentice demo`` was asked to do, parsed (the runner and the suite read it)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from protocol.messages import SegmenterParams
from services.demo.evaluation import evaluate as evaluation
from services.demo.evaluation.score import DEFAULT_MARGIN
from services.segmenter import methods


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
    #: What the live segmenter runs (None: the default method with its parameters).
    params: SegmenterParams | None = None
    #: Scenario files to run instead of built-in names.
    files: tuple[Path, ...] = ()
    #: Run the suite (every shipped suite file, each with its seeds).
    suite: bool = False
    #: Score this recorded suite folder again instead of simulating.
    rescore: Path | None = None
    #: Parallel workers for the suite.
    jobs: int = 2
    #: Write path.png and features.png for each run.
    figures: bool = True
    #: Methods to compare (None: every method and baseline).
    methods: tuple[str, ...] | None = None
    #: With ``suite``: keep runs already recorded in ``out``, record only the missing.
    resume: bool = False
    #: Print this built-in scenario's file and exit.
    print_scenario: str | None = None
    #: Drive the scenarios in-process and print their ground truth only.
    dry_run: bool = False

    @property
    def live_params(self) -> SegmenterParams:
        """The parameters the live segmenter runs."""
        return self.params or evaluation.params_for(evaluation.default_method())

    @property
    def live_method(self) -> str:
        """The name the reports give the live segmenter's method (marked if changed)."""
        return methods.label(self.live_params)
