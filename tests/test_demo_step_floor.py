"""``apprentice demo --step-floor``: the live segmenter runs the named option, end to end."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest

from protocol.errors import ApprenticeError
from protocol.featurelog import read_log
from services.demo.cli import parse
from services.demo.config import DemoConfig
from services.demo.runner.scenario import run
from services.launch.launcher import segmenter_flags
from services.segmenter import methods
from services.segmenter.cli import build_parser
from services.segmenter.params import params_from_args


def test_flag_selects_the_option_and_the_segmenter_flags() -> None:
    assert parse(["zigzag"]).live_method == methods.DEFAULT
    assert parse(["zigzag", "--step-floor"]).live_method == "step-floor"
    assert parse(["zigzag", "--method", "paper"]).live_params == methods.get("paper").params
    with pytest.raises(SystemExit):  # an unknown method is a usage error
        parse(["zigzag", "--method", "nope"])


def test_demo_takes_the_parameter_flags_that_up_and_segment_take() -> None:
    config = parse(["zigzag", "--method", "paper", "--window", "7", "--min-agree", "1"])
    assert config.live_params.window == 7 and config.live_params.min_agree == 1
    assert config.live_method == "paper (custom)"
    with pytest.raises(SystemExit):  # a parameter out of range, as for up and segment
        parse(["zigzag", "--window", "1"])


def test_one_function_turns_the_parameters_into_the_segmenters_flags() -> None:
    params = parse(["zigzag", "--step-floor", "--tolerance", "3"]).live_params
    argv = list(segmenter_flags(params))
    assert params_from_args(build_parser().parse_args(argv)) == params
    with pytest.raises(ApprenticeError):
        params_from_args(build_parser().parse_args(["--method", "paper", "--window", "0"]))


def _visibility_changes(log_file: Path) -> list[tuple[float, tuple[str, ...]]]:
    changes: list[tuple[float, tuple[str, ...]]] = []
    for frame in read_log(log_file).frames:
        seen = tuple(sorted(n for n, v in frame.values.items() if v is not None))
        if not changes or changes[-1][1] != seen:
            changes.append((frame.t, seen))
    return changes


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_pick_and_place_live_step_floor_boundaries_are_the_visibility_changes(
    tmp_path: Path,
) -> None:
    config = DemoConfig(
        scenarios=("pick-and-place",),
        out=tmp_path,
        in_process=True,
        mirror=False,
        params=methods.get("step-floor").params,
    )
    (outcome,) = run(config, threading.Event())
    assert outcome.online_equals_offline and not outcome.warnings, outcome.warnings
    assert outcome.run.summary is not None and outcome.run.summary.params.min_step == 0.1
    assert outcome.live_method == "step-floor"
    assert outcome.method("paper").score.found > 0  # the paper's, scored offline beside it
    # Every boundary is at a visibility change, and none is where a double view ends or
    # where the final pair comes into view (blue-1 let go beside blue-2).
    changes = _visibility_changes(next((tmp_path / "pick-and-place").glob("*.features.jsonl")))
    times = [t for t, _ in changes]
    boundaries = outcome.live_times
    assert len(boundaries) == 6 and outcome.method(outcome.live_method).score.f1 == 1.0
    assert set(boundaries) <= set(times[1:])
    double_ends = [times[i + 1] for i, (_, s) in enumerate(changes[:-1]) if len(s) == 2]
    final_pair = changes[-1][0]
    assert len(changes[-1][1]) == 2 and final_pair not in boundaries
    assert len(double_ends) == 3 and not set(double_ends) & set(boundaries)
    report = (tmp_path / "pick-and-place" / "report.md").read_text()
    assert "Boundaries found live (step-floor)" in report
