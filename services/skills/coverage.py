"""Whether a context track covers a stretch of time, and what to do with one that does not.

A segment's signature is computed from the track samples between its start and end, so
a track that misses part of a demonstration (the skills service started after it, was
restarted during it, or the robot's messages stopped) gives signatures of nothing: a
segment with no samples looks like ``open-space``. :func:`check_cover` says, for a
stretch, whether the samples cover it; a stretch they do not cover is never labeled,
and a demonstration they do not cover is refused (:func:`write_refusal`) instead of
entering the repertoire.

The bounds are stated in ticks of the track's rate, not fitted to any run: the first
sample may come at most :data:`EDGE_TICKS` ticks after the stretch starts (and the last
as much before its end), no gap between samples may be longer than :data:`GAP_TICKS`,
and the gaps longer than two ticks may miss at most :data:`MISSING_FRACTION` of it.
"""

from __future__ import annotations

import itertools
import json
import time
from collections.abc import Sequence
from pathlib import Path

from services.skills.track import TrackSample

#: Ticks the first (last) sample may lie after the start (before the end) of a stretch.
EDGE_TICKS = 10
#: The longest gap between two samples, in ticks, that still counts as covered.
GAP_TICKS = 20
#: The share of a stretch that gaps (longer than two ticks) may miss.
MISSING_FRACTION = 0.10


def check_cover(
    samples: Sequence[TrackSample], t_start: float, t_end: float, rate: float
) -> str | None:
    """None when ``samples`` (the track's, in time order) cover ``[t_start, t_end]``.

    Otherwise a sentence saying what is missing, e.g. ``"no context samples between
    0.0 and 71.1 s"`` or ``"the track starts at 40.2 s, 40.2 s after 0.0 s"``.
    """
    period = 1.0 / rate
    inside = [s for s in samples if t_start - 1e-6 <= s.t <= t_end + 1e-6]
    span = f"between {t_start:.1f} and {t_end:.1f} s"
    if not inside:
        return f"no context samples {span}"
    edge = EDGE_TICKS * period
    if inside[0].t - t_start > edge:
        late = inside[0].t - t_start
        return f"the track starts at {inside[0].t:.1f} s, {late:.1f} s after {t_start:.1f} s"
    if t_end - inside[-1].t > edge:
        early = t_end - inside[-1].t
        return f"the track ends at {inside[-1].t:.1f} s, {early:.1f} s before {t_end:.1f} s"
    missing, longest, where = 0.0, 0.0, inside[0].t
    for a, b in itertools.pairwise(inside):
        gap = b.t - a.t
        if gap > 2 * period:
            missing += gap - period
        if gap > longest:
            longest, where = gap, a.t
    if longest > GAP_TICKS * period:
        return f"the track has a gap of {longest:.1f} s after {where:.1f} s ({span})"
    duration = max(t_end - t_start, period)
    if missing > MISSING_FRACTION * duration:
        share = missing / duration
        return f"the track misses {share:.0%} of the time {span} in gaps"
    return None


def write_refusal(folder: Path, record_id: str, reason: str, **details: object) -> Path:
    """Write why a demonstration was not learned to ``folder/<record_id>.json``."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{record_id}.json"
    body = {"id": record_id, "reason": reason, "refused_at": time.time(), **details}
    path.write_text(json.dumps(body, indent=1, sort_keys=True) + "\n")
    return path


def read_refusals(folder: Path) -> list[dict[str, object]]:
    """Every refusal written in ``folder`` (unreadable files skipped), by file name."""
    out: list[dict[str, object]] = []
    for path in sorted(folder.glob("*.json")) if folder.is_dir() else []:
        try:
            body = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(body, dict):
            out.append(body)
    return out
