"""Development data beyond level shifts, scored: every method beside ClaSS and BOCPD.

Run from the repository root (ClaSS needs the ``bench`` extra)::

    .venv/bin/python benchmarks/devdata.py                # 5 seeds of each generator
    .venv/bin/python benchmarks/devdata.py --seeds 10 --baselines ""

Data: :mod:`services.segmenter.devdata` (pattern changes, small shifts in slow
signals, one of several features changing; seeded, 10 Hz). Each method runs
``Segmenter.run`` with its default parameters; ClaSS and BOCPD are the suite's baselines
(:mod:`services.demo.evaluation.baselines`, their stated rules). Scores: F1 with the project's
one-to-one matching within ``--margin`` seconds, pooled over the seeds of a generator.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from services.demo.evaluation.baselines import BASELINES
from services.demo.evaluation.score import match
from services.segmenter.core import Segmenter
from services.segmenter.devdata import GENERATORS
from services.segmenter.methods import METHODS


def f1(hits: int, found: int, truth: int) -> float:
    """F1 of ``hits`` among ``found`` against ``truth`` (1 when both are empty)."""
    if not found and not truth:
        return 1.0
    if not found or not truth or not hits:
        return 0.0
    p, r = hits / found, hits / truth
    return 2 * p * r / (p + r)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=5, help="seeds per generator")
    parser.add_argument("--margin", type=float, default=2.0, help="seconds a match may be off")
    parser.add_argument("--baselines", default="ClaSS,BOCPD", help="comma-separated, or empty")
    args = parser.parse_args(argv)
    wanted = [b for name, b in BASELINES.items() if name in args.baselines.split(",")]
    names = [*METHODS, *(b.name for b in wanted)]
    print("| data | seeds | truth | " + " | ".join(f"F1 {n}" for n in names) + " |")
    print("|---|---|---|" + "---|" * len(names))
    for label, generate in GENERATORS.items():
        tally = {n: [0, 0] for n in names}  # hits, found
        truth = 0
        for seed in range(args.seeds):
            demo = generate(seed)
            frames = list(demo.frames())
            true = demo.boundaries.tolist()
            truth += len(true)
            for name, method in METHODS.items():
                result = Segmenter(demo.specs, method.params).run(frames)
                found = [b.t for b in result.boundaries]
                tally[name][0] += len(match(true, found, args.margin))
                tally[name][1] += len(found)
            for baseline in wanted:
                times = baseline.run(demo.specs, frames).times
                tally[baseline.name][0] += len(match(true, times, args.margin))
                tally[baseline.name][1] += len(times)
        row = " | ".join(f"{f1(h, n, truth):.2f}" for h, n in tally.values())
        print(f"| {label} | {args.seeds} | {truth} | {row} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
