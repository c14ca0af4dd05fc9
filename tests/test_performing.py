"""The skills service's perform command, refused with the reason where it cannot run."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import zenoh

from protocol import keys
from protocol.bus import poll
from protocol.messages import PerformCommand
from protocol.session import request
from services.skills.performing import TASKS, saved_tasks, serve


def test_perform_refuses_an_unknown_task_naming_the_saved_ones_and_a_stop_with_none(
    peers: Callable[[], zenoh.Session], tmp_path: Path
) -> None:
    service, teacher = peers(), peers()
    (tmp_path / TASKS).mkdir()
    (tmp_path / TASKS / "broken.json").write_text("{not json")
    performer = serve(service, "r1", tmp_path)
    try:
        key = keys.skills_cmd_key("r1", "perform")
        start = PerformCommand(action="start", task="zigzag")
        # The queryable's declaration reaches the teacher's peer a moment after it is made.
        assert poll(lambda: not request(teacher, key, start, timeout=5).retryable, 10.0)
        reply = request(teacher, key, start, timeout=5)
        assert not reply.accepted
        assert "no task 'zigzag'" in reply.reason and "valid are none yet" in reply.reason
        reply = request(teacher, key, PerformCommand(action="stop"), timeout=5)
        assert not reply.accepted and reply.reason == "no performance is running"
        reply = request(teacher, key, PerformCommand(action="start"), timeout=5)
        assert not reply.accepted and reply.reason == "name the task to perform"
        assert not performer.running
    finally:
        performer.undeclare()
    assert saved_tasks(tmp_path) == []  # a file that is no task model is skipped
