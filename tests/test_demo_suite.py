"""The suite: record once over the real services, score offline; rescore equals the live run."""

from __future__ import annotations

import json
import threading
from dataclasses import replace
from pathlib import Path

import pytest

from protocol.errors import ApprenticeError
from services.demo.cli import parse
from services.demo.config import DemoConfig
from services.demo.runner import suite


def test_jobs_are_scenarios_times_seeds_and_names_must_differ(tmp_path: Path) -> None:
    a = tmp_path / "a.toml"
    a.write_text('base = "zigzag"\nseeds = [1, 2]\n')
    b = tmp_path / "b.toml"
    b.write_text('base = "clockwise"\nname = "a"\n')
    jobs = suite.jobs_for([a], tmp_path / "out")
    assert [(j.name, j.seed, j.out.name) for j in jobs] == [("a", 1, "seed-1"), ("a", 2, "seed-2")]
    with pytest.raises(ApprenticeError, match="have the same name 'a'"):
        suite.jobs_for([a, b], tmp_path / "out")


def test_cli_flags_of_the_suite(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = parse(["--suite", "--out", str(tmp_path), "--jobs", "3"])
    assert config.suite and config.jobs == 3 and config.rescore is None
    assert parse(["--rescore", str(tmp_path)]).rescore == tmp_path
    assert parse(["--suite", "--resume"]).resume
    with pytest.raises(SystemExit):
        parse(["--resume"])
    assert "--resume goes with --suite" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse(["--rescore", str(tmp_path), "--suite"])
    assert "--rescore scores a recorded folder" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse(["--scenario", str(tmp_path / "missing.toml")])
    assert "no such file" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse(["--methods", "paper,nope"])
    assert "unknown method(s) nope" in capsys.readouterr().err
    with pytest.raises(ApprenticeError, match="no recorded runs"):
        suite.rescore(tmp_path)


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_rescore_of_a_recorded_suite_equals_its_live_scores(tmp_path: Path) -> None:
    scenario = tmp_path / "fast-zigzag.toml"
    scenario.write_text('base = "zigzag"\nseeds = [0, 1]\n[robot]\nspeed = 0.8\n')
    out = tmp_path / "out"
    config = DemoConfig(
        scenarios=(),
        out=out,
        in_process=True,
        mirror=False,
        figures=False,
        files=(scenario,),
        suite=True,
        jobs=2,
        command="test",
    )
    live = suite.run_suite(config, threading.Event())
    assert [(r.scenario, r.seed) for r in sorted(live.runs, key=lambda r: r.seed)] == [
        ("fast-zigzag", 0),
        ("fast-zigzag", 1),
    ]
    for seed in (0, 1):
        folder = out / "fast-zigzag" / f"seed-{seed}"
        truth = json.loads((folder / "ground_truth.json").read_text())
        assert len(truth["boundaries"]) == 3 and len(truth["dont_care"]) == 1
        assert truth["live"]["online_equals_offline"]
        assert (folder / truth["log"]).is_file() and (folder / "report.md").is_file()
    recorded = {
        seed: json.loads((out / "fast-zigzag" / f"seed-{seed}" / "scores.json").read_text())
        for seed in (0, 1)
    }
    again = suite.rescore(out)  # no simulation: only the logs and the ground truth
    for seed in (0, 1):
        rescored = json.loads((out / "fast-zigzag" / f"seed-{seed}" / "scores.json").read_text())
        assert rescored == recorded[seed]
    assert again.methods == live.methods and len(again.methods) >= 3
    for method in again.methods:
        assert again.mean_f1(method) == live.mean_f1(method)
        assert again.mean_f1(method, "single-room") == live.mean_f1(method)
    # The live boundaries are the default method's offline ones, seed by seed.
    for run in again.runs:
        truth = json.loads(
            (out / "fast-zigzag" / f"seed-{run.seed}" / "ground_truth.json").read_text()
        )
        assert run.method(truth["live"]["method"]).times == truth["live"]["times"]
    summary = (out / "summary.md").read_text()
    assert "| **single-room** | 1 |" in summary and "fast-zigzag" in summary
    assert "delay median" in summary
    report = (out / "fast-zigzag" / "report.md").read_text()
    assert "seed 0: F1 (found)" in report and "seed 1: F1 (found)" in report
    # --resume keeps both recorded runs and records nothing.
    kept = suite.run_suite(replace(config, resume=True), threading.Event())
    manifest = json.loads((out / suite.MANIFEST).read_text())
    assert (manifest["runs"], manifest["kept"]) == (0, 2)
    assert [kept.mean_f1(m) for m in kept.methods] == [live.mean_f1(m) for m in live.methods]
