"""Segmenter throughput and quality: ``robust`` and ``paper`` streaming, against ruptures' Window.

Run from the repository root::

    .venv/bin/python benchmarks/segmenter.py                  # 2e5 frames x 4 features
    .venv/bin/python benchmarks/segmenter.py --samples 1e6    # the issue's upper size

Data: :func:`services.segmenter.synthetic.make_demo` (piecewise constant/ramp features
with noise, whole-behavior gaps and short dropouts, 10 Hz; seeded). A "sample" is one
value of one feature, so a frame of 4 features is 4 samples; "frames/s" is samples per
second per feature.

- ``robust`` (the default method) and ``paper`` (Algorithm 1): ``Segmenter.run`` over
  every frame (``push`` per frame, then ``finish``; there is one implementation, the
  streaming one). Frames are built in chunks by the iterator ``run`` consumes; the time
  spent building them is measured and subtracted, so the rate is the segmenter's own.
  Each is run ``--repeat`` times: the rates use the best run (like ``timeit``: on a
  shared machine the fastest run is the least disturbed); the median is printed too,
  and the best CPU time (``process_time``), which other load disturbs less.
- baseline: ``ruptures.Window(model="l2", width=W)`` with ruptures' defaults otherwise
  (``jump=5``, ``min_size=2``), on the same features normalized like the segmenter and
  with invalid samples set to 0 (ruptures takes no NaN), penalty
  ``pen = 2 * d * sigma^2 * ln(n)`` (BIC-like; ``sigma`` from the median absolute first
  difference). ruptures' penalized search re-sums the cost of every breakpoint for each
  candidate (superlinear), so it runs on the first ``--ruptures-samples`` frames; its
  samples/s there are what the ratios use, which flatters ruptures on the full data. Its
  fit alone (the score curve, linear in the data) is timed too, as a lower bound.

Quality: precision, recall and F1 against the synthetic truth with the project's
one-to-one matching (:func:`services.demo.evaluation.score.match`) within ``--margin`` seconds
(the issue's 2 s), for both methods on the whole data and for all three on the prefix
ruptures ran on; and each method's detection delay (boundary time to the frame that
made it certain, ``Result.emitted``), median and p99.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from protocol.messages import FeatureFrame
from services.demo.evaluation.score import DEFAULT_MARGIN, match
from services.segmenter.core import Result, Segmenter
from services.segmenter.methods import METHODS
from services.segmenter.synthetic import SyntheticDemo, make_demo

METHOD_NAMES = ("robust", "paper")
CHUNK = 20_000


class TimedFrames:
    """The demonstration's frames, built ``CHUNK`` at a time; ``building`` is the time
    spent building them (to subtract from a run that consumed them)."""

    def __init__(self, demo: SyntheticDemo) -> None:
        self._source = demo.frames()
        self.building = 0.0
        self.building_cpu = 0.0

    def __iter__(self) -> Iterator[FeatureFrame]:
        while True:
            start, start_cpu = time.perf_counter(), time.process_time()
            chunk = list(itertools.islice(self._source, CHUNK))
            self.building += time.perf_counter() - start
            self.building_cpu += time.process_time() - start_cpu
            if not chunk:
                return
            yield from chunk


@dataclass(frozen=True)
class Quality:
    """Precision, recall and F1 of found boundary times against the true ones."""

    precision: float
    recall: float
    f1: float
    found: int
    truth: int


def quality(found: Sequence[float], truth: Sequence[float], margin: float) -> Quality:
    """Score with the project's one-to-one matching within ``margin`` seconds."""
    hits = len(match(truth, found, margin))
    p = hits / len(found) if found else 1.0
    r = hits / len(truth) if truth else 1.0
    f = 2 * p * r / (p + r) if p + r and found and truth else float(not found and not truth)
    return Quality(p, r, f, len(found), len(truth))


def bench_method(
    demo: SyntheticDemo, method: str, repeat: int
) -> tuple[list[float], list[float], Result]:
    """Wall and CPU seconds of each ``Segmenter.run`` over the whole demonstration, and
    its result."""
    params = METHODS[method].params
    Segmenter(demo.specs, params).run(itertools.islice(demo.frames(), 2000))  # warm up
    seconds: list[float] = []
    cpu: list[float] = []
    result = Result()
    for _ in range(repeat):
        frames = TimedFrames(demo)
        seg = Segmenter(demo.specs, params)
        start, start_cpu = time.perf_counter(), time.process_time()
        result = seg.run(frames)
        seconds.append(time.perf_counter() - start - frames.building)
        cpu.append(time.process_time() - start_cpu - frames.building_cpu)
    return seconds, cpu, result


def bench_ruptures(
    demo: SyntheticDemo, samples: int, width: int
) -> tuple[float, float, np.ndarray]:
    """Seconds of ruptures Window fit, and of fit + predict, on the first ``samples``
    frames, and its boundary times."""
    import ruptures

    columns = []
    for spec in demo.specs:
        x = (demo.values[spec.name][:samples] - spec.low) / (spec.high - spec.low)
        columns.append(np.nan_to_num(np.clip(x, 0.0, 1.0), nan=0.0))
    signal = np.column_stack(columns)
    n, d = signal.shape
    sigma = float(np.median(np.abs(np.diff(signal, axis=0)))) / (0.6745 * np.sqrt(2.0))
    pen = 2.0 * d * max(sigma, 1e-6) ** 2 * np.log(n)
    start = time.perf_counter()
    algo = ruptures.Window(model="l2", width=width).fit(signal)
    fitted = time.perf_counter() - start
    bkps = algo.predict(pen=pen)
    spent = time.perf_counter() - start
    return fitted, spent, demo.t[np.array(bkps[:-1], dtype=int)]


def _runs(seconds: list[float]) -> str:
    if len(seconds) == 1:
        return f"{seconds[0]:.3f}"
    return f"best {min(seconds):.3f}, median {statistics.median(seconds):.3f} of {len(seconds)}"


def _delays(result: Result) -> str:
    finite = sorted(
        e - b.t for b, e in zip(result.boundaries, result.emitted, strict=True) if e < 1e300
    )
    if not finite:
        return "no boundary"
    p99 = finite[min(len(finite) - 1, int(0.99 * len(finite)))]
    return f"median {statistics.median(finite):.2f} s, p99 {p99:.2f} s, max {finite[-1]:.2f} s"


def _quality_row(name: str, q: Quality) -> str:
    return (
        f"  {name:24} precision {q.precision:.3f}  recall {q.recall:.3f}  F1 {q.f1:.3f}  "
        f"({q.found:,} found / {q.truth:,} true)"
    )


def build_parser() -> argparse.ArgumentParser:
    """The benchmark's command line."""
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    parser.add_argument(
        "--samples", type=float, default=2e5, help="frames (samples per feature), 1e3..1e7"
    )
    parser.add_argument("--features", type=int, default=4, help="features per frame, 1..16")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each method")
    parser.add_argument("--ruptures-samples", type=int, default=20_000, help="frames for ruptures")
    parser.add_argument("--width", type=int, default=40, help="ruptures Window width, samples")
    parser.add_argument(
        "--margin", type=float, default=DEFAULT_MARGIN, help="F1 matching margin, seconds"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic data")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print a report."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not 1e3 <= args.samples <= 1e7:
        parser.error(f"--samples must be in 1e3..1e7 frames, got {args.samples:g}")
    if not 1 <= args.features <= 16:
        parser.error(f"--features must be in 1..16, got {args.features}")
    if args.repeat < 1 or args.ruptures_samples < 100 or args.width < 4 or args.margin < 0:
        parser.error(
            "expected --repeat >= 1, --ruptures-samples >= 100, --width >= 4, --margin >= 0"
        )
    n = int(args.samples)
    names = tuple(f"f{k}" for k in range(args.features))
    demo = make_demo(args.seed, names=names, duration=n / 10.0)
    n = demo.t.size
    total = n * len(names)
    print(
        f"data: {n:,} frames x {len(names)} features = {total:,} samples (seed {args.seed}), "
        f"{demo.boundaries.size:,} true boundaries"
    )

    runs: dict[str, list[float]] = {}
    cpu: dict[str, list[float]] = {}
    results: dict[str, Result] = {}
    for method in METHOD_NAMES:
        runs[method], cpu[method], results[method] = bench_method(demo, method, args.repeat)
    m = min(args.ruptures_samples, n)
    fit_s, rpt_s, rpt_times = bench_ruptures(demo, m, args.width)

    def rate(seconds: float, frames: int = n) -> float:
        return frames * len(names) / seconds

    print(f"\n{'':32} {'samples/s':>14} {'frames/s':>12}  seconds")
    rows: list[tuple[str, float, str]] = [
        (f"{method} Segmenter.run", rate(min(runs[method])), _runs(runs[method]))
        for method in METHOD_NAMES
    ]
    rows += [
        (f"ruptures Window (first {m:,})", rate(rpt_s, m), _runs([rpt_s])),
        ("  of which fit (linear part)", rate(fit_s, m), _runs([fit_s])),
    ]
    for name, samples_s, note in rows:
        print(f"{name:32} {samples_s:14,.0f} {samples_s / len(names):12,.0f}  {note}")
    robust, paper, rpt, fit = (r[1] for r in rows)
    medians = {k: rate(statistics.median(v)) for k, v in runs.items()}
    print(
        f"\nrobust / paper    = {robust / paper:.3f} (best runs), "
        f"{medians['robust'] / medians['paper']:.3f} (median runs)"
    )
    print(
        f"robust / ruptures = {robust / rpt:,.1f}x (best), {medians['robust'] / rpt:,.1f}x "
        f"(median); against ruptures' fit alone {robust / fit:,.2f}x"
    )
    print(f"paper / ruptures  = {paper / rpt:,.1f}x (best)")
    cpu_rates = {k: rate(min(v)) for k, v in cpu.items()}
    print(
        "CPU time (process_time, less disturbed by other load): "
        + ", ".join(f"{k} {r:,.0f} samples/s" for k, r in cpu_rates.items())
        + f"; robust / paper = {cpu_rates['robust'] / cpu_rates['paper']:.3f}"
    )

    truth = demo.boundaries.tolist()
    print(f"\nquality on all {n:,} frames (margin {args.margin:g} s):")
    for method in METHOD_NAMES:
        found = [b.t for b in results[method].boundaries]
        print(_quality_row(method, quality(found, truth, args.margin)))
    end = float(demo.t[m - 1])
    prefix_truth = [t for t in truth if t < end]
    print(f"quality on the first {m:,} frames (ruptures' prefix):")
    for method in METHOD_NAMES:
        found = [b.t for b in results[method].boundaries if b.t < end]
        print(_quality_row(method, quality(found, prefix_truth, args.margin)))
    print(
        _quality_row(
            f"ruptures Window w={args.width}",
            quality(rpt_times.tolist(), prefix_truth, args.margin),
        )
    )
    print("detection delay (boundary time to the frame that made it certain):")
    for method in METHOD_NAMES:
        print(f"  {method:24} {_delays(results[method])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
