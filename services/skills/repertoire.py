"""The behavior repertoire: segment signatures of every demonstration, clustered.

Clustering is agglomerative with average linkage under :func:`signature.distance`:
start with one cluster per segment, repeatedly merge the two clusters whose mean
pairwise distance is smallest, and stop when that is above ``threshold``
(:data:`THRESHOLD`). Ties break by the order segments were added, so the result is
deterministic. Every cluster is a behavior; its name is proposed from its centre
(:mod:`services.skills.naming`) unless the teacher renamed it.

The repertoire is a JSON file that grows with every demonstration (:meth:`add_demo`
re-clusters everything). Behavior ids stay stable across re-clusterings: a new cluster
takes the id (and the teacher's name) of the old behavior it shares most segments with.
A new segment is labeled online with :meth:`assign`: the behavior whose members lie
nearest on average, or a new one when none lies within ``threshold``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import msgspec
import numpy as np

from protocol.errors import ApprenticeError
from protocol.messages import BehaviorInfo
from services.skills.naming import propose_name
from services.skills.signature import Signature, centre, distance

FORMAT = "apprentice-skills-repertoire"
#: Average-linkage distance above which two clusters stay apart.
THRESHOLD = 0.10


class SegmentRecord(msgspec.Struct):
    """One labeled segment of a stored demonstration."""

    index: int
    t_start: float
    t_end: float
    signature: Signature
    behavior: str = ""
    #: The candidates of the boundary that closed it, ``feature:kind`` (none for the last).
    ended_by: list[str] = []
    #: The behavior's name when labeled (kept for performances, whose new behaviors the
    #: repertoire does not hold).
    name: str = ""


class DemoRecord(msgspec.Struct):
    """A demonstration the repertoire learned from; ``track`` is relative to the file."""

    id: str
    robot: str
    demo: str
    world: str
    segments: list[SegmentRecord]
    name: str = ""
    salient: list[str] = []
    track: str = ""
    #: Who published its boundaries (the segmenter publisher's zid/eid); "" when not known.
    source: str = ""


class Behavior(msgspec.Struct):
    """One behavior: its id, name (proposed or the teacher's), members and centre."""

    id: str
    name: str
    proposed: str
    members: list[tuple[str, int]]
    centre: Signature
    renamed: bool = False


class RepertoireFile(msgspec.Struct):
    """The file's contents."""

    threshold: float = THRESHOLD
    linkage: str = "average"
    demos: list[DemoRecord] = []
    behaviors: list[Behavior] = []
    next_id: int = 1
    format: str = FORMAT
    version: int = 1


@dataclass(frozen=True)
class Assignment:
    """Where a signature falls: the behavior id and name, how far, and whether it is new."""

    behavior: str
    name: str
    distance: float
    new: bool


def cluster(signatures: list[Signature], threshold: float) -> list[list[int]]:
    """Average-linkage agglomerative clusters of ``signatures`` (lists of indices, sorted).

    The linkage matrix is updated by the Lance-Williams rule for average linkage
    (the merged row is the size-weighted mean of the two rows), so each merge costs
    O(n) rather than recomputing every pairwise mean.
    """
    n = len(signatures)
    if n == 0:
        return []
    link = np.full((n, n), np.inf)
    for i in range(n):
        for j in range(i + 1, n):
            link[i, j] = link[j, i] = distance(signatures[i], signatures[j])
    members: dict[int, list[int]] = {i: [i] for i in range(n)}
    alive = np.ones(n, dtype=bool)
    while len(members) > 1:
        masked = np.where(alive[:, None] & alive[None, :], link, np.inf)
        flat = int(np.argmin(masked))  # first minimum in row-major order: deterministic
        a, b = divmod(flat, n)
        if not masked[a, b] <= threshold:
            break
        a, b = min(a, b), max(a, b)
        na, nb = len(members[a]), len(members[b])
        row = (na * link[a] + nb * link[b]) / (na + nb)
        link[a, :] = row
        link[:, a] = row
        link[a, a] = np.inf
        alive[b] = False
        link[b, :] = np.inf
        link[:, b] = np.inf
        members[a] = sorted(members[a] + members.pop(b))
    return sorted(members.values(), key=lambda m: m[0])


class Repertoire:
    """The repertoire in memory, loaded from and saved to one JSON file."""

    def __init__(self, data: RepertoireFile | None = None, path: Path | None = None) -> None:
        self.data = data or RepertoireFile()
        self.path = path
        # Behaviors founded online since the last re-clustering: (id, name, signatures).
        self._provisional: list[tuple[str, str, list[Signature]]] = []

    # --- file -------------------------------------------------------------------------------

    @classmethod
    def load(cls, path: Path) -> Repertoire:
        """The repertoire in ``path``; a missing file is an empty repertoire."""
        path = Path(path)
        if not path.exists():
            return cls(RepertoireFile(), path)
        try:
            data = msgspec.json.decode(path.read_bytes(), type=RepertoireFile)
        except (msgspec.ValidationError, msgspec.DecodeError) as exc:
            raise ApprenticeError(f"{path}: not a {FORMAT} file: {exc}") from None
        if data.format != FORMAT:
            raise ApprenticeError(f"{path}: format {data.format!r}, expected {FORMAT!r}")
        return cls(data, path)

    def save(self, path: Path | None = None) -> Path:
        """Write the file (atomically: a reader never sees half of it); returns its path."""
        target = Path(path or self.path or "repertoire.json")
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_suffix(target.suffix + ".tmp")
        tmp.write_bytes(msgspec.json.format(msgspec.json.encode(self.data), indent=2) + b"\n")
        os.replace(tmp, target)
        self.path = target
        return target

    # --- queries ------------------------------------------------------------------------------

    @property
    def behaviors(self) -> list[Behavior]:
        """Every behavior, in id order."""
        return self.data.behaviors

    def behavior(self, behavior_id: str) -> Behavior:
        """The behavior ``behavior_id``; an unknown id lists the valid ones."""
        for b in self.data.behaviors:
            if b.id == behavior_id:
                return b
        valid = ", ".join(f"{b.id} ({b.name})" for b in self.data.behaviors) or "none yet"
        raise ApprenticeError(f"no behavior {behavior_id!r} in the repertoire: valid are {valid}")

    def find(self, id_or_name: str) -> Behavior:
        """A behavior by id or by its current name."""
        for b in self.data.behaviors:
            if id_or_name in (b.id, b.name):
                return b
        return self.behavior(id_or_name)  # raises, listing the valid ones

    def demo_ids(self) -> list[str]:
        """The ids of the stored demonstrations, in the order they were added."""
        return [d.id for d in self.data.demos]

    def unique_demo_id(self, wanted: str) -> str:
        """``wanted``, or ``wanted-2``, ``-3``... if a stored demonstration has that id."""
        return _unique_in(wanted, set(self.demo_ids()))

    def info(self) -> list[BehaviorInfo]:
        """The behaviors as bus messages."""
        return [
            BehaviorInfo(
                behavior=b.id,
                name=b.name,
                proposed=b.proposed,
                segments=len(b.members),
                centre=dict(b.centre.values),
            )
            for b in self.data.behaviors
        ]

    def _signatures_of(self, b: Behavior) -> list[Signature]:
        by_key = {(d.id, s.index): s.signature for d in self.data.demos for s in d.segments}
        return [by_key[(demo, index)] for demo, index in b.members if (demo, index) in by_key]

    def assign(self, sig: Signature) -> Assignment:
        """The behavior ``sig`` belongs to (average linkage), or a new one founded for it.

        A new behavior is provisional: later segments of the same demonstration can join
        it, and the next re-clustering (:meth:`add_demo`) makes it permanent or merges it.
        """
        best: tuple[float, str, str, list[Signature]] | None = None
        candidates = [(b.id, b.name, self._signatures_of(b)) for b in self.data.behaviors]
        for bid, name, members in [*candidates, *self._provisional]:
            if not members:
                continue
            link = sum(distance(sig, m) for m in members) / len(members)
            if best is None or link < best[0] - 1e-12:
                best = (link, bid, name, members)
        if best is not None and best[0] <= self.data.threshold:
            provisional = any(bid == best[1] for bid, _, _ in self._provisional)
            if provisional:
                best[3].append(sig)
            return Assignment(best[1], best[2], round(best[0], 4), provisional)
        bid = f"b{self.data.next_id + len(self._provisional)}"
        taken = {b.name for b in self.data.behaviors} | {n for _, n, _ in self._provisional}
        name = _unique_in(propose_name(sig), taken)
        self._provisional.append((bid, name, [sig]))
        return Assignment(bid, name, round(best[0], 4) if best else 0.0, True)

    # --- changes ------------------------------------------------------------------------------

    def rename(self, id_or_name: str, name: str) -> Behavior:
        """Give a behavior the teacher's name; another behavior's name is refused."""
        b = self.find(id_or_name)
        for other in self.data.behaviors:
            if other is not b and other.name == name:
                raise ApprenticeError(
                    f"behavior {other.id} is already called {name!r}: choose another name"
                )
        b.name, b.renamed = name, True
        return b

    def add_demo(self, record: DemoRecord) -> DemoRecord:
        """Add a demonstration, re-cluster every segment, and label the record's segments."""
        if record.id in self.demo_ids():
            raise ApprenticeError(f"demonstration {record.id!r} is already in the repertoire")
        self.data.demos.append(record)
        self.recluster()
        return record

    def recluster(self) -> None:
        """Cluster every stored segment again; keep ids and teacher names of matched behaviors."""
        self._provisional.clear()
        keys = [(d.id, s.index) for d in self.data.demos for s in d.segments]
        segs = [s for d in self.data.demos for s in d.segments]
        groups = cluster([s.signature for s in segs], self.data.threshold)
        old = {b.id: b for b in self.data.behaviors}
        old_of = {tuple(m): b.id for b in self.data.behaviors for m in b.members}
        # Largest clusters choose first, so a split keeps the id on its bigger part.
        order = sorted(range(len(groups)), key=lambda g: (-len(groups[g]), groups[g][0]))
        used: set[str] = set()
        made: list[Behavior] = []
        for g in order:
            members = [keys[i] for i in groups[g]]
            votes: dict[str, int] = {}
            for m in members:
                prior = old_of.get(m)
                if prior is not None and prior not in used:
                    votes[prior] = votes.get(prior, 0) + 1
            centre_sig = centre([segs[i].signature for i in groups[g]])
            proposed = propose_name(centre_sig)
            if votes:
                bid = max(sorted(votes), key=lambda k: votes[k])
                prev = old[bid]
                renamed, name = prev.renamed, prev.name if prev.renamed else ""
            else:
                bid = f"b{self.data.next_id}"
                self.data.next_id += 1
                renamed, name = False, ""
            used.add(bid)
            made.append(Behavior(bid, name, proposed, members, centre_sig, renamed))
        # Proposed names are made unique in a fixed order (teacher names are kept as given).
        taken = {b.name for b in made if b.renamed}
        for b in sorted(made, key=lambda b: (-len(b.members), b.id)):
            if not b.renamed:
                b.name = _unique_in(b.proposed, taken)
                taken.add(b.name)
        made.sort(key=lambda b: int(b.id[1:]) if b.id[1:].isdigit() else 0)
        self.data.behaviors = made
        label = {m: b.id for b in made for m in b.members}
        for d in self.data.demos:
            for s in d.segments:
                s.behavior = label[(d.id, s.index)]


def _unique_in(name: str, taken: set[str]) -> str:
    if name not in taken:
        return name
    n = 2
    while f"{name}-{n}" in taken:
        n += 1
    return f"{name}-{n}"
