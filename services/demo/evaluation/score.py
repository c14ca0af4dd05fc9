"""Scoring found boundaries against ground truth: precision, recall and F1 within a margin.

A found boundary is a true positive when it is matched one-to-one to a ground-truth
boundary no more than ``margin`` seconds away. The matching is a maximum one-to-one
matching: on a line, taking the ground-truth times in order and giving each the
earliest still-unmatched found time inside its window is optimal (the usual interval
scheduling exchange argument), so no assignment solver is needed.

Don't-care events (a corner turned while the behavior label stays the same) are
excluded: after the matching, a found boundary left unmatched that lies within
``margin`` of a don't-care time counts neither as a hit nor as a false positive (it
is dropped from ``found``). A found boundary near both a true boundary and a
don't-care goes to the true boundary first.

Conventions for empty sets (stated so a reader can check a table): with no found
boundaries precision is 1 (nothing claimed, nothing wrong); with no ground truth recall
is 1; F1 is 0 when either is 0 and the other set is not empty, 1 when both sets are empty.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from protocol.errors import ApprenticeError

#: The margin the issue fixes for every table, seconds.
DEFAULT_MARGIN = 2.0


@dataclass(frozen=True)
class Score:
    """Precision, recall and F1 of ``found`` against ``truth`` within ``margin`` seconds."""

    precision: float
    recall: float
    f1: float
    margin: float
    found: int
    truth: int
    matched: list[tuple[float, float]] = field(default_factory=list)  # (truth t, found t)
    false_positives: list[float] = field(default_factory=list)
    missed: list[float] = field(default_factory=list)
    #: Found boundaries excluded as lying at a don't-care event.
    ignored: list[float] = field(default_factory=list)

    def as_dict(self) -> dict[str, object]:
        """Plain data for JSON."""
        return {
            "precision": self.precision,
            "recall": self.recall,
            "f1": self.f1,
            "margin": self.margin,
            "found": self.found,
            "truth": self.truth,
            "matched": [list(pair) for pair in self.matched],
            "false_positives": list(self.false_positives),
            "missed": list(self.missed),
            "ignored": list(self.ignored),
        }


def match(
    truth: Sequence[float], found: Sequence[float], margin: float
) -> list[tuple[float, float]]:
    """A maximum one-to-one matching of ``truth`` to ``found`` times within ``margin``."""
    if not margin >= 0:
        raise ApprenticeError(f"margin must be a non-negative number of seconds, got {margin!r}")
    found_sorted = sorted(found)
    used = [False] * len(found_sorted)
    pairs: list[tuple[float, float]] = []
    start = 0  # found times before truth - margin can never match a later truth
    for t in sorted(truth):
        while start < len(found_sorted) and found_sorted[start] < t - margin - 1e-9:
            start += 1
        for j in range(start, len(found_sorted)):
            if found_sorted[j] > t + margin + 1e-9:
                break
            if not used[j]:
                used[j] = True
                pairs.append((t, found_sorted[j]))
                break
    return pairs


def score(
    truth: Sequence[float],
    found: Sequence[float],
    margin: float = DEFAULT_MARGIN,
    dont_care: Sequence[float] = (),
) -> Score:
    """Score ``found`` boundary times against ``truth`` times (seconds) within ``margin``.

    Unmatched found times within ``margin`` of a ``dont_care`` time are left out.
    """
    pairs = match(truth, found, margin)
    matched_found = sorted(f for _, f in pairs)
    left = list(found)
    for f in matched_found:
        left.remove(f)
    ignored = sorted(f for f in left if any(abs(f - d) <= margin + 1e-9 for d in dont_care))
    if ignored:
        kept = list(found)
        for f in ignored:
            kept.remove(f)
        found = kept
    n_match = len(pairs)
    precision = n_match / len(found) if found else 1.0
    recall = n_match / len(truth) if truth else 1.0
    if not found and not truth:
        f1 = 1.0
    elif precision + recall == 0:
        f1 = 0.0
    else:
        f1 = 2 * precision * recall / (precision + recall)
        if (not found) or (not truth):
            f1 = 0.0
    remaining_found = list(found)
    remaining_truth = list(truth)
    for t, f in pairs:
        remaining_found.remove(f)
        remaining_truth.remove(t)
    return Score(
        precision=precision,
        recall=recall,
        f1=f1,
        margin=margin,
        found=len(found),
        truth=len(truth),
        matched=pairs,
        false_positives=sorted(remaining_found),
        missed=sorted(remaining_truth),
        ignored=ignored,
    )
