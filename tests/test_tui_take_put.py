"""Take and put from the console, against the REAL robot service (pick-and-place, max speed).

Driven only as a teacher would at 80x24: a click on a box, the ``p`` key and a box's name,
the ``k`` key for a close by hand.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Iterator
from functools import partial
from typing import Any

import pytest
import zenoh
from test_tui_app import message, run_app
from test_tui_app import until as _until
from textual.widgets import Static

from services.robot.config import RobotConfig
from services.robot.service import run
from tui.app import ApprenticeConsole
from tui.capture import screen_text
from tui.config import ConsoleConfig
from tui.widgets.map import MapView

#: The console with its own default command timeout, driven at 80x24.
run_console = partial(run_app, command_timeout=ConsoleConfig().command_timeout)
#: Real services take longer than the scripted peer: a longer default wait.
until = partial(_until, timeout=60.0)


@pytest.fixture
def console_session(peers: Callable[[], zenoh.Session]) -> Iterator[zenoh.Session]:
    """The robot service in a thread on its own peer; yields the console's peer."""
    robot, console = peers(), peers()
    stop = threading.Event()
    config = RobotConfig(world="pick-and-place", max_speed=True)
    thread = threading.Thread(target=run, args=(robot, config, stop))
    thread.start()
    try:
        yield console
    finally:
        stop.set()
        thread.join(timeout=20)
        assert not thread.is_alive(), "the robot service did not stop"


def holding(app: ApprenticeConsole) -> str | None:
    state = app.query_one(MapView).state
    return state.gripper.holding if state is not None else None


def test_take_by_click_and_put_by_name_beside_the_other_box_of_its_colour(
    console_session: zenoh.Session,
) -> None:
    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        map_view = app.query_one(MapView)
        await until(pilot, lambda: map_view.frame and map_view.state, "map and state")
        frame = map_view.frame
        assert frame is not None
        rows = screen_text(app).splitlines()
        col, row = frame.cell(2.0, 5.6)  # blue-2, drawn with its tag
        assert rows[row + 2][col + 1 : col + 4] == "■B2"  # the status line, the border
        await pilot.click(MapView, offset=(col + 2, row + 1))  # on the tag
        await until(pilot, lambda: "take object.blue.2" in message(app), "the take")
        await until(pilot, lambda: "take object.blue.2: done" in message(app), "the grasp")
        assert holding(app) == "blue-2"
        assert "object.blue.2" in screen_text(app)  # the gripper panel says what it holds
        await pilot.press("p")
        dialog = screen_text(app)
        assert "Put object.blue.2 beside which box?" in dialog
        await pilot.press(*"blue.1", "enter")
        await until(pilot, lambda: "done, put down" in message(app), "the put")
        assert holding(app) is None

        def beside() -> bool:  # the map fetched after the put (not the one before it)
            world = map_view.world
            if world is None or len(world.objects) != 4:
                return False
            boxes = {b.object_id: (b.x, b.y) for b in world.objects}
            return math.dist(boxes["blue-2"], boxes["blue-1"]) < 0.5

        await until(pilot, beside, "the map to show blue-2 beside its partner")

    run_console(console_session, script)


def test_a_close_on_nothing_and_a_bad_name_say_so(console_session: zenoh.Session) -> None:
    async def script(pilot: Any, app: ApprenticeConsole) -> None:
        await until(pilot, lambda: app.query_one(MapView).state, "the robot")
        await pilot.press("k")
        await until(pilot, lambda: "failed" in message(app), "the close's answer")
        assert "gripper close failed: the gripper closed on nothing" in message(app)
        await pilot.press("p", *"green.9", "enter")
        assert "expected one of object.red.1" in screen_text(app)  # the dialog stays open
        await pilot.press("escape")
        await pilot.press("?")
        help_text = str(app.screen.query_one(Static).render())  # all of it, scrolled or not
        words = " ".join(help_text.split())  # wrapped at word boundaries for the width
        assert "driven backwards" in words and "take it" in words
        rows = screen_text(app).splitlines()
        assert len(rows) == 24 and all(len(row) <= 80 for row in rows)
        assert "Boxes" in screen_text(app)

    run_console(console_session, script)
