"""The ``apprentice`` command: one subcommand per process or tool.

Each subcommand lives in its own module exposing ``main(argv) -> int``; the module is
imported only when its subcommand runs, so ``apprentice segment`` never loads MuJoCo.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Sequence

from protocol.cli_flags import version
from protocol.errors import ApprenticeError
from services.commands import SUBCOMMANDS


def usage() -> str:
    """The top-level help text."""
    width = max(len(name) for name in SUBCOMMANDS)
    lines = [
        "usage: apprentice <command> [options]",
        "",
        "Teach a simulated robot by demonstration and segment it into behaviors, online.",
        "",
        "commands:",
        *(f"  {name:<{width}}  {text}" for name, (_, text) in SUBCOMMANDS.items()),
        "",
        "Run 'apprentice <command> --help' for a command's options.",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Dispatch to a subcommand; errors we expect are printed, not traced back."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args and args[0] == "--version":
        print(f"apprentice {version()}")
        return 0
    if not args or args[0] in {"-h", "--help", "help"}:
        print(usage())
        return 0 if args else 2
    name, rest = args[0], args[1:]
    if name not in SUBCOMMANDS:
        print(
            f"apprentice: unknown command {name!r}; expected one of {', '.join(SUBCOMMANDS)}",
            file=sys.stderr,
        )
        return 2
    module = importlib.import_module(SUBCOMMANDS[name][0])
    try:
        return int(module.main(rest) or 0)
    except ApprenticeError as exc:
        print(f"apprentice {name}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # `apprentice watch --json | head`: the reader left, so do we
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no flush error
        return 141


if __name__ == "__main__":
    raise SystemExit(main())
