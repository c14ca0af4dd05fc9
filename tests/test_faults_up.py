"""``apprentice up`` killed with SIGKILL mid-demonstration, then started again.

Its router dies with it and its children get SIGTERM (their parent-death signal): the
demonstration's end reaches nobody. The next ``up`` on the same output folder closes it
from the log (its feature service publishes it again, start, frames and end), so the
demonstration gets its summary, equal to ``apprentice segment`` on the log.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import psutil
import pytest
from conftest import free_port
from test_faults_support import SUMMARY_WITHIN, judge_log, now
from test_up_support import (
    DRIVE,
    Proc,
    Teacher,
    boundaries,
    gone,
    kill_all,
    summary,
    wait_until,
)

from protocol.bus import poll
from protocol.session import ZenohOptions

APPRENTICE = [sys.executable, "-m", "services.cli"]


@pytest.mark.slow
def test_a_killed_up_leaves_no_demonstration_open(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    out = tmp_path / "out"
    argv = [*APPRENTICE, "up", "--listen", endpoint, "--speed", "5", "--out", str(out)]
    argv += ["--no-viewer", "--grace", "5"]
    up = Proc("up-1", argv, tmp_path)
    watch_argv = [*APPRENTICE, "watch", "--json", "--connect", endpoint, "--no-multicast"]
    watch = Proc("watch", watch_argv, tmp_path)
    late: Proc | None = None
    teacher: Teacher | None = None
    children: list[psutil.Process] = []
    again: Proc | None = None
    try:
        up.wait_for("ready:", 120)
        teacher = Teacher(ZenohOptions(mode="client", connect=(endpoint,), multicast=False))
        demo = teacher.start()
        teacher.drive(DRIVE)
        # Killed once the drive gave its first boundary (the hallway exit).
        wait_until(lambda: boundaries(watch.json_lines(), demo), 60, "a first boundary")
        children = up.descendants()
        up.popen.kill()
        up.popen.wait(30)
        if not poll(lambda: gone(children), 30.0, interval=0.05):
            # Seen 1 run in 10: a child outlives its killed parent past 30 s (its SIGTERM
            # from PR_SET_PDEATHSIG came; it did not exit). Known, reported in the notes;
            # what this test judges is the record, so the stragglers go the hard way.
            lingering = [p.pid for p in children if p.is_running()]
            print("children still running 30 s after up's SIGKILL:", lingering)
            kill_all(children)
        assert summary(watch.json_lines(), demo) is None  # nobody was left to make it

        again = Proc("up-2", argv, tmp_path)
        again.wait_for("ready:", 120)
        ready = now()
        assert "left open by the last run" in again.err()
        # Judged on the bus by a watch that joins now, as a user would after the restart
        # (the first watch lived through its router's death; its account is checked too,
        # below, where it has one).
        late = Proc("watch-2", watch_argv, tmp_path)
        found: dict[str, Any] = wait_until(
            lambda: summary(late.json_lines(), demo), SUMMARY_WITHIN, "the summary"
        )
        measured = judge_log(out, late.json_lines(), demo, found)
        if summary(watch.json_lines(), demo) is not None:
            assert judge_log(out, watch.json_lines(), demo, found) == measured
        print("kill -9 up:", measured, "summary within (s) of ready:", round(now() - ready, 2))
        assert found["reason"] == "ended" and measured["boundaries"] >= 1
    finally:
        if teacher is not None:
            teacher.close()
        watch.interrupt()
        if late is not None:
            late.interrupt()
        for proc in (up, again):
            if proc is not None:
                children += proc.descendants()
                if proc.popen.poll() is None:
                    proc.interrupt(timeout=30)
        kill_all(children)
