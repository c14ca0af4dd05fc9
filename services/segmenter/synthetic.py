"""Seeded synthetic demonstrations with known behavior boundaries, for tests and benchmarks.

A demonstration is a sequence of behaviors. In each behavior every feature is constant
or a ramp (a wall at a steady distance, or one drifting closer), plus Gaussian noise,
or invalid for the whole behavior (no wall in sight); at each boundary the features
jump to new levels or appear/disappear. Short dropouts (a few invalid samples within
a behavior) are noise the fusion has to filter. The true boundary times are the first
sample time of each new behavior.

:func:`make_demo` draws random behaviors; :func:`hallway_demo` scripts a robot leaving
a hallway into a room (the bundled example recording).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from protocol.messages import FeatureFrame, FeatureLogHeader, FeatureSpec

#: A feature during one behavior: normalized (start, end) levels in [0, 1], or None when
#: it holds no valid data.
Levels = tuple[float, float] | None


@dataclass(frozen=True)
class Behavior:
    """One stretch of a scripted demonstration: how long, and each feature's levels."""

    duration: float
    levels: Mapping[str, Levels]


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

    def header(
        self, robot: str = "r1", demo: str | None = "synthetic", name: str = ""
    ) -> FeatureLogHeader:
        """A feature-log header describing this demonstration."""
        return FeatureLogHeader(
            robot=robot, rate=self.rate, features=list(self.specs), demo=demo, name=name
        )


def render(
    behaviors: Sequence[Behavior],
    specs: Sequence[FeatureSpec],
    *,
    seed: int,
    rate: float = 10.0,
    noise: float = 0.003,
    dropouts_per_minute: float = 0.0,
) -> SyntheticDemo:
    """Sample scripted behaviors at ``rate`` Hz with Gaussian ``noise`` (a fraction of
    each feature's range) and random 1..3-sample dropouts."""
    if not behaviors:
        raise ValueError("render needs at least one behavior")
    rng = np.random.default_rng(seed)
    starts = [0]
    for behavior in behaviors:
        starts.append(starts[-1] + max(1, round(behavior.duration * rate)))
    n = starts[-1]
    t = np.arange(n) / rate
    values: dict[str, np.ndarray] = {}
    for spec in specs:
        column = np.empty(n)
        for s, behavior in enumerate(behaviors):
            a, b = starts[s], starts[s + 1]
            levels = behavior.levels.get(spec.name)
            column[a:b] = np.nan if levels is None else np.linspace(*levels, b - a)
        column += rng.normal(0.0, noise, n)
        for _ in range(rng.poisson(dropouts_per_minute * n / rate / 60.0)):
            at = int(rng.integers(1, max(2, n - 3)))
            column[at : at + int(rng.integers(1, 4))] = np.nan
        values[spec.name] = spec.low + column * (spec.high - spec.low)
    return SyntheticDemo(
        specs=tuple(specs),
        rate=rate,
        t=t,
        values=values,
        boundaries=t[np.array(starts[1:-1], dtype=int)],
    )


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
    """A random demonstration of about ``duration`` seconds (seeded, repeatable).

    Behaviors last uniformly ``segment`` seconds; at a boundary each feature's level
    moves by at least ``jump`` (a fraction of its range), within a behavior it drifts
    by up to ``ramp`` with probability 1/2. Each feature is invalid for a whole behavior
    with ``gap_probability`` (never every feature at once, never in the first behavior).
    """
    if not names:
        raise ValueError("make_demo needs at least one feature name")
    if not high > low:
        raise ValueError(f"range high {high} must exceed low {low}")
    rng = np.random.default_rng(seed)
    durations: list[float] = []
    while sum(durations) < duration - segment[0] / 2:
        durations.append(min(float(rng.uniform(*segment)), duration - sum(durations)))
    level = {name: float(rng.uniform(0.1, 0.9)) for name in names}
    grid = np.linspace(0.05, 0.95, 19)
    behaviors = []
    for s, length in enumerate(durations):
        hide = rng.random(len(names)) < gap_probability
        if s == 0:
            hide[:] = False
        elif len(names) > 1 and hide.all():
            hide[rng.integers(len(names))] = False
        levels: dict[str, Levels] = {}
        for name, hidden in zip(names, hide, strict=True):
            if s > 0:  # jump by at least `jump`, staying inside [0.05, 0.95]
                level[name] = float(rng.choice(grid[np.abs(grid - level[name]) >= jump]))
            drift = float(rng.uniform(-ramp, ramp)) if rng.random() < 0.5 else 0.0
            end = min(0.95, max(0.05, level[name] + drift))
            levels[name] = None if hidden else (level[name], end)
            level[name] = end
        behaviors.append(Behavior(duration=length, levels=levels))
    specs = [FeatureSpec(name=name, unit=unit, low=low, high=high) for name in names]
    return render(
        behaviors,
        specs,
        seed=seed,
        rate=rate,
        noise=noise,
        dropouts_per_minute=dropouts_per_minute,
    )


def hallway_demo(seed: int = 2, *, noise: float = 0.0) -> SyntheticDemo:
    """A robot driving out of a hallway into a room, walls left and right in [0, 2.5] m.

    Hallway (both walls at 0.6 m), exit into the room (both walls jump away), the right
    wall lost while the robot closes on the left wall, then a corner where the right wall
    comes back: true boundaries at 20, 45 and 70 s, plus a few short laser dropouts.
    Noise-free by default like the simulator's laser: with noise the paper's threshold
    (the mean of the costs so far) starts at the noise level, so the straight hallway
    itself yields boundaries until the first real change.
    """
    walls = [
        FeatureSpec(name=name, unit="m", low=0.0, high=2.5, description=text)
        for name, text in (
            ("wall.left", "distance to the wall on the robot's left"),
            ("wall.right", "distance to the wall on the robot's right"),
        )
    ]

    def m(start: float, end: float | None = None) -> Levels:
        return (start / 2.5, (start if end is None else end) / 2.5)

    script = [
        Behavior(20.0, {"wall.left": m(0.6), "wall.right": m(0.6)}),
        Behavior(25.0, {"wall.left": m(1.6, 1.5), "wall.right": m(2.1, 2.0)}),
        Behavior(25.0, {"wall.left": m(0.9, 0.8), "wall.right": None}),
        Behavior(20.0, {"wall.left": m(0.5), "wall.right": m(1.2)}),
    ]
    return render(script, walls, seed=seed, noise=noise, dropouts_per_minute=0.5)
