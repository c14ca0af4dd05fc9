"""Every message on the Apprentice bus, one tagged ``msgspec.Struct`` each.

Payloads are JSON (encoding ``application/json``) so any Zenoh client can read them.
Each struct carries a ``type`` tag; decoding checks it, so a command sent to the wrong
key is rejected instead of being misread. Times are simulation seconds.

Use :func:`encode` and :func:`decode`; a bad payload raises :class:`ProtocolError`
naming the field that failed (``$.points[0].x``).
"""

from __future__ import annotations

from typing import Annotated, Any, Final, Literal, TypeVar, get_args, overload

import msgspec
from msgspec import Meta, Struct

from protocol.errors import ProtocolError

#: Biggest payload any decoder accepts, before parsing (a full scan is ~4 KiB).
MAX_PAYLOAD_BYTES = 1 << 20

# A finite float. The bounds reject inf (JSON 1e999 decodes to inf) and NaN, which fails
# every comparison; nothing in a simulated room is a billion metres or seconds away.
Finite = Annotated[float, Meta(ge=-1e9, le=1e9)]
NonNegative = Annotated[float, Meta(ge=0.0, le=1e9)]
Name = Annotated[str, Meta(min_length=1, max_length=64)]
Text = Annotated[str, Meta(max_length=2048)]
Count = Annotated[int, Meta(ge=0)]

MAX_POINTS = 256
MAX_BEAMS = 1081
MAX_OBJECTS = 64
MAX_FEATURES = 64
MAX_MAP_ITEMS = 4096
MAX_LIST = 10_000


class Message(Struct, tag_field="type", forbid_unknown_fields=False, omit_defaults=False):
    """Base of every tagged message; subclasses set ``tag=``."""


# --- geometry ---------------------------------------------------------------------------


class Point(Struct, frozen=True):
    """A map location in metres (world frame)."""

    x: Finite
    y: Finite


class Pose2D(Struct, frozen=True):
    """Planar pose: position in metres, heading ``theta`` in radians (counter-clockwise)."""

    x: Finite
    y: Finite
    theta: Finite


# --- robot service ----------------------------------------------------------------------


class GripperState(Struct, frozen=True):
    """Paddles open or closed, lift raised or lowered, and the box held (object id) if any."""

    open: bool = True
    raised: bool = False
    holding: Name | None = None


NavStatus = Literal["idle", "driving", "blocked"]


class RobotState(Message, tag="state"):
    """Pose, velocity, gripper and navigation state of one robot (20 Hz).

    ``waypoints`` are the pending map locations, ``path`` the planned trajectory still
    to drive; ``tasks_done`` counts queued tasks (waypoints, queued gripper actions)
    completed since the service started, ``tasks_pending`` those still queued.
    """

    robot: Name
    t: NonNegative
    pose: Pose2D
    v: Finite
    omega: Finite
    gripper: GripperState
    nav: NavStatus = "idle"
    waypoints: Annotated[list[Point], Meta(max_length=MAX_POINTS)] = []
    path: Annotated[list[Point], Meta(max_length=MAX_LIST)] = []
    tasks_done: Count = 0
    tasks_pending: Count = 0
    paused: bool = False
    #: The take or put being carried out, or the last one (console engineer, issue 14).
    task: TaskStatus | None = None


class Scan(Message, tag="scan"):
    """Laser ranges from ``angle_min`` (radians, robot frame) in steps of ``angle_increment``.

    A beam that hits nothing within ``range_max`` reads exactly ``range_max``.
    """

    robot: Name
    t: NonNegative
    angle_min: Finite
    angle_increment: Finite
    range_max: NonNegative
    ranges: Annotated[list[NonNegative], Meta(max_length=MAX_BEAMS)]


class Detection(Struct, frozen=True):
    """One colored object the camera model sees: bearing in radians (robot frame), metres."""

    object_id: Name
    color: Name
    bearing: Finite
    distance: NonNegative


class Detections(Message, tag="detections"):
    """Every object in view and not occluded at time ``t`` (10 Hz)."""

    robot: Name
    t: NonNegative
    objects: Annotated[list[Detection], Meta(max_length=MAX_OBJECTS)] = []


class BoxMoved(Message, tag="box-moved"):
    """A box the robot does not hold moved by contact (pushed or dragged) by ``distance`` m.

    Published by the robot service on ``box_moved_key`` once the box came to rest (at
    most once a second while a push goes on): from ``start`` to ``end`` (world frame),
    at sim time ``t``. ``object_id`` is the wire id (``red-1``); ``message`` a line for
    the teacher naming the box as its feature does (``object.red.1``).
    """

    robot: Name
    t: NonNegative
    object_id: Name
    start: Point
    end: Point
    distance: NonNegative
    message: Text = ""


# --- teacher commands (queryables under <robot>/cmd/<name>) -------------------------------

WaypointAction = Literal["append", "replace", "clear"]
GripperAction = Literal["open", "close", "lift", "lower"]
DemoAction = Literal["start", "stop"]


class WaypointsCommand(Message, tag="waypoints"):
    """Append to, replace or clear the robot's waypoint queue."""

    action: WaypointAction
    points: Annotated[list[Point], Meta(max_length=MAX_POINTS)] = []
    #: Final heading at the last point, radians counter-clockwise from +x (None: any).
    heading: Finite | None = None


class StopCommand(Message, tag="stop"):
    """Stop now and drop every pending waypoint."""


class PauseCommand(Message, tag="pause"):
    """Pause (``paused=True``) or resume the robot's task queue.

    A paused robot brakes and starts no queued task; commands are still accepted and
    queued. Under ``--max-speed`` a paused, stopped robot has no work, so simulation
    time stands still: a scripted teacher pauses, queues its whole script, then resumes,
    and the script's timing no longer depends on how fast its commands cross the bus.
    """

    paused: bool = True


class GripperCommand(Message, tag="gripper"):
    """Open, close, lift or lower the gripper.

    ``queued`` runs the action after the waypoints already queued, in order, instead of
    now: a scripted teacher can send a whole pick-and-place up front and its timing in
    simulation time no longer depends on how fast commands cross the network.
    """

    action: GripperAction
    queued: bool = False


class WaitCommand(Message, tag="wait"):
    """Queue a wait: once the tasks before it are done, hold still for ``seconds`` (sim time).

    One task, like a queued gripper action: a scripted teacher pausing mid-demonstration.
    """

    seconds: Annotated[float, Meta(gt=0.0, le=3600.0)]


class DemoCommand(Message, tag="demo"):
    """Start or stop a demonstration; ``start`` may name the salient features to record."""

    action: DemoAction
    features: Annotated[list[Name], Meta(max_length=MAX_FEATURES)] | None = None
    name: Annotated[str, Meta(max_length=64)] = ""


class FeaturesCommand(Message, tag="features"):
    """Choose the salient features (only between demonstrations)."""

    select: Annotated[list[Name], Meta(min_length=1, max_length=MAX_FEATURES)]


# --- take and put (console engineer, issue 14) -------------------------------------------------
# A box is named as its feature is (``object.blue.2``); the robot also accepts the world's
# object id (``blue-2``) and the short form (``blue.2``): see :mod:`protocol.boxes`.

TaskKind = Literal["take", "put"]
TaskPhase = Literal[
    "driving", "turning", "approaching", "gripping", "backing-off", "done", "failed", "cancelled"
]


class TakeCommand(Message, tag="take"):
    """Take box ``box``: drive to a pre-grasp pose facing it, approach, close and lift.

    Accepted once the route is planned; how it went follows in ``RobotState.task``.
    """

    box: Name


class PutCommand(Message, tag="put"):
    """Put the held box down beside box ``beside``, or with its centre at ``at``.

    The robot drives to a pose facing the spot, approaches, lowers, opens and backs off.
    """

    beside: Name | None = None
    at: Point | None = None


class TaskStatus(Struct, frozen=True):
    """Where a take or put stands; ``reason`` says why one failed or was cancelled."""

    id: Annotated[int, Meta(ge=1)]
    kind: TaskKind
    box: Name
    phase: TaskPhase
    reason: Text = ""
    target: Name | None = None


# --- end of take and put ----------------------------------------------------------------------


class CommandReply(Message, tag="reply"):
    """Answer to every command: ``accepted`` or the ``reason`` it was refused.

    ``retryable`` says a refusal is about now, not about the command (a full queue, a rate
    limit, nobody serving the key yet): the same command may succeed later. Callers test
    it instead of matching on the reason's text.
    """

    accepted: bool
    reason: Text = ""
    demo: Name | None = None
    retryable: bool = False


# --- world map (queryable) -------------------------------------------------------------------


class Bounds(Struct, frozen=True):
    """Axis-aligned rectangle the robot may drive in, metres."""

    xmin: Finite
    ymin: Finite
    xmax: Finite
    ymax: Finite


class Wall(Struct, frozen=True):
    """A wall as a segment from (x1, y1) to (x2, y2) with a thickness, metres."""

    x1: Finite
    y1: Finite
    x2: Finite
    y2: Finite
    thickness: NonNegative = 0.1


class Obstacle(Struct, frozen=True):
    """A round obstacle (a column), metres."""

    x: Finite
    y: Finite
    radius: NonNegative


class MapObject(Struct, frozen=True):
    """A colored box that can be seen and carried; its position when the map was made."""

    object_id: Name
    color: Name
    x: Finite
    y: Finite
    size: NonNegative


class WorldMap(Message, tag="map"):
    """Everything the console, mirror and planner need to know about a world."""

    robot: Name
    world: Name
    bounds: Bounds
    start: Pose2D
    walls: Annotated[list[Wall], Meta(max_length=MAX_MAP_ITEMS)] = []
    obstacles: Annotated[list[Obstacle], Meta(max_length=MAX_MAP_ITEMS)] = []
    objects: Annotated[list[MapObject], Meta(max_length=MAX_OBJECTS)] = []


# --- features --------------------------------------------------------------------------------


class FeatureSpec(Struct, frozen=True):
    """A salient feature: its unit and the range ``[low, high]`` used to normalize it."""

    name: Name
    unit: Annotated[str, Meta(max_length=16)]
    low: Finite
    high: Finite
    description: Text = ""

    def __post_init__(self) -> None:
        if not self.high > self.low:
            raise ValueError(
                f"feature {self.name!r}: range high {self.high} must exceed low {self.low}"
            )


class FeatureSpecs(Message, tag="feature-specs"):
    """The feature service's announcement: what can be selected and what is selected."""

    robot: Name
    rate: Annotated[float, Meta(gt=0.0, le=1000.0)]
    selected: Annotated[list[FeatureSpec], Meta(max_length=MAX_FEATURES)]
    available: Annotated[list[FeatureSpec], Meta(max_length=MAX_FEATURES)] = []
    demo: Name | None = None


class FeatureFrame(Message, tag="frame"):
    """One sample of every selected feature at sim time ``t``; ``None`` is "no valid data".

    ``seq`` counts frames of one feature-service run; ``demo`` is set while a
    demonstration is being recorded.
    """

    robot: Name
    t: NonNegative
    seq: Count
    values: Annotated[dict[Name, Finite | None], Meta(max_length=MAX_FEATURES)]
    demo: Name | None = None


# --- segmentation ----------------------------------------------------------------------------

CandidateKind = Literal["peak", "appear", "disappear"]


class Candidate(Message, tag="candidate"):
    """A point where one feature's sequence changes: a cost peak or a validity edge."""

    robot: Name
    demo: Name
    feature: Name
    t: NonNegative
    kind: CandidateKind
    cost: NonNegative = 0.0


class CandidateRef(Struct, frozen=True):
    """The part of a candidate a boundary cites."""

    feature: Name
    t: NonNegative
    kind: CandidateKind


class Boundary(Message, tag="boundary"):
    """A behavior boundary: candidates of enough different features agree around ``t``.

    ``index`` numbers the boundaries of one demonstration from 1; ``quorum`` is how many
    features had to agree (it drops where fewer features held valid data); ``score`` is in
    [0, 1], higher when more features agree more tightly.
    """

    robot: Name
    demo: Name
    index: Annotated[int, Meta(ge=1)]
    t: NonNegative
    features: Annotated[list[Name], Meta(max_length=MAX_FEATURES)]
    candidates: Annotated[list[CandidateRef], Meta(max_length=MAX_LIST)]
    score: Annotated[float, Meta(ge=0.0, le=1.0)]
    quorum: Annotated[int, Meta(ge=1)]


class Segment(Struct, frozen=True):
    """The stretch between two boundaries (or a boundary and the demonstration's end)."""

    index: Annotated[int, Meta(ge=1)]
    t_start: NonNegative
    t_end: NonNegative
    features: Annotated[list[Name], Meta(max_length=MAX_FEATURES)] = []


#: The segmentation methods, by name: ``robust`` (the default) and ``paper`` (Algorithm 1
#: exactly). :mod:`services.segmenter.methods` describes each and gives its defaults.
MethodName = Literal["robust", "paper"]


class SegmenterParams(Struct, frozen=True):
    """The method and parameters a segmentation ran with (defaults: the robust method's).

    ``window`` is samples per window (the paper's variance window; the robust method's
    line fit on each side of a split), ``tolerance`` seconds within which candidates of
    different features agree, ``min_agree`` how many distinct features must agree.
    ``min_step`` is the paper's option ``step-floor`` (0: off). ``significance`` and
    ``min_change``, ``alone`` are the robust method's (see its module docstrings).
    """

    method: MethodName = "robust"
    window: Annotated[int, Meta(ge=2, le=1000)] = 10
    tolerance: Annotated[float, Meta(gt=0.0, le=1000.0)] = 4.0
    min_agree: Annotated[int, Meta(ge=1, le=MAX_FEATURES)] = 2
    #: The paper's option ``step-floor``: a cost peak counts only if it reaches the cost of
    #: a clean step of this fraction of the feature's range (0, the paper: no floor).
    min_step: Annotated[float, Meta(ge=0.0, le=1.0)] = 0.0
    significance: Annotated[float, Meta(ge=0.0, le=1000.0)] = 5.0
    min_change: Annotated[float, Meta(ge=0.0, le=1.0)] = 0.05
    alone: Annotated[float, Meta(ge=0.0, le=1.0)] = 0.25


class DemoStarted(Message, tag="demo-started"):
    """A demonstration began at sim time ``t`` recording ``features`` at ``rate`` Hz.

    ``seq`` is the sequence number of its first frame: its frames are numbered ``seq``,
    ``seq + 1``, ... on the features key, where this message comes first, in band.
    """

    robot: Name
    demo: Name
    t: NonNegative
    rate: Annotated[float, Meta(gt=0.0, le=1000.0)]
    features: Annotated[list[FeatureSpec], Meta(max_length=MAX_FEATURES)]
    name: Annotated[str, Meta(max_length=64)] = ""
    seq: Count = 0


class DemoEnded(Message, tag="demo-ended"):
    """A demonstration ended at sim time ``t`` after ``frames`` frames; ``log`` is its file.

    ``seq`` is the number the next frame would have had: the demonstration's frames are
    exactly ``[DemoStarted.seq, seq)``. It comes after the last of them on the features key.
    """

    robot: Name
    demo: Name
    t: NonNegative
    frames: Count
    log: Text | None = None
    seq: Count = 0


class Gap(Struct, frozen=True):
    """Frames of a demonstration that never reached the segmenter (a router outage ...).

    ``count`` frames from sequence number ``seq`` on, between sim times ``t_before`` (the
    last frame before) and ``t_after`` (the first after, or the end).
    """

    seq: Count
    count: Annotated[int, Meta(ge=1)]
    t_before: NonNegative
    t_after: NonNegative


class DemoSummary(Message, tag="demo-summary"):
    """The segmenter's account of a finished demonstration: its boundaries and segments.

    It comes after the demonstration's last boundary on the boundaries key. ``frames``
    were segmented; ``missed`` frames never arrived, in the ``gaps`` listed (a summary
    with gaps may differ from an offline run over the complete log).
    """

    robot: Name
    demo: Name
    t_start: NonNegative
    t_end: NonNegative
    boundaries: Annotated[list[Boundary], Meta(max_length=MAX_LIST)]
    segments: Annotated[list[Segment], Meta(max_length=MAX_LIST)]
    params: SegmenterParams = SegmenterParams()
    frames: Count = 0
    missed: Count = 0
    gaps: Annotated[list[Gap], Meta(max_length=MAX_LIST)] = []
    reason: Annotated[str, Meta(max_length=256)] = "ended"


DemoEvent = DemoStarted | DemoEnded | DemoSummary
#: What the feature service's features key carries, in order: a demonstration's start,
#: its frames (and frames outside any demonstration), its end.
FeatureStream = DemoStarted | FeatureFrame | DemoEnded
#: What the segmenter's boundaries key carries: each boundary, then the summary.
SegmentStream = Boundary | DemoSummary

#: Tagged unions accepted on keys that carry more than one message type.
AnyCommand = (
    WaypointsCommand
    | StopCommand
    | PauseCommand
    | GripperCommand
    | WaitCommand
    | DemoCommand
    | FeaturesCommand
    | TakeCommand
    | PutCommand
)

# --- feature log (one JSON line each) ---------------------------------------------------------

LOG_FORMAT: Final = "apprentice-feature-log"
LOG_VERSION: Final = 1


class FeatureLogHeader(Message, tag="feature-log"):
    """First line of a recorded feature log; every following line is a :class:`FeatureFrame`."""

    robot: Name
    rate: Annotated[float, Meta(gt=0.0, le=1000.0)]
    features: Annotated[list[FeatureSpec], Meta(min_length=1, max_length=MAX_FEATURES)]
    demo: Name | None = None
    format: Literal["apprentice-feature-log"] = "apprentice-feature-log"
    version: Literal[1] = 1
    name: Annotated[str, Meta(max_length=64)] = ""


# --- codec -----------------------------------------------------------------------------------

T = TypeVar("T")

_encoder = msgspec.json.Encoder()


def encode(message: Any) -> bytes:
    """JSON bytes of a message (or any msgspec-encodable value)."""
    return _encoder.encode(message)


_decoders: dict[Any, msgspec.json.Decoder[Any]] = {}


def _decoder(kind: Any) -> msgspec.json.Decoder[Any]:
    # One decoder per type: building it compiles the schema, reusing it is ~free.
    decoder = _decoders.get(kind)
    if decoder is None:
        decoder = _decoders[kind] = msgspec.json.Decoder(kind)
    return decoder


#: Deepest nesting of arrays and objects any decoder accepts (the deepest message, a
#: summary citing its boundaries' candidates, nests 5 levels).
MAX_DEPTH = 32
_BRACKETS = b"[]{}"
_NOT_BRACKETS = bytes(c for c in range(256) if c not in _BRACKETS)


def nesting_depth_exceeds(data: bytes, limit: int = MAX_DEPTH) -> bool:
    """True if the JSON in ``data`` nests arrays/objects deeper than ``limit``.

    Checked before parsing, in C-speed passes: a payload with few brackets cannot be deep;
    otherwise strings are cut out (escaped backslashes and quotes first) and matched
    ``[]``/``{}`` pairs are removed ``limit`` times; brackets left over mean deeper than
    ``limit`` (or unbalanced, which is malformed anyway).
    """
    if data.count(b"[") + data.count(b"{") <= limit:
        return False
    plain = data.replace(b"\\\\", b"").replace(b'\\"', b"")
    outside = b"".join(plain.split(b'"')[0::2]).translate(None, _NOT_BRACKETS)
    for _ in range(limit):
        shorter = outside.replace(b"[]", b"").replace(b"{}", b"")
        if not shorter:
            return False
        if len(shorter) == len(outside):
            break  # nothing matched: unbalanced
        outside = shorter
    return True


@overload
def decode(
    data: bytes | bytearray | memoryview | str, kind: type[T], *, max_bytes: int = ...
) -> T: ...
@overload
def decode(
    data: bytes | bytearray | memoryview | str, kind: Any, *, max_bytes: int = ...
) -> Any: ...
def decode(
    data: bytes | bytearray | memoryview | str, kind: Any, *, max_bytes: int = MAX_PAYLOAD_BYTES
) -> Any:
    """Decode ``data`` as ``kind`` (a message type or a union of them).

    The one decode path of the project: it raises nothing but :class:`ProtocolError`
    (with the failing field where msgspec names one) for any input whatever: too big
    (over ``max_bytes``, checked first), nested deeper than :data:`MAX_DEPTH` (checked
    before parsing), malformed JSON, a wrong type, a value out of range (NaN, inf), an
    unknown or mismatched tag, or too long a list.
    """
    try:
        if isinstance(data, str):
            data = data.encode("utf-8", errors="surrogateescape")
        elif isinstance(data, bytearray | memoryview):
            data = bytes(data)
        elif not isinstance(data, bytes):
            raise ProtocolError(f"expected bytes for {_name(kind)}, got {type(data).__name__}")
        if len(data) > max_bytes:
            raise ProtocolError(
                f"payload of {len(data)} bytes exceeds the limit of {max_bytes} bytes "
                f"for {_name(kind)}"
            )
        if nesting_depth_exceeds(data):
            raise ProtocolError(
                f"payload for {_name(kind)} nests deeper than {MAX_DEPTH} levels "
                "(or its brackets do not balance)"
            )
        return _decoder(kind).decode(data)
    except ProtocolError:
        raise
    except msgspec.ValidationError as exc:
        text = str(exc)
        field = text.rsplit("`", 2)[-2] if text.count("`") >= 2 else None
        raise ProtocolError(f"invalid {_name(kind)}: {text}", field=field) from None
    except msgspec.DecodeError as exc:
        raise ProtocolError(f"malformed JSON for {_name(kind)}: {exc}") from None
    except (RecursionError, MemoryError, UnicodeError, ValueError, TypeError) as exc:
        # Not expected past the checks above; still a bad payload, never a crash.
        raise ProtocolError(f"undecodable {_name(kind)}: {type(exc).__name__}: {exc}") from None


def _name(kind: Any) -> str:
    members = get_args(kind)
    if members:  # a union: name its members, "RobotState | Scan"
        return " | ".join(_name(m) for m in members)
    return str(getattr(kind, "__name__", kind))


def to_builtins(message: Any) -> Any:
    """Plain dicts and lists of a message, for printing or embedding."""
    return msgspec.to_builtins(message)


# === skills (issue 15): behavior labels, the repertoire, rename ==============================
# Appended as one section so the skills service adds messages without touching the ones
# above. Published by services/skills; read by the console, watch and the viewer.

Signature = Annotated[dict[Name, Finite], Meta(max_length=MAX_FEATURES)]


class SegmentLabel(Message, tag="segment-label"):
    """The behavior of one closed segment of a demonstration (or a performance).

    Published on ``labels_key`` after the boundary that closed segment ``index`` (the
    last one after the demonstration's summary). ``behavior`` is the repertoire's id,
    ``name`` its current name (proposed from the signature, or the teacher's rename);
    ``distance`` how far the segment's signature lies from the behavior's centre
    (0: typical; a new behavior is founded above the repertoire's threshold);
    ``signature`` the numbers it was judged by.
    """

    robot: Name
    demo: Name
    index: Annotated[int, Meta(ge=1)]
    t_start: NonNegative
    t_end: NonNegative
    behavior: Name
    name: Name
    distance: NonNegative = 0.0
    new: bool = False
    signature: Signature = {}


class RenameBehavior(Message, tag="rename-behavior"):
    """The teacher's name for a behavior of the repertoire (answered with a CommandReply)."""

    behavior: Name
    name: Annotated[str, Meta(pattern=r"^[a-z0-9][a-z0-9_.-]{0,63}$")]


class BehaviorInfo(Struct, frozen=True):
    """One behavior of the repertoire: its id, name, how many segments, a typical signature."""

    behavior: Name
    name: Name
    proposed: Name
    segments: Count
    centre: Signature = {}


class RepertoireView(Message, tag="repertoire"):
    """The skills service's repertoire, as the ``repertoire_key`` queryable answers it."""

    robot: Name
    demos: Count
    behaviors: Annotated[list[BehaviorInfo], Meta(max_length=MAX_LIST)] = []
    path: Text = ""


class VelocityCommand(Message, tag="velocity"):
    """Drive at forward speed ``v`` (m/s) and turn rate ``omega`` (rad/s) for ``duration`` s.

    For reactive controllers (``apprentice perform``): each command holds for at most
    ``duration`` seconds of simulation time (the watchdog), after which the robot brakes
    unless a newer command came. Refused while waypoints or queued gripper actions are
    pending, and outside the robot's limits (|v| <= 1.2 m/s, |omega| <= 3 rad/s,
    0 < duration <= 2 s). Served on ``velocity_cmd_key``.
    """

    v: Annotated[float, Meta(ge=-1.2, le=1.2)]
    omega: Annotated[float, Meta(ge=-3.0, le=3.0)]
    duration: Annotated[float, Meta(gt=0.0, le=2.0)] = 0.25
