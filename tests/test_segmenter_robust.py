"""The robust method's rules, one test each, on small hand-made or seeded sequences.

Every rule stated in the docstrings of :mod:`services.segmenter.robust` (the per-feature
detector) and :mod:`services.segmenter.evidence` (its fusion) is checked here through
the public streaming interface, ``Segmenter(specs, params).run(frames)`` (push per
frame, then finish), at 10 Hz, with features declared on ``[0, 1]`` so values are
already normalized, and the default parameters (``SegmenterParams()``; the sizes below
assume significance 5 sd, min-change 0.05, alone 0.25 and a tolerance above 1.5 s).

Where the code does not (yet) do what a docstring states, the test asserts the stated
rule and is marked ``xfail(strict=True)`` with the reason: it fails today, and turns
into an error the moment the code is fixed, so the marker has to be removed then.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence

import numpy as np
import numpy.typing as npt
import pytest

from protocol.messages import FeatureFrame, FeatureSpec, SegmenterParams
from services.segmenter.core import CandidatePoint, Result, Segmenter
from services.segmenter.methods import METHODS
from services.segmenter.robust import NOISE_FLOOR, NOISE_MEMORY, jump_sd, longest_dropout_of
from services.segmenter.synthetic import make_demo

RATE = 10.0
PERIOD = 1.0 / RATE
DEFAULT = SegmenterParams()
Column = Sequence[float | None] | npt.NDArray[np.float64]


def specs(*names: str) -> list[FeatureSpec]:
    """Features declared on [0, 1]: a value is its own normalized value."""
    return [FeatureSpec(name=name, unit="", low=0.0, high=1.0) for name in names]


def frames(columns: Mapping[str, Column]) -> Iterator[FeatureFrame]:
    """10 Hz frames from t = 0 of equally long columns (None or NaN: invalid)."""
    n = len(next(iter(columns.values())))
    for i in range(n):
        values: dict[str, float | None] = {}
        for name, column in columns.items():
            v = column[i]
            values[name] = None if v is None or v != v else float(v)
        yield FeatureFrame(robot="r1", t=i * PERIOD, seq=i, values=values)


def run(columns: Mapping[str, Column], params: SegmenterParams | None = None) -> Result:
    """Segment the columns with ``params`` (default: the default method, robust)."""
    return Segmenter(specs(*columns), params, period=PERIOD).run(frames(columns))


def noisy(level: float, n: int, sd: float, rng: np.random.Generator) -> npt.NDArray[np.float64]:
    """``n`` samples of a constant ``level`` plus Gaussian noise of ``sd``."""
    return level + rng.normal(0.0, sd, n)


def peaks(result: Result, feature: str | None = None) -> list[CandidatePoint]:
    """The peak candidates of ``result`` (of one feature if given)."""
    return [
        c
        for c in result.candidates
        if c.kind == "peak" and (feature is None or c.feature == feature)
    ]


def near(points: Sequence[CandidatePoint], t: float, within: float = 0.5) -> list[CandidatePoint]:
    """The candidates within ``within`` seconds of ``t``."""
    return [c for c in points if abs(c.t - t) <= within]


# --- the detector: noise, the jump statistic, candidates -------------------------------------


def test_the_method_tested_is_the_default() -> None:
    assert DEFAULT.method == "robust" and METHODS["robust"].params == DEFAULT
    assert next(iter(METHODS)) == "robust"


def _line_at(xs: npt.NDArray[np.float64], at: float) -> npt.NDArray[np.float64]:
    """Each row's least-squares line (samples at 0 .. w-1) evaluated at ``at``."""
    w = xs.shape[1]
    k = np.arange(w, dtype=float)
    k_mean = (w - 1) / 2.0
    slope = ((k - k_mean) * xs).sum(axis=1) / (w * (w * w - 1) / 12.0)
    return np.asarray(xs.mean(axis=1) + slope * (at - k_mean))


def test_jump_sd_is_the_statistics_standard_deviation_under_white_noise() -> None:
    """``sd(D)`` for unit white noise, by simulation, matches the closed form."""
    rng = np.random.default_rng(7)
    for w in (5, 10, 20):
        x = rng.normal(0.0, 1.0, (40_000, 2 * w))
        d = _line_at(x[:, w:], -0.5) - _line_at(x[:, :w], w - 0.5)
        assert np.std(d) == pytest.approx(jump_sd(w), rel=0.02), w


def test_noise_comes_from_first_differences_so_level_jumps_do_not_inflate_it() -> None:
    """Six level jumps of 0.5 in the last minute (each level held 10 s) leave the estimate
    at the true noise (0.01): a later step of 0.1 is still 10 noise deviations. A standard
    deviation of the same differences would put the threshold above 0.1 and miss it."""
    for seed in range(3):
        rng = np.random.default_rng(seed)
        x = noisy(0.3, 1200, 0.01, rng)
        for k in range(3):  # up at 30, 50, 70 s; down at 40, 60, 80 s
            x[300 + 200 * k : 400 + 200 * k] += 0.5
        x[900:] += 0.1  # the step at 90 s
        window = x[900 - NOISE_MEMORY : 900]
        naive_sigma = float(np.std(np.diff(window))) / math.sqrt(2.0)
        naive_threshold = DEFAULT.significance * naive_sigma * jump_sd(DEFAULT.window)
        assert naive_threshold > 0.1, "the data does not tell a robust estimate from a naive one"
        result = run({"a": x})
        assert len(result.boundaries) == 7, [b.t for b in result.boundaries]
        found = near(peaks(result), 90.0, within=0.15)
        assert found, f"seed {seed}: the 0.1 step after the jumps was not a candidate"
        assert found[0].cost == pytest.approx(0.1, abs=0.03)


def test_the_same_step_under_real_noise_of_that_size_is_not_significant() -> None:
    """The counterpart: noise of 0.06 (threshold 5 * 0.06 * sd(D) = 0.27) hides a 0.1 step;
    with significance 0 the step is a candidate again, so it is that rule that drops it."""
    for seed in range(3):
        rng = np.random.default_rng(100 + seed)
        x = noisy(0.3, 1200, 0.06, rng)
        x[900:] += 0.1
        assert peaks(run({"a": x})) == [], f"seed {seed}"
        loose = SegmenterParams(significance=0.0)
        assert near(peaks(run({"a": x}, loose)), 90.0), f"seed {seed}: step not seen at all"


def test_a_clean_step_is_a_candidate_at_the_step_with_its_height_as_cost() -> None:
    for sd in (0.0, 0.005):
        rng = np.random.default_rng(1)
        x = noisy(0.4, 600, sd, rng)
        x[300:] += 0.3  # first sample of the new level at t = 30.0
        result = run({"a": x})
        strongest = max(peaks(result), key=lambda c: c.cost)
        assert strongest.t == pytest.approx(30.0)
        assert strongest.cost == pytest.approx(0.3, abs=1e-9 if sd == 0 else 0.02)
        assert [b.t for b in result.boundaries] == pytest.approx([30.0]), sd


@pytest.mark.xfail(
    strict=True,
    reason="robust.py drops a weaker peak within a window *after* a stronger one, but the "
    "side lobe *before* a clean step (-0.7 s, a third of its height) is emitted first and "
    "stays: the step is two candidates, not one",
)
def test_a_clean_step_is_exactly_one_candidate() -> None:
    x = np.full(600, 0.4)
    x[300:] += 0.3
    assert [(c.t, c.kind) for c in run({"a": x}).candidates] == [(pytest.approx(30.0), "peak")]


def test_a_linear_ramp_gives_no_peak_candidate() -> None:
    """A ramp continues across every split (D = 0), also where it starts and ends (kinks)."""
    for seed in range(3):
        rng = np.random.default_rng(seed)
        ramp = np.linspace(0.1, 0.9, 600) + rng.normal(0.0, 0.005, 600)
        kinked = np.concatenate(
            [np.full(200, 0.2), np.linspace(0.2, 0.8, 300), np.full(100, 0.8)]
        ) + rng.normal(0.0, 0.005, 600)
        for name, x in (("ramp", ramp), ("level-ramp-level", kinked)):
            result = run({"a": x})
            assert peaks(result) == [] and result.boundaries == [], (name, seed)


def test_a_step_below_min_change_is_no_candidate() -> None:
    """Noise-free (so only the noise floor, 1e-3, stands in for sigma): a 0.04 step is
    below min-change 0.05; a 0.06 step is above it and is a candidate."""
    for height, expected in ((0.04, 0), (0.06, 1)):
        x = np.full(600, 0.4)
        x[300:] += height
        result = run({"a": x})
        assert len(near(peaks(result), 30.0)) >= expected
        if not expected:
            assert result.candidates == [] and result.boundaries == []


def test_noise_never_drops_below_the_floor() -> None:
    """Noise-free data has sigma = NOISE_FLOOR: with min-change off, a step just under
    ``significance * NOISE_FLOOR * sd(D)`` is none and one just over it is a candidate."""
    threshold = DEFAULT.significance * NOISE_FLOOR * jump_sd(DEFAULT.window)
    free = SegmenterParams(min_change=0.0)
    for factor, expected in ((0.9, 0), (1.1, 1)):
        x = np.full(600, 0.4)
        x[300:] += factor * threshold
        found = run({"a": x}, free).candidates
        assert len(found) == expected, (factor, found)
        assert all(c.t == pytest.approx(30.0) for c in found)


def test_min_change_is_a_fraction_of_the_declared_range() -> None:
    """A wall in [0, 2.5] m: a 0.1 m step is 0.04 of the range (below 0.05), 0.15 m is 0.06;
    values beyond the range are clipped to it (a step from 2.4 m to 3.0 m is 0.04)."""
    wall = [FeatureSpec(name="wall", unit="m", low=0.0, high=2.5)]

    def found(before: float, after: float) -> list[CandidatePoint]:
        column = [before] * 300 + [after] * 300
        return Segmenter(wall, period=PERIOD).run(frames({"wall": column})).candidates

    assert found(1.0, 1.1) == []
    assert [c.t for c in found(1.0, 1.15)] == pytest.approx([30.0])
    assert found(2.4, 3.0) == []


def test_a_step_below_significance_noise_deviations_is_no_candidate() -> None:
    """A 0.07 step (above min-change) in noise of 0.03 (5 sd of D: 0.135) is none; the same
    step in noise of 0.005 (threshold 0.022) is one."""
    for seed in range(3):
        rng = np.random.default_rng(seed)
        loud = noisy(0.4, 600, 0.03, rng)
        loud[300:] += 0.07
        quiet = noisy(0.4, 600, 0.005, rng)
        quiet[300:] += 0.07
        assert run({"a": loud}).candidates == [], seed
        assert near(peaks(run({"a": quiet})), 30.0, within=0.15), seed


def test_validity_edges_are_always_candidates() -> None:
    """Invalid at the start, a gap, whatever the size of the change (0.97 to the filled 1.0):
    appear at the first valid frame after invalid ones, disappear at the first invalid one."""
    rng = np.random.default_rng(0)
    x: list[float | None] = list(0.97 + rng.normal(0.0, 0.002, 600))
    x[:5] = [None] * 5
    x[200:260] = [None] * 60
    result = run({"a": x})
    edges = [(c.t, c.kind) for c in result.candidates if c.kind != "peak"]
    assert edges == [
        (pytest.approx(0.5), "appear"),
        (pytest.approx(20.0), "disappear"),
        (pytest.approx(26.0), "appear"),
    ]
    assert result.boundaries == []  # 0.97 -> 1.0 is below min-change: no lasting change
    # Frame 0 valid is no appear.
    assert [c.kind for c in run({"a": [0.5] * 100}).candidates] == []


def test_a_validity_edges_cost_is_the_jump_at_that_split() -> None:
    x: list[float | None] = [0.2] * 300 + [None] * 300  # filled 1.0: a jump of 0.8
    (edge,) = [c for c in run({"a": x}).candidates if c.kind == "disappear"]
    assert edge.cost == pytest.approx(0.8, abs=0.05)


@pytest.mark.parametrize("samples", [1, 3, 5])
def test_a_dropout_of_up_to_half_a_window_is_bridged(samples: int) -> None:
    """Held at the last value: no validity edge, no peak, no boundary."""
    assert longest_dropout_of(DEFAULT.window) == 5
    rng = np.random.default_rng(samples)
    x: list[float | None] = list(noisy(0.3, 600, 0.005, rng))
    x[300 : 300 + samples] = [None] * samples
    result = run({"a": x})
    assert result.candidates == [] and result.boundaries == []


def test_a_gap_longer_than_half_a_window_is_a_disappearance_at_its_first_sample() -> None:
    rng = np.random.default_rng(0)
    x: list[float | None] = list(noisy(0.3, 600, 0.005, rng))
    x[300:306] = [None] * 6
    edges = [(c.t, c.kind) for c in run({"a": x}).candidates if c.kind != "peak"]
    assert edges == [(pytest.approx(30.0), "disappear"), (pytest.approx(30.6), "appear")]


@pytest.mark.parametrize(
    ("tail", "kind", "at"),
    [(3, "disappear", 59.7), (8, "disappear", 59.2), (8, "appear", 59.2)],
)
def test_a_validity_edge_in_the_last_window_of_a_recording_is_a_candidate(
    tail: int, kind: str, at: float
) -> None:
    """A dropout the recording ends in is a disappearance at its first sample (the code's
    own comment); a wall lost or found 0.8 s before the end is an edge there too."""
    rng = np.random.default_rng(0)
    level: list[float | None] = list(noisy(0.3, 600, 0.005, rng))
    gap: list[float | None] = [None] * tail
    before: list[float | None] = [None] * (600 - tail)
    x = level[: 600 - tail] + gap if kind == "disappear" else before + level[:tail]
    edges = [(c.t, c.kind) for c in run({"a": x}).candidates if c.kind != "peak"]
    assert edges == [(pytest.approx(at), kind)]


def test_a_wandering_signal_raises_the_threshold_through_the_statistics_own_spread() -> None:
    """An AR(0.95) walk (first differences: white noise of 0.01; the level wanders over
    0.15..0.2) moves D routinely; the spread of D itself keeps it from firing."""
    for seed in range(4):
        rng = np.random.default_rng(seed)
        e = rng.normal(0.0, 0.01, 1500)
        y = np.zeros(1500)
        for i in range(1, 1500):
            y[i] = 0.95 * y[i - 1] + e[i]
        result = run({"a": 0.5 + y})
        assert result.boundaries == [], (seed, [b.t for b in result.boundaries])
        assert len(run({"a": 0.5 + y}, METHODS["paper"].params).boundaries) > 10


def test_the_first_samples_of_a_recording_give_no_candidate_or_boundary() -> None:
    """No split exists before 2 windows of samples: nothing is judged against its own
    running mean. The paper's rule (its first cost is its own running mean) gives a
    boundary within the first second of the same data."""
    for seed in range(5):
        rng = np.random.default_rng(seed)
        columns = {"a": noisy(0.4, 200, 0.005, rng), "b": noisy(0.6, 200, 0.005, rng)}
        robust = run(columns)
        assert robust.candidates == [] and robust.boundaries == [], seed
        paper = run(columns, METHODS["paper"].params)
        assert paper.boundaries and paper.boundaries[0].t <= 1.0, (seed, paper.boundaries[:1])
        single = run({"a": columns["a"]}, METHODS["paper"].params)
        assert single.boundaries and single.boundaries[0].t <= 1.0, seed
        assert run({"a": columns["a"]}).boundaries == [], seed


# --- fusion: lasting change, quorum, alone ------------------------------------------------------


def test_two_features_stepping_together_give_one_boundary_at_the_step() -> None:
    for seed in range(5):
        rng = np.random.default_rng(seed)
        a, b = noisy(0.4, 600, 0.005, rng), noisy(0.6, 600, 0.005, rng)
        a[300:] += 0.3
        b[300:] -= 0.3
        (boundary,) = run({"a": a, "b": b}).boundaries
        assert boundary.t == pytest.approx(30.0, abs=PERIOD / 2), seed
        assert set(boundary.features) == {"a", "b"} and boundary.quorum == 2


def test_two_features_stepping_below_alone_together_give_a_boundary() -> None:
    """The quorum of 2 is met by two changes that neither makes a boundary alone."""
    rng = np.random.default_rng(3)
    a, b = noisy(0.4, 600, 0.005, rng), noisy(0.6, 600, 0.005, rng)
    a[300:] += 0.15
    b[300:] -= 0.15
    (boundary,) = run({"a": a, "b": b}).boundaries
    assert boundary.t == pytest.approx(30.0, abs=PERIOD / 2)


@pytest.mark.parametrize("height", [0.3, 0.6])
def test_one_feature_moving_by_more_than_alone_is_a_boundary_while_another_is_quiet(
    height: float,
) -> None:
    for seed in range(3):
        rng = np.random.default_rng(seed)
        a, b = noisy(0.2, 600, 0.005, rng), noisy(0.6, 600, 0.005, rng)
        a[300:] += height  # settled at 0.2, settled at 0.2 + height
        (boundary,) = run({"a": a, "b": b}).boundaries
        assert boundary.t == pytest.approx(30.0, abs=PERIOD / 2), (height, seed)
        assert boundary.features == ("a",)


def test_one_feature_moving_by_less_than_alone_is_no_boundary_while_another_is_quiet() -> None:
    """0.15 is a candidate and a lasting change (above min-change) but one feature of the
    two valid ones: short of the quorum of 2 and of alone (0.25)."""
    for seed in range(3):
        rng = np.random.default_rng(seed)
        a, b = noisy(0.2, 600, 0.005, rng), noisy(0.6, 600, 0.005, rng)
        a[300:] += 0.15
        result = run({"a": a, "b": b})
        assert near(peaks(result, "a"), 30.0, within=0.15), seed
        assert result.boundaries == [], seed


def test_one_changed_feature_among_several_must_be_a_new_situation_on_its_own() -> None:
    """The second feature never valid: the quorum drops to 1, but one changed feature of
    several monitored still has to move `alone` (0.25) and stay; 0.15 does not, 0.3 does."""
    rng = np.random.default_rng(0)
    small = noisy(0.2, 600, 0.005, rng)
    small[300:] += 0.15
    assert run({"a": small, "b": [None] * 600}).boundaries == []
    big = noisy(0.2, 600, 0.005, rng)
    big[300:] += 0.3
    (boundary,) = run({"a": big, "b": [None] * 600}).boundaries
    assert boundary.t == pytest.approx(30.0, abs=PERIOD / 2) and boundary.quorum == 1


def test_a_lone_change_is_judged_over_a_tolerance_after_its_own_moment() -> None:
    """An obstacle passed on one side (single-room-far): feature ``a`` blips into view for
    0.5 s, is gone 3 s, then reads 0.3 for 2.3 s and is gone again, while ``b`` holds.
    The blip's cluster reaches the obstacle's first second only; judged from its own
    moment the obstacle did not last: no boundary. Held for good it is one, at its
    moment."""
    rng = np.random.default_rng(0)
    a: list[float | None] = [None] * 600
    a[200:205] = list(noisy(0.7, 5, 0.005, rng))
    a[235:258] = list(noisy(0.3, 23, 0.005, rng))
    b = noisy(0.4, 600, 0.005, rng)
    assert run({"a": a, "b": b}).boundaries == []
    a[258:] = list(noisy(0.3, 342, 0.005, rng))
    (boundary,) = run({"a": a, "b": b}).boundaries
    assert boundary.t == pytest.approx(23.5, abs=PERIOD / 2) and boundary.features == ("a",)


def test_a_wall_lost_from_close_by_is_a_boundary_on_its_own() -> None:
    """A feature at 0.2 turning invalid (filled 1.0) changed by 0.8: a boundary at the
    disappear although the other feature stays quiet."""
    rng = np.random.default_rng(0)
    a: list[float | None] = list(noisy(0.2, 600, 0.005, rng))
    a[300:] = [None] * 300
    (boundary,) = run({"a": a, "b": noisy(0.6, 600, 0.005, rng)}).boundaries
    assert boundary.t == pytest.approx(30.0) and boundary.features == ("a",)


def test_a_ramp_to_a_new_level_within_the_tolerance_is_one_boundary() -> None:
    """Not a clean step: 0.3 over 1 s in both features, one boundary inside the ramp."""
    rng = np.random.default_rng(2)
    a, b = noisy(0.3, 600, 0.005, rng), noisy(0.7, 600, 0.005, rng)
    a[300:310] += np.linspace(0.0, 0.3, 10)
    a[310:] += 0.3
    b[300:310] -= np.linspace(0.0, 0.3, 10)
    b[310:] -= 0.3
    (boundary,) = run({"a": a, "b": b}).boundaries
    assert 29.5 <= boundary.t <= 31.5


@pytest.mark.parametrize("samples", [6, 10, 15])
def test_a_gap_that_ends_within_the_tolerance_gives_no_boundary(samples: int) -> None:
    """A wall at 0.3 lost for 0.6 to 1.5 s (longer than a bridged dropout) and back: the
    filled level went to 1.0 and returned, nothing lasted."""
    rng = np.random.default_rng(samples)
    x: list[float | None] = list(noisy(0.3, 600, 0.005, rng))
    x[300 : 300 + samples] = [None] * samples
    result = run({"a": x})
    assert [c.kind for c in result.candidates if c.kind != "peak"] == ["disappear", "appear"]
    assert result.boundaries == [], [(b.t, b.features) for b in result.boundaries]


@pytest.mark.parametrize("samples", [3, 10, 15])
@pytest.mark.parametrize("n_features", [1, 2])
def test_an_excursion_that_returns_within_the_tolerance_gives_no_boundary(
    samples: int, n_features: int
) -> None:
    """A pulse of 0.3 lasting up to 1.5 s (an obstacle passed, a box lost for a moment)
    changed nothing: no boundary, with one feature or two pulsing together."""
    rng = np.random.default_rng(0)
    a, b = noisy(0.4, 600, 0.005, rng), noisy(0.6, 600, 0.005, rng)
    a[300 : 300 + samples] += 0.3
    b[300 : 300 + samples] -= 0.3
    columns = {"a": a, "b": b} if n_features == 2 else {"a": a}
    result = run(columns)
    assert near(peaks(result, "a"), 30.0), "the excursion should still be a candidate"
    assert result.boundaries == [], [(b.t, b.features) for b in result.boundaries]


def test_a_feature_that_came_and_went_within_a_boundarys_cluster_keeps_its_reference() -> None:
    """A box put down (the gripper's feature lost from close by) comes into view at 30 s
    and is lost again 3 s later as the robot backs away and turns: inside the boundary's
    cluster it came and went, so it changed nothing and its loss is no boundary."""
    for seed in range(3):
        rng = np.random.default_rng(seed)
        held: list[float | None] = list(noisy(0.05, 600, 0.004, rng))
        held[300:] = [None] * 300
        seen: list[float | None] = [None] * 600
        seen[300:331] = list(0.1 + np.linspace(0.0, 0.12, 31) + rng.normal(0.0, 0.004, 31))
        result = run({"held": held, "seen": seen})
        assert [round(b.t, 1) for b in result.boundaries] == [30.0], seed


def test_a_situation_held_two_windows_inside_the_tolerance_is_a_segment_of_its_own() -> None:
    """A short corridor driven fast: both walls close in at 30 s, hold 2.5 s (less than
    the tolerance, more than two windows), then one is lost and the other opens out. The
    entry and the exit are two boundaries, not one between them."""
    for seed in range(3):
        rng = np.random.default_rng(seed)
        a: list[float | None] = list(noisy(0.78, 600, 0.004, rng))
        b: list[float | None] = list(noisy(0.62, 600, 0.004, rng))
        for k in range(300, 325):
            a[k] = 0.22 + rng.normal(0.0, 0.004)
            b[k] = 0.22 + rng.normal(0.0, 0.004)
        a[325:] = [None] * 275  # the left wall lost
        b[325:] = list(noisy(0.62, 275, 0.004, rng))  # the right one back at its distance
        result = run({"a": a, "b": b})
        times = [round(bd.t, 1) for bd in result.boundaries]
        assert len(times) == 2, (seed, times)
        assert times[0] == pytest.approx(30.0, abs=0.5) and times[1] == pytest.approx(32.5, abs=0.5)


def test_a_stretch_too_few_features_see_is_no_segment_of_its_own() -> None:
    """Out of a corridor and round a corner: one wall lost at 30 s, the other opens out;
    2.5 s later the first comes back at another distance and the second is lost. Only
    one feature held data in between: that was the way from one situation to the next,
    one boundary."""
    rng = np.random.default_rng(0)
    a: list[float | None] = list(noisy(0.22, 600, 0.004, rng))
    b: list[float | None] = list(noisy(0.22, 600, 0.004, rng))
    a[300:325] = [None] * 25
    b[300:325] = list(noisy(0.62, 25, 0.004, rng))
    a[325:] = list(noisy(0.3, 275, 0.004, rng))
    b[325:] = [None] * 275
    (boundary,) = run({"a": a, "b": b}).boundaries
    assert 29.5 <= boundary.t <= 33.0


def test_a_ramp_between_two_steps_is_no_segment_of_its_own() -> None:
    """Both features step up at 30 s, ramp down for 2.6 s (no candidate: a ramp gives
    ``D = 0``) and step up again: the features never held a level in between, so the
    cluster stays one event."""
    rng = np.random.default_rng(0)
    a, b = noisy(0.3, 600, 0.004, rng), noisy(0.35, 600, 0.004, rng)
    for x in (a, b):
        x[300:] += 0.3
        x[302:328] -= np.linspace(0.0, 0.4, 26)
        x[328:] -= 0.4
        x[328:] += 0.3
    result = run({"a": a, "b": b})
    assert len(result.boundaries) == 1, [(bd.t, bd.features) for bd in result.boundaries]


@pytest.mark.parametrize("n_features", [1, 2])
@pytest.mark.parametrize("kind", ["pulse", "gap"])
@pytest.mark.parametrize("second", [33.0, 34.0])
def test_two_excursions_a_few_seconds_apart_give_no_boundary(
    second: float, kind: str, n_features: int
) -> None:
    """Two 1 s excursions (a pulse of 0.3, or a gap: the filled level goes to 1.0), the
    second 3 or 4 s after the first; each returns within the tolerance."""
    assert DEFAULT.tolerance >= 1.0
    rng = np.random.default_rng(0)
    columns: dict[str, list[float | None]] = {}
    for name, level in (("a", 0.3), ("b", 0.5))[:n_features]:
        x: list[float | None] = list(noisy(level, 900, 0.005, rng))
        for begin in (300, round(second * RATE)):
            for k in range(begin, begin + 10):
                value = x[k]
                assert value is not None
                x[k] = None if kind == "gap" else value + 0.3
        columns[name] = x
    result = run(columns)
    assert result.boundaries == [], [(b.t, b.features) for b in result.boundaries]


# --- latency -------------------------------------------------------------------------------------


def _pushed_delays(seg: Segmenter, stream: Iterator[FeatureFrame]) -> tuple[list[float], int]:
    """For every boundary a pushed frame made certain: frame time minus boundary time;
    and how many boundaries only finish() settled."""
    delays = []
    last_t = -math.inf
    for frame in stream:
        for b in seg.push(frame).boundaries:
            delays.append(frame.t - b.t)
        last_t = frame.t
    assert seg.latency_bound is not None
    late = [b for b in seg.finish().boundaries if b.t + seg.latency_bound < last_t]
    assert late == [], f"boundaries settled only at finish though frames ran past: {late}"
    return delays, len(delays)


def test_every_boundary_is_pushed_out_at_most_latency_bound_after_its_time() -> None:
    seg = Segmenter(specs("a"), period=PERIOD)
    assert seg.latency_bound == pytest.approx(DEFAULT.tolerance + DEFAULT.window * PERIOD)
    total = 0
    for seed in range(6):
        demo = make_demo(seed, names=("f0", "f1", "f2", "f3"), duration=600.0)
        seg = Segmenter(demo.specs)
        delays, n = _pushed_delays(seg, demo.frames())
        bound = seg.latency_bound
        assert bound is not None
        assert bound == pytest.approx(DEFAULT.tolerance + DEFAULT.window * PERIOD)
        assert n > 20, f"seed {seed}: too few boundaries ({n}) to say anything"
        assert max(delays) <= bound + 1e-6, (seed, max(delays))
        assert min(delays) >= 0.0
        total += n
    # And on the hand-made steps and disappearances above, with one feature and two.
    rng = np.random.default_rng(0)
    a: list[float | None] = list(noisy(0.2, 900, 0.005, rng))
    a[300:] = [0.6 + 0.005 * z for z in rng.normal(size=300)] + [None] * 300
    for columns in ({"a": a}, {"a": a, "b": list(noisy(0.6, 900, 0.005, rng))}):
        seg = Segmenter(specs(*columns), period=PERIOD)
        delays, n = _pushed_delays(seg, frames(columns))
        bound = seg.latency_bound
        assert bound is not None and n == 2 and max(delays) <= bound + 1e-6, delays
    assert total > 100


def test_result_emitted_is_when_each_boundary_became_certain() -> None:
    demo = make_demo(4, names=("f0", "f1"), duration=300.0)
    result = Segmenter(demo.specs).run(demo.frames())
    assert len(result.emitted) == len(result.boundaries) > 5
    bound = DEFAULT.tolerance + DEFAULT.window * PERIOD
    for b, at in zip(result.boundaries, result.emitted, strict=True):
        assert at == math.inf or 0.0 <= at - b.t <= bound + 1e-6, (b.t, at)
