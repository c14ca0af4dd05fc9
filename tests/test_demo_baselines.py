"""The ruptures baselines on a small seeded synthetic feature log."""

from __future__ import annotations

import numpy as np

from protocol.messages import FeatureFrame, FeatureSpec
from services.demo.baselines import noise_level, pelt, penalty, run_all, signal, window
from services.demo.score import score


def synthetic(seed: int = 3) -> tuple[list[FeatureSpec], list[FeatureFrame], list[float]]:
    """Two wall features, piecewise constant with noise, one going null for a stretch."""
    rng = np.random.default_rng(seed)
    specs = [FeatureSpec("wall.left", "m", 0.0, 2.5), FeatureSpec("wall.right", "m", 0.0, 2.5)]
    levels = [(0.5, 0.6), (1.5, 0.6), (None, 1.8), (0.8, 1.0)]
    frames = []
    seq = 0
    for left, right in levels:
        for _ in range(150):
            t = round(seq * 0.1, 6)
            values: dict[str, float | None] = {
                "wall.left": None if left is None else left + rng.normal(0, 0.01),
                "wall.right": right + rng.normal(0, 0.01),
            }
            frames.append(FeatureFrame(robot="r1", t=t, seq=seq, values=values, demo="d"))
            seq += 1
    return specs, frames, [15.0, 30.0, 45.0]


def test_signal_rule_nulls_become_far_end_and_channels_are_noise_scaled() -> None:
    specs, frames, _ = synthetic()
    times, data = signal(specs, frames)
    assert data.shape == (600, 2) and times[1] == 0.1
    assert not np.isnan(data).any()
    # In the null stretch wall.left reads the far end (1.0) divided by its noise level.
    left = np.array([f.values["wall.left"] is None for f in frames])
    assert np.allclose(data[left, 0], data[left, 0][0])
    assert noise_level(np.zeros(50)) == 1e-3


def test_pelt_and_window_find_the_three_steps() -> None:
    specs, frames, truth = synthetic()
    for result in (pelt(specs, frames), window(specs, frames, rate=10.0)):
        s = score(truth, result.times, margin=2.0)
        assert s.recall == 1.0, (result.name, result.times)
        assert result.penalty == penalty(600, 2)


def test_run_all_names_and_short_logs() -> None:
    specs, frames, _ = synthetic()
    assert [r.name for r in run_all(specs, frames, 10.0)] == ["pelt", "window"]
    assert pelt(specs, frames[:6]).times == []
    assert window(specs, frames[:30], 10.0).times == []
