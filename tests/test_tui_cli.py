"""``apprentice console``'s arguments: typed config, clear errors, a helpful --help."""

from __future__ import annotations

import subprocess
import sys

import pytest

from protocol.errors import ApprenticeError
from tui.cli import build_parser, config_from_args


def test_flags_become_a_typed_config() -> None:
    args = build_parser().parse_args(
        ["--robot", "r7", "--refresh", "20", "--connect", "tcp/127.0.0.1:7447", "--no-multicast"]
    )
    config = config_from_args(args)
    assert config.robot == "r7" and config.refresh_hz == 20.0
    assert config.zenoh.connect == ("tcp/127.0.0.1:7447",) and not config.zenoh.multicast


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--robot", "Bad Robot!"], "invalid robot id 'Bad Robot!'"),
        (["--refresh", "0"], "refresh_hz must be within 0.5..60 Hz, got 0.0"),
        (["--command-timeout", "-1"], "must be positive"),
    ],
)
def test_bad_values_say_what_was_expected(argv: list[str], message: str) -> None:
    with pytest.raises(ApprenticeError, match=message):
        config_from_args(build_parser().parse_args(argv))


def test_help_describes_the_console_and_its_defaults() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "services.cli", "console", "--help"],
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    assert "Click the map" in result.stdout and "(default: r1)" in result.stdout
    assert "--connect ENDPOINT" in result.stdout and "--log-file FILE" in result.stdout


def test_a_bad_robot_id_fails_before_any_screen_opens() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "services.cli", "console", "--robot", "NOPE!"],
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
    )
    assert result.returncode == 1
    assert "apprentice console: error: invalid robot id 'NOPE!'" in result.stderr
