"""The layer rules in pyproject.toml hold, and break when a rule is broken.

``lint-imports`` (import-linter) checks the contracts on the real tree; each case below
copies the tree, adds one forbidden import and shows the contract that catches it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("protocol", "services", "sim", "tui")


def lint_imports(root: Path, contract: str | None = None) -> subprocess.CompletedProcess[str]:
    """``lint-imports`` on the tree at ``root`` (its packages first on the path), every
    contract or the one with id ``contract``."""
    tool = shutil.which("lint-imports", path=str(Path(sys.executable).parent))
    if tool is None:
        pytest.fail(
            "lint-imports is not installed: install the test extra, pip install -e '.[test]'"
        )
    env = dict(os.environ, PYTHONPATH=str(root))
    only = ["--contract", contract] if contract else []
    return subprocess.run(
        [tool, "--no-cache", *only], cwd=root, env=env, capture_output=True, text=True, check=False
    )


def test_the_layer_contracts_hold() -> None:
    result = lint_imports(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 broken" in result.stdout


@pytest.fixture(scope="module")
def tree(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the project's packages and pyproject.toml (sources only)."""
    root = tmp_path_factory.mktemp("tree")
    for package in PACKAGES:
        shutil.copytree(
            ROOT / package,
            root / package,
            ignore=shutil.ignore_patterns("*.pyc", "__pycache__", "*.toml", "*.xml", "assets"),
        )
    shutil.copy(ROOT / "pyproject.toml", root / "pyproject.toml")
    return root


@pytest.mark.parametrize(
    ("module", "line", "contract"),
    [
        # The issue's own case: the mirror loading MuJoCo for one constant.
        ("services/mirror/scene.py", "import sim", "sim-door"),
        ("services/demo/cli.py", "from sim.worlds import load", "sim-door"),
        ("sim/robot.py", "import protocol.messages", "sim-alone"),
        ("protocol/keys.py", "import services.logs", "layers"),
        ("services/segmenter/core.py", "import services.watch", "layers"),
        ("services/features/engine.py", "import services.robot", "layers"),
        ("services/demo/cli.py", "from services.robot import translate", "internals-robot"),
        ("services/skills/cli.py", "import services.launch.up", "commands-on-top"),
        ("services/demo/scenario/model.py", "import services.demo.runner.suite", "acyclic"),
        # The three circles the other rooms once had: the contract now covers every room.
        ("services/mirror/viewers.py", "import services.mirror.outputs", "acyclic"),
        ("services/segmenter/shards.py", "import services.segmenter.service", "acyclic"),
        ("services/skills/performing.py", "import services.skills.perform", "acyclic"),
    ],
)
def test_a_forbidden_import_breaks_its_contract(
    tree: Path, module: str, line: str, contract: str
) -> None:
    path = tree / module
    original = path.read_text()
    path.write_text(original + f"\n{line}  # noqa\n")
    try:
        result = lint_imports(tree, contract)
    finally:
        path.write_text(original)
    assert result.returncode != 0, result.stdout
    dotted = module.removesuffix(".py").replace("/", ".")
    # Layer and protected contracts name the module; acyclic ones the sibling package or module.
    siblings = (f".{part} ->" for part in dotted.split(".")[-2:])
    named = dotted in result.stdout or any(sibling in result.stdout for sibling in siblings)
    assert "BROKEN" in result.stdout and named, result.stdout
