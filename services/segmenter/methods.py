"""The segmentation methods by name: each one's parts, default parameters and summary.

- ``robust`` (the default): level jumps significant against each feature's own noise,
  estimated online (:mod:`services.segmenter.robust`), fused by what lasts
  (:mod:`services.segmenter.evidence`).
- ``paper``: Koenig & Matarić's Algorithm 1 exactly, with the paper's parameters
  (:mod:`services.segmenter.pipeline`, :mod:`services.segmenter.fusion`).
- ``step-floor``: ``paper`` plus one rule, a cost peak must reach the cost of a clean
  step of a tenth of the feature's range (``SegmenterParams.min_step``).

Each method is a builder of a detector and a fusion (:mod:`services.segmenter.parts`);
the core runs whichever :func:`parts_for` gives. Every report shows them side by side.
"""

from __future__ import annotations

from dataclasses import dataclass

from protocol.errors import ApprenticeError
from protocol.messages import METHOD_PARAMS, SegmenterParams, method_label
from services.segmenter.evidence import EvidenceFuser
from services.segmenter.fusion import Fuser
from services.segmenter.parts import Builder, Context, Parts
from services.segmenter.pipeline import PaperDetector, step_cost
from services.segmenter.robust import RobustDetector

#: The step the ``step-floor`` method uses, as a fraction of each feature's range.
STEP_FLOOR = METHOD_PARAMS["step-floor"].min_step


def build_robust(context: Context) -> Parts:
    """The robust method's parts: :class:`RobustDetector` and :class:`EvidenceFuser`."""
    p, specs = context.params, context.specs
    filled: list[list[float]] = [[] for _ in specs]
    detector = RobustDetector(
        specs, p.window, p.significance, p.min_change, context.out, context.runs, filled
    )
    names = [spec.name for spec in specs]
    fusion = EvidenceFuser(
        names,
        p.min_agree,
        p.tolerance,
        p.window,
        p.min_change,
        p.alone,
        context.times,
        filled,
        context.validity,
    )
    return Parts(detector, fusion)


def build_paper(context: Context) -> Parts:
    """Algorithm 1's parts (with ``min_step > 0``, the step floor's)."""
    p, specs = context.params, context.specs
    detector = PaperDetector(
        [spec.name for spec in specs],
        [(spec.low, spec.high) for spec in specs],
        p.window,
        step_cost(p.window, p.min_step),
        context.out,
        list(context.runs),
    )
    return Parts(detector, Fuser(len(specs), p.min_agree, p.tolerance, context.validity))


@dataclass(frozen=True)
class Method:
    """A named method: its default parameters and one line for reports and ``--help``."""

    name: str
    params: SegmenterParams
    summary: str


PAPER = METHOD_PARAMS["paper"]

#: Every method, by the name ``--method`` and the reports use; the first is the default.
METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method(
            "robust",
            METHOD_PARAMS["robust"],
            "level jumps significant against each feature's own noise; a boundary is a "
            "change that lasts past the tolerance, seen by enough features",
        ),
        Method("paper", PAPER, "Koenig & Mataric's Algorithm 1 exactly (running-mean threshold)"),
        Method(
            "step-floor",
            METHOD_PARAMS["step-floor"],
            f"paper + a cost peak must reach a clean {STEP_FLOOR:g}-of-range step's cost",
        ),
    )
}
DEFAULT = "robust"

#: The builder of each ``SegmenterParams.method`` value (``step-floor`` is ``paper``'s
#: parts with a floor: its params say ``method="paper"`` and ``min_step > 0``).
BUILDERS: dict[str, Builder] = {"robust": build_robust, "paper": build_paper}


def parts_for(context: Context) -> Parts:
    """The parts of the method ``context.params`` names."""
    try:
        builder = BUILDERS[context.params.method]
    except KeyError:
        raise ApprenticeError(
            f"no segmentation method {context.params.method!r}: expected one of "
            f"{', '.join(BUILDERS)}"
        ) from None
    return builder(context)


def get(name: str) -> Method:
    """The method called ``name``; an unknown name lists the valid ones."""
    try:
        return METHODS[name]
    except KeyError:
        raise ApprenticeError(
            f"unknown segmentation method {name!r}: expected one of {', '.join(METHODS)}"
        ) from None


def label(params: SegmenterParams) -> str:
    """The name a report gives these parameters (a method's name, marked if changed)."""
    return method_label(params)


def describe(params: SegmenterParams) -> str:
    """The parameters that matter to ``params.method``, for one line of a report."""
    return params.describe()
