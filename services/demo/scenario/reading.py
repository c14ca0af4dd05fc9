"""Reading a scenario file: its TOML table, merged over the file it names as ``base``."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from protocol.errors import ApprenticeError
from services.demo.scenario.shipped import PAPER, builtin_path


class ScenarioError(ApprenticeError):
    """A scenario file that cannot be read or does not fit the schema."""


def _read(path: Path) -> dict[str, Any]:
    try:
        with path.open("rb") as handle:
            return tomllib.load(handle)
    except FileNotFoundError:
        raise ScenarioError(f"scenario file {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"scenario {path.name}: not valid TOML: {exc}") from None


def read_merged(path: Path, seen: tuple[Path, ...] = ()) -> dict[str, Any]:
    """The file's table, merged over its ``base`` (recursively); ``name`` is never inherited."""
    raw = _read(path)
    base = raw.pop("base", None)
    if base is None:
        return raw
    if not isinstance(base, str):
        raise ScenarioError(
            f"scenario {path.name}: base: expected a built-in name or a file path, got {base!r}"
        )
    base_path = builtin_path(base) if base in PAPER else (path.parent / base)
    if base_path.resolve() in seen or base_path.resolve() == path.resolve():
        raise ScenarioError(f"scenario {path.name}: base: {base!r} includes itself")
    if not base_path.exists():
        raise ScenarioError(
            f"scenario {path.name}: base: {base!r} is neither a built-in "
            f"({', '.join(PAPER)}) nor a file next to this one"
        )
    parent = read_merged(base_path, (*seen, path.resolve()))
    parent.pop("name", None)
    return _merge(parent, raw)


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base``: tables merge key by key, anything else is replaced."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out
