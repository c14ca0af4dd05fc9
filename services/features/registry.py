"""The feature registry: every salient feature a teacher can choose, and how to compute it.

A feature is a :class:`FeatureSpec` (name, unit, declared range, description) and a
function from the latest :class:`FrameInputs` to a float or ``None`` ("no valid data").
Adding one is a small function and a line in :data:`STATIC_FEATURES`; features that
depend on the world (one per box) are made in :meth:`Registry.for_map`.

The registry, not the feature functions, guarantees the two rules every frame keeps:
a message older than 1.5 frame periods is hidden from the functions (stale data reads
``None``, never an old value as if fresh), and a value above its declared range reads
``None`` (distances: nothing within reach) while one below it reads the low end.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace

from protocol.errors import ApprenticeError
from protocol.messages import (
    MAX_FEATURES,
    Detections,
    FeatureSpec,
    MapObject,
    RobotState,
    Scan,
    WorldMap,
)
from services.features import laser

#: How far a sensor message may lag the frame, in frame periods, and still count as fresh.
STALE_PERIODS = 1.5

#: The camera model's reach, metres: the declared high end of every object distance.
CAMERA_RANGE = 4.5

#: How far a wall may be and still count as "a wall within reach", metres.
WALL_REACH = 2.5

_OBJECT_ID_RE = re.compile(r"^(?P<color>[a-z]+)-(?P<n>[0-9]+)$")


class UnknownFeatureError(ApprenticeError):
    """A feature name the registry does not know; the message lists the valid names."""

    def __init__(self, unknown: Sequence[str], valid: Sequence[str]) -> None:
        names = ", ".join(repr(name) for name in unknown)
        super().__init__(
            f"unknown feature{'s' if len(unknown) > 1 else ''} {names}: "
            f"valid names are {', '.join(valid)}"
        )
        self.unknown = tuple(unknown)
        self.valid = tuple(valid)


@dataclass(frozen=True)
class FrameInputs:
    """The robot's latest messages at frame time ``t`` (sim seconds), and the world map.

    Inside a feature function every message present is fresh: :meth:`Registry.evaluate`
    replaces stale ones by ``None`` first.
    """

    t: float
    state: RobotState | None
    scan: Scan | None
    detections: Detections | None
    world: WorldMap


FeatureFn = Callable[[FrameInputs], float | None]


@dataclass(frozen=True)
class Feature:
    """A spec and its function; ``clip_high`` clips values above the range instead of nulling."""

    spec: FeatureSpec
    compute: FeatureFn
    clip_high: bool = False

    @property
    def name(self) -> str:
        """The feature's name."""
        return self.spec.name


# --- the features ------------------------------------------------------------------------


def wall_left(snap: FrameInputs) -> float | None:
    """Clearance to the nearest wall within +-20 degrees of the robot's left."""
    return laser.clearance(snap.scan, "left") if snap.scan else None


def wall_right(snap: FrameInputs) -> float | None:
    """Clearance to the nearest wall within +-20 degrees of the robot's right."""
    return laser.clearance(snap.scan, "right") if snap.scan else None


def wall_front(snap: FrameInputs) -> float | None:
    """Clearance from the front bumper to the nearest wall within +-20 degrees ahead."""
    return laser.clearance(snap.scan, "front") if snap.scan else None


def gripper_holding(snap: FrameInputs) -> float | None:
    """1 while the gripper holds a box, 0 while it holds nothing."""
    if snap.state is None:
        return None
    return 1.0 if snap.state.gripper.holding else 0.0


def robot_speed(snap: FrameInputs) -> float | None:
    """Forward speed, m/s (negative when reversing)."""
    return snap.state.v if snap.state else None


def robot_turn_rate(snap: FrameInputs) -> float | None:
    """Turn rate, rad/s (counter-clockwise positive)."""
    return snap.state.omega if snap.state else None


def _wall_spec(name: str, where: str) -> FeatureSpec:
    return FeatureSpec(
        name=name,
        unit="m",
        low=0.0,
        high=WALL_REACH,
        description=f"clearance to the nearest wall {where} (laser, +-20 deg sector; "
        f"null beyond {WALL_REACH:g} m)",
    )


#: Features every world has. One line each: spec, function, and whether to clip high.
STATIC_FEATURES: tuple[Feature, ...] = (
    Feature(_wall_spec("wall.left", "on the left"), wall_left),
    Feature(_wall_spec("wall.right", "on the right"), wall_right),
    Feature(_wall_spec("wall.front", "ahead"), wall_front),
    Feature(
        FeatureSpec("gripper.holding", "", 0.0, 1.0, "1 while the gripper holds a box, else 0"),
        gripper_holding,
    ),
    Feature(
        FeatureSpec("robot.speed", "m/s", -1.2, 1.2, "forward speed (clipped to +-1.2 m/s)"),
        robot_speed,
        clip_high=True,
    ),
    Feature(
        FeatureSpec("robot.turn-rate", "rad/s", -3.0, 3.0, "turn rate, counter-clockwise +"),
        robot_turn_rate,
        clip_high=True,
    ),
)


def object_feature_name(object_id: str) -> str:
    """``object.<color>.<n>`` for a box ``<color>-<n>`` (others: ``object.<id>``)."""
    match = _OBJECT_ID_RE.match(object_id)
    if match:
        return f"object.{match['color']}.{match['n']}"
    return f"object.{object_id}"


def object_feature(obj: MapObject) -> Feature:
    """The distance-to-``obj`` feature: what the camera reports, null while not in view."""
    object_id = obj.object_id

    def distance(snap: FrameInputs) -> float | None:
        if snap.detections is None:
            return None
        for seen in snap.detections.objects:
            if seen.object_id == object_id:
                return seen.distance
        return None

    spec = FeatureSpec(
        name=object_feature_name(object_id),
        unit="m",
        low=0.0,
        high=CAMERA_RANGE,
        description=f"distance to the {obj.color} box {object_id} (camera; null when not seen)",
    )
    return Feature(spec, distance)


# --- the registry -----------------------------------------------------------------------------


class Registry:
    """The features available in one world, by name, in a fixed order."""

    def __init__(self, features: Iterable[Feature]) -> None:
        self._features: dict[str, Feature] = {}
        for feature in features:
            if feature.name in self._features:
                raise ValueError(f"feature {feature.name!r} is registered twice")
            self._features[feature.name] = feature
        if len(self._features) > MAX_FEATURES:
            raise ApprenticeError(
                f"{len(self._features)} features exceed the protocol's limit of {MAX_FEATURES}"
            )

    @classmethod
    def for_map(cls, world_map: WorldMap) -> Registry:
        """The static features plus one ``object.<color>.<n>`` per box in ``world_map``."""
        return cls([*STATIC_FEATURES, *(object_feature(obj) for obj in world_map.objects)])

    @property
    def names(self) -> tuple[str, ...]:
        """Every feature name, in registration order."""
        return tuple(self._features)

    def spec(self, name: str) -> FeatureSpec:
        """The spec of ``name`` (raises :class:`UnknownFeatureError`)."""
        return self._features[self.validate([name])[0]].spec

    def specs(self, names: Iterable[str] | None = None) -> list[FeatureSpec]:
        """Specs of ``names`` (all features when ``None``), in the order given."""
        chosen = self.names if names is None else self.validate(names)
        return [self._features[name].spec for name in chosen]

    def validate(self, names: Iterable[str]) -> tuple[str, ...]:
        """``names`` without repeats, in order; unknown ones raise :class:`UnknownFeatureError`."""
        chosen = tuple(dict.fromkeys(names))
        unknown = [name for name in chosen if name not in self._features]
        if unknown:
            raise UnknownFeatureError(unknown, self.names)
        return chosen

    def evaluate(
        self, names: Sequence[str], snapshot: FrameInputs, *, period: float
    ) -> dict[str, float | None]:
        """The value of each feature in ``names`` at ``snapshot.t``, frames ``period`` s apart."""
        fresh = fresh_only(snapshot, max_age=STALE_PERIODS * period)
        return {name: self._value(self._features[name], fresh) for name in names}

    @staticmethod
    def _value(feature: Feature, snapshot: FrameInputs) -> float | None:
        value = feature.compute(snapshot)
        if value is None or not math.isfinite(value):
            return None
        spec = feature.spec
        if value > spec.high:
            return spec.high if feature.clip_high else None
        return max(spec.low, float(value))


def fresh_only(snapshot: FrameInputs, *, max_age: float) -> FrameInputs:
    """``snapshot`` with every message more than ``max_age`` from ``t`` set to ``None``.

    Older is stale; newer can only come from another clock (a restarted robot) and is
    just as unusable for this frame.
    """
    # A hair of slack: times are sums of float steps, and a message exactly 1.5 periods
    # old still counts as fresh.
    slack = max_age + 1e-9

    def keep(message: RobotState | Scan | Detections | None) -> bool:
        return message is not None and abs(snapshot.t - message.t) <= slack

    return replace(
        snapshot,
        state=snapshot.state if keep(snapshot.state) else None,
        scan=snapshot.scan if keep(snapshot.scan) else None,
        detections=snapshot.detections if keep(snapshot.detections) else None,
    )
