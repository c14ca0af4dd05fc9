"""Every Zenoh key expression Apprentice uses, built and parsed in one place.

All keys live under ``apprentice/@v2/<robot>/...``. The ``@v2`` chunk is a verbatim
chunk: another wire format can publish under ``@v1`` or ``@v3`` beside it and a ``*`` in
a subscriber never matches across versions. ``@v2`` carries each stream's lifecycle in
band: the features key carries ``DemoStarted | FeatureFrame | DemoEnded`` and the
boundaries key ``Boundary | DemoSummary``, so no consumer re-orders across keys.

Each key has a builder (``state_key("r1")``) and a parser (``parse_state_key(key)``)
that returns the robot id, or raises :class:`KeyFormatError` naming the expected form.
Builders accept ``"*"`` as the robot, for subscribers that serve every robot.
"""

from __future__ import annotations

import re

from protocol.errors import KeyFormatError

PREFIX = "apprentice/@v2"

ROBOT_ID_RE = re.compile(r"^[a-z0-9][a-z0-9_-]{0,31}$")
SERVICE_RE = ROBOT_ID_RE

#: Teacher commands, each a queryable under ``<robot>/cmd/<name>``.
COMMANDS = (
    "waypoints",
    "stop",
    "pause",
    "gripper",
    "wait",
    "demo",
    "features",
    "take",
    "put",
    "velocity",
)

#: Services that declare a liveliness token under ``<robot>/alive/<service>``.
SERVICES = ("robot", "features", "segmenter", "mirror", "console", "skills")

ANY_ROBOT = "*"


def validate_robot(robot: str, *, wildcard: bool = False) -> str:
    """Return ``robot`` if it is a valid robot id (or ``*`` when ``wildcard``)."""
    if wildcard and robot == ANY_ROBOT:
        return robot
    if not isinstance(robot, str) or not ROBOT_ID_RE.match(robot):
        raise KeyFormatError(
            f"invalid robot id {robot!r}: expected 1-32 characters of a-z, 0-9, '_' or '-', "
            "starting with a letter or digit" + (" (or '*' for every robot)" if wildcard else "")
        )
    return robot


def _build(robot: str, *suffix: str) -> str:
    return "/".join((PREFIX, validate_robot(robot, wildcard=True), *suffix))


def _parse(key: str, *suffix: str) -> str:
    """Return the robot chunk of ``key`` if it reads ``PREFIX/<robot>/<suffix...>``."""
    expected = "/".join((PREFIX, "<robot>", *suffix))
    parts = str(key).split("/")
    head = PREFIX.split("/")
    if len(parts) != len(head) + 1 + len(suffix) or parts[: len(head)] != head:
        raise KeyFormatError(f"key {key!r} does not have the form {expected!r}")
    if tuple(parts[len(head) + 1 :]) != suffix:
        raise KeyFormatError(f"key {key!r} does not have the form {expected!r}")
    try:
        return validate_robot(parts[len(head)])
    except KeyFormatError as exc:
        raise KeyFormatError(f"key {key!r}: {exc}") from None


def _command_key(robot: str, command: str, commands: tuple[str, ...], what: str, *path: str) -> str:
    """``PREFIX/<robot>/<path...>/<command>``, ``command`` one of ``commands``."""
    if command not in commands:
        raise KeyFormatError(f"unknown {what} {command!r}: expected one of {', '.join(commands)}")
    return _build(robot, *path, command)


def _parse_command_key(key: str, commands: tuple[str, ...], *path: str) -> tuple[str, str]:
    """``(robot, command)`` of a :func:`_command_key` with this ``path``."""
    parts = str(key).split("/")
    if len(parts) < len(path) + 1 or parts[-1] not in commands:
        raise KeyFormatError(
            f"key {key!r} does not have the form {PREFIX}/<robot>/{'/'.join(path)}/<command> "
            f"with <command> one of {', '.join(commands)}"
        )
    return _parse("/".join(parts[:-1]), *path), parts[-1]


def state_key(robot: str) -> str:
    """Robot pose, velocity, gripper and navigation state (published at 20 Hz)."""
    return _build(robot, "state")


def parse_state_key(key: str) -> str:
    """Robot id of a :func:`state_key`."""
    return _parse(key, "state")


def scan_key(robot: str) -> str:
    """Laser range scan (10 Hz)."""
    return _build(robot, "scan")


def parse_scan_key(key: str) -> str:
    """Robot id of a :func:`scan_key`."""
    return _parse(key, "scan")


def detections_key(robot: str) -> str:
    """Colored objects the camera model sees (10 Hz)."""
    return _build(robot, "detections")


def parse_detections_key(key: str) -> str:
    """Robot id of a :func:`detections_key`."""
    return _parse(key, "detections")


def box_moved_key(robot: str) -> str:
    """A box the robot does not hold moved by contact (:class:`BoxMoved`, robot service)."""
    return _build(robot, "box-moved")


def parse_box_moved_key(key: str) -> str:
    """Robot id of a :func:`box_moved_key`."""
    return _parse(key, "box-moved")


def map_key(robot: str) -> str:
    """Queryable answering the world map (walls, obstacles, objects, bounds)."""
    return _build(robot, "map")


def parse_map_key(key: str) -> str:
    """Robot id of a :func:`map_key`."""
    return _parse(key, "map")


def features_key(robot: str) -> str:
    """Feature frames, with each demonstration's start and end in band (``FeatureStream``)."""
    return _build(robot, "features")


def parse_features_key(key: str) -> str:
    """Robot id of a :func:`features_key`."""
    return _parse(key, "features")


def feature_specs_key(robot: str) -> str:
    """The announced feature selection (names, units, ranges), with history for late joiners."""
    return _build(robot, "feature-specs")


def parse_feature_specs_key(key: str) -> str:
    """Robot id of a :func:`feature_specs_key`."""
    return _parse(key, "feature-specs")


def candidates_key(robot: str) -> str:
    """Per-feature candidate points found by the segmenter."""
    return _build(robot, "candidates")


def parse_candidates_key(key: str) -> str:
    """Robot id of a :func:`candidates_key`."""
    return _parse(key, "candidates")


def boundaries_key(robot: str) -> str:
    """Fused behavior boundaries, then each demonstration's summary (``SegmentStream``)."""
    return _build(robot, "boundaries")


def parse_boundaries_key(key: str) -> str:
    """Robot id of a :func:`boundaries_key`."""
    return _parse(key, "boundaries")


def demo_key(robot: str) -> str:
    """Demonstration started and ended, for observers (consumers of frames use the features key)."""
    return _build(robot, "demo")


def parse_demo_key(key: str) -> str:
    """Robot id of a :func:`demo_key`."""
    return _parse(key, "demo")


def cmd_key(robot: str, command: str) -> str:
    """Queryable for one teacher command; ``command`` is one of :data:`COMMANDS`."""
    return _command_key(robot, command, COMMANDS, "command", "cmd")


def parse_cmd_key(key: str) -> tuple[str, str]:
    """``(robot, command)`` of a :func:`cmd_key`."""
    return _parse_command_key(key, COMMANDS, "cmd")


def alive_key(robot: str, service: str = "*") -> str:
    """Liveliness token of ``service`` for ``robot`` (``*`` for every service)."""
    if service != "*" and service not in SERVICES:
        raise KeyFormatError(f"unknown service {service!r}: expected one of {', '.join(SERVICES)}")
    return _build(robot, "alive", service)


def parse_alive_key(key: str) -> tuple[str, str]:
    """``(robot, service)`` of an :func:`alive_key`."""
    parts = str(key).split("/")
    if len(parts) < 2 or parts[-1] not in SERVICES:
        raise KeyFormatError(
            f"key {key!r} does not have the form {PREFIX}/<robot>/alive/<service> "
            f"with <service> one of {', '.join(SERVICES)}"
        )
    return _parse("/".join(parts[:-1]), "alive"), parts[-1]


def writer_key(robot: str, service: str, zid: str = "*") -> str:
    """Liveliness token naming the session (``zid``) that writes ``robot``'s ``service`` keys.

    One writer per robot: a second robot or segmenter service for the same id sees the
    first one's token here and refuses to start (or, started at the same time, both warn).
    """
    if service not in SERVICES:
        raise KeyFormatError(f"unknown service {service!r}: expected one of {', '.join(SERVICES)}")
    if zid != "*" and not re.fullmatch(r"[0-9a-f]{1,64}", zid):
        raise KeyFormatError(f"invalid session id {zid!r}: expected up to 64 hex digits")
    return _build(robot, "writer", service, zid)


def parse_writer_key(key: str) -> tuple[str, str, str]:
    """``(robot, service, zid)`` of a :func:`writer_key`."""
    parts = str(key).split("/")
    if len(parts) < 3 or parts[-2] not in SERVICES:
        raise KeyFormatError(
            f"key {key!r} does not have the form {PREFIX}/<robot>/writer/<service>/<zid>"
        )
    return _parse("/".join(parts[:-2]), "writer"), parts[-2], parts[-1]


def robot_topics_key(robot: str) -> str:
    """Every one-chunk key of ``robot`` (``state``, ``detections``, ``scan``, ...) as a wildcard.

    One subscriber on it gets the robot service's messages in the order they were
    published; separate subscribers' callbacks may interleave. Dispatch on the sample's
    key (e.g. with :func:`parse_scan_key`).
    """
    return _build(robot, "*")


def robot_of(key: str) -> str:
    """The robot chunk of any Apprentice key (for routing in ``*`` subscribers)."""
    parts = str(key).split("/")
    head = PREFIX.split("/")
    if len(parts) <= len(head) or parts[: len(head)] != head:
        raise KeyFormatError(f"key {key!r} does not start with {PREFIX}/<robot>/")
    return validate_robot(parts[len(head)])


# --- skills (issue 15): behavior labels and the repertoire ---------------------------------
# Appended here, apart from the keys above, so the skills service adds keys without
# touching the others. ``alive_key(robot, "skills")`` is the skills service's token
# ("skills" is in :data:`SERVICES` above).

#: Commands the skills service serves, each a queryable under ``<robot>/skills/cmd/<name>``.
SKILLS_COMMANDS = ("rename", "perform")


def labels_key(robot: str) -> str:
    """Behavior labels: one per closed segment, after the boundary that closed it."""
    return _build(robot, "labels")


def parse_labels_key(key: str) -> str:
    """Robot id of a :func:`labels_key`."""
    return _parse(key, "labels")


def repertoire_key(robot: str) -> str:
    """Queryable answering the skills service's behavior repertoire."""
    return _build(robot, "repertoire")


def parse_repertoire_key(key: str) -> str:
    """Robot id of a :func:`repertoire_key`."""
    return _parse(key, "repertoire")


def skills_cmd_key(robot: str, command: str) -> str:
    """Queryable for one skills command; ``command`` is one of :data:`SKILLS_COMMANDS`."""
    return _command_key(robot, command, SKILLS_COMMANDS, "skills command", "skills", "cmd")


def parse_skills_cmd_key(key: str) -> tuple[str, str]:
    """``(robot, command)`` of a :func:`skills_cmd_key`."""
    return _parse_command_key(key, SKILLS_COMMANDS, "skills", "cmd")


def velocity_cmd_key(robot: str) -> str:
    """Queryable of the robot service for :class:`VelocityCommand` (reactive controllers)."""
    return _build(robot, "cmd", "velocity")


def performance_key(robot: str) -> str:
    """Progress of a performance the skills service runs (:class:`PerformanceStatus`)."""
    return _build(robot, "performance")


def parse_performance_key(key: str) -> str:
    """Robot id of a :func:`performance_key`."""
    return _parse(key, "performance")


# --- shards (issue 25): segmenters sharing the robots of one bus ----------------------------
# Appended apart, like the skills keys. A shard's token is not under a robot (it serves
# many), so its first chunk is ``_shards``, which no robot id can be.

SHARDS = "_shards"
SHARD_RE = re.compile(r"^[a-z0-9][a-z0-9_.-]{0,63}$")


def shard_key(service: str, shard: str = "*", zid: str = "*") -> str:
    """Liveliness token of one shard (named ``shard``, session ``zid``) of ``service``.

    Every process of a sharded service declares one, so killing it removes its token and
    the others take its robots (``services.segmenter.shards``).
    """
    if service not in SERVICES:
        raise KeyFormatError(f"unknown service {service!r}: expected one of {', '.join(SERVICES)}")
    if shard != "*" and not SHARD_RE.match(shard):
        raise KeyFormatError(
            f"invalid shard name {shard!r}: expected 1-64 characters of a-z, 0-9, '_', '.' "
            "or '-', starting with a letter or digit"
        )
    if zid != "*" and not re.fullmatch(r"[0-9a-f]{1,64}", zid):
        raise KeyFormatError(f"invalid session id {zid!r}: expected up to 64 hex digits")
    return "/".join((PREFIX, SHARDS, service, shard, zid))


def parse_shard_key(key: str) -> tuple[str, str, str]:
    """``(service, shard, zid)`` of a :func:`shard_key`."""
    parts = str(key).split("/")
    head = PREFIX.split("/")
    if len(parts) != len(head) + 4 or parts[: len(head) + 1] != [*head, SHARDS]:
        raise KeyFormatError(
            f"key {key!r} does not have the form {PREFIX}/{SHARDS}/<service>/<shard>/<zid>"
        )
    service, shard, zid = parts[len(head) + 1 :]
    shard_key(service, shard, zid)  # validates each chunk
    return service, shard, zid
