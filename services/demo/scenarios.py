"""The paper's four demonstrations as data: world, salient features, script, labels.

A :class:`Scenario` says which world to load, which salient features the teacher
selects, the teacher's whole command script (waypoints and gripper actions, all queued
up front so their timing is fixed in simulation time), and the behavior label of each
part of the demonstration. A part begins when its :data:`Trigger` fires while the
script runs: either a named script step completes (:class:`Done`, read from
``RobotState.tasks_done``) or the robot's pose enters a region (:class:`Enters`). The
ground-truth boundaries are the simulation times at which those triggers fire, recorded
by the teacher from the state stream.

Waypoints name a world's places (``sim.worlds``) or give map coordinates. The
geometry of each script was laid out against the world's map so that the events the
paper describes happen (the hallway exit, the round obstacle passed on the left, three
moments with two boxes in view); it was never adjusted to the segmenter's output.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

from protocol.errors import ApprenticeError

GripAction = Literal["open", "close", "lift", "lower"]


@dataclass(frozen=True)
class Toward:
    """The point ``distance`` metres from place ``origin`` in the direction of ``target``."""

    origin: str
    target: str
    distance: float


Where = str | tuple[float, float] | Toward


@dataclass(frozen=True)
class Goto:
    """Drive through ``points`` in order (one ``WaypointsCommand(append)``; one task each)."""

    points: tuple[Where, ...]
    name: str = ""


@dataclass(frozen=True)
class Grip:
    """A gripper action queued after the waypoints before it (one task)."""

    action: GripAction
    name: str = ""


Step = Goto | Grip


@dataclass(frozen=True)
class Done:
    """Fires when the script step called ``step`` has completed (all its tasks done)."""

    step: str


@dataclass(frozen=True)
class Enters:
    """Fires when the robot's centre enters this axis-aligned region (None = unbounded)."""

    xmin: float | None = None
    xmax: float | None = None
    ymin: float | None = None
    ymax: float | None = None

    def contains(self, x: float, y: float) -> bool:
        """Whether the point ``(x, y)`` lies in the region."""
        return (
            (self.xmin is None or x >= self.xmin)
            and (self.xmax is None or x <= self.xmax)
            and (self.ymin is None or y >= self.ymin)
            and (self.ymax is None or y <= self.ymax)
        )


@dataclass(frozen=True)
class Near:
    """Fires when the robot's centre comes within ``radius`` metres of the place ``place``.

    With ``after``, only once the script step of that name has completed (the robot may
    pass near the place earlier on its way somewhere else).
    """

    place: str
    radius: float
    after: str | None = None


Trigger = Done | Enters | Near


@dataclass(frozen=True)
class Part:
    """One labeled stretch of the demonstration; ``begins`` is None only for the first."""

    label: str
    begins: Trigger | None = None
    note: str = ""


@dataclass(frozen=True)
class Scenario:
    """One scripted demonstration (see the module docstring)."""

    name: str
    world: str
    features: tuple[str, ...]
    script: tuple[Step, ...]
    parts: tuple[Part, ...]
    description: str
    expected: str
    world_params: Mapping[str, float] = field(default_factory=dict)

    def step_task_ends(self) -> dict[str, int]:
        """For each named step, how many tasks are done when it completes."""
        ends: dict[str, int] = {}
        count = 0
        for step in self.script:
            count += len(step.points) if isinstance(step, Goto) else 1
            if step.name:
                ends[step.name] = count
        return ends

    def task_count(self) -> int:
        """How many queued tasks the whole script is."""
        return sum(len(s.points) if isinstance(s, Goto) else 1 for s in self.script)

    def check(self) -> None:
        """Raise if the scenario is inconsistent (a trigger naming no step, no first part)."""
        names = self.step_task_ends()
        if not self.parts or self.parts[0].begins is not None:
            raise ApprenticeError(f"scenario {self.name!r}: the first part must have begins=None")
        for part in self.parts[1:]:
            if part.begins is None:
                raise ApprenticeError(
                    f"scenario {self.name!r}: part {part.label!r} needs a trigger"
                )
            step = (
                part.begins.step
                if isinstance(part.begins, Done)
                else part.begins.after
                if isinstance(part.begins, Near)
                else None
            )
            if step is not None and step not in names:
                raise ApprenticeError(
                    f"scenario {self.name!r}: part {part.label!r} waits for step "
                    f"{step!r}, expected one of {', '.join(sorted(names))}"
                )


# --- single-room (defaults of sim.worlds.single_room) --------------------------------------
# Hallway: x 0..4.5, centre line y = 1.8. Room: x 4.5..12.5, y 0..7 (inner faces 0.05 in).
# Following a wall at 0.7 m from its face keeps the wall at about 0.5 m clearance in the
# side sector and the planner's 0.45 m inflation satisfied. The round obstacle is at
# (10.65, 3.5), r 0.35, placed by the world so that following the east wall at 0.7 m
# passes it on the left.
HALLWAY_Y = 1.8
HALLWAY_END_X = 4.5

CLOCKWISE = Scenario(
    name="clockwise",
    world="single-room",
    features=("wall.left", "wall.right"),
    script=(
        Goto(((3.8, HALLWAY_Y),), name="hallway"),
        Goto(
            (
                (6.3, HALLWAY_Y),
                (7.8, 0.75),
                (11.95, 0.55),
                (11.95, 6.45),
                (5.05, 6.45),
                (5.25, 3.6),
            ),
            name="around-the-room",
        ),
    ),
    parts=(
        Part("corridor-follow", None, "down the hallway, a wall close on either side"),
        Part(
            "wall-follow-right",
            Enters(xmin=HALLWAY_END_X),
            "out of the hallway, then counter-clockwise round the room with the wall on the "
            "right, passing the round obstacle on the left",
        ),
    ),
    description="Leave the hallway into the room and follow the right wall round it "
    "(counter-clockwise, as in the paper's Figure 1a), passing the round obstacle on the left.",
    expected="one boundary, at the hallway exit; the obstacle's left-wall candidates are "
    "filtered (no boundary there)",
)

# Zig-zag. The north-south crossing runs at x = 7.4, the one line where neither the west
# wall (face 4.55) nor the obstacle (face 10.3) is within the 2.5 m side reach: open space.
CROSS_X = 7.4
ZIGZAG = Scenario(
    name="zigzag",
    world="single-room",
    features=("wall.left", "wall.right"),
    script=(
        Goto(((3.8, HALLWAY_Y),), name="hallway"),
        Goto(((CROSS_X, HALLWAY_Y),), name="exit-east"),
        Goto(((CROSS_X, 6.25),), name="cross-north"),
        Goto(((5.25, 6.25),), name="north-wall-west"),
        Goto(((5.25, 3.4),), name="west-wall-south"),
    ),
    parts=(
        Part("corridor-follow", None, "down the hallway"),
        Part(
            "wall-follow-right",
            Enters(xmin=HALLWAY_END_X),
            "hallway exit: east with the room's south wall on the right",
        ),
        Part(
            "open-space",
            Done("exit-east"),
            "turn left and cross the room northwards, no wall within reach",
        ),
        Part(
            "wall-follow-right",
            Done("cross-north"),
            "wall sensed ahead: stop, turn left, follow the north wall west, then the west wall "
            "south",
        ),
    ),
    description="Zig-zag through the same room: out of the hallway along the south wall, "
    "across the open middle to the north wall, then back along the north and west walls.",
    expected="boundaries tied to events: hallway exit, the right wall lost on turning into the "
    "open room, the north wall sensed (stop and turn)",
)

# --- pick-and-place (defaults of sim.worlds.pick_and_place) --------------------------------
# Boxes: red-1 (2, 2.4), red-2 (8, 5.6), blue-1 (8, 2.4), blue-2 (2, 5.6); centre (5, 4);
# start (5.2, 4) facing west, red-1 and blue-2 both in view. The camera sees 60 degrees and
# 4 m; a held box is never reported, a box just let go is (it stands 0.26 m ahead of the
# camera). The robot grasps a box GRASP m ahead of its axle, so each pick stops GRASP short
# of the box on the line it approaches along, and each put-down stops GRASP short of where
# the box is to stand. The route was laid out with ``services.demo.route.visibility``:
# - every "none seen" stretch faces away from all boxes within 4 m (turns on the spot go
#   the side that sweeps past no box; legs shorter than 1 m with the target behind are
#   reversed by the navigator, so the carry's first leg is longer than that);
# - the two double views "while moving through the centre" (the paper's Fig. 1d) are the
#   sightings of the next target: driving east on the line equidistant from the two boxes
#   ahead, both come within 4 m at the same tick, then the robot turns to its target and
#   the other leaves view (one feature's edge alone: no boundary);
# - red-1 is put down 0.30 m in front of red-2 on the line from the centre, so the moment
#   it is let go it hides red-2 (the one visibility change of that drop); the robot
#   reverses 0.6 m and turns away within 4 s, out of sight of both;
# - blue-1 is put down 0.60 m from blue-2, so blue-2 stays in view over it: the
#   demonstration ends on the blue pair in view (a second box appearing alone at the very
#   end: no boundary), where a hidden blue-2 would make a seventh visibility change.
CAMERA_RANGE = 4.0
#: Axle centre to the centre of a held box (sim.robot.GRASP_OFFSET).
GRASP = 0.34
#: Centre-to-centre distance of a put-down box from its partner (see above).
RED_GAP = 0.30
BLUE_GAP = 0.60
PICK_AND_PLACE = Scenario(
    name="pick-and-place",
    world="pick-and-place",
    features=("object.red.1", "object.red.2", "object.blue.1", "object.blue.2"),
    script=(
        Goto((Toward("red-1", "center", 1.3), Toward("red-1", "center", GRASP)), name="to-red-1"),
        Grip("close", name="grab-red-1"),
        Grip("lift"),
        Goto(
            (
                (3.4, 2.0),  # turn left on the spot (away from blue-2), then north-east
                (3.9, 3.93),  # turn east on the spot: the equidistant line of red-2, blue-1
                (5.0, 3.93),  # through the centre: red-2 and blue-1 come into view together
                Toward("red-2", "center", RED_GAP + GRASP),
            ),
            name="carry-red-1",
        ),
        Grip("lower", name="put-down-red-1"),
        Grip("open", name="drop-red-1"),
        Goto((Toward("red-2", "center", RED_GAP + GRASP + 0.6),), name="back-off-red"),
        Goto(((3.5, 3.68),), name="away-red"),  # turn away left, west, past the centre
        Goto(
            (
                (4.7, 3.73),  # east on the line equidistant from red-1 (put down) and blue-1
                Toward("blue-1", "center", GRASP),
            ),
            name="to-blue-1",
        ),
        Grip("close", name="grab-blue-1"),
        Grip("lift"),
        Goto(
            (
                Toward("blue-1", "center", 0.9),
                Toward("blue-2", "center", BLUE_GAP + 1.5),
                Toward("blue-2", "center", BLUE_GAP + GRASP),
            ),
            name="carry-blue-1",
        ),
        Grip("lower", name="put-down-blue-1"),
        Grip("open", name="drop-blue-1"),
    ),
    parts=(
        Part("approach-and-take", None, "red-1 in view from the start: drive to it and grasp"),
        Part(
            "carry",
            Done("grab-red-1"),
            "red-1 held (the camera no longer reports it); no box in view",
        ),
        Part(
            "approach-and-drop",
            Near("red-2", CAMERA_RANGE),
            "red-2 within sight (blue-1 too, for a moment, in the centre): approach it and put "
            "red-1 down in front of it",
        ),
        Part(
            "search",
            Done("put-down-red-1"),
            "red-1 let go (it hides red-2); back off, turn away and cross back west",
        ),
        Part(
            "approach-and-take",
            Near("blue-1", CAMERA_RANGE, after="away-red"),
            "blue-1 within sight (red-1 too, for a moment, in the centre): approach and grasp it",
        ),
        Part("carry", Done("grab-blue-1"), "blue-1 held; no box in view"),
        Part(
            "approach-and-drop",
            Near("blue-2", CAMERA_RANGE),
            "blue-2 within sight: approach it and put blue-1 down beside it",
        ),
    ),
    description="Put like-coloured boxes together: take red-1 to red-2, then blue-1 to blue-2 "
    "(the paper's Figure 1d), with the distance to each box as the salient features.",
    expected="six boundaries between seven segments (approach and take red, none seen, approach "
    "red and drop, none, approach and take blue, none, approach blue and drop); the three "
    "moments with two boxes in view (the start, twice in the centre) yield no boundary",
)

# --- multi-room (defaults of sim.worlds.multi_room) ----------------------------------------
# Room C (x 0..4, y 8..11) where the robot starts facing south; a corridor (x 1.0..2.6,
# y 6..8) down into the large room A (x 0..8, y 0..6); a doorway in A's east wall
# (y 1.5..2.8) into the medium room B (x 8..12.5, y 0..4.5).
MID_CORRIDOR_X = 1.8
DOOR_Y = 2.15
MULTI_ROOM = Scenario(
    name="multi-room",
    world="multi-room",
    features=("wall.left", "wall.right", "wall.front"),
    script=(
        Goto(((MID_CORRIDOR_X, 8.6), (MID_CORRIDOR_X, 5.0)), name="through-corridor"),
        Goto(((MID_CORRIDOR_X, DOOR_Y),), name="down-room-a"),
        Goto(((6.5, DOOR_Y), (9.0, DOOR_Y), (10.8, DOOR_Y)), name="into-room-b"),
    ),
    parts=(
        Part("open-space", None, "room C: walls on both sides beyond following distance"),
        Part("corridor-follow", Enters(ymax=8.0), "down the corridor from C to A"),
        Part(
            "wall-follow-right",
            Enters(ymax=6.0),
            "out into the large room A, west wall on the right",
        ),
        Part(
            "wall-follow-right",
            Done("down-room-a"),
            "turn east along A's south wall towards the doorway",
        ),
        Part(
            "corridor-follow",
            Enters(xmin=8.0),
            "through the doorway into room B, walls on both sides, B's east wall ahead",
        ),
    ),
    description="Explore three rooms of different sizes: from the small room C down the "
    "corridor into the large room A, along its walls to the doorway and into room B.",
    expected="boundaries at significant feature changes: entering and leaving the corridor, "
    "turning along A's south wall, passing the doorway into B",
)

SCENARIOS: dict[str, Scenario] = {
    s.name: s for s in (CLOCKWISE, ZIGZAG, MULTI_ROOM, PICK_AND_PLACE)
}


def get(name: str) -> Scenario:
    """The scenario called ``name``; an unknown name lists the valid ones."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ApprenticeError(
            f"unknown scenario {name!r}: expected one of {', '.join(SCENARIOS)} or 'all'"
        ) from None
