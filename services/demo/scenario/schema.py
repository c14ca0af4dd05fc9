"""Scenario files: the TOML schema a user writes, validated into a :class:`Scenario`.

A scenario file is TOML (read with :mod:`tomllib`), checked with msgspec so that every
error names the field, e.g. ``scenario my.toml: script[2].goto[0]: expected [x, y], a
place name or {from, toward, distance}``. The schema, with defaults::

    name = "clockwise"              # default: the file name without .toml
    base = "clockwise"              # optional: start from a built-in or another file
                                    # (a path relative to this one) and override it
    description = "..."             # what the teacher does (for the report)
    expected = "..."                # what a segmenter should find (for the report)
    features = ["wall.left", "wall.right"]   # the salient features the teacher ticks
    seeds = [0, 1, 2]               # the seeds the suite runs it with

    [world]
    name = "single-room"            # single-room | multi-room | pick-and-place
    params = { hallway_length = 4.5 }        # sim/worlds/<world>.py build() parameters

    [robot]
    start = [1.0, 1.8, 0.0]         # x, y (m), heading (degrees); default: the world's
    speed = 0.5                     # teaching speed, m/s (0.05 .. 1.2)

    [sensors]
    laser_noise = 0.01              # laser range noise sigma, m
    camera_noise = 0.0              # camera distance noise sigma, m
    camera_miss = 0.0               # probability a box in view is missed on one tick
    camera_dropout = 0.0            # per tick and box, probability a short dropout starts
    camera_dropout_ticks = 5        # a dropout lasts 2 .. this many ticks of 0.1 s

    [places]                        # extra named points for the script
    corner = [7.8, 0.75]

    [[script]]                      # one step per entry, in order; exactly one of:
    goto = ["corner", [11.95, 0.55], { from = "red-1", toward = "center", distance = 0.34 }]
    name = "along-south"            # a name, for triggers (optional)
    [[script]]
    grip = "close"                  # open | close | lift | lower
    [[script]]
    wait = 40.0                     # hold still for this many sim seconds

    [[truth]]                       # the labeled parts, in order
    label = "corridor-follow"       # the first part has no trigger
    [[truth]]
    label = "wall-follow-right"
    when = { enters = { xmin = 4.5 } }       # or { done = "STEP" },
                                    # { near = "PLACE", radius = 4.0, after = "STEP" },
                                    # { sees = "red-2", after = "STEP" }

Ground-truth conventions: a **boundary** is a change of behavior label. A part whose
label equals the one before it (a corner turned while following the same wall) is a
**don't-care** event: a found boundary within the margin of it counts neither as a hit
nor as a false positive. A trigger marks the moment the behavior changes (the robot
leaves the hallway, turns at a waypoint, the box comes into view), not the moment a
sensor or a feature notices it.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Annotated, Any, Literal

import msgspec
from msgspec import Meta, Struct

from protocol.errors import ApprenticeError
from protocol.messages import WorldLayout
from services.demo.scenario.model import (
    Done,
    Enters,
    Goto,
    Grip,
    Near,
    Part,
    Scenario,
    Sees,
    Sensors,
    Step,
    Toward,
    Trigger,
    Wait,
    Where,
)
from services.demo.scenario.reading import ScenarioError, read_merged
from services.features.registry import STATIC_FEATURES, object_feature_name

Speed = Annotated[float, Meta(gt=0.0, le=1.2)]
Probability = Annotated[float, Meta(ge=0.0, lt=1.0)]
Label = Annotated[str, Meta(min_length=1, max_length=64)]


class WorldSpec(Struct, forbid_unknown_fields=True, frozen=True):
    """``[world]``: which world and its layout parameters."""

    name: str
    params: dict[str, Any] = {}


class RobotSpec(Struct, forbid_unknown_fields=True, frozen=True):
    """``[robot]``: start pose (x, y, heading in degrees) and teaching speed."""

    start: tuple[float, float, float] | None = None
    speed: Speed = 0.5


class SensorsSpec(Struct, forbid_unknown_fields=True, frozen=True):
    """``[sensors]``: noise of the laser and the camera."""

    laser_noise: Annotated[float, Meta(ge=0.0, le=0.5)] = 0.01
    camera_noise: Annotated[float, Meta(ge=0.0, le=1.0)] = 0.0
    camera_miss: Probability = 0.0
    camera_dropout: Probability = 0.0
    camera_dropout_ticks: Annotated[int, Meta(ge=2, le=100)] = 5


class StepSpec(Struct, forbid_unknown_fields=True, frozen=True):
    """One ``[[script]]`` entry: exactly one of ``goto``, ``grip``, ``wait``."""

    name: str = ""
    goto: list[Any] | None = None
    grip: Literal["open", "close", "lift", "lower"] | None = None
    wait: Annotated[float, Meta(gt=0.0, le=3600.0)] | None = None


class RegionSpec(Struct, forbid_unknown_fields=True, frozen=True):
    """An axis-aligned region; a missing bound is unbounded."""

    xmin: float | None = None
    xmax: float | None = None
    ymin: float | None = None
    ymax: float | None = None


class TriggerSpec(Struct, forbid_unknown_fields=True, frozen=True):
    """``when``: exactly one of ``enters``, ``done``, ``near`` (+ ``radius``), ``sees``."""

    enters: RegionSpec | None = None
    done: str | None = None
    near: str | None = None
    radius: Annotated[float, Meta(gt=0.0)] | None = None
    sees: str | None = None
    after: str | None = None
    range: Annotated[float, Meta(gt=0.0)] = 4.0
    fov: Annotated[float, Meta(gt=0.0, le=360.0)] = 60.0


class PartSpec(Struct, forbid_unknown_fields=True, frozen=True):
    """One ``[[truth]]`` entry: a labeled part and the trigger that begins it."""

    label: Label
    when: TriggerSpec | None = None
    note: str = ""


class ScenarioSpec(Struct, forbid_unknown_fields=True, frozen=True):
    """A whole scenario file (see the module docstring)."""

    world: WorldSpec
    features: Annotated[list[str], Meta(min_length=1)]
    script: Annotated[list[StepSpec], Meta(min_length=1)]
    truth: Annotated[list[PartSpec], Meta(min_length=1)]
    name: str | None = None
    base: str | None = None
    description: str = ""
    expected: str = ""
    seeds: Annotated[list[int], Meta(min_length=1)] = msgspec.field(
        default_factory=lambda: [0, 1, 2]
    )
    robot: RobotSpec = RobotSpec()
    sensors: SensorsSpec = SensorsSpec()
    places: dict[str, tuple[float, float]] = {}


def load(path: Path | str) -> Scenario:
    """Read, validate and convert the scenario file ``path``; errors name the field."""
    path = Path(path)
    raw = read_merged(path)
    where = f"scenario {path.name}"
    try:
        spec = msgspec.convert(raw, ScenarioSpec)
    except msgspec.ValidationError as exc:
        raise ScenarioError(f"{where}: {_field_error(str(exc))}") from None
    return _convert(spec, path, where)


_AT = re.compile(r"^(?P<msg>.*?)(?: - at `\$(?P<path>[^`]*)`)?$", re.S)


def _field_error(text: str) -> str:
    """msgspec's ``Expected X, got Y - at `$.a[0].b``` as ``a[0].b: expected X, got Y``."""
    match = _AT.match(text)
    if match is None:  # pragma: no cover - the pattern matches any text
        return text
    msg = match["msg"].replace("`", "")
    msg = msg[:1].lower() + msg[1:]
    path = (match["path"] or "").lstrip(".")
    return f"{path}: {msg}" if path else msg


def _convert(spec: ScenarioSpec, path: Path, where: str) -> Scenario:
    # Imported here: the robot's door to the worlds loads MuJoCo, needed only to load a file.
    from services.robot.worlds import layout, world_names

    if spec.world.name not in world_names():
        raise ScenarioError(
            f"{where}: world.name: unknown world {spec.world.name!r}, expected one of "
            f"{', '.join(world_names())}"
        )
    params = {k: tuple(v) if isinstance(v, list) else v for k, v in spec.world.params.items()}
    try:
        world = layout(spec.world.name, params)
    except ApprenticeError as exc:
        raise ScenarioError(f"{where}: world.params: {exc}") from None
    places = {**{k: (p.x, p.y) for k, p in world.places.items()}, **spec.places}
    _check_features(spec, world, where)
    script = tuple(_step(i, step, places, where) for i, step in enumerate(spec.script))
    names = [s.name for s in script if s.name]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ScenarioError(f"{where}: script: step names must be unique, got {duplicates}")
    parts = tuple(_part(i, part, places, set(names), where) for i, part in enumerate(spec.truth))
    start = None
    if spec.robot.start is not None:
        x, y, heading = spec.robot.start
        start = (x, y, math.radians(heading))
    scenario = Scenario(
        name=spec.name or path.stem,
        world=spec.world.name,
        features=tuple(spec.features),
        script=script,
        parts=parts,
        description=spec.description,
        expected=spec.expected,
        world_params=params,
        start=start,
        speed=spec.robot.speed,
        sensors=Sensors(**msgspec.structs.asdict(spec.sensors)),
        seeds=tuple(spec.seeds),
        places=dict(spec.places),
        source=str(path),
    )
    try:
        scenario.check()
    except ApprenticeError as exc:
        raise ScenarioError(f"{where}: {exc}") from None
    return scenario


def _check_features(spec: ScenarioSpec, world: WorldLayout, where: str) -> None:
    valid = [f.name for f in STATIC_FEATURES] + [
        object_feature_name(o.object_id) for o in world.objects
    ]
    for i, name in enumerate(spec.features):
        if name not in valid:
            raise ScenarioError(
                f"{where}: features[{i}]: unknown feature {name!r} in world "
                f"{spec.world.name!r}, expected one of {', '.join(valid)}"
            )


def _step(i: int, step: StepSpec, places: dict[str, tuple[float, float]], where: str) -> Step:
    kinds = [k for k in ("goto", "grip", "wait") if getattr(step, k) is not None]
    if len(kinds) != 1:
        raise ScenarioError(
            f"{where}: script[{i}]: expected exactly one of goto, grip, wait, got "
            f"{', '.join(kinds) or 'none'}"
        )
    if step.goto is not None:
        if not step.goto:
            raise ScenarioError(f"{where}: script[{i}].goto: expected at least one point")
        points = tuple(
            _where(f"{where}: script[{i}].goto[{j}]", p, places) for j, p in enumerate(step.goto)
        )
        return Goto(points, name=step.name)
    if step.grip is not None:
        return Grip(step.grip, name=step.name)
    assert step.wait is not None
    return Wait(step.wait, name=step.name)


def _where(at: str, value: Any, places: dict[str, tuple[float, float]]) -> Where:
    expected = "expected [x, y], a place name or {from, toward, distance}"
    if isinstance(value, str):
        if value not in places:
            raise ScenarioError(
                f"{at}: unknown place {value!r}, expected one of {', '.join(sorted(places))}"
            )
        return places[value]
    if isinstance(value, list):
        if len(value) != 2 or not all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in value
        ):
            raise ScenarioError(f"{at}: {expected}, got {value!r}")
        return (float(value[0]), float(value[1]))
    if isinstance(value, dict):
        keys = {"from", "toward", "distance"}
        if set(value) != keys:
            raise ScenarioError(f"{at}: {expected}, got a table with keys {sorted(value)}")
        for key in ("from", "toward"):
            if value[key] not in places:
                raise ScenarioError(
                    f"{at}.{key}: unknown place {value[key]!r}, expected one of "
                    f"{', '.join(sorted(places))}"
                )
        distance = value["distance"]
        if not isinstance(distance, int | float) or isinstance(distance, bool):
            raise ScenarioError(f"{at}.distance: expected a number of metres, got {distance!r}")
        a, b = places[value["from"]], places[value["toward"]]
        if a == b:
            raise ScenarioError(f"{at}: places {value['from']!r} and {value['toward']!r} coincide")
        return Toward(value["from"], value["toward"], float(distance))
    raise ScenarioError(f"{at}: {expected}, got {value!r}")


def _part(
    i: int, part: PartSpec, places: dict[str, tuple[float, float]], steps: set[str], where: str
) -> Part:
    at = f"{where}: truth[{i}]"
    if i == 0:
        if part.when is not None:
            raise ScenarioError(f"{at}.when: the first part begins the demonstration, no trigger")
        return Part(part.label, None, part.note)
    if part.when is None:
        raise ScenarioError(f"{at}.when: expected a trigger (enters, done, near or sees)")
    return Part(part.label, _trigger(f"{at}.when", part.when, places, steps), part.note)


def _trigger(
    at: str, when: TriggerSpec, places: dict[str, tuple[float, float]], steps: set[str]
) -> Trigger:
    kinds = [k for k in ("enters", "done", "near", "sees") if getattr(when, k) is not None]
    if len(kinds) != 1:
        raise ScenarioError(
            f"{at}: expected exactly one of enters, done, near, sees, got "
            f"{', '.join(kinds) or 'none'}"
        )
    for key in ("done", "after"):
        step = getattr(when, key)
        if step is not None and step not in steps:
            raise ScenarioError(
                f"{at}.{key}: no script step is named {step!r}, expected one of "
                f"{', '.join(sorted(steps)) or '(no step has a name)'}"
            )
    if when.enters is not None:
        r = when.enters
        return Enters(r.xmin, r.xmax, r.ymin, r.ymax)
    if when.done is not None:
        return Done(when.done)
    place = when.near if when.near is not None else when.sees
    assert place is not None
    if place not in places:
        raise ScenarioError(
            f"{at}.{kinds[0]}: unknown place {place!r}, expected one of {', '.join(sorted(places))}"
        )
    if when.near is not None:
        if when.radius is None:
            raise ScenarioError(f"{at}.radius: near needs a radius in metres")
        return Near(when.near, when.radius, after=when.after)
    return Sees(place, after=when.after, range=when.range, fov=when.fov)
