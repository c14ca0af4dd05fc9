"""Scoring boundaries against ground truth: hand-worked cases."""

from __future__ import annotations

import pytest

from protocol.errors import ApprenticeError
from services.demo.evaluation.score import match, score


def test_perfect_and_within_margin() -> None:
    s = score([10.0, 20.0, 30.0], [10.5, 19.0, 31.9], margin=2.0)
    assert (s.precision, s.recall, s.f1) == (1.0, 1.0, 1.0)
    assert s.false_positives == [] and s.missed == []


def test_outside_margin_is_a_miss_and_a_false_positive() -> None:
    s = score([10.0, 20.0], [10.0, 22.5], margin=2.0)
    assert s.precision == 0.5 and s.recall == 0.5 and s.f1 == 0.5
    assert s.false_positives == [22.5] and s.missed == [20.0]


def test_one_to_one_two_found_near_one_truth() -> None:
    # Two detections of one event: only one may count.
    s = score([10.0], [9.5, 10.5], margin=2.0)
    assert s.precision == 0.5 and s.recall == 1.0
    assert s.f1 == pytest.approx(2 * 0.5 * 1.0 / 1.5)


def test_matching_is_maximum_not_nearest_first() -> None:
    # Nearest-first would pair 11.0 with truth 12 and leave truth 10 unmatched (10 vs 12.9
    # is too far); the maximum matching pairs 10-11 and 12-12.9.
    pairs = match([10.0, 12.0], [11.0, 12.9], margin=2.0)
    assert pairs == [(10.0, 11.0), (12.0, 12.9)]


def test_margin_is_inclusive() -> None:
    assert score([10.0], [12.0], margin=2.0).f1 == 1.0
    assert score([10.0], [12.01], margin=2.0).f1 == 0.0


def test_empty_conventions() -> None:
    assert score([], []).f1 == 1.0
    none_found = score([5.0], [])
    assert (none_found.precision, none_found.recall, none_found.f1) == (1.0, 0.0, 0.0)
    none_true = score([], [5.0])
    assert (none_true.precision, none_true.recall, none_true.f1) == (0.0, 1.0, 0.0)


def test_negative_margin_is_refused() -> None:
    with pytest.raises(ApprenticeError, match="margin"):
        score([1.0], [1.0], margin=-1.0)


def test_a_boundary_at_a_dont_care_is_neither_hit_nor_false_positive() -> None:
    # Truth at 10; a corner (don't-care) at 30; found at 10.5 (hit), 30.8 (at the corner),
    # and 50 (a false positive).
    s = score([10.0], [10.5, 30.8, 50.0], margin=2.0, dont_care=[30.0])
    assert s.ignored == [30.8] and s.found == 2
    assert s.false_positives == [50.0] and s.precision == 0.5 and s.recall == 1.0
    # Outside the margin of the don't-care it is a false positive again.
    far = score([10.0], [10.5, 32.5], margin=2.0, dont_care=[30.0])
    assert far.ignored == [] and far.false_positives == [32.5]
    # Only a don't-care found: nothing claimed, nothing missed of what was not there.
    assert score([], [30.1], margin=2.0, dont_care=[30.0]).f1 == 1.0


def test_a_boundary_near_both_goes_to_the_true_boundary_first() -> None:
    # The true change at 20 and a don't-care at 21 share one found boundary: it is a hit,
    # and a second found there is excluded, not a false positive.
    s = score([20.0], [20.5, 21.2], margin=2.0, dont_care=[21.0])
    assert s.matched == [(20.0, 20.5)] and s.ignored == [21.2]
    assert (s.precision, s.recall, s.f1) == (1.0, 1.0, 1.0)
