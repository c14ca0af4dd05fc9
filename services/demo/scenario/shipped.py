"""The scenario files that ship in the package: the paper's four and the suite."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

#: The package folder of the shipped scenario files (``paper/`` and ``suite/``).
FILES = "files"
#: The package that holds :data:`FILES`.
PACKAGE = "services.demo.scenario"

#: The paper's four, in report order (files in ``files/paper``).
PAPER = ("clockwise", "zigzag", "multi-room", "pick-and-place")


def builtin_path(name: str) -> Path:
    """The shipped file of the built-in scenario ``name`` (``files/paper``)."""
    root = resources.files(PACKAGE).joinpath(FILES, "paper", f"{name}.toml")
    return Path(str(root))


def suite_paths() -> list[Path]:
    """Every shipped suite scenario file, sorted by name (``files/suite``)."""
    root = Path(str(resources.files(PACKAGE).joinpath(FILES, "suite")))
    return sorted(root.glob("*.toml"))
