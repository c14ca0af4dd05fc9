"""Every baseline in the registry on seeded synthetic logs, the bundled example, bad input."""

from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np
import pytest

from protocol.featurelog import read_log
from protocol.messages import FeatureFrame, FeatureSpec
from services.demo.evaluation import baselines, class_baseline
from services.demo.evaluation.baselines import (
    BASELINES,
    RULE,
    noise_level,
    pelt,
    penalty,
    run_all,
    sample_rate,
    signal,
    window,
)
from services.demo.evaluation.score import score

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "hallway.features.jsonl"
SPECS = [FeatureSpec("wall.left", "m", 0.0, 2.5), FeatureSpec("wall.right", "m", 0.0, 2.5)]


def frames_of(columns: dict[str, list[float | None]], rate: float = 10.0) -> list[FeatureFrame]:
    """Frames at ``rate`` Hz from one value column per feature."""
    n = len(next(iter(columns.values())))
    return [
        FeatureFrame(
            robot="r1",
            t=round(i / rate, 6),
            seq=i,
            values={name: column[i] for name, column in columns.items()},
            demo="d",
        )
        for i in range(n)
    ]


def synthetic(seed: int = 3) -> tuple[list[FeatureSpec], list[FeatureFrame], list[float]]:
    """Two wall features, piecewise constant with noise, one going null for a stretch."""
    rng = np.random.default_rng(seed)
    levels = [(0.5, 0.6), (1.5, 0.6), (None, 1.8), (0.8, 1.0)]
    left: list[float | None] = []
    right: list[float | None] = []
    for lv, rv in levels:
        for _ in range(150):
            left.append(None if lv is None else lv + rng.normal(0, 0.01))
            right.append(rv + rng.normal(0, 0.01))
    return SPECS, frames_of({"wall.left": left, "wall.right": right}), [15.0, 30.0, 45.0]


def four_feature_steps(seed: int) -> tuple[list[FeatureSpec], list[FeatureFrame], list[float]]:
    """Four features, 60 s at 10 Hz; at 20 s two of them step, at 40 s the other two."""
    rng = np.random.default_rng(seed)
    specs = [FeatureSpec(f"f{i}", "m", 0.0, 2.5) for i in range(4)]
    t = np.arange(600)
    base = rng.uniform(0.5, 2.0, 4)
    steps = [(200, 0), (200, 1), (400, 2), (400, 3)]
    columns: dict[str, list[float | None]] = {}
    for i in range(4):
        at = next(s for s, j in steps if j == i)
        x = base[i] + np.where(t >= at, 0.3 if base[i] < 1.2 else -0.3, 0.0)
        columns[f"f{i}"] = [float(v) for v in x + rng.normal(0, 0.01, 600)]
    return specs, frames_of(columns), [20.0, 40.0]


def test_signal_rule_nulls_become_far_end_and_channels_are_noise_scaled() -> None:
    specs, frames, _ = synthetic()
    times, data = signal(specs, frames)
    assert data.shape == (600, 2) and times[1] == 0.1
    assert not np.isnan(data).any()
    # In the null stretch wall.left reads the far end (1.0) divided by its noise level.
    left = np.array([f.values["wall.left"] is None for f in frames])
    assert np.allclose(data[left, 0], data[left, 0][0])
    assert noise_level(np.zeros(50)) == 1e-3
    assert sample_rate(frames) == pytest.approx(10.0)
    assert sample_rate(frames[:1]) == baselines.DEFAULT_RATE


def test_registry_names_rules_and_report_order() -> None:
    assert list(BASELINES) == ["ruptures pelt", "ruptures window", "ClaSS", "BOCPD"]
    for name, b in BASELINES.items():
        assert b.name == name and b.description
        assert b.rule and "\n" not in b.rule and f"{name}: {b.rule}" in RULE
    assert RULE.startswith(baselines.SIGNAL_RULE)


@pytest.mark.parametrize("key", list(BASELINES))
def test_each_baseline_finds_the_synthetic_steps(key: str) -> None:
    specs, frames, truth = synthetic()
    result = BASELINES[key].run(specs, frames)
    assert result.available
    s = score(truth, result.times, margin=2.0)
    assert s.f1 == 1.0, (key, result.times)


@pytest.mark.parametrize("key", list(BASELINES))
@pytest.mark.parametrize("seed", [0, 1])
def test_each_baseline_finds_steps_of_some_features_among_four(key: str, seed: int) -> None:
    specs, frames, truth = four_feature_steps(seed)
    result = BASELINES[key].run(specs, frames)
    assert score(truth, result.times, margin=2.0).recall == 1.0, (key, result.times)


@pytest.mark.parametrize("key", list(BASELINES))
def test_each_baseline_runs_on_the_bundled_example_and_sees_the_hallway_exit(key: str) -> None:
    log = read_log(EXAMPLE)
    frames = list(log.frames)
    result = BASELINES[key].run(list(log.header.features), frames)
    assert result.times == sorted(result.times)
    assert all(frames[0].t <= t <= frames[-1].t for t in result.times)
    # The example's first true boundary is the hallway exit at 20 s.
    assert any(abs(t - 20.0) <= 2.0 for t in result.times), (key, result.times)


@pytest.mark.parametrize("key", list(BASELINES))
def test_empty_short_and_all_null_logs_give_no_boundaries_and_say_why(key: str) -> None:
    specs, frames, _ = synthetic()
    baseline = BASELINES[key]
    for n in (0, 1, 3):
        result = baseline.run(specs, frames[:n])
        assert result.times == [] and result.note, (key, n, result)
    nulls = frames_of({"wall.left": [None] * 400, "wall.right": [None] * 400})
    assert baseline.run(specs, nulls).times == []
    assert baseline.run([], frames).times == []


def test_pelt_and_window_keep_their_penalty_and_short_log_rules() -> None:
    specs, frames, _ = synthetic()
    for result in (pelt(specs, frames), window(specs, frames, rate=10.0)):
        assert result.penalty == penalty(600, 2)
        assert result.note == f"pen {penalty(600, 2):.1f}"
    assert pelt(specs, frames[:6]).times == []
    assert window(specs, frames[:30], 10.0).times == []
    assert window(specs, frames).times == window(specs, frames, 10.0).times


def test_run_all_gives_every_baseline_in_order() -> None:
    specs, frames, _ = synthetic()
    assert [r.name for r in run_all(specs, frames)] == ["pelt", "window", "class", "bocpd"]


@pytest.mark.parametrize("key", list(BASELINES))
def test_emitted_times_say_when_each_boundary_was_known(key: str) -> None:
    specs, frames, _ = synthetic()
    result = BASELINES[key].run(specs, frames)
    assert len(result.emitted) == len(result.times)
    if result.name in ("pelt", "window"):  # offline: once the whole log is in
        assert set(result.emitted) == {frames[-1].t}
    else:  # streaming: after the change, before the log ends
        assert all(
            t <= e <= frames[-1].t for t, e in zip(result.times, result.emitted, strict=True)
        )
    if result.name == "bocpd":  # confirmed MIN_SIZE - 1 samples after the MAP drop
        assert all(
            e - t >= (baselines.MIN_SIZE - 1) * 0.1 - 1e-9
            for t, e in zip(result.times, result.emitted, strict=True)
        )


def test_without_claspy_class_is_left_out_and_the_rule_says_so(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(class_baseline, "available", lambda: False)
    specs, frames, _ = synthetic()
    result = baselines.class_(specs, frames)
    assert not result.available and result.times == []
    assert result.note == "not installed (pip install 'apprentice-teach[bench]')"
    reloaded = importlib.reload(baselines)
    try:
        assert list(reloaded.BASELINES) == ["ruptures pelt", "ruptures window", "BOCPD"]
        assert "ClaSS: not installed (pip install 'apprentice-teach[bench]')" in reloaded.RULE
    finally:
        monkeypatch.undo()
        importlib.reload(baselines)
