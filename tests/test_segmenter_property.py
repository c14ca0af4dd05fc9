"""Property: streaming (push every frame, then finish) equals batch, exactly.

Random multi-feature data with gaps (invalid runs, missing keys), exact plateaus and
ties (values from a small set), irregular frame times, random window, tolerance and
min_agree. Candidates and boundaries must be equal: same floats, same order.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol.messages import FeatureFrame, FeatureSpec
from services.segmenter.core import Segmenter

LEVELS = (0.0, 0.25, 0.5, 1.0, 1.7, -0.3)

# One stretch of a feature's sequence: (kind, length, seed).
stretch = st.tuples(
    st.sampled_from(["gap", "missing", "level", "levels", "noise", "ramp"]),
    st.integers(1, 25),
    st.integers(0, 2**16),
)


def render(stretches: list[tuple[str, int, int]], n: int) -> list[float | str | None]:
    """A feature's n values: a float, None (null) or "missing" (key left out)."""
    out: list[float | str | None] = []
    for kind, length, seed in stretches:
        rng = np.random.default_rng(seed)
        if kind == "gap":
            out += [None] * length
        elif kind == "missing":
            out += ["missing"] * length
        elif kind == "level":
            out += [LEVELS[seed % len(LEVELS)]] * length
        elif kind == "levels":  # exact repeats make exact cost plateaus
            out += [LEVELS[k] for k in rng.integers(0, len(LEVELS), length)]
        elif kind == "noise":
            out += (rng.normal(0.5, 0.2, length)).tolist()
        else:
            out += np.linspace(rng.uniform(-0.2, 1.2), rng.uniform(-0.2, 1.2), length).tolist()
    return (out + [None] * n)[:n]


@st.composite
def demonstrations(draw: st.DrawFn) -> tuple[list[FeatureSpec], list[FeatureFrame], dict]:
    n_features = draw(st.integers(1, 4))
    n = draw(st.integers(0, 160))
    steps = draw(st.lists(st.sampled_from([0.1, 0.1, 0.1, 0.05, 0.3, 1.5]), min_size=n, max_size=n))
    start = draw(st.sampled_from([0.0, 2.0]))
    times = (start + np.cumsum([0.0, *steps[1:]])).tolist() if n else []
    names = [f"f{k}" for k in range(n_features)]
    specs = [FeatureSpec(name=name, unit="", low=0.0, high=1.0) for name in names]
    columns = {name: render(draw(st.lists(stretch, min_size=1, max_size=12)), n) for name in names}
    frames = []
    for k, t in enumerate(times):
        values: dict[str, float | None] = {}
        for name in names:
            v = columns[name][k]
            if v != "missing":
                values[name] = v  # type: ignore[assignment]
        frames.append(FeatureFrame(robot="r1", t=t, seq=k, values=values))
    params = {
        "window": draw(st.integers(2, 8)),
        "tolerance": draw(st.sampled_from([0.05, 0.3, 1.0, 2.5, 4.0])),
        "min_agree": draw(st.integers(1, 4)),
        "min_step": draw(st.sampled_from([0.0, 0.0, 0.02, 0.1, 0.5])),
    }
    return specs, frames, params


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(demonstrations())
def test_streaming_equals_batch_exactly(
    demo: tuple[list[FeatureSpec], list[FeatureFrame], dict],
) -> None:
    specs, frames, params = demo
    streaming = Segmenter(specs, **params)
    candidates, boundaries = [], []
    for frame in frames:
        update = streaming.push(frame)
        candidates += update.candidates
        boundaries += update.boundaries
    update = streaming.finish()
    candidates += update.candidates
    boundaries += update.boundaries
    batch = Segmenter(specs, **params).run(frames)
    assert candidates == batch.candidates
    assert boundaries == batch.boundaries
    # Same floats, not merely equal ones (== would let -0.0 and 0.0 pass).
    assert [(c.t.hex(), c.cost.hex()) for c in candidates] == [
        (c.t.hex(), c.cost.hex()) for c in batch.candidates
    ]
    assert [(b.t.hex(), b.score.hex()) for b in boundaries] == [
        (b.t.hex(), b.score.hex()) for b in batch.boundaries
    ]
    # Streaming emits in time order.
    assert [(c.t, c.feature, c.kind) for c in candidates] == sorted(
        (c.t, c.feature, c.kind) for c in candidates
    )
    assert [b.index for b in boundaries] == list(range(1, len(boundaries) + 1))
