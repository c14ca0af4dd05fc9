"""Labels where the teacher looks (issue 19): the console and a real ``apprentice watch``.

The REAL robot (max speed), feature, segmenter and skills services run in threads on
their own in-process peers; ``apprentice watch`` runs as a process on the same bus. The
console, at 80x24, is driven as a teacher would (keys only): tick the features, start a
demonstration, type waypoints, stop it; then rename a behavior from the repertoire
dialog. Judged against the skills service's store (the repertoire file it wrote), not
against what the views say of themselves: every segment of the demonstration shows the
behavior the repertoire holds for it, in the console and in watch, and after the rename
the new name, in both.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh
from test_tui_services import ready, run_console, until

from services.skills.repertoire import Repertoire
from tui.app import ApprenticeConsole
from tui.capture import screen_text
from tui.widgets.boundaries import BoundaryLog
from tui.widgets.map import MapView
from tui.widgets.repertoire import RepertoireScreen

robot_service = pytest.importorskip("services.robot.service")
robot_config = pytest.importorskip("services.robot.config")
features_service = pytest.importorskip("services.features.service")
segmenter_service = pytest.importorskip("services.segmenter.service")
skills_service = pytest.importorskip("services.skills.service")

ROOT = Path(__file__).resolve().parents[1]
#: The zigzag's opening in the single room: out of the hallway, east, then north.
ROUTE = ("3.8 1.8", "7.4 1.8", "7.4 6.2")


class Watch:
    """``apprentice watch`` as a process on the test's bus; its stdout lines, as they come."""

    def __init__(self, endpoint: str) -> None:
        env = {**os.environ, "PYTHONPATH": str(ROOT)}
        bus = ["--connect", endpoint, "--no-multicast"]
        self.popen = subprocess.Popen(
            [sys.executable, "-m", "services.watch", "--robot", "r1", *bus],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        self.lines: list[tuple[float, str]] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.popen.stdout is not None
        for line in self.popen.stdout:
            self.lines.append((time.monotonic(), line.rstrip("\n")))

    def text(self) -> list[str]:
        return [line for _, line in self.lines]

    def stop(self) -> str:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
        try:
            _, err = self.popen.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            _, err = self.popen.communicate()
        return err


@pytest.fixture
def stack(
    peers: Callable[[], zenoh.Session], zenoh_endpoint: str, tmp_path: Path
) -> Iterator[tuple[zenoh.Session, Path, Watch]]:
    """Robot, features, segmenter and skills in threads; a watch process; the console's peer."""
    robot, features, segmenter, skills, console = peers(), peers(), peers(), peers(), peers()
    store = tmp_path / "skills"
    stop = threading.Event()
    errors: list[BaseException] = []
    runs: list[tuple[Callable[..., None], zenoh.Session, Any]] = [
        (robot_service.run, robot, robot_config.RobotConfig(world="single-room", max_speed=True)),
        (
            features_service.run,
            features,
            features_service.FeaturesConfig(log_dir=tmp_path, map_retry=0.2),
        ),
        (segmenter_service.run, segmenter, segmenter_service.SegmenterConfig(end_grace=0.5)),
        (skills_service.run, skills, skills_service.SkillsConfig(store=store, map_retry=0.2)),
    ]

    def guarded(target: Callable[..., None], session: zenoh.Session, config: Any) -> None:
        try:
            target(session, config, stop)
        except BaseException as exc:  # surfaced by the fixture, not lost in a thread
            errors.append(exc)

    threads = [threading.Thread(target=guarded, args=run) for run in runs]
    for thread in threads:
        thread.start()
    watch = Watch(zenoh_endpoint)
    try:
        yield console, store, watch
    finally:
        err = watch.stop()
        stop.set()
        for thread in threads:
            thread.join(timeout=20)
        assert not any(t.is_alive() for t in threads), "a service did not stop"
        assert not errors, errors
        assert "Traceback" not in err, err


def stored_names(store: Path, demo: str) -> dict[int, str]:
    """Segment index -> behavior name, as the skills service's repertoire file holds them."""
    repertoire = Repertoire.load(store / "repertoire.json")
    names = {b.id: b.name for b in repertoire.behaviors}
    record = next((d for d in repertoire.data.demos if d.demo == demo), None)
    if record is None:
        return {}
    return {s.index: names[s.behavior] for s in record.segments}


def watch_names(lines: list[str], demo: str) -> dict[int, str]:
    """Segment index -> the name ``watch`` printed last for it (labels, then renames)."""
    names: dict[int, str] = {}
    behaviors: dict[int, str] = {}
    for line in lines:
        words = line.split()
        if len(words) > 4 and words[:2] == ["r1", demo] and words[2] in ("label", "labeled"):
            at = 3 if words[2] == "label" else 4
            index, name = int(words[at]), words[at + 1]
            tag = next(w for w in words if w.startswith("["))  # [b3] or [b3, new]
            names[index], behaviors[index] = name, tag.strip("[],")
        elif len(words) >= 5 and words[:2] == ["r1", "behavior"] and words[3] == "renamed":
            for index, behavior in behaviors.items():
                if behavior == words[2]:
                    names[index] = words[-1]
    return names


async def teach_route(pilot: Any, app: ApprenticeConsole) -> str:
    """Teach :data:`ROUTE` by keys (``t``, ``g x y`` per waypoint, ``t``) and wait for the
    demonstration's summary in the log; returns the demonstration's id."""
    await pilot.press("t")
    demo: str = await until(pilot, lambda: app.recording, "the demonstration to start")
    for where in ROUTE:
        await pilot.press("g", *where, "enter")
    map_view = app.query_one(MapView)

    def driven() -> bool:
        s = map_view.state
        return s is not None and s.pose.y > 5.8 and s.nav == "idle" and not s.tasks_pending

    await until(pilot, driven, "the drive", timeout=90)
    await pilot.press("t")
    log = app.query_one(BoundaryLog)
    await until(pilot, lambda: demo in log.summarised, "the summary", timeout=30)
    return demo


def test_every_segment_is_labeled_in_the_console_and_in_watch_and_a_rename_reaches_both(
    stack: tuple[zenoh.Session, Path, Watch],
) -> None:
    session, store, watch = stack
    timings: dict[str, float] = {}

    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        await ready(pilot, app)
        await until(pilot, lambda: "skills" in app.services, "the skills service")
        assert "skills●" in screen_text(app).splitlines()[0]
        demo = await teach_route(pilot, app)
        log = app.query_one(BoundaryLog)
        truth = await until(pilot, lambda: stored_names(store, demo), "the repertoire file")
        segments = sorted(truth)
        assert segments == list(range(1, len(segments) + 1)) and len(segments) >= 2

        def console_names() -> dict[int, str]:
            return {i: log.labels.get(("r1", demo, i), "") for i in segments}

        await until(pilot, lambda: console_names() == truth, "the console's labels", timeout=15)
        await until(pilot, lambda: watch_names(watch.text(), demo) == truth, "watch's labels")
        # Every boundary line names the segment it closed; the summary the last one.
        lines = [e for e in log.entries if e.startswith("#")]
        assert len(lines) == len(segments) - 1
        for i, line in enumerate(lines, start=1):
            assert line.split()[2] == truth[i], line
        assert f"#{segments[-1]} {truth[segments[-1]]}" in log.entries[-1]
        # The teacher renames the first segment's behavior in the repertoire dialog.
        await pilot.press("b")
        dialog = await until(
            pilot, lambda: isinstance(app.screen, RepertoireScreen) and app.screen, "the dialog"
        )
        behaviors = [b.name for b in dialog.view.behaviors]
        index = behaviors.index(truth[1])
        await pilot.press(*(["down"] * index), "enter")
        await pilot.press("ctrl+a", "ctrl+k", *"taught-first")
        sent = time.monotonic()
        await pilot.press("enter")
        renamed = {i: ("taught-first" if n == truth[1] else n) for i, n in truth.items()}
        await until(pilot, lambda: console_names() == renamed, "the new name in the console")
        timings["console"] = time.monotonic() - sent
        await until(pilot, lambda: watch_names(watch.text(), demo) == renamed, "in watch")
        seen = [t for t, line in watch.lines if "renamed" in line and "taught-first" in line]
        timings["watch"] = seen[0] - sent
        assert stored_names(store, demo) == renamed  # the store holds the teacher's name
        assert sum("renamed" in line for line in watch.text()) == 1  # one line, once
        assert sum(e.startswith("#") for e in log.entries) == len(segments) - 1  # in place

    run_console(session, script)
    print(f"rename shown after: console {timings['console']:.3f} s, watch {timings['watch']:.3f} s")
