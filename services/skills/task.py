"""A task model: the sequence of behaviors a task is made of, learned from demonstrations.

Each demonstration in the repertoire becomes a sequence of :class:`Step` s: one per
segment, consecutive segments of the same behavior joined (a corner while following the
same wall is no new step), segments shorter than ``min_duration`` joined to the one
after. Each step carries:

- its behavior (id and name) and **parameters** measured over its stretch of the track:
  the side and distance of the followed wall, the colour and box approached and how near
  it came, the mean speed, the turn direction;
- the gripper **actions** the teacher took at its end (``close``, ``lift``, ``lower``,
  ``open``), read from the track's gripper state;
- the **end event**: the feature event that ended it, read from the track around its end
  (the gripper came to hold a box; a feature appeared or disappeared; a box came within
  a distance), preferring the features the segmenter's boundary cited.

Several demonstrations merge by their longest common subsequence of behavior ids:
the steps all share, in order, with parameters and end values the median of theirs.
The model is a JSON file (:func:`save_task`) meant to be read and edited by a person.
"""

from __future__ import annotations

import statistics
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import msgspec

from protocol.errors import ApprenticeError
from services.skills.repertoire import DemoRecord, Repertoire
from services.skills.taught import TaughtLayout, situation_of, taught_layout
from services.skills.track import Track, TrackSample, feature_color, read_track

FORMAT = "apprentice-task"
#: Seconds either side of a step's end in which its end event is looked for.
EVENT_WINDOW = 1.0
#: Gripper actions this soon after a step began are the previous step's ending actions.
ACTION_LAG = 2.5
MIN_DURATION = 1.0

EventKind = str  # "appear" | "disappear" | "below" | "above" | "becomes" | "end"


class EndEvent(msgspec.Struct, frozen=True):
    """What ended a step: ``feature`` ``kind`` (``value``); ``end`` is the task's end."""

    feature: str
    kind: EventKind
    value: float | None = None

    def text(self) -> str:
        """A sentence for people: ``object.red.1 below 0.35``."""
        if self.kind == "end":
            return "the demonstration ends"
        value = "" if self.value is None else f" {self.value:g}"
        return f"{self.feature} {self.kind}{value}"


class Step(msgspec.Struct):
    """One behavior of the task, its parameters, ending actions and end event."""

    behavior: str
    name: str
    params: dict[str, float | str]
    until: EndEvent
    then: list[str] = []
    support: int = 1
    text: str = ""


class Task(msgspec.Struct):
    """A task model file."""

    name: str
    world: str
    demonstrations: list[str]
    steps: list[Step]
    #: The salient features the demonstrations recorded (a performance records them too).
    features: list[str] = []
    #: What the demonstrations showed of the world (the map a performance may use).
    layout: TaughtLayout | None = None
    format: str = FORMAT
    version: int = 1


# --- one demonstration -------------------------------------------------------------------


def _median(xs: Sequence[float]) -> float:
    return round(float(statistics.median(xs)), 3)


def _nearest_box(sample: TrackSample) -> tuple[str, float] | None:
    best: tuple[str, float] | None = None
    for name, value in sample.values.items():
        if feature_color(name) and value is not None and (best is None or value < best[1]):
            best = (name, value)
    return best


def params_of(name: str, samples: Sequence[TrackSample]) -> dict[str, float | str]:
    """The parameters of behavior ``name`` measured over ``samples``."""
    params: dict[str, float | str] = {}
    if samples:
        params["speed"] = _median([s.v for s in samples])
        turn = statistics.fmean([s.omega for s in samples])
        params["turn"] = "left" if turn > 0.05 else "right" if turn < -0.05 else "straight"
    for side in ("left", "right"):
        seen = [s.values.get(f"wall.{side}") for s in samples]
        valid = [v for v in seen if v is not None]
        if valid and len(valid) >= 0.5 * len(samples):
            params[f"wall.{side}"] = _median(valid)
    boxes = [b for b in (_nearest_box(s) for s in samples) if b is not None]
    if boxes and (name.startswith("approach") or name.startswith("carry-to")):
        feature = Counter(b[0] for b in boxes).most_common(1)[0][0]
        params["target"] = feature
        params["color"] = feature_color(feature) or ""
        params["closest"] = round(min(b[1] for b in boxes if b[0] == feature), 3)
    if any(s.holding for s in samples):
        held = Counter(s.holding for s in samples if s.holding).most_common(1)[0][0]
        params["holding"] = str(held)
    return params


def _gripper_actions(before: TrackSample, after: TrackSample) -> list[str]:
    actions = []
    if before.open and not after.open:
        actions.append("close")
    if before.raised and not after.raised:
        actions.append("lower")
    if not before.raised and after.raised:
        actions.append("lift")
    if not before.open and after.open:
        actions.append("open")
    return actions


def end_event(track: Track, t_end: float, cited: Sequence[str], last: bool) -> EndEvent:
    """The feature event that ended a step at ``t_end`` (module docstring)."""
    if last:
        return EndEvent("demonstration", "end")
    before = track.between(t_end - EVENT_WINDOW, t_end - 0.05)
    after = track.between(t_end + 0.05, t_end + EVENT_WINDOW)
    if not before or not after:
        return EndEvent("demonstration", "end")
    if bool(before[0].holding) != bool(after[-1].holding):
        return EndEvent("gripper.holding", "becomes", 1.0 if after[-1].holding else 0.0)
    cited_features = [c.split(":")[0] for c in cited]
    names = list(dict.fromkeys([*cited_features, *before[0].values]))
    for name in names:
        if name.startswith(("robot.", "gripper.")):
            continue
        was = before[0].values.get(name) is not None
        now = after[-1].values.get(name) is not None
        if was != now:
            return EndEvent(name, "appear" if now else "disappear")
    for name in cited_features:
        a = before[0].values.get(name)
        b = after[-1].values.get(name)
        if a is not None and b is not None:
            at_end = track.between(t_end - 0.1, t_end + 0.1)
            value = at_end[0].values.get(name) if at_end else b
            if value is None:
                continue
            return EndEvent(name, "below" if b < a else "above", round(value, 3))
    return EndEvent("demonstration", "end")


def steps_of(
    record: DemoRecord,
    track: Track,
    repertoire: Repertoire,
    min_duration: float = MIN_DURATION,
) -> list[Step]:
    """The steps of one stored demonstration (module docstring)."""
    names = {b.id: b.name for b in repertoire.behaviors}
    # Join short segments to the next, then runs of the same behavior.
    runs: list[tuple[str, float, float, list[str]]] = []
    carry_start: float | None = None
    segments = record.segments
    for i, seg in enumerate(segments):
        start = seg.t_start if carry_start is None else carry_start
        if seg.t_end - seg.t_start < min_duration and i + 1 < len(segments):
            carry_start = start
            continue
        carry_start = None
        if runs and runs[-1][0] == seg.behavior:
            runs[-1] = (seg.behavior, runs[-1][1], seg.t_end, seg.ended_by)
        else:
            runs.append((seg.behavior, start, seg.t_end, seg.ended_by))
    steps: list[Step] = []
    for n, (bid, t0, t1, cited) in enumerate(runs):
        name = names.get(bid, bid)
        stretch = track.between(t0, t1)
        params = params_of(name, stretch)
        params["duration"] = round(t1 - t0, 2)
        params.update(situation_of(stretch))
        step = Step(
            behavior=bid,
            name=name,
            params=params,
            until=end_event(track, t1, cited, last=n == len(runs) - 1),
        )
        steps.append(step)
    # Gripper actions: to the step they happen in, or the previous one if right after it.
    for before, after in zip(track.samples, track.samples[1:], strict=False):
        actions = _gripper_actions(before, after)
        if not actions:
            continue
        index = 0
        for n, (_, t0, _, _) in enumerate(runs):
            if after.t >= t0 - 1e-6:
                index = n
        if index > 0 and after.t - runs[index][1] <= ACTION_LAG:
            index -= 1
        steps[index].then.extend(actions)
    for step in steps:
        step.text = describe(step)
    return steps


def describe(step: Step) -> str:
    """A sentence for the step: ``follow the right wall at 0.55 m; then close; until ...``."""
    p = step.params
    name = step.name
    if name.startswith("wall-follow") and ("wall.right" in p or "wall.left" in p):
        side = "right" if "wall.right" in p and "right" in name else "left"
        value = p.get(f"wall.{side}", p.get("wall.right", p.get("wall.left")))
        what = f"follow the {side} wall at {value} m"
    elif name.startswith("corridor"):
        what = f"follow the corridor ({p.get('wall.left', '?')} m left, "
        what += f"{p.get('wall.right', '?')} m right)"
    elif "target" in p:
        verb = "carry the box to" if name.startswith("carry") else "approach"
        what = f"{verb} the {p.get('color')} box {p['target']} (to {p.get('closest')} m)"
    elif name.startswith("carry"):
        what = f"carry {p.get('holding', 'the box')}, turning {p.get('turn', 'straight')}"
    else:
        what = f"{name}, turning {p.get('turn', 'straight')}"
    then = f"; then {', '.join(step.then)} the gripper" if step.then else ""
    return f"{what}{then}; until {step.until.text()}"


# --- several demonstrations ---------------------------------------------------------------


def lcs(a: Sequence[str], b: Sequence[str]) -> list[tuple[int, int]]:
    """Index pairs of a longest common subsequence of ``a`` and ``b`` (first one found)."""
    n, m = len(a), len(b)
    table = [[0] * (m + 1) for _ in range(n + 1)]
    for i in range(n - 1, -1, -1):
        for j in range(m - 1, -1, -1):
            table[i][j] = (
                table[i + 1][j + 1] + 1 if a[i] == b[j] else max(table[i + 1][j], table[i][j + 1])
            )
    pairs, i, j = [], 0, 0
    while i < n and j < m:
        if a[i] == b[j]:
            pairs.append((i, j))
            i, j = i + 1, j + 1
        elif table[i + 1][j] >= table[i][j + 1]:
            i += 1
        else:
            j += 1
    return pairs


def merge(sequences: Sequence[Sequence[Step]]) -> list[Step]:
    """The steps common to all ``sequences`` in order; numbers are medians across them."""
    if not sequences:
        return []
    groups: list[list[Step]] = [[s] for s in sequences[0]]
    for other in sequences[1:]:
        pairs = lcs([g[0].behavior for g in groups], [s.behavior for s in other])
        groups = [[*groups[i], other[j]] for i, j in pairs]
    merged = []
    for group in groups:
        first = group[0]
        params: dict[str, float | str] = {}
        for key in first.params:
            vals = [g.params[key] for g in group if key in g.params]
            if all(isinstance(v, int | float) for v in vals):
                params[key] = _median([float(v) for v in vals])
            else:
                params[key] = Counter(str(v) for v in vals).most_common(1)[0][0]
        kinds = Counter((g.until.feature, g.until.kind) for g in group).most_common(1)[0][0]
        values = [
            g.until.value
            for g in group
            if (g.until.feature, g.until.kind) == kinds and g.until.value is not None
        ]
        until = EndEvent(kinds[0], kinds[1], _median(values) if values else None)
        thens = Counter(tuple(g.then) for g in group).most_common(1)[0][0]
        step = Step(first.behavior, first.name, params, until, list(thens), len(group))
        step.text = describe(step)
        merged.append(step)
    return merged


def build_task(
    repertoire: Repertoire, demo_ids: Sequence[str], name: str = "", store: Path | None = None
) -> Task:
    """The task model of the stored demonstrations ``demo_ids`` (tracks read from ``store``)."""
    if not demo_ids:
        raise ApprenticeError("a task needs at least one demonstration")
    by_id = {d.id: d for d in repertoire.data.demos}
    missing = [d for d in demo_ids if d not in by_id]
    if missing:
        raise ApprenticeError(
            f"no demonstration {', '.join(missing)} in the repertoire: valid are "
            f"{', '.join(by_id) or 'none yet'}"
        )
    root = Path(store) if store is not None else (repertoire.path or Path(".")).parent
    records = [by_id[d] for d in demo_ids]
    worlds = {r.world for r in records}
    if len(worlds) > 1:
        raise ApprenticeError(
            f"demonstrations of one task must share a world, got {', '.join(sorted(worlds))}"
        )
    tracks = [read_track(root / r.track) for r in records]
    world = worlds.pop()
    # Imported here: the robot's door to the worlds loads MuJoCo, only to build a task.
    from services.robot.worlds import layout

    return Task(
        name=name or records[0].name or demo_ids[0],
        world=world,
        demonstrations=list(demo_ids),
        steps=merge([steps_of(r, t, repertoire) for r, t in zip(records, tracks, strict=True)]),
        features=list(records[0].salient),
        layout=taught_layout(layout(world).objects, records, tracks),
    )


def save_task(task: Task, path: Path) -> None:
    """Write the task model as indented JSON."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(msgspec.json.format(msgspec.json.encode(task), indent=2) + b"\n")


def load_task(path: Path) -> Task:
    """Read a task model; a bad file is an error that names the field."""
    try:
        task = msgspec.json.decode(Path(path).read_bytes(), type=Task)
    except OSError as exc:
        raise ApprenticeError(f"cannot read task {path}: {exc}") from None
    except (msgspec.ValidationError, msgspec.DecodeError) as exc:
        raise ApprenticeError(f"{path}: not a task model: {exc}") from None
    if task.format != FORMAT:
        raise ApprenticeError(f"{path}: format {task.format!r}, expected {FORMAT!r}")
    if not task.steps:
        raise ApprenticeError(f"{path}: a task model needs at least one step")
    return task


__all__ = ["EndEvent", "Step", "Task", "build_task", "load_task", "save_task"]
