"""ClaSS (claspy's streaming ClaSP) under the stated rule: one channel, the merge, thresholds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.demo.evaluation.class_baseline import (
    channel_changes,
    class_times,
    merge,
    split_threshold,
)


def test_one_channel_level_steps_are_found_within_two_seconds() -> None:
    rng = np.random.default_rng(5)
    x = np.concatenate([np.zeros(300), np.full(300, 30.0), np.full(300, 10.0)])
    found = channel_changes(x + rng.normal(0, 1, 900), rate=10.0)
    assert len(found) == 2
    (a, seen_a), (b, seen_b) = found
    assert abs(a - 300) <= 20 and abs(b - 600) <= 20, found
    assert a < seen_a < b < seen_b < 900  # reported after the change, while streaming


def test_noise_alone_and_logs_within_the_warm_up_give_nothing() -> None:
    rng = np.random.default_rng(6)
    assert channel_changes(rng.normal(0, 1, 1500), rate=10.0) == []
    assert channel_changes(np.arange(100.0), rate=10.0) == []  # warm-up is 10 s = 100
    assert channel_changes(np.full(600, 3.0), rate=10.0) == []


def test_channels_are_unioned_and_merged_within_the_tolerance() -> None:
    assert merge([10.0, 3.0, 12.9, 14.0, 30.0]) == [3.0, 10.0, 14.0, 30.0]
    assert merge([]) == []
    rng = np.random.default_rng(8)
    times = np.arange(900) / 10.0
    data = rng.normal(0, 1, (900, 2))
    data[300:, 0] += 30.0
    data[310:, 1] += 30.0  # one second later: the same event
    data[600:, 1] -= 30.0
    found, emitted = class_times(times, data, rate=10.0)
    assert len(found) == 2 and abs(found[0] - 30.0) <= 2.0 and abs(found[1] - 60.0) <= 2.0
    assert found[0] < emitted[0] and found[1] < emitted[1]


def test_split_threshold_is_the_p_of_a_perfect_split_four_seconds_a_side() -> None:
    m = 40
    z = (m * m / 2) / math.sqrt(m * m * (2 * m + 1) / 12)
    assert split_threshold(10.0) == pytest.approx(math.erfc(z / math.sqrt(2)), rel=1e-9)
    assert split_threshold(20.0) < split_threshold(10.0)
