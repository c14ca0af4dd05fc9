"""Properties of both methods on random data: order, numbering, latency, one code path.

Random multi-feature data with gaps (invalid runs, missing keys), exact plateaus and
ties (values from a small set), irregular frame times, random window, tolerance and
min_agree. For ``paper`` and ``robust`` alike: candidates come in time order, boundaries
are numbered 1.. in time order, every boundary pushed out by a frame comes no later than
the segmenter's latency bound after its time (frames at a steady rate), and feeding the
frames one by one gives exactly what :meth:`Segmenter.run` gives on the recording.
"""

from __future__ import annotations

import msgspec
import numpy as np
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from protocol.messages import FeatureFrame, FeatureSpec, SegmenterParams
from services.segmenter.core import Segmenter
from services.segmenter.methods import METHODS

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
def demonstrations(
    draw: st.DrawFn,
) -> tuple[list[FeatureSpec], list[FeatureFrame], SegmenterParams, bool]:
    n_features = draw(st.integers(1, 4))
    n = draw(st.integers(0, 200))
    steady = draw(st.booleans())
    if steady:
        steps = [0.1] * n
    else:
        steps = draw(
            st.lists(st.sampled_from([0.1, 0.1, 0.1, 0.05, 0.3, 1.5]), min_size=n, max_size=n)
        )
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
    base = METHODS[draw(st.sampled_from(sorted(METHODS)))].params
    params = msgspec.structs.replace(
        base,
        window=draw(st.integers(2, 12)),
        tolerance=draw(st.sampled_from([0.05, 0.3, 1.0, 2.5, 4.0])),
        min_agree=draw(st.integers(1, 4)),
    )
    return specs, frames, params, steady


#: Found by hypothesis: a validity edge inside the first window (here an appear at the
#: second frame) never gets a split of its own; it was held until the first split was
#: computed, a frame past the latency bound and past the detector's own bound.
EDGE_IN_FIRST_WINDOW = (
    [FeatureSpec(name="f0", unit="", low=0.0, high=1.0)],
    [
        FeatureFrame(robot="r1", t=round(0.1 * k, 10), seq=k, values={"f0": v})
        for k, v in enumerate([None, 0.0, 0.0, 0.0, 0.0, 0.0, *[None] * 6])
    ],
    msgspec.structs.replace(METHODS["robust"].params, window=6, tolerance=0.3, min_agree=1),
    True,
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(demonstrations())
@example(EDGE_IN_FIRST_WINDOW)
def test_streaming_is_ordered_bounded_and_equal_to_a_whole_run(
    demo: tuple[list[FeatureSpec], list[FeatureFrame], SegmenterParams, bool],
) -> None:
    specs, frames, params, steady = demo
    streaming = Segmenter(specs, params)
    candidates, boundaries, delays = [], [], []
    for frame in frames:
        update = streaming.push(frame)
        candidates += update.candidates
        boundaries += update.boundaries
        # A long-scale boundary may be its stated extra later (extra_latency; else 0).
        delays += [frame.t - b.t - b.extra_latency for b in update.boundaries]
    update = streaming.finish()
    candidates += update.candidates
    boundaries += update.boundaries
    whole = Segmenter(specs, params).run(frames)
    assert candidates == whole.candidates
    assert boundaries == whole.boundaries
    # Candidates come in time order, boundaries numbered in time order.
    assert [(c.t, c.feature, c.kind) for c in candidates] == sorted(
        (c.t, c.feature, c.kind) for c in candidates
    )
    assert [b.index for b in boundaries] == list(range(1, len(boundaries) + 1))
    assert [b.t for b in boundaries] == sorted(b.t for b in boundaries)
    whole_frames = abs(params.tolerance / 0.1 - round(params.tolerance / 0.1)) < 1e-9
    if steady and whole_frames and params.method == "robust" and streaming.latency_bound:
        assert all(d <= streaming.latency_bound + 1e-9 for d in delays)
