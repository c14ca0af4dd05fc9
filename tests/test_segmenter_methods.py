"""Methods are parts behind one interface: a registry builds them, reports name them.

The core drives whatever detector and fusion :func:`services.segmenter.methods.parts_for`
gives; a :class:`protocol.messages.DemoSummary` carries the label of the method it ran
with, so a reader needs no segmenter code to name it.
"""

from __future__ import annotations

import typing

import msgspec
import pytest

from protocol.errors import ApprenticeError
from protocol.messages import (
    METHOD_PARAMS,
    DemoSummary,
    FeatureSpec,
    MethodName,
    SegmenterParams,
)
from services.segmenter import methods
from services.segmenter.core import Segmenter
from services.segmenter.fusion import ValidityIndex
from services.segmenter.parts import Context
from services.segmenter.pipeline import PaperDetector
from services.segmenter.robust import RobustDetector


def _context(params: SegmenterParams) -> Context:
    specs = [FeatureSpec(name="a", unit="", low=0.0, high=1.0)]
    runs: list[tuple[list[int], list[int]]] = [([], [])]
    times: list[float] = []
    return Context(specs, params, [], runs, times, ValidityIndex(times, runs))


def test_every_method_name_on_the_wire_has_a_builder() -> None:
    assert set(methods.BUILDERS) == set(typing.get_args(MethodName))
    assert set(methods.METHODS) == set(METHOD_PARAMS)


@pytest.mark.parametrize(
    ("name", "detector"),
    [("robust", RobustDetector), ("paper", PaperDetector), ("step-floor", PaperDetector)],
)
def test_the_registry_builds_each_methods_parts(name: str, detector: type) -> None:
    parts = methods.parts_for(_context(methods.get(name).params))
    assert isinstance(parts.detector, detector)
    assert parts.detector.lazy is (name == "robust")


def test_an_unknown_method_is_refused_with_the_valid_names() -> None:
    with pytest.raises(ApprenticeError, match="robust, paper, step-floor"):
        methods.get("best")


@pytest.mark.parametrize("name", ["robust", "paper", "step-floor"])
def test_a_summary_carries_its_methods_label(name: str) -> None:
    params = methods.get(name).params
    summary = DemoSummary(
        robot="r1", demo="d", t_start=0.0, t_end=1.0, boundaries=[], segments=[], params=params
    )
    assert summary.method == name == methods.label(params)
    # A summary from an older peer (no label on the wire) gets it on decoding.
    fields = msgspec.to_builtins(summary)
    del fields["method"]
    assert msgspec.convert(fields, DemoSummary).method == name


def test_changed_parameters_are_marked_custom() -> None:
    params = msgspec.structs.replace(METHOD_PARAMS["robust"], window=12)
    assert DemoSummary(
        robot="r1", demo="d", t_start=0.0, t_end=1.0, boundaries=[], segments=[], params=params
    ).method == ("robust (custom)")
    assert Segmenter([FeatureSpec(name="a", unit="", low=0.0, high=1.0)], params).window == 12
