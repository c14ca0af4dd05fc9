"""Bounded and quiet: queued waits are capped, and a flood of refusals logs a few lines."""

from __future__ import annotations

import logging
from typing import Any

import pytest
from test_robot_service import robot, send

from protocol.messages import PauseCommand, TakeCommand, WaitCommand
from services.robot.service import MAX_QUEUED_GRIPPER

__all__ = ["robot"]  # the fixture, from the robot service's tests


def test_queued_waits_are_capped_and_refusals_are_throttled(
    robot: Any, caplog: pytest.LogCaptureFixture
) -> None:
    # 3,754 waits were once accepted and queued; a flood of takes logged a line each.
    client, start = robot
    start(world="single-room")
    assert send(client, "pause", PauseCommand(paused=True)).accepted  # nothing drains
    for _ in range(MAX_QUEUED_GRIPPER):
        assert send(client, "wait", WaitCommand(seconds=1.0)).accepted
    over = send(client, "wait", WaitCommand(seconds=1.0))
    assert not over.accepted and over.retryable and "wait queue full" in over.reason
    with caplog.at_level(logging.INFO, logger="apprentice.robot"):
        for _ in range(50):
            assert not send(client, "take", TakeCommand(box="green.9")).accepted
    lines = [r for r in caplog.records if "refused TakeCommand" in r.getMessage()]
    assert 1 <= len(lines) <= 2, [r.getMessage() for r in lines]
