"""BOCPD (services.demo.evaluation.bocpd): known change points, none under noise, a reference."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats
from scipy.special import logsumexp

from protocol.errors import ApprenticeError
from services.demo.evaluation.bocpd import BOCPD


def step_series(seed: int) -> tuple[np.ndarray, list[int]]:
    """Unit-noise series with mean steps at samples 300 and 600."""
    rng = np.random.default_rng(seed)
    mean = np.concatenate([np.zeros(300), np.full(300, 8.0), np.full(300, 3.0)])
    return (mean + rng.normal(0, 1, 900))[:, None], [300, 600]


def test_steps_are_found_within_two_seconds_at_10_hz() -> None:
    for seed in range(5):
        x, truth = step_series(seed)
        found = BOCPD(1).run(x)
        assert len(found) == len(truth), (seed, found)
        assert all(abs(f - t) <= 20 for f, t in zip(found, truth, strict=True)), (seed, found)


def test_a_variance_change_is_found() -> None:
    for seed in range(5):
        rng = np.random.default_rng(seed)
        x = np.concatenate([rng.normal(0, 1, 400), rng.normal(0, 4, 400)])[:, None]
        found = BOCPD(1).run(x)
        assert len(found) == 1 and abs(found[0] - 400) <= 20, (seed, found)


def test_no_change_under_noise_gives_no_change_points() -> None:
    for seed in range(5):
        rng = np.random.default_rng(100 + seed)
        assert BOCPD(4).run(rng.normal(0, 1, (3000, 4))) == [], seed
        assert BOCPD(1).run(rng.normal(5, 1, (1000, 1))) == [], seed


def test_channels_combine_a_step_in_one_of_three() -> None:
    rng = np.random.default_rng(7)
    x = rng.normal(0, 1, (600, 3))
    x[250:, 1] += 6.0
    found = BOCPD(3).run(x)
    assert len(found) == 1 and abs(found[0] - 250) <= 5


def test_a_moderate_outlier_is_withdrawn_a_huge_one_is_a_change() -> None:
    # The model is Gaussian: a 4.5-sigma sample is a wobble the rule withdraws; a 7-sigma
    # one makes every run holding it improbable for good, so it ends the run.
    for seed in range(5):
        rng = np.random.default_rng(seed)
        x = rng.normal(0, 1, (800, 1))
        x[400, 0] = 4.5
        assert BOCPD(1).run(x) == [], seed
        x[400, 0] = 7.0
        assert BOCPD(1).run(x) == [400], seed


def reference_log_posterior(
    x: np.ndarray, hazard: float, kappa0: float, alpha0: float, beta0: float
) -> list[np.ndarray]:
    """Direct O(n^2) BOCPD: each run's predictive recomputed from its raw samples.

    ``post[t][r]`` is log P(r_t = r | x_0..t), the run holding samples t-r..t.
    """
    n, d = x.shape
    mu0 = x[0]

    def log_pred(value: np.ndarray, run: np.ndarray) -> float:
        m = run.shape[0]
        mean = run.mean(axis=0) if m else np.zeros(d)
        ss = ((run - mean) ** 2).sum(axis=0) if m else np.zeros(d)
        kappa = kappa0 + m
        mu = (kappa0 * mu0 + m * mean) / kappa
        alpha = alpha0 + m / 2.0
        beta = beta0 + 0.5 * ss + kappa0 * m * (mean - mu0) ** 2 / (2.0 * kappa)
        scale = np.sqrt(beta * (kappa + 1.0) / (alpha * kappa))
        return float(stats.t.logpdf(value, df=2.0 * alpha, loc=mu, scale=scale).sum())

    joint = [np.array([log_pred(x[0], x[:0])])]
    for t in range(1, n):
        prev = joint[-1]
        row = np.empty(t + 1)
        row[0] = np.log(hazard) + logsumexp(prev) + log_pred(x[t], x[:0])
        for r in range(1, t + 1):
            row[r] = np.log1p(-hazard) + prev[r - 1] + log_pred(x[t], x[t - r : t])
        joint.append(row)
    return [row - logsumexp(row) for row in joint]


def test_posterior_equals_a_direct_reference_without_truncation() -> None:
    rng = np.random.default_rng(11)
    x = rng.normal(0, 1, (40, 2))
    x[22:, 0] += 5.0
    x[30:, 1] *= 3.0
    expected = reference_log_posterior(x, 1 / 15, 0.01, 1.0, 1.0)
    detector = BOCPD(2, expected_run=15, max_runs=1000, prune=0.0)
    for t, row in enumerate(x):
        detector.push(row)
        got = detector.run_length_posterior()
        assert sorted(got) == list(range(t + 1))
        np.testing.assert_allclose(
            [got[r] for r in range(t + 1)], np.exp(expected[t]), rtol=1e-9, atol=1e-12
        )


def test_truncation_bounds_memory_and_keeps_the_change_points() -> None:
    x, _ = step_series(1)
    full = BOCPD(1, max_runs=10_000, prune=0.0)
    small = BOCPD(1, max_runs=20)
    sizes = []
    found_small: list[int] = []
    for row in x:
        found_small.extend(small.push(row))
        sizes.append(len(small.runs))
    assert max(sizes) <= 20
    assert found_small == full.run(x)


def test_bad_input_is_refused_with_what_was_expected() -> None:
    detector = BOCPD(2)
    with pytest.raises(ApprenticeError, match="2 finite values"):
        detector.push([1.0, float("nan")])
    with pytest.raises(ApprenticeError, match="2 finite values"):
        detector.push([1.0])
    with pytest.raises(ApprenticeError, match=r"\(n, 2\) array"):
        detector.run(np.zeros(5))
    with pytest.raises(ApprenticeError, match="at least 1 channel"):
        BOCPD(0)
    with pytest.raises(ApprenticeError, match="expected_run"):
        BOCPD(1, expected_run=0.5)
    assert BOCPD(1).run(np.zeros((0, 1))) == []
