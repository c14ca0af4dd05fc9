"""Segmenter throughput: batch (numpy) and streaming (push), against ruptures' Window.

Run from the repository root::

    /work/venv/bin/python benchmarks/segmenter.py            # 1e6 samples x 4 features

Data: :func:`services.segmenter.synthetic.make_demo` (piecewise constant/ramp features
with noise, whole-behavior gaps and short dropouts, 10 Hz). A "sample" is one value of
one feature, so a frame of 4 features is 4 samples; "per feature" is frames per second.

- batch: ``Segmenter.run_arrays`` on the whole demonstration;
- streaming: ``Segmenter.push`` for every frame, then ``finish`` (frames are built
  beforehand in chunks, outside the timing); its result is checked equal to batch;
- each is run ``--repeat`` times; the rates use the best run (like ``timeit``: on a
  shared machine the fastest run is the least disturbed), the median is printed too;
- baseline: ``ruptures.Window(model="l2", width=W)`` with ruptures' defaults otherwise
  (``jump=5``, ``min_size=2``), on the same features normalized like the segmenter and
  with invalid samples set to 0 (ruptures takes no NaN), penalty
  ``pen = 2 * d * sigma^2 * ln(n)`` (BIC-like; ``sigma`` from the median absolute first
  difference). ruptures' penalized search re-sums the cost of every breakpoint for each
  candidate (superlinear), so it runs on the first ``--ruptures-samples`` frames; its
  samples/s there are what the ratios use, which flatters ruptures on the full data.
  Its fit alone (the score curve, linear in the data) is timed too, as a lower bound
  on ruptures' cost.

Boundary quality on that same prefix (F1 within 1 s of the true boundaries) is printed
too, so the speed ratio is not read without it.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import time
from collections.abc import Sequence

import numpy as np

from services.segmenter.core import BoundaryPoint, CandidatePoint, Segmenter
from services.segmenter.synthetic import SyntheticDemo, make_demo

MARGIN = 1.0


def f1(found: np.ndarray, true: np.ndarray) -> tuple[float, float, float]:
    """Precision, recall and F1 of found boundary times against true ones (within MARGIN)."""
    if found.size == 0 or true.size == 0:
        return 0.0, 0.0, 0.0
    precision = float(np.mean([np.any(np.abs(true - x) <= MARGIN) for x in found]))
    recall = float(np.mean([np.any(np.abs(found - x) <= MARGIN) for x in true]))
    score = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return precision, recall, score


def bench_batch(demo: SyntheticDemo, repeat: int) -> tuple[list[float], list[BoundaryPoint]]:
    """Seconds of each run_arrays over the whole demonstration, and its boundaries."""
    seg = Segmenter(demo.specs)
    seg.run_arrays(demo.t[:1000], {k: v[:1000] for k, v in demo.values.items()})  # warm up
    times = []
    result = None
    for _ in range(repeat):
        start = time.perf_counter()
        result = seg.run_arrays(demo.t, demo.values)
        times.append(time.perf_counter() - start)
    assert result is not None
    return times, result.boundaries


def bench_streaming(demo: SyntheticDemo, chunk: int = 50_000) -> tuple[float, list, list]:
    """Seconds spent in push/finish for every frame, and the candidates and boundaries."""
    seg = Segmenter(demo.specs)
    frames = demo.frames()
    candidates: list[CandidatePoint] = []
    boundaries: list[BoundaryPoint] = []
    spent = 0.0
    push = seg.push
    while batch := list(itertools.islice(frames, chunk)):
        start = time.perf_counter()
        for frame in batch:
            update = push(frame)
            if update.candidates:
                candidates += update.candidates
            if update.boundaries:
                boundaries += update.boundaries
        spent += time.perf_counter() - start
    start = time.perf_counter()
    update = seg.finish()
    spent += time.perf_counter() - start
    return spent, candidates + update.candidates, boundaries + update.boundaries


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


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print a report."""
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    parser.add_argument("--samples", type=float, default=1e6, help="frames (samples per feature)")
    parser.add_argument("--features", type=int, default=4, help="features per frame")
    parser.add_argument("--repeat", type=int, default=3, help="runs of batch and of streaming")
    parser.add_argument("--ruptures-samples", type=int, default=20_000, help="frames for ruptures")
    parser.add_argument("--width", type=int, default=40, help="ruptures Window width, samples")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    n = int(args.samples)
    names = tuple(f"f{k}" for k in range(args.features))
    demo = make_demo(args.seed, names=names, duration=n / 10.0)
    n = demo.t.size
    total = n * len(names)
    print(
        f"data: {n:,} frames x {len(names)} features = {total:,} samples (seed {args.seed}), "
        f"{demo.boundaries.size:,} true boundaries"
    )

    batch_runs, batch_bounds = bench_batch(demo, args.repeat)
    stream_runs = []
    for _ in range(args.repeat):
        spent, stream_cands, stream_bounds = bench_streaming(demo)
        stream_runs.append(spent)
    reference = Segmenter(demo.specs).run_arrays(demo.t, demo.values)
    same = stream_cands == reference.candidates and stream_bounds == reference.boundaries
    m = min(args.ruptures_samples, n)
    fit_s, rpt_s, rpt_times = bench_ruptures(demo, m, args.width)

    batch_s, stream_s = min(batch_runs), min(stream_runs)
    rows = [
        ("batch run_arrays", total / batch_s, n / batch_s, _runs(batch_runs)),
        ("streaming push", total / stream_s, n / stream_s, _runs(stream_runs)),
        (f"ruptures Window (first {m:,})", m * len(names) / rpt_s, m / rpt_s, _runs([rpt_s])),
        ("  of which fit (linear part)", m * len(names) / fit_s, m / fit_s, _runs([fit_s])),
    ]
    print(f"\n{'':30} {'samples/s':>14} {'per feature':>14}  seconds")
    for name, rate, per, note in rows:
        print(f"{name:30} {rate:14,.0f} {per:14,.0f}  {note}")
    rpt_rate = rows[2][1]
    print(f"\nbatch / ruptures     = {rows[0][1] / rpt_rate:,.0f}x")
    print(f"streaming / ruptures = {rows[1][1] / rpt_rate:,.0f}x")
    print(
        f"(against ruptures' fit alone: batch {rows[0][1] / rows[3][1]:,.0f}x, "
        f"streaming {rows[1][1] / rows[3][1]:,.0f}x)"
    )
    print(
        f"streaming == batch: {same} ({len(stream_cands):,} candidates, "
        f"{len(stream_bounds):,} boundaries)"
    )
    goals_ok = rows[0][1] >= 20e6 and rows[1][2] >= 300e3
    print(
        f"goals (batch >= 20M samples/s, streaming >= 300k samples/s per feature): "
        f"{'met' if goals_ok else 'NOT met'}"
    )

    true = demo.boundaries[demo.boundaries < demo.t[m - 1]]
    ours = np.array([b.t for b in batch_bounds if b.t < demo.t[m - 1]])
    p, r, f = f1(ours, true)
    print(
        f"\nquality on the first {m:,} frames ({true.size} true boundaries, margin {MARGIN:g} s):"
    )
    print(f"  segmenter (paper defaults)  precision {p:.2f}  recall {r:.2f}  F1 {f:.2f}")
    p, r, f = f1(rpt_times, true)
    print(f"  ruptures Window width {args.width:<5} precision {p:.2f}  recall {r:.2f}  F1 {f:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
