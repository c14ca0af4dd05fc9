"""The built-in scenarios by name, loaded from their shipped files on first use."""

from __future__ import annotations

from collections.abc import Iterator, Mapping

from protocol.errors import ApprenticeError
from services.demo.scenario import schema
from services.demo.scenario.model import Scenario
from services.demo.scenario.shipped import PAPER, builtin_path


class _BuiltIns(Mapping[str, Scenario]):
    """The built-in scenarios by name, loaded from their files on first use."""

    def __init__(self) -> None:
        self._loaded: dict[str, Scenario] | None = None

    def _all(self) -> dict[str, Scenario]:
        if self._loaded is None:
            self._loaded = {name: schema.load(builtin_path(name)) for name in PAPER}
        return self._loaded

    def __getitem__(self, name: str) -> Scenario:
        return self._all()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(PAPER)

    def __len__(self) -> int:
        return len(PAPER)


SCENARIOS: Mapping[str, Scenario] = _BuiltIns()


def get(name: str) -> Scenario:
    """The built-in scenario called ``name``; an unknown name lists the valid ones."""
    if name not in PAPER:
        raise ApprenticeError(
            f"unknown scenario {name!r}: expected one of {', '.join(PAPER)} or 'all'"
        )
    return SCENARIOS[name]
