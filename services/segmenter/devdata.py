"""Seeded development data beyond level shifts: pattern changes, small shifts in slow
signals, and a change only one of several features shows.

Each generator returns a :class:`services.segmenter.synthetic.SyntheticDemo` at 10 Hz
with its true boundary times (the first sample of each new segment). Values are
normalized (declared range ``[0, 1]``). Segment lengths, shapes, sizes and noise are drawn
from the seed; nothing is tuned to any method. ``benchmarks/devdata.py`` scores every
method and the streaming baselines on them.

- :func:`pattern_demo`: one feature whose segments share their mean and spread but not
  their shape: a sine of one period or another, a square or triangle wave, white noise
  or a slow AR(1) wander (the kind of change the TSSB series hold).
- :func:`drift_demo`: one slow feature (a steady level plus a slow sine wander of a
  few noise deviations) with small lasting shifts, 4 to 8 noise deviations.
- :func:`one_of_several_demo`: four features; at each boundary exactly one of them
  steps (0.08 to 0.3 of the range) and the others hold, noisy.
"""

from __future__ import annotations

import numpy as np

from protocol.messages import FeatureSpec
from services.segmenter.synthetic import SyntheticDemo

RATE = 10.0


def _specs(*names: str) -> tuple[FeatureSpec, ...]:
    return tuple(FeatureSpec(name=name, unit="", low=0.0, high=1.0) for name in names)


def _lengths(rng: np.random.Generator, total: float, shortest: float, longest: float) -> list[int]:
    """Segment lengths in samples, each ``shortest..longest`` seconds, about ``total``."""
    lengths: list[int] = []
    while sum(lengths) < total * RATE:
        lengths.append(int(rng.uniform(shortest, longest) * RATE))
    return lengths


def _demo(
    specs: tuple[FeatureSpec, ...], columns: dict[str, np.ndarray], lengths: list[int]
) -> SyntheticDemo:
    n = sum(lengths)
    boundaries = np.cumsum(lengths)[:-1] / RATE
    return SyntheticDemo(
        specs=specs,
        rate=RATE,
        t=np.arange(n) / RATE,
        values={k: np.clip(v, 0.0, 1.0) for k, v in columns.items()},
        boundaries=boundaries,
    )


def _pattern(kind: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` samples of pattern ``kind``, mean 0 and standard deviation about 1."""
    k = np.arange(n)
    period = RATE * rng.uniform(0.8, 1.2)
    phase = rng.uniform(0, 2 * np.pi)
    if kind == 0:  # a sine of about 1 s
        return np.sqrt(2) * np.sin(2 * np.pi * k / period + phase)
    if kind == 1:  # a sine of about 3 s
        return np.sqrt(2) * np.sin(2 * np.pi * k / (3 * period) + phase)
    if kind == 2:  # a square wave of about 2 s
        return np.sign(np.sin(2 * np.pi * k / (2 * period) + phase) + 1e-9)
    if kind == 3:  # a triangle wave of about 2 s
        saw = (k / (2 * period) + phase / (2 * np.pi)) % 1.0
        return np.sqrt(3) * (4 * np.abs(saw - 0.5) - 1)
    if kind == 4:  # white noise
        return rng.normal(0.0, 1.0, n)
    x = np.empty(n)  # a slow AR(1) wander, coefficient 0.95
    x[0] = rng.normal()
    for i in range(1, n):
        x[i] = 0.95 * x[i - 1] + rng.normal(0.0, np.sqrt(1 - 0.95**2))
    return x


def pattern_demo(seed: int, total: float = 400.0) -> SyntheticDemo:
    """One feature changing only its pattern, segments 20-50 s (see the module)."""
    rng = np.random.default_rng(seed)
    lengths = _lengths(rng, total, 20.0, 50.0)
    kinds: list[int] = []
    for _ in lengths:
        kinds.append(int(rng.choice([k for k in range(6) if not kinds or k != kinds[-1]])))
    amplitude = rng.uniform(0.08, 0.15)
    x = np.concatenate([_pattern(k, n, rng) for k, n in zip(kinds, lengths, strict=True)])
    x = 0.5 + amplitude * x + rng.normal(0.0, 0.005, len(x))
    return _demo(_specs("value"), {"value": x}, lengths)


def drift_demo(seed: int, total: float = 600.0) -> SyntheticDemo:
    """One slow feature with small lasting shifts, segments 30-80 s (see the module)."""
    rng = np.random.default_rng(seed)
    lengths = _lengths(rng, total, 30.0, 80.0)
    noise = rng.uniform(0.005, 0.02)
    level, parts = rng.uniform(0.3, 0.7), []
    for n in lengths:
        parts.append(np.full(n, level))
        level += rng.choice([-1, 1]) * rng.uniform(4, 8) * noise
        level = float(np.clip(level, 0.15, 0.85))
    n_all = sum(lengths)
    k = np.arange(n_all)
    wander = 1.5 * noise * np.sin(2 * np.pi * k / (RATE * rng.uniform(60, 120)))
    x = np.concatenate(parts) + wander + rng.normal(0.0, noise, n_all)
    return _demo(_specs("value"), {"value": x}, lengths)


def one_of_several_demo(seed: int, total: float = 400.0) -> SyntheticDemo:
    """Four features; at each boundary one of them steps (see the module)."""
    rng = np.random.default_rng(seed)
    names = ("f0", "f1", "f2", "f3")
    lengths = _lengths(rng, total, 10.0, 30.0)
    levels = rng.uniform(0.2, 0.8, len(names))
    noise = rng.uniform(0.003, 0.02, len(names))
    columns: dict[str, list[np.ndarray]] = {name: [] for name in names}
    for n in lengths:
        for f, name in enumerate(names):
            columns[name].append(levels[f] + rng.normal(0.0, noise[f], n))
        f = int(rng.integers(len(names)))
        step = rng.uniform(0.08, 0.3)
        levels[f] += step if levels[f] + step <= 0.95 else -step
    return _demo(_specs(*names), {k: np.concatenate(v) for k, v in columns.items()}, lengths)


GENERATORS = {
    "pattern": pattern_demo,
    "drift": drift_demo,
    "one-of-several": one_of_several_demo,
}
