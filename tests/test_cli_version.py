"""``--version`` on every ``apprentice`` command and every subcommand, one help style."""

from __future__ import annotations

import argparse
import importlib

import pytest

from protocol import cli_flags
from services import cli
from services.commands import SUBCOMMANDS


def _subcommands(name: str) -> list[list[str]]:
    """``[name]`` and ``[name, sub]`` for each subcommand the command's parser declares."""
    module = importlib.import_module(SUBCOMMANDS[name][0])
    build = getattr(module, "build_parser", None)
    found = [[name]]
    if build is None:  # a command without a parser builder: its main parses
        return found
    parser = build()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            found += [[name, sub] for sub in action.choices]
    return found


def _every_command() -> list[list[str]]:
    return [argv for name in SUBCOMMANDS for argv in _subcommands(name)]


@pytest.mark.parametrize("argv", _every_command(), ids=" ".join)
def test_every_command_and_subcommand_prints_the_version(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as stopped:
        cli.main([*argv, "--version"])
    assert stopped.value.code == 0
    assert capsys.readouterr().out.strip() == f"apprentice {cli_flags.version()}"


def test_the_subcommands_are_found() -> None:
    commands = {" ".join(argv) for argv in _every_command()}
    assert {"skills teach", "skills serve", "security credentials", "demo", "up"} <= commands


def test_the_dispatcher_prints_the_version() -> None:
    assert cli.main(["--version"]) == 0


@pytest.mark.parametrize("name", list(SUBCOMMANDS))
def test_every_command_builds_its_help_with_the_one_formatter(name: str) -> None:
    module = importlib.import_module(SUBCOMMANDS[name][0])
    build = getattr(module, "build_parser", None)
    if build is None:
        pytest.skip(f"{name} builds its parser inside main")
    assert build().formatter_class is cli_flags.HelpFormatter
