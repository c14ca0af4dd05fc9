"""``meta/stats.json`` of a LeRobot v3.0 dataset, in LeRobot's own layout.

LeRobot (``lerobot/datasets/compute_stats.py``, ``utils.load_stats``) keeps, per
feature key, ``{"min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90",
"q99"}``, each a list: one number per element of the feature (its ``shape``), and
``count`` the number of frames, ``[n]``. ``load_stats`` turns every list into a numpy
array, so ``stats["observation.state"]["mean"]`` is an array of the state's width.

A feature element with no valid value in some frames (``observation.features`` is NaN
where a feature had no data) gets its statistics over the frames that have one; an
element with none at all gets 0 for every statistic (JSON has no NaN).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

#: LeRobot's DEFAULT_QUANTILES, and the keys it stores them under.
QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS = tuple(f"q{round(q * 100):02d}" for q in QUANTILES)


def feature_stats(matrix: np.ndarray) -> dict[str, list[float] | list[int]]:
    """LeRobot's statistics of one feature: ``matrix`` is frames x elements (NaN: no value)."""
    data = np.asarray(matrix, dtype=np.float64)
    if data.ndim == 1:
        data = data[:, None]
    valid = ~np.isnan(data)
    some: np.ndarray = np.asarray(valid.any(axis=0))
    filled = np.where(some[None, :], data, 0.0)  # all-NaN columns: zeros, not warnings
    out: dict[str, list[float] | list[int]] = {
        "min": _zeros_where(np.nanmin(filled, axis=0), some),
        "max": _zeros_where(np.nanmax(filled, axis=0), some),
        "mean": _zeros_where(np.nanmean(filled, axis=0), some),
        "std": _zeros_where(np.nanstd(filled, axis=0), some),
        "count": [int(data.shape[0])],
    }
    quantiles = np.nanquantile(filled, QUANTILES, axis=0)
    for key, row in zip(QUANTILE_KEYS, quantiles, strict=True):
        out[key] = _zeros_where(row, some)
    return out


def _zeros_where(values: np.ndarray, some: np.ndarray) -> list[float]:
    return [float(v) if ok else 0.0 for v, ok in zip(values, some, strict=True)]


def dataset_stats(
    columns: Mapping[str, np.ndarray],
) -> dict[str, dict[str, list[float] | list[int]]]:
    """``stats.json``'s contents: :func:`feature_stats` of every numeric column."""
    return {key: feature_stats(values) for key, values in columns.items()}
