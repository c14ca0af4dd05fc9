"""Named improvement options over the paper's parameters, measured beside them.

The paper thresholds each feature's cost below its *running mean*: a relative rule.
Where a demonstration starts with a long steady stretch (a hallway) the running mean is
the sensor noise alone, so noise wiggles become cost peaks, and with two walls in view
two features' noise peaks always lie within the 4 s tolerance: boundaries from nothing.
The same happens at room corners, where a wall-following robot's side distance bumps
by a few centimetres. The paper's simulated laser was noise-free; ours is not.

``step-floor``: a cost peak must also reach the cost that a clean step of
``min_step`` (a fraction of the feature's declared range, default 0.1) would produce
in one window: ``floor(w/2) * ceil(w/2) / w**2 * min_step**2``. Validity edges are
unaffected. Dropping peaks below an absolute floor after peak detection is the same as
zeroing the thresholded cost below the floor first (a value at or above the floor is a
peak iff both neighbours are lower, which zeroing smaller values cannot change), so
this runs the core and fuses the surviving candidates with the core's own fusion.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from protocol.messages import FeatureFrame, FeatureSpec
from services.segmenter.core import Result, Segmenter
from services.segmenter.fusion import fuse_batch


def step_cost(window: int, step: float) -> float:
    """The window variance of a clean step of ``step`` (normalized units), best split."""
    lo, hi = window // 2, window - window // 2
    return lo * hi / window**2 * step**2


@dataclass(frozen=True)
class StepFloor:
    """The ``step-floor`` option (see the module docstring)."""

    min_step: float = 0.1
    window: int = 5
    tolerance: float = 4.0
    min_agree: int = 2

    @property
    def description(self) -> str:
        """One line for reports."""
        return (
            f"paper parameters + cost peaks must reach a {self.min_step:g}-of-range step's "
            f"cost ({step_cost(self.window, self.min_step):.2e})"
        )

    def run(self, specs: Sequence[FeatureSpec], frames: Sequence[FeatureFrame]) -> Result:
        """Segment a whole demonstration with this option."""
        core = Segmenter(
            list(specs), window=self.window, tolerance=self.tolerance, min_agree=self.min_agree
        )
        result = core.run(list(frames))
        floor = step_cost(self.window, self.min_step)
        kept = [c for c in result.candidates if c.kind != "peak" or c.cost >= floor]
        names = sorted(spec.name for spec in specs)
        row = {name: i for i, name in enumerate(names)}
        times = np.array([f.t for f in frames], dtype=np.float64)
        boundaries = fuse_batch(
            kept,
            np.array([c.t for c in kept], dtype=np.float64),
            np.array([row[c.feature] for c in kept], dtype=np.int64),
            times,
            [_runs([f.values.get(name) is not None for f in frames]) for name in names],
            min_agree=self.min_agree,
            tolerance=self.tolerance,
        )
        return Result(candidates=kept, boundaries=boundaries)


def _runs(valid: list[bool]) -> tuple[np.ndarray, np.ndarray]:
    """(first, last) frame indices of each unbroken run of valid frames."""
    v = np.concatenate(([False], np.array(valid, dtype=bool), [False]))
    change = np.flatnonzero(v[1:] != v[:-1])
    return change[0::2].astype(np.int64), (change[1::2] - 1).astype(np.int64)


#: Every named option, by the name reports use.
NAMED: dict[str, StepFloor] = {"step-floor": StepFloor()}
