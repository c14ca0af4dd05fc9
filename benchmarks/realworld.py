"""Real-world change-point series, shipped inside installed packages, scored for every method.

Run from the repository root (needs the ``bench`` extra: ``pip install -e '.[bench]'``)::

    .venv/bin/python benchmarks/realworld.py
    .venv/bin/python benchmarks/realworld.py --write out/realworld   # also the feature logs

Nothing is downloaded: each series is read from a file its package ships.

| series | read with | samples | change points |
|---|---|---|---|
| ``nile`` | ``statsmodels.datasets.nile`` (Nile flow 1871-1970) | 100 | 1898 (Cobb 1978) |
| ``gun-point`` | ``aeon.datasets.load_gun_point_segmentation`` | 1875 | as shipped |
| ``electric-devices`` | ``aeon.datasets.load_electric_devices_segmentation`` | 11532 | as shipped |

(the aeon two are TSSB series, Ermshaus et al.; their change points are sample indices).

Each series becomes a one-feature feature log: feature ``value``, declared range the
series' min..max, 10 Hz (sample ``i`` at ``t = i / 10`` s). Every segmentation method
(``services.segmenter.methods.METHODS``, each with its default parameters), every
baseline (``services.demo.evaluation.baselines.BASELINES``) and the predictor "no change at all"
run on it. Scores, in the conventions of van den Burg & Williams (2020) and the TSSB:

- **F1** within a margin of 1 % of the series length (at least one sample): the series
  start counts as a change point in both the truth and the prediction, matched one to
  one (:func:`services.demo.evaluation.score.match`), so "no change" scores ``2 / (k + 2)`` with
  ``k`` true change points;
- **covering**: segments from the change points; for each true segment, its largest
  Jaccard overlap with a predicted one, weighted by its length (1 is perfect).
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from protocol.featurelog import write_log
from protocol.messages import FeatureFrame, FeatureLogHeader, FeatureSpec, SegmenterParams
from services.demo.evaluation.baselines import BASELINES
from services.demo.evaluation.score import match
from services.segmenter.core import Segmenter
from services.segmenter.methods import METHODS

RATE = 10.0
MARGIN_FRACTION = 0.01


@dataclass(frozen=True)
class Series:
    """One real-world series and its annotated change points (sample indices)."""

    name: str
    source: str
    values: np.ndarray
    changes: list[int]


def nile() -> Series:
    """Annual Nile flow at Aswan, 1871-1970; the level drops from 1898 on."""
    from statsmodels.datasets import nile as data

    frame = data.load_pandas().data
    years = frame["year"].to_numpy()
    at = int(np.flatnonzero(years == 1898)[0])
    return Series("nile", "statsmodels.datasets.nile", frame["volume"].to_numpy(float), [at])


def gun_point() -> Series:
    """TSSB GunPoint as aeon ships it."""
    from aeon.datasets import load_gun_point_segmentation

    ts, _, cps = load_gun_point_segmentation()
    return Series(
        "gun-point", "aeon load_gun_point_segmentation", ts.to_numpy(float), [int(c) for c in cps]
    )


def electric_devices() -> Series:
    """TSSB ElectricDevices as aeon ships it."""
    from aeon.datasets import load_electric_devices_segmentation

    ts, _, cps = load_electric_devices_segmentation()
    return Series(
        "electric-devices",
        "aeon load_electric_devices_segmentation",
        ts.to_numpy(float),
        [int(c) for c in cps],
    )


LOADERS: tuple[Callable[[], Series], ...] = (nile, gun_point, electric_devices)


def feature_log(series: Series) -> tuple[FeatureLogHeader, list[FeatureFrame]]:
    """The series as a one-feature log: range its min..max, 10 Hz."""
    spec = FeatureSpec(
        name="value",
        unit="",
        low=float(series.values.min()),
        high=float(series.values.max()),
        description=f"{series.name} ({series.source})",
    )
    header = FeatureLogHeader(robot="r1", rate=RATE, features=[spec], demo=series.name)
    frames = [
        FeatureFrame(robot="r1", t=round(i / RATE, 6), seq=i, values={"value": float(v)})
        for i, v in enumerate(series.values)
    ]
    return header, frames


def f1(truth: Sequence[float], found: Sequence[float], margin: float) -> float:
    """F1 with the series start (t = 0) counted as a change point in both sets."""
    true_set = sorted({0.0, *truth})
    found_set = sorted({0.0, *found})
    hits = len(match(true_set, found_set, margin))
    precision, recall = hits / len(found_set), hits / len(true_set)
    return 0.0 if hits == 0 else 2 * precision * recall / (precision + recall)


def covering(truth: Sequence[int], found: Sequence[int], n: int) -> float:
    """Covering of the true segmentation by the found one (van den Burg & Williams 2020)."""

    def segments(cps: Sequence[int]) -> list[tuple[int, int]]:
        edges = sorted({0, n, *(c for c in cps if 0 < c < n)})
        return list(itertools.pairwise(edges))

    predicted = segments(found)
    total = 0.0
    for a, b in segments(truth):
        best = 0.0
        for c, d in predicted:
            inter = max(0, min(b, d) - max(a, c))
            if inter:
                best = max(best, inter / (max(b, d) - min(a, c)))
        total += (b - a) * best
    return total / n


def methods() -> dict[str, Callable[[list[FeatureSpec], list[FeatureFrame]], list[float]]]:
    """Every segmentation method (default parameters), every baseline, and "no change"."""

    def segmenter(params: SegmenterParams) -> Callable[..., list[float]]:
        return lambda specs, frames: [
            float(b.t) for b in Segmenter.from_params(specs, params).run(frames).boundaries
        ]

    out: dict[str, Callable[[list[FeatureSpec], list[FeatureFrame]], list[float]]] = {}
    for name, method in METHODS.items():
        out[name] = segmenter(method.params)
    for name, baseline in BASELINES.items():
        out[name] = lambda specs, frames, b=baseline: b.run(specs, frames).times
    out["no change"] = lambda specs, frames: []
    return out


def main(argv: list[str] | None = None) -> int:
    """Score every method on every shipped series and print the table."""
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--write", type=Path, default=None, help="also write each feature log into this folder"
    )
    parser.add_argument(
        "--series",
        default=",".join(s.__name__.replace("_", "-") for s in LOADERS),
        help="comma-separated series to score",
    )
    parser.add_argument(
        "--skip", default="", help="comma-separated methods or baselines to leave out"
    )
    args = parser.parse_args(argv)
    wanted = [name for name in args.series.split(",") if name]
    known = {s.__name__.replace("_", "-"): s for s in LOADERS}
    unknown = [name for name in wanted if name not in known]
    if unknown:
        parser.error(f"unknown series {', '.join(unknown)}: expected some of {', '.join(known)}")
    try:
        all_series = [known[name]() for name in wanted]
    except ImportError as exc:
        print(
            f"realworld: {exc.name} is not installed (pip install 'apprentice-teach[bench]')",
            file=sys.stderr,
        )
        return 2
    runners = methods()
    skip = [name for name in args.skip.split(",") if name]
    if any(name not in runners for name in skip):
        parser.error(f"--skip: expected some of {', '.join(runners)}, got {args.skip}")
    runners = {name: run for name, run in runners.items() if name not in skip}
    table: dict[str, dict[str, tuple[float, float, int]]] = {}
    for series in all_series:
        header, frames = feature_log(series)
        if args.write is not None:
            args.write.mkdir(parents=True, exist_ok=True)
            write_log(args.write / f"{series.name}.features.jsonl", header, frames)
        n = len(series.values)
        margin = max(MARGIN_FRACTION * n, 1.0) / RATE
        truth = [c / RATE for c in series.changes]
        table[series.name] = {}
        seconds = {}
        for name, run in runners.items():
            start = time.perf_counter()
            found = run(list(header.features), frames)
            seconds[name] = time.perf_counter() - start
            idx = [round(t * RATE) for t in found]
            table[series.name][name] = (
                f1(truth, found, margin),
                covering(series.changes, idx, n),
                len(found),
            )
        print(
            f"{series.name}: {n} samples from {series.source}, change points {series.changes}, "
            f"margin {margin * RATE:g} samples; seconds: "
            + ", ".join(f"{k} {v:.1f}" for k, v in seconds.items()),
            flush=True,
        )
    names = list(runners)
    print("\nF1 (series start counted) / covering / boundaries found\n")
    print("| method | " + " | ".join(table) + " | mean F1 | mean covering |")
    print("|---|" + "---|" * (len(table) + 2))
    for name in names:
        cells = [f"{v[0]:.2f} / {v[1]:.2f} / {v[2]}" for v in (table[s][name] for s in table)]
        mean_f1 = float(np.mean([table[s][name][0] for s in table]))
        mean_cov = float(np.mean([table[s][name][1] for s in table]))
        print(f"| {name} | " + " | ".join(cells) + f" | {mean_f1:.2f} | {mean_cov:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
