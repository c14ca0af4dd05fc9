"""The robust detector gives the same result however its frames are split into blocks.

:class:`services.segmenter.robust.RobustDetector` works on blocks of frames (numpy); the
core processes a block when a candidate in it could be due. Every rule is stated per
sample at fixed indices, so processing after every frame, at random frames, or once at
the end must give identical candidates, filled values and valid runs.
"""

from __future__ import annotations

import numpy as np
import pytest

from protocol.messages import FeatureSpec
from services.segmenter.pipeline import RawCandidate
from services.segmenter.robust import RobustDetector

NAMES = ("a", "b", "c")


def _columns(seed: int, n: int) -> list[list[float | None]]:
    """Steps, ramps and noise with dropouts (1-8 samples) and long gaps, per feature."""
    rng = np.random.default_rng(seed)
    columns: list[list[float | None]] = []
    for _ in NAMES:
        level = np.repeat(rng.uniform(0.1, 0.9, n // 40 + 1), 40)[:n]
        x = level + rng.normal(0.0, rng.choice([0.0, 0.002, 0.02]), n)
        column: list[float | None] = [float(v) for v in x]
        for _gap in range(n // 60):
            start, length = int(rng.integers(0, n)), int(rng.integers(1, 9))
            for k in range(start, min(n, start + length)):
                column[k] = None
        if rng.random() < 0.5:
            start = int(rng.integers(0, n // 2))
            for k in range(start, start + n // 5):
                column[k] = float("nan") if k % 2 else None
        columns.append(column)
    return columns


def _run(
    columns: list[list[float | None]], cuts: set[int]
) -> tuple[list[RawCandidate], list[list[float]], list[tuple[list[int], list[int]]]]:
    specs = [FeatureSpec(name=name, unit="", low=0.0, high=1.0) for name in NAMES]
    out: list[RawCandidate] = []
    runs: list[tuple[list[int], list[int]]] = [([], []) for _ in NAMES]
    filled: list[list[float]] = [[] for _ in NAMES]
    detector = RobustDetector(specs, 10, 5.0, 0.05, out, runs, filled)
    for i in range(len(columns[0])):
        detector.push({name: column[i] for name, column in zip(NAMES, columns, strict=True)})
        if i in cuts:
            detector.process()
    detector.finish()
    return sorted(out), filled, runs


@pytest.mark.parametrize("seed", range(6))
def test_any_split_into_blocks_gives_the_same_result(seed: int) -> None:
    n = 1500
    columns = _columns(seed, n)
    every = _run(columns, set(range(n)))
    rng = np.random.default_rng(100 + seed)
    assert any(c[2] == "peak" for c in every[0]) and any(c[2] != "peak" for c in every[0])
    for cuts in (set(), set(rng.integers(0, n, 30).tolist()), set(range(0, n, 7))):
        assert _run(columns, cuts) == every
