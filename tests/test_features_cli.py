"""``apprentice features``: its flags, its refusals, and the process on a real bus."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import free_port

from protocol import keys
from protocol.errors import ApprenticeError
from protocol.messages import DemoCommand
from protocol.session import ZenohOptions, open_session, request
from services.features.cli import build_parser, config_from_args
from services.features.service import FeaturesConfig


def config(*argv: str) -> FeaturesConfig:
    return config_from_args(build_parser().parse_args(list(argv)))


def test_flags_become_a_typed_config(tmp_path: Path) -> None:
    c = config("--robot", "r2", "--rate", "5", "--select", "wall.left, object.red.1",
               "--log-dir", str(tmp_path))  # fmt: skip
    assert (c.robot, c.rate, c.select, c.log_dir) == (
        "r2",
        5.0,
        ("wall.left", "object.red.1"),
        tmp_path,
    )
    assert config().select == ()  # every feature of the world


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--rate", "0"], "--rate must be above 0"),
        (["--rate", "20"], "at most 10 Hz"),
        (["--select", "wall.lfet"], "valid names are wall.left"),
        (["--robot", "R 1"], "invalid robot id"),
    ],
)
def test_bad_flags_are_refused_with_what_was_expected(argv: list[str], message: str) -> None:
    with pytest.raises(ApprenticeError, match=message):
        config(*argv)


def test_help_names_every_flag_and_default() -> None:
    text = build_parser().format_help()
    for flag in ("--robot", "--rate", "--select", "--log-dir", "--connect", "--no-multicast"):
        assert flag in text
    assert "default: r1" in text and "default: 10.0" in text and "object.<color>.<n>" in text


def test_process_serves_commands_and_stops_on_sigterm(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    command = [sys.executable, "-m", "services.cli", "features", "--log-dir", str(tmp_path),
               "--listen", endpoint, "--no-multicast"]  # fmt: skip
    process = subprocess.Popen(command, stderr=subprocess.PIPE, text=True)
    try:
        with open_session(ZenohOptions(connect=(endpoint,), multicast=False)) as client:
            deadline = time.monotonic() + 20
            reply = None
            while time.monotonic() < deadline:
                reply = request(
                    client, keys.cmd_key("r1", "demo"), DemoCommand(action="start"), timeout=1.0
                )
                if "no reply" not in reply.reason:
                    break
            assert reply is not None and "waiting for the robot's map" in reply.reason
        process.send_signal(signal.SIGTERM)
        _, stderr = process.communicate(timeout=15)
        assert process.returncode == 0, stderr
        assert "waiting for the robot's map" in stderr
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
