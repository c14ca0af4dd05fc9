"""Performing a saved task from the console (issue 19): start it, watch its progress, stop it.

The same real stack as test_loop_labels.py (robot at max speed, features, segmenter,
skills; a watch process). The teacher teaches the zigzag's opening by keys, a task model
is built from what the skills service stored and saved in its store's ``tasks/``; then
the teacher opens the repertoire (``b``), performs the task, sees its steps in the
status bar, and stops it with ``s``. Judged by the robot's own published pose: it drove
while performing, and after the stop it drives where the teacher sends it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import zenoh
from test_loop_labels import Watch, stack, teach_route  # noqa: F401  (stack: the fixture)
from test_tui_app import message
from test_tui_services import ready, run_console, until
from textual.widgets import OptionList

from services.skills.performing import TASKS
from services.skills.repertoire import Repertoire
from services.skills.task import build_task, save_task
from tui.app import ApprenticeConsole
from tui.widgets.repertoire import RepertoireScreen
from tui.widgets.status import StatusBar


def test_a_saved_task_is_performed_from_the_console_with_its_progress_and_stopped(
    stack: tuple[zenoh.Session, Path, Watch],  # noqa: F811
) -> None:
    session, store, _ = stack

    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        map_view = await ready(pilot, app)
        await until(pilot, lambda: "skills" in app.services, "the skills service")
        await teach_route(pilot, app)
        repertoire = await until(
            pilot,
            lambda: (r := Repertoire.load(store / "repertoire.json")).data.demos and r,
            "the repertoire file",
        )
        task = build_task(repertoire, repertoire.demo_ids(), "zigzag", store)
        save_task(task, store / TASKS / "zigzag.json")
        # Back to the hallway by hand, then perform it from the repertoire dialog.
        await pilot.press("g", *"1.0 1.8 0", "enter")  # facing east, as the teacher began
        home = lambda: (s := map_view.state) and s.pose.x < 2.0 and s.nav == "idle"  # noqa: E731
        await until(pilot, home, "the robot back in the hallway", timeout=60)
        await pilot.press("b")
        dialog = await until(
            pilot, lambda: isinstance(app.screen, RepertoireScreen) and app.screen, "the dialog"
        )
        assert [t.name for t in dialog.view.tasks] == ["zigzag"]
        listing = dialog.query_one(OptionList)
        steps = listing.get_option_index("task:zigzag") - (listing.highlighted or 0)
        await pilot.press(*(["down"] * steps), "enter")
        bar = app.query_one(StatusBar)
        # Its progress in the status bar: the task, the step under way of how many.
        await until(pilot, lambda: bar.performing.startswith("▶ zigzag "), "the performance")
        assert f"/{len(task.steps)}" in bar.performing
        start = map_view.state
        assert start is not None

        def moved() -> bool:
            s = map_view.state
            assert s is not None and start is not None
            return math.hypot(s.pose.x - start.pose.x, s.pose.y - start.pose.y) > 0.2

        await until(pilot, moved, "the robot to drive the task", timeout=60)
        await pilot.press("s")
        await until(pilot, lambda: "stopped after" in message(app), "the stop")
        assert bar.performing == ""

        # The robot is the teacher's again: it takes a waypoint and drives there.
        await pilot.press("g", *"2.5 1.8", "enter")

        def arrived() -> bool:
            s = map_view.state
            return s is not None and abs(s.pose.x - 2.5) < 0.3 and s.nav == "idle"

        await until(pilot, arrived, "the robot to take the teacher's waypoint", timeout=60)

    run_console(session, script)
