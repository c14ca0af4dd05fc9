"""The robust fusion's long scale: a small lasting level shift the line fits miss is
found, published at most its stated extra latency late; ramps, patterns, noise and
shifts the short scale already judged give nothing (services/segmenter/longscale.py)."""

from __future__ import annotations

import numpy as np
import pytest

from protocol.messages import SegmenterParams
from services.segmenter.core import Segmenter
from services.segmenter.longscale import LONG_SIDE
from tests.test_segmenter_robust import PERIOD, frames, noisy, run, specs

DEFAULT = SegmenterParams()
SIGMA = 0.06  # noisy: the line fits' threshold (5 spreads) is about 0.27 here


def shifted(seed: int, height: float, n: int = 600, at: int = 300) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = noisy(0.4, n, SIGMA, rng)
    x[at:] += height
    return x


def test_a_shift_below_the_line_fits_threshold_is_found_at_the_long_scale() -> None:
    for seed in range(4):
        x = shifted(seed, 0.15)  # 2.5 noise deviations: no line-fit candidate reaches it
        seg = Segmenter(specs("a"), period=PERIOD)
        delays = []
        for frame in frames({"a": x}):
            delays += [(frame.t - b.t, b) for b in seg.push(frame).boundaries]
        assert not seg.finish().boundaries
        ((delay, boundary),) = delays
        assert boundary.t == pytest.approx(30.0, abs=0.5), seed
        extra = LONG_SIDE * DEFAULT.window * PERIOD
        assert boundary.extra_latency == pytest.approx(extra)
        assert seg.latency_bound is not None
        assert 0.0 < delay <= seg.latency_bound + extra + 1e-9


def test_noise_ramps_and_patterns_give_no_long_scale_boundary() -> None:
    rng = np.random.default_rng(7)
    k = np.arange(900)
    series = {
        "noise": noisy(0.5, 900, SIGMA, rng),
        "ramp": 0.2 + 0.6 * k / 900 + rng.normal(0.0, 0.01, 900),
        "sine": 0.5 + 0.2 * np.sin(2 * np.pi * k / 80) + rng.normal(0.0, 0.005, 900),
    }
    for name, x in series.items():
        assert run({"a": x}).boundaries == [], name


def test_the_long_scale_leaves_a_shift_the_line_fits_judged_alone() -> None:
    """0.15 in a quiet feature is a line-fit candidate the clusters drop (one feature of
    several, short of `alone`): the long scale does not overrule them."""
    rng = np.random.default_rng(0)
    small = noisy(0.2, 600, 0.005, rng)
    small[300:] += 0.15
    assert run({"a": small, "b": [None] * 600}).boundaries == []


def test_the_long_scale_speaks_only_where_no_other_feature_could_vote() -> None:
    x = shifted(1, 0.15)
    other = noisy(0.6, 600, 0.005, np.random.default_rng(3))
    assert len(run({"a": x}).boundaries) == 1
    assert run({"a": x, "b": other}).boundaries == []
