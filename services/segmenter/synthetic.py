"""Seeded synthetic demonstrations with known behavior boundaries, for tests and benchmarks.

A demonstration is a sequence of behaviors of random duration. In each behavior every
feature is constant or a ramp (a wall at a steady distance, or one drifting closer),
plus Gaussian noise; at each boundary every feature jumps to a new level, and a feature
may be invalid for a whole behavior (no wall in sight), so it appears or disappears at
the boundary. Short dropouts (a few invalid samples mid-behavior) are noise the fusion
has to filter. The true boundary times are the first sample time of each new behavior.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from protocol.messages import FeatureFrame, FeatureLogHeader, FeatureSpec


@dataclass(frozen=True)
class SyntheticDemo:
    """A generated demonstration: frame times, one value column per feature (NaN =
    invalid), the feature specs, and the true boundary times."""

    specs: tuple[FeatureSpec, ...]
    rate: float
    t: np.ndarray
    values: dict[str, np.ndarray]
    boundaries: np.ndarray

    def frames(self, robot: str = "r1", demo: str | None = "synthetic") -> Iterator[FeatureFrame]:
        """The demonstration as feature frames (``None`` where a value is invalid)."""
        names = [spec.name for spec in self.specs]
        columns = [self.values[name].tolist() for name in names]
        for seq, t in enumerate(self.t.tolist()):
            row = {
                name: (None if v != v else v)  # NaN -> None
                for name, v in zip(names, (column[seq] for column in columns), strict=True)
            }
            yield FeatureFrame(robot=robot, t=t, seq=seq, values=row, demo=demo)

    def header(self, robot: str = "r1", demo: str | None = "synthetic") -> FeatureLogHeader:
        """A feature-log header describing this demonstration."""
        return FeatureLogHeader(robot=robot, rate=self.rate, features=list(self.specs), demo=demo)


def make_demo(
    seed: int,
    *,
    names: Sequence[str] = ("f0", "f1"),
    low: float = 0.0,
    high: float = 1.0,
    unit: str = "",
    duration: float = 120.0,
    rate: float = 10.0,
    segment: tuple[float, float] = (8.0, 20.0),
    jump: float = 0.2,
    noise: float = 0.003,
    ramp: float = 0.3,
    gap_probability: float = 0.1,
    dropouts_per_minute: float = 0.5,
) -> SyntheticDemo:
    """Generate a demonstration of ``duration`` seconds at ``rate`` Hz (seeded, repeatable).

    Behaviors last uniformly ``segment`` seconds; at a boundary each feature's level
    moves by at least ``jump`` (a fraction of its range), within a behavior it drifts
    by up to ``ramp`` with probability 1/2; ``noise`` is the Gaussian noise's standard
    deviation (fraction of the range). Each feature is invalid for a whole behavior with
    ``gap_probability`` (never all features at once), and has short 1..3-sample
    dropouts at ``dropouts_per_minute``.
    """
    if not names:
        raise ValueError("make_demo needs at least one feature name")
    if not high > low:
        raise ValueError(f"range high {high} must exceed low {low}")
    rng = np.random.default_rng(seed)
    n = int(round(duration * rate))
    t = np.arange(n) / rate
    # Behavior starts (sample indices), the first at 0.
    starts = [0]
    while True:
        nxt = starts[-1] + int(round(rng.uniform(*segment) * rate))
        if nxt >= n - int(segment[0] * rate / 2):
            break
        starts.append(nxt)
    edges = [*starts, n]
    f_count = len(names)
    span = high - low
    values: dict[str, np.ndarray] = {}
    columns = np.empty((f_count, n))
    hidden = np.zeros((f_count, len(starts)), dtype=bool)
    for s in range(len(starts)):
        hide = rng.random(f_count) < gap_probability
        if s > 0 and f_count > 1 and hide.all():
            hide[rng.integers(f_count)] = False
        hidden[:, s] = hide if s > 0 else False  # every feature valid at the start
    for f in range(f_count):
        level = rng.uniform(0.1, 0.9)
        for s in range(len(starts)):
            a, b = edges[s], edges[s + 1]
            if s > 0:  # jump by at least `jump`, staying inside (0.05, 0.95)
                options = [x for x in np.linspace(0.05, 0.95, 19) if abs(x - level) >= jump]
                level = float(rng.choice(options))
            drift = rng.uniform(-ramp, ramp) if rng.random() < 0.5 else 0.0
            end = min(0.95, max(0.05, level + drift))
            columns[f, a:b] = np.linspace(level, end, b - a)
            level = end
        columns[f] += rng.normal(0.0, noise, n)
        for s in range(len(starts)):
            if hidden[f, s]:
                columns[f, edges[s] : edges[s + 1]] = np.nan
        for _ in range(rng.poisson(dropouts_per_minute * duration / 60.0)):
            at = int(rng.integers(1, n - 3))
            columns[f, at : at + int(rng.integers(1, 4))] = np.nan
        values[names[f]] = low + columns[f] * span
    specs = tuple(FeatureSpec(name=name, unit=unit, low=low, high=high) for name in names)
    return SyntheticDemo(
        specs=specs, rate=rate, t=t, values=values, boundaries=t[np.array(starts[1:], dtype=int)]
    )
