"""Named improvement options over the paper's parameters, measured beside them.

The paper thresholds each feature's cost below its *running mean*: a relative rule.
Where a demonstration starts with a long steady stretch (a hallway) the running mean is
the sensor noise alone, so noise wiggles become cost peaks, and with two walls in view
two features' noise peaks always lie within the 4 s tolerance: boundaries from nothing.
The same happens at room corners, where a wall-following robot's side distance bumps
by a few centimetres. The paper's simulated laser was noise-free; ours is not.

``step-floor``: a cost peak must also reach the cost that a clean step of ``min_step``
(a fraction of the feature's declared range, 0.1 here) would produce in one window
(see :func:`services.segmenter.pipeline.step_cost`). Validity edges are unaffected. The
core implements it (``Segmenter(min_step=...)``, ``SegmenterParams.min_step``), so the
live service (``apprentice segmenter --step-floor``) and ``apprentice segment
--step-floor`` run it too, online equal to offline.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from protocol.messages import FeatureFrame, FeatureSpec, SegmenterParams
from services.segmenter.core import Result, Segmenter
from services.segmenter.pipeline import step_cost

#: The step the ``step-floor`` option uses, as a fraction of each feature's range.
STEP_FLOOR = 0.1


@dataclass(frozen=True)
class NamedOption:
    """A named set of segmenter parameters, runnable on a recorded demonstration."""

    name: str
    params: SegmenterParams

    @property
    def description(self) -> str:
        """One line for reports."""
        p = self.params
        return (
            f"paper parameters + cost peaks must reach a {p.min_step:g}-of-range step's "
            f"cost ({step_cost(p.window, p.min_step):.2e})"
        )

    def run(self, specs: Sequence[FeatureSpec], frames: Sequence[FeatureFrame]) -> Result:
        """Segment a whole demonstration with this option."""
        return Segmenter.from_params(list(specs), self.params).run(list(frames))


#: Every named option, by the name reports and ``--help`` use.
NAMED: dict[str, NamedOption] = {
    "step-floor": NamedOption("step-floor", SegmenterParams(min_step=STEP_FLOOR)),
}
