"""The main job end to end: real services over loopback Zenoh, scored and written down.

One short scenario (zigzag, about 33 s of sim time, a few seconds of wall time) runs
twice: once with every service its own process, once with the services as threads.
Both runs must give the same feature log and the same boundaries (determinism), and
the live boundaries must equal the core's batch segmentation of the written log
(online == offline).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from protocol.featurelog import read_log
from services.demo.cli import parse
from services.demo.config import DemoConfig
from services.demo.runner.scenario import run
from services.segmenter.core import Segmenter


def _frames_and_times(
    folder: Path,
) -> tuple[list[tuple[float, dict[str, float | None]]], list[float]]:
    data = json.loads((folder / "boundaries.json").read_text())
    log_file = next(folder.glob("*.features.jsonl"))
    log = read_log(log_file)
    offline = [b.t for b in Segmenter(list(log.header.features)).run(log.frames).boundaries]
    live = [b["t"] for b in data["live"]]
    assert live == offline, "live boundaries differ from the batch segmentation of the log"
    return [(f.t, dict(f.values)) for f in log.frames], live


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_zigzag_processes_and_threads_agree_and_online_equals_offline(tmp_path: Path) -> None:
    import threading

    outcomes = {}
    for mode, in_process in (("processes", False), ("threads", True)):
        config = DemoConfig(scenarios=("zigzag",), out=tmp_path / mode, in_process=in_process)
        (outcome,) = run(config, threading.Event())
        outcomes[mode] = outcome
        folder = tmp_path / mode / "zigzag"
        for name in (
            "boundaries.json",
            "ground_truth.json",
            "report.md",
            "path.png",
            "features.png",
            "recording.rrd",
        ):
            assert (folder / name).is_file() and (folder / name).stat().st_size > 0, name
        assert outcome.online_equals_offline
        assert outcome.run.summary is not None
        # Every labeled part began: the script drove the scripted events.
        assert [(e.after, e.dont_care) for e in outcome.run.truth] == [
            ("wall-follow-right", False),
            ("open-space", False),
            ("wall-follow-right", False),
            ("wall-follow-right", True),  # the north-west corner: the same wall followed
        ]
    frames_a, live_a = _frames_and_times(tmp_path / "processes" / "zigzag")
    frames_b, live_b = _frames_and_times(tmp_path / "threads" / "zigzag")
    assert frames_a == frames_b, "the same seed gave different feature logs"
    assert live_a == live_b and live_a
    a, b = outcomes["processes"], outcomes["threads"]
    assert a.truth_times == b.truth_times
    assert a.method(a.live_method).score == b.method(b.live_method).score
    report = (tmp_path / "processes" / "zigzag" / "report.md").read_text()
    assert "online == offline: **yes**" in report and "ruptures pelt" in report


def test_cli_refuses_unknown_scenario_and_bad_margin(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        parse(["nowhere"])
    assert "expected one of clockwise, zigzag, multi-room, pick-and-place or all" in (
        capsys.readouterr().err
    )
    with pytest.raises(SystemExit):
        parse(["zigzag", "--margin", "0"])
    config = parse(["zigzag", "--seed", "3", "--in-process"])
    assert config.scenarios == ("zigzag",) and config.seed == 3 and config.in_process
    assert parse([]).scenarios == ("clockwise", "zigzag", "multi-room", "pick-and-place")
