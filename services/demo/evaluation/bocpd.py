"""Bayesian online change-point detection (Adams & MacKay 2007), streaming, bounded memory.

Model, per channel: the samples of one run are Gaussian with unknown mean and variance,
under a Normal-Gamma prior ``(mu0, kappa0, alpha0, beta0)``; the posterior predictive of
the next sample is Student-t. Channels are independent given the run, so the predictive
of a frame is the product of the channels' predictives (a sum of log densities). The
hazard is constant, ``1 / expected_run``.

Run lengths. After sample ``t`` (0-based) the hypothesis ``r`` says the current run
started at sample ``t - r``: ``r = 0`` means ``x_t`` is the first sample of a new run
(its predictive is the prior's), so every hypothesis's statistics include ``x_t``::

    P(r_t = 0,   x_0..t) = H     * sum_r P(r_{t-1} = r, x_0..t-1) * p(x_t | prior)
    P(r_t = r+1, x_0..t) = (1-H) *       P(r_{t-1} = r, x_0..t-1) * p(x_t | run r)

Truncation: after each sample, hypotheses whose posterior is below ``prune`` are dropped
and at most ``max_runs`` of the most probable are kept (never the MAP), so memory and time
per sample are bounded by ``max_runs * channels``.

Change points (the stated rule): let ``m_t`` be the MAP run length after sample ``t``,
so the MAP run starts at ``a_t = t - m_t``. A *drop*, ``m_t < m_{t-1}``, proposes that the
run which started at ``a_{t-1}`` has ended. The proposal is withdrawn if, at this or any of
the next ``min_size - 1`` samples, the MAP run starts at or before ``a_{t-1}`` again (the
data went back to the old run: a wobble, an outlier of 4 to 5 noise levels); otherwise,
``min_size - 1`` samples after the drop, the change point is the MAP run's start then (the
drop's own estimate refined by those samples). A drop while a proposal is pending
restarts the count and keeps the old run the first drop left. Change points are strictly
increasing; a proposal still pending at the end of the stream is not reported. (A single
sample 6 or more noise levels off makes every run holding it improbable for good: the
Gaussian model reports a change there.)
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import gammaln

from protocol.errors import ApprenticeError


def student_t_logpdf(
    x: np.ndarray, mu: np.ndarray, kappa: np.ndarray, alpha: np.ndarray, beta: np.ndarray
) -> np.ndarray:
    """Log density of ``x`` under the Normal-Gamma posterior predictive (Student-t).

    ``df = 2 alpha``, location ``mu``, squared scale ``beta (kappa + 1) / (alpha kappa)``;
    arrays broadcast (hypotheses x channels).
    """
    df = 2.0 * alpha
    scale2 = beta * (kappa + 1.0) / (alpha * kappa)
    z2 = (x - mu) ** 2 / (df * scale2)
    return (
        gammaln((df + 1.0) / 2.0)
        - gammaln(df / 2.0)
        - 0.5 * np.log(df * math.pi * scale2)
        - (df + 1.0) / 2.0 * np.log1p(z2)
    )


class BOCPD:
    """Streaming BOCPD over ``channels`` independent Gaussian channels.

    ``push(x)`` takes one frame (``channels`` finite values) and returns the change
    points (sample indices) that became certain with it; ``run(data)`` does that over an
    ``(n, channels)`` array. The prior mean of every channel is its first sample; the
    prior precision is Gamma(alpha0, beta0) (mean 1: the inputs are noise-scaled, so unit
    variance is the expected noise).
    """

    def __init__(
        self,
        channels: int,
        *,
        expected_run: float = 200.0,
        kappa0: float = 0.01,
        alpha0: float = 1.0,
        beta0: float = 1.0,
        min_size: int = 5,
        max_runs: int = 100,
        prune: float = 1e-12,
    ) -> None:
        if channels < 1:
            raise ApprenticeError(f"BOCPD needs at least 1 channel, got {channels}")
        if not expected_run > 1.0:
            raise ApprenticeError(f"BOCPD expected_run must exceed 1 sample, got {expected_run}")
        if kappa0 <= 0 or alpha0 <= 0 or beta0 <= 0:
            raise ApprenticeError(
                f"BOCPD prior kappa0, alpha0, beta0 must be > 0, got {kappa0}, {alpha0}, {beta0}"
            )
        if min_size < 1 or max_runs < 1:
            raise ApprenticeError(
                f"BOCPD min_size and max_runs must be >= 1, got {min_size}, {max_runs}"
            )
        self.channels = channels
        self.log_hazard = math.log(1.0 / expected_run)
        self.log_stay = math.log1p(-1.0 / expected_run)
        self.kappa0, self.alpha0, self.beta0 = kappa0, alpha0, beta0
        self.min_size = min_size
        self.max_runs = max_runs
        self.log_prune = math.log(prune) if prune > 0 else -math.inf
        self.t = -1
        self.mu0: np.ndarray = np.zeros(channels)
        # One row per run-length hypothesis: its run length, log posterior, and the
        # Normal-Gamma posterior of each channel given that run's samples.
        self.runs: np.ndarray = np.zeros(0, dtype=np.int64)
        self.log_post: np.ndarray = np.zeros(0)
        self.mu: np.ndarray = np.zeros((0, channels))
        self.kappa: np.ndarray = np.zeros((0, channels))
        self.alpha: np.ndarray = np.zeros((0, channels))
        self.beta: np.ndarray = np.zeros((0, channels))
        self.map_run = 0
        #: The pending proposal: (start of the run it says ended, sample of the drop).
        self.pending: tuple[int, int] | None = None
        self.last_change = -1

    def _prior(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        """The Normal-Gamma parameters of a run holding only ``x`` (one row)."""
        k0 = self.kappa0
        mu = (k0 * self.mu0 + x) / (k0 + 1.0)
        beta = self.beta0 + k0 * (x - self.mu0) ** 2 / (2.0 * (k0 + 1.0))
        ones = np.ones((1, self.channels))
        return mu[None, :], ones * (k0 + 1.0), ones * (self.alpha0 + 0.5), beta[None, :]

    def push(self, x: np.ndarray | list[float]) -> list[int]:
        """Take one frame; return the change points (sample indices) confirmed by it."""
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape != (self.channels,) or not np.isfinite(x).all():
            raise ApprenticeError(
                f"BOCPD expects {self.channels} finite values per frame, got {x.tolist()}"
            )
        self.t += 1
        ones = np.ones(self.channels)
        if self.t == 0:
            self.mu0 = x.copy()
        # Log predictive of x_t: under the prior (a new run) and under each run.
        prior_lp = float(
            student_t_logpdf(
                x, self.mu0, self.kappa0 * ones, self.alpha0 * ones, self.beta0 * ones
            ).sum()
        )
        if self.t == 0:
            log_new = np.array([0.0])
            growth = np.zeros(0)
        else:
            pred = student_t_logpdf(x, self.mu, self.kappa, self.alpha, self.beta).sum(axis=1)
            growth = self.log_post + pred + self.log_stay
            log_new = np.array([self.log_hazard + np.logaddexp.reduce(self.log_post) + prior_lp])
        log_joint = np.concatenate([log_new, growth])
        self.log_post = log_joint - np.logaddexp.reduce(log_joint)
        # Conjugate update of every old run with x_t; the new run is the prior plus x_t.
        k = self.kappa
        mu_new = (k * self.mu + x) / (k + 1.0)
        beta_new = self.beta + k * (x - self.mu) ** 2 / (2.0 * (k + 1.0))
        pm, pk, pa, pb = self._prior(x)
        self.mu = np.concatenate([pm, mu_new])
        self.kappa = np.concatenate([pk, k + 1.0])
        self.alpha = np.concatenate([pa, self.alpha + 0.5])
        self.beta = np.concatenate([pb, beta_new])
        self.runs = np.concatenate([[0], self.runs + 1])
        self._truncate()
        return self._changes()

    def _truncate(self) -> None:
        """Drop improbable hypotheses; keep at most ``max_runs``, the MAP always among them."""
        keep = self.log_post >= self.log_prune
        keep[int(np.argmax(self.log_post))] = True
        idx = np.flatnonzero(keep)
        if idx.size > self.max_runs:
            idx = idx[np.argsort(self.log_post[idx])[::-1][: self.max_runs]]
            idx.sort()
        if idx.size < self.runs.size:
            self.runs, self.log_post = self.runs[idx], self.log_post[idx]
            self.log_post -= np.logaddexp.reduce(self.log_post)
            self.mu, self.kappa = self.mu[idx], self.kappa[idx]
            self.alpha, self.beta = self.alpha[idx], self.beta[idx]

    def _changes(self) -> list[int]:
        """Apply the stated MAP-drop rule after sample ``t``."""
        previous = self.map_run
        self.map_run = int(self.runs[int(np.argmax(self.log_post))])
        start = self.t - self.map_run
        if self.map_run < previous:
            old_start = self.t - 1 - previous
            left = old_start if self.pending is None else self.pending[0]
            self.pending = (left, self.t)
        if self.pending is None:
            return []
        left, proposed = self.pending
        if start <= left:
            self.pending = None
            return []
        if self.t - proposed + 1 >= self.min_size:
            self.pending = None
            if start > self.last_change:
                self.last_change = start
                return [start]
        return []

    def run_length_posterior(self) -> dict[int, float]:
        """The current posterior over run lengths (after truncation), for inspection."""
        return {int(r): float(p) for r, p in zip(self.runs, np.exp(self.log_post), strict=True)}

    def run(self, data: np.ndarray) -> list[int]:
        """Push every row of an ``(n, channels)`` array; every confirmed change point."""
        data = np.asarray(data, dtype=float)
        if data.ndim != 2 or data.shape[1] != self.channels:
            raise ApprenticeError(
                f"BOCPD.run expects an (n, {self.channels}) array, got shape {data.shape}"
            )
        changes: list[int] = []
        for row in data:
            changes.extend(self.push(row))
        return changes
