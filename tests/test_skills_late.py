"""A skills service that missed a demonstration refuses it; a restarted one repeats nothing.

Real robot, feature and segmenter services in-process over Zenoh (in-process peers on the
demo's own loopback bus), the scripted ``clockwise`` teacher, the real skills service.
Judged by what reached the bus (labels heard) and the store (repertoire, refusals).
"""

from __future__ import annotations

import json
import logging
import threading
import time
from pathlib import Path

import pytest

from protocol.bus import poll
from services.cli import main as apprentice
from services.skills.repertoire import Repertoire
from services.skills.service import SkillsConfig
from services.skills.teach import Skills, drive, resolve, stack

pytestmark = pytest.mark.slow

#: Wall seconds a just-started service gets to hear the bus's history (generous, 2 cores).
HEAR = 60.0


def _demos(store: Path) -> list[str]:
    path = store / "repertoire.json"
    return Repertoire.load(path).demo_ids() if path.exists() else []


def _skipped(caplog: pytest.LogCaptureFixture, demo: str) -> bool:
    return any(f"{demo} is in the store already: skipped" in r.getMessage() for r in caplog.records)


@pytest.fixture
def store(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> Path:
    caplog.set_level(logging.INFO, logger="apprentice.skills")
    return tmp_path / "skills"


def test_started_after_the_demonstration_it_refuses_and_says_why(
    tmp_path: Path,
    store: Path,
    caplog: pytest.LogCaptureFixture,
    capsys: pytest.CaptureFixture[str],
) -> None:
    scenario = resolve("clockwise")
    with stack(scenario, tmp_path / "run") as running:
        result = drive(running, scenario, threading.Event(), skills=False)
        assert result.summary is not None and len(result.summary.segments) >= 2
        with Skills(running, SkillsConfig(store=store)) as late:
            assert poll(lambda: (store / "refused").is_dir(), HEAR, interval=0.1)
            time.sleep(0.5)  # a label sent before the refusal would have arrived by now
        (path,) = (store / "refused").glob("*.json")
        refusal = json.loads(path.read_text())
        assert refusal["demo"] == result.demo and refusal["source"]
        # No sample, or only the robot's last tick re-sent while it waits for frames.
        reason = refusal["reason"]
        assert "no context samples" in reason or "the track starts at" in reason, reason
        assert "does not cover the demonstration" in reason and "not learned" in reason
        assert late.heard == []  # no segment labeled from nothing
        assert _demos(store) == []
        assert apprentice(["skills", "show", "--store", str(store)]) == 0
        assert f"not learned: {path.stem}: {reason}" in capsys.readouterr().out
        # Killed and started again: it knows that one; nothing new, nothing twice.
        with Skills(running, SkillsConfig(store=store)) as again:
            assert poll(lambda: _skipped(caplog, result.demo), HEAR, interval=0.1)
        assert again.heard == [] and len(list((store / "refused").glob("*.json"))) == 1
        assert _demos(store) == []


def test_a_restarted_service_publishes_no_label_twice(
    tmp_path: Path, store: Path, caplog: pytest.LogCaptureFixture
) -> None:
    scenario = resolve("clockwise")
    with stack(scenario, tmp_path / "run") as running:
        with Skills(running, SkillsConfig(store=store)) as first:
            result = drive(running, scenario, threading.Event())
            assert poll(lambda: bool(_demos(store)), HEAR, interval=0.1)
        assert result.summary is not None
        assert sorted({label.index for label in first.heard}) == [
            s.index for s in result.summary.segments
        ]
        # Each label once; one is sent again only as an update (re-clustering renamed it).
        sent = [(label.index, label.behavior, label.name) for label in first.heard]
        assert len(sent) == len(set(sent))
        with Skills(running, SkillsConfig(store=store)) as again:
            assert poll(lambda: _skipped(caplog, result.demo), HEAR, interval=0.1)
            time.sleep(0.5)
        assert again.heard == []
        assert _demos(store) == ["r1-clockwise"]
