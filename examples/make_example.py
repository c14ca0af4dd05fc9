"""Write ``examples/hallway.features.jsonl``: a synthetic hallway-exit feature log.

Run from the repository root: ``python examples/make_example.py``. The log comes from
the seeded generator in :mod:`services.segmenter.synthetic` (walls left and right in
[0, 2.5] m at 10 Hz; true boundaries at 20, 45 and 70 s), so re-running it rewrites the
same bytes. Try it with ``apprentice segment examples/hallway.features.jsonl``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from protocol.featurelog import write_log
from services.segmenter.synthetic import hallway_demo

OUT = Path(__file__).resolve().parent / "hallway.features.jsonl"


def main() -> int:
    """Generate the example log and say where it went and what it holds."""
    demo = hallway_demo()
    header = demo.header(robot="r1", demo="hallway-1", name="hallway exit (synthetic)")
    write_log(OUT, header, demo.frames(robot="r1", demo="hallway-1"))
    print(
        f"wrote {OUT} ({OUT.stat().st_size // 1024} KiB, {demo.t.size} frames); "
        f"true boundaries at {', '.join(f'{t:g}' for t in demo.boundaries)} s",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
