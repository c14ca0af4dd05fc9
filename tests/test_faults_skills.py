"""The skills service learns an interrupted demonstration from its final summary only.

Real processes (:mod:`test_faults_support`'s stack plus ``apprentice skills serve``):
the feature service is killed mid-demonstration, so the segmenter publishes a
provisional summary (reason ``interrupted``); the skills service must not learn from it
or mark the demonstration done while the final one may come. The feature service is
restarted, closes the demonstration from its log, and the final summary follows: the
demonstration is learned once, with the final summary's segments, which are held to
``apprentice segment`` on the log. (An interrupted demonstration that never resumes is
learned or refused after ``RESUME_WAIT``: tests/test_skills_labeler_resume.py.)
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from typing import Any

import pytest
from test_faults_stack import current_demo, frames_of, interrupted
from test_faults_support import APPRENTICE, SUMMARY_WITHIN, Stack, judge, now, wait_summary
from test_up_support import Proc, wait_until

from services.skills.labeler import COVER_WAIT
from services.skills.repertoire import Repertoire

pytestmark = pytest.mark.slow


@pytest.fixture
def stack(tmp_path: Any) -> Iterator[Stack]:
    running = Stack(tmp_path, tmp_path / "out")
    try:
        running.up()
        yield running
    finally:
        running.down()


def start_skills(stack: Stack) -> Proc:
    argv = [*APPRENTICE, "skills", "--log-level", "INFO", "serve", "--robot", "r1"]
    argv += ["--store", str(stack.out / "skills"), "--mode", "client"]
    argv += ["--connect", stack.endpoint, "--no-multicast"]
    skills = stack.procs["skills"] = Proc("skills", argv, stack.folder)
    skills.wait_for("skills service for robot r1", 60, stream="err")
    return skills


def learned(skills: Proc, demo: str) -> list[str]:
    """What the skills service logged it learned (or refused) of ``demo``."""
    pattern = re.compile(rf"r1: (learned r1-{demo}\b.*|refused {demo}\b.*)")
    return [m.group(1) for m in pattern.finditer(skills.err())]


def test_an_interrupted_demonstration_is_learned_from_its_final_summary(stack: Stack) -> None:
    skills = start_skills(stack)
    teacher = stack.teacher
    assert teacher is not None
    demo = teacher.start()
    teacher.drive()
    frames_of(stack, demo, 10)
    assert current_demo(stack) == demo
    stack.kill("features")
    wait_until(lambda: interrupted(stack, demo), SUMMARY_WITHIN + 10, "the interrupted summary")
    # The provisional summary is in: the labeler would learn within COVER_WAIT of it (the
    # robot's track covers it). Nothing may be learned or refused while the feature
    # service is away and the demonstration may still resume.
    deadline = now() + COVER_WAIT + 2.0
    while now() < deadline:
        assert learned(skills, demo) == [], skills.err()[-3000:]
        time.sleep(0.2)  # a bounded watch for what must not happen, not a wait for readiness
    stack.start("features")  # closes the demonstration from its log: the final summary
    final = wait_summary(stack, demo, 90)
    assert final["reason"] == "ended"
    judge(stack, demo, final)  # the final summary is the log's offline result
    wait_until(lambda: learned(skills, demo), 60, f"the skills service to learn {demo}")
    said = learned(skills, demo)
    assert len(said) == 1 and said[0].startswith("learned"), said
    records = Repertoire.load(stack.out / "skills" / "repertoire.json").data.demos
    (record,) = [d for d in records if d.demo == demo]
    spans = [(s.index, round(s.t_start, 6), round(s.t_end, 6)) for s in record.segments]
    assert spans == [
        (s["index"], round(s["t_start"], 6), round(s["t_end"], 6)) for s in final["segments"]
    ]
    # Each segment's live label (the last one per index) spans the final segment.
    labels: dict[int, dict[str, Any]] = {}
    for e in stack.events():
        if e.get("type") == "segment-label" and e.get("demo") == demo:
            labels[e["index"]] = e
    for s in final["segments"]:
        if s["index"] in labels:
            assert labels[s["index"]]["t_end"] == pytest.approx(s["t_end"], abs=1e-6)
    assert labels, "no label was published"
