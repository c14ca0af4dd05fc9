"""Read a mirror recording (``.rrd``) back into plain Python, for tests and tools.

``read_rrd(path)`` gives, per entity path, its rows in time order: the simulation time
(``None`` for static rows) and each component's values, keyed as Rerun names them
(``"Boxes2D:labels"``, ``"Scalars:scalars"``). It reads the first recording store of
the file with :class:`rerun.chunk.RrdReader`; blueprints are skipped.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
from rerun.chunk import RrdReader

from protocol.errors import ApprenticeError
from services.mirror.paths import TIMELINE


@dataclass(frozen=True)
class Row:
    """One logged row of an entity: its time in sim seconds (None when static) and data."""

    t: float | None
    components: dict[str, Any]
    row_id: bytes

    def get(self, component: str) -> Any:
        """The values of ``component`` (a list), or None when this row does not carry it."""
        return self.components.get(component)


def read_rrd(path: str | Path) -> dict[str, list[Row]]:
    """Rows of every entity in the recording at ``path``: static first, then by time."""
    path = Path(path)
    if not path.is_file():
        raise ApprenticeError(f"no recording at {path}")
    try:
        chunks = RrdReader(path).stream().to_chunks()
    except (ValueError, OSError) as exc:
        raise ApprenticeError(f"cannot read the Rerun recording {path}: {exc}") from None
    rows: dict[str, list[Row]] = defaultdict(list)
    for chunk in chunks:
        batch = chunk.to_record_batch()
        names = batch.schema.names
        times: list[float | None]
        if TIMELINE in names:
            nanos = batch.column(TIMELINE).cast(pa.int64()).to_pylist()
            times = [None if n is None else n / 1e9 for n in nanos]
        else:
            times = [None] * batch.num_rows
        ids = batch.column("rerun.controls.RowId").to_pylist()
        data = {n: batch.column(n).to_pylist() for n in names if ":" in n}
        for i in range(batch.num_rows):
            values = {n: col[i] for n, col in data.items() if col[i] is not None}
            rows[chunk.entity_path].append(Row(times[i], values, bytes(ids[i])))
    for entity_rows in rows.values():
        # Row ids grow with logging order, so equal times keep the order they were logged in.
        entity_rows.sort(key=lambda r: (r.t is not None, r.t or 0.0, r.row_id))
    return dict(rows)


def latest(rows: list[Row], component: str, at: float | None = None) -> Any:
    """What the viewer shows for ``component`` at time ``at`` (the end when None)."""
    found = None
    for row in rows:
        if at is not None and row.t is not None and row.t > at:
            break
        if "Clear:is_recursive" in row.components:
            found = None
        elif component in row.components:
            found = row.components[component]
    return found


def series(rows: list[Row], component: str = "Scalars:scalars") -> list[tuple[float, float | None]]:
    """``(t, value)`` of a scalar entity's temporal rows; an empty (cleared) row gives None."""
    out: list[tuple[float, float | None]] = []
    for row in rows:
        if row.t is None or component not in row.components:
            continue
        values = row.components[component]
        out.append((row.t, values[0] if values else None))
    return out
