"""``sim/`` knows nothing of the wire: no module under it imports the protocol or the bus.

Checked on the parsed sources (``ast``), so every form counts: ``import protocol.x as y``,
``from protocol import messages``, an import inside a function or under ``TYPE_CHECKING``,
and ``importlib.import_module("protocol.x")`` / ``__import__("protocol")`` with a literal.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SIM = Path(__file__).resolve().parents[1] / "sim"
#: Top-level packages ``sim`` must not import: the wire, the bus and their users.
FORBIDDEN = ("protocol", "zenoh", "msgspec", "services", "tui")


def forbidden_imports(
    source: str, filename: str = "<source>", forbidden: tuple[str, ...] = FORBIDDEN
) -> list[tuple[int, str]]:
    """``(line, module)`` of every import of a ``forbidden`` package in ``source``."""
    found: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(source, filename)):
        modules: list[str] = []
        if isinstance(node, ast.Import):
            modules = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            # A relative import (``from . import x``) stays inside sim; level > 0 only.
            if node.level == 0 and node.module is not None:
                modules = [node.module]
        elif isinstance(node, ast.Call) and node.args:
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            first = node.args[0]
            if name in ("import_module", "__import__") and isinstance(first, ast.Constant):
                modules = [str(first.value)]
        found += [(node.lineno, m) for m in modules if m.split(".")[0] in forbidden]
    return found


def test_no_module_under_sim_imports_the_wire() -> None:
    sources = sorted(SIM.rglob("*.py"))
    assert len(sources) >= 15, f"expected the sim package's modules under {SIM}"
    offences = [
        f"{path.relative_to(SIM.parent)}:{line}: imports {module}"
        for path in sources
        for line, module in forbidden_imports(path.read_text(), str(path))
    ]
    assert not offences, "sim/ must not know the wire:\n" + "\n".join(offences)


@pytest.mark.parametrize(
    "source",
    [
        "import protocol",
        "import protocol.messages as wire",
        "import numpy, zenoh",
        "from protocol import messages",
        "from protocol.errors import ApprenticeError",
        "from services.robot import translate",
        "if TYPE_CHECKING:\n    from protocol.messages import Point",
        "def f():\n    from msgspec import Struct\n    return Struct",
        "import importlib\nm = importlib.import_module('protocol.messages')",
        "m = __import__('tui')",
    ],
)
def test_the_check_catches_every_form_of_import(source: str) -> None:
    assert forbidden_imports(source)


@pytest.mark.parametrize(
    "source",
    [
        "import numpy as np",
        "from sim.types import Point",
        "from . import types",
        "import protocolish",  # a different package that only starts alike
        "x = 'protocol.messages'",
    ],
)
def test_the_check_lets_other_imports_through(source: str) -> None:
    assert forbidden_imports(source) == []
