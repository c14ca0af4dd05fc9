"""``apprentice robot`` from the command line: help, bad flags, a real process on the bus."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable

import pytest
import zenoh
from conftest import free_port

from protocol import keys
from protocol.errors import ApprenticeError
from protocol.messages import RobotState, decode
from protocol.session import ZenohOptions, open_session
from services.robot import cli


def test_help_describes_the_service_and_shows_defaults(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    for expected in (
        "MuJoCo robot service",
        "single-room,multi-room,pick-and-place",
        "--max-speed",
        "(default: 0.3)",
        "(default: 0.5)",
        "--connect",
    ):
        assert expected in text


def test_bad_flags_are_clear_errors(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        cli.main(["--world", "moon"])
    assert "invalid choice: 'moon'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["--speed", "2", "--max-speed"])
    assert "not allowed with argument" in capsys.readouterr().err
    with pytest.raises(ApprenticeError, match=r"speed must be in \(0, 1000\]"):
        cli.main(["--speed", "-1"])
    with pytest.raises(ApprenticeError, match="cruise must be in"):
        cli.main(["--cruise", "3"])
    with pytest.raises(ApprenticeError, match="invalid robot id"):
        cli.main(["--robot", "Bad Id"])
    # The simulation's own errors (sim knows nothing of ApprenticeError) arrive as the
    # project's, so `apprentice robot` prints them instead of a traceback.
    with pytest.raises(ApprenticeError, match="hallway_lenght"):
        cli.main(["--world-param", "hallway_lenght=3"])
    with pytest.raises(ApprenticeError, match=r"camera miss must be a probability in \[0, 1\)"):
        cli.main(["--camera-miss", "1.5"])


def test_the_command_runs_and_another_process_sees_its_state() -> None:
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    command = [sys.executable, "-m", "services.cli", "robot", "--robot", "cli1"]
    command += ["--listen", endpoint, "--no-multicast", "--log-level", "WARNING"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    process = subprocess.Popen(command, env=env, stderr=subprocess.PIPE, text=True)
    session: zenoh.Session | None = None
    try:
        states: list[RobotState] = []
        deadline = time.monotonic() + 20
        while session is None and time.monotonic() < deadline:
            try:  # the process may not listen yet
                session = open_session(ZenohOptions(connect=(endpoint,), multicast=False))
            except ApprenticeError:
                time.sleep(0.2)
        assert session is not None, "could not connect to the robot process"
        on: Callable[[zenoh.Sample], None] = lambda s: states.append(  # noqa: E731
            decode(s.payload.to_bytes(), RobotState)
        )
        sub = session.declare_subscriber(keys.state_key("cli1"), on)
        while len(states) < 10 and time.monotonic() < deadline:
            assert process.poll() is None, process.stderr.read() if process.stderr else ""
            time.sleep(0.05)
        sub.undeclare()
        assert len(states) >= 10 and states[-1].robot == "cli1"
        assert states[-1].t > states[0].t  # real time runs even when idle
    finally:
        if session is not None:
            session.close()
        process.send_signal(signal.SIGTERM)
        try:
            code = process.wait(timeout=15)
        finally:
            if process.poll() is None:
                process.kill()
    assert code == 0, process.stderr.read() if process.stderr else ""
