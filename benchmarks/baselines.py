"""Time of each baseline on one 300 s, 4-feature demonstration, against decoding its log.

Run from the repository root::

    .venv/bin/python benchmarks/baselines.py                 # seed 0, best of 3
    .venv/bin/python benchmarks/baselines.py --cold-jit      # + ClaSS's first call, no cache

Data: :func:`services.segmenter.synthetic.make_demo` (4 features, 300 s at 10 Hz, noise,
whole-behavior gaps, short dropouts), written as a feature log to a temporary file.

- baseline of the run: ``protocol.featurelog.read_log`` of that file (decoding 3000
  frames), the work every offline method does before it starts;
- each baseline in :data:`services.demo.evaluation.baselines.BASELINES`: ``run(specs, frames)``
  (its signal rule included); the first call is timed apart (ClaSS's numba functions
  load from their cache or compile then), then the best of ``--repeat`` runs, like
  ``timeit`` (on a shared machine the fastest run is the least disturbed);
- ratios: baseline seconds / decode seconds, both from this run. F1 within 2 s against
  the demo's true boundaries is printed beside them, so a speed is not read alone;
- ``--cold-jit``: ClaSS's first call in a fresh interpreter with ``NUMBA_CACHE_DIR``
  an empty directory, i.e. what a first ``apprentice demo`` after install pays.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from protocol.featurelog import read_log, write_log
from services.demo.evaluation.baselines import BASELINES
from services.demo.evaluation.score import score
from services.segmenter.synthetic import make_demo

COLD = """
import time
from services.demo.evaluation.baselines import BASELINES
from protocol.featurelog import read_log
log = read_log({path!r})
t = time.perf_counter()
BASELINES["ClaSS"].run(list(log.header.features), list(log.frames))
print(time.perf_counter() - t)
"""


def best_of(repeat: int, fn: Callable[[], object]) -> float:
    """The fastest of ``repeat`` timed calls of ``fn()``."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def main(argv: list[str] | None = None) -> int:
    """Time every baseline and print the table."""
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--seed", type=int, default=0, help="demonstration seed")
    parser.add_argument("--duration", type=float, default=300.0, help="seconds of demonstration")
    parser.add_argument("--repeat", type=int, default=3, help="timed runs per baseline")
    parser.add_argument(
        "--cold-jit", action="store_true", help="also time ClaSS's first call with no numba cache"
    )
    args = parser.parse_args(argv)

    demo = make_demo(args.seed, names=("f0", "f1", "f2", "f3"), duration=args.duration)
    truth = [float(t) for t in demo.boundaries]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.features.jsonl"
        write_log(path, demo.header(), demo.frames())
        decode = best_of(args.repeat, lambda: read_log(path))
        log = read_log(path)
        specs, frames = list(log.header.features), list(log.frames)
        print(
            f"demonstration: {len(frames)} frames x {len(specs)} features "
            f"({args.duration:g} s at {demo.rate:g} Hz), {len(truth)} true boundaries"
        )
        print(f"decode (read_log): {decode * 1e3:.1f} ms (the baseline of this run)\n")
        print("| baseline | first call | best run | x decode | found | F1 (2 s) |")
        print("|---|---|---|---|---|---|")
        for baseline in BASELINES.values():
            start = time.perf_counter()
            result = baseline.run(specs, frames)
            first = time.perf_counter() - start
            if not result.available:
                print(f"| {baseline.name} | {result.note} | | | | |")
                continue
            best = best_of(args.repeat, lambda b=baseline: b.run(specs, frames))
            f1 = score(truth, result.times, 2.0).f1
            print(
                f"| {baseline.name} | {first:.3f} s | {best:.3f} s | {best / decode:.1f} | "
                f"{len(result.times)} | {f1:.2f} |"
            )
        if args.cold_jit and "ClaSS" in BASELINES:
            with tempfile.TemporaryDirectory() as cache:
                env = dict(os.environ, NUMBA_CACHE_DIR=cache)
                out = subprocess.run(
                    [sys.executable, "-c", COLD.format(path=str(path))],
                    env=env,
                    capture_output=True,
                    text=True,
                    check=True,
                )
                print(f"\nClaSS first call, empty numba cache: {float(out.stdout):.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
