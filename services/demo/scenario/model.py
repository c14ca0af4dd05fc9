"""Scripted demonstrations as data: world, robot and sensors, features, script, labels.

A :class:`Scenario` says which world to load (and its layout parameters), where the
robot starts, how fast the teacher drives and how noisy the sensors are, which salient
features the teacher selects, the teacher's whole command script (waypoints, gripper
actions and waits, all queued up front so their timing is fixed in simulation time),
and the behavior label of each part of the demonstration. A part begins when its
:data:`Trigger` fires while the script runs: a named script step completes
(:class:`Done`, read from ``RobotState.tasks_done``), the robot's pose enters a region
(:class:`Enters`), comes near a place (:class:`Near`) or has a box in the camera's view
(:class:`Sees`). The ground truth is the simulation times at which those triggers fire,
recorded by the teacher from the state stream.

Ground-truth conventions (the same in ``docs`` and in :mod:`services.demo.scenario.schema`):

* a **boundary** is a change of behavior label;
* a part whose label equals the label before it (a corner turned while following the
  same wall) marks a **don't-care** event: a found boundary within the margin of it
  counts neither as a hit nor as a false positive;
* a trigger marks the moment the behavior changes, not the moment a sensor notices it.

Scenarios are written as TOML files (:mod:`services.demo.scenario.schema`); the paper's four
ship in the package (``services/demo/scenario/files/paper``) and load through the same
loader as a user's file. Their geometry was laid out against the world maps so that the
events the paper describes happen; it was never adjusted to a segmenter's output.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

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


@dataclass(frozen=True)
class Wait:
    """The teacher holds the robot still for ``seconds`` of sim time (one task)."""

    seconds: float
    name: str = ""


Step = Goto | Grip | Wait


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


@dataclass(frozen=True)
class Sees:
    """Fires when the box ``box`` is in the camera's view from the robot's pose.

    Geometric, from the box's place at the start and the robot's pose: within
    ``range`` metres and ``fov`` degrees centred ahead (occlusion is not modelled, so
    lay the route out where nothing stands between). With ``after``, only once the step
    of that name has completed.
    """

    box: str
    after: str | None = None
    range: float = 4.0
    fov: float = 60.0


Trigger = Done | Enters | Near | Sees


@dataclass(frozen=True)
class Sensors:
    """Sensor noise of one scenario (see ``sim.sensors.CameraNoise`` for the camera)."""

    laser_noise: float = 0.01
    camera_noise: float = 0.0
    camera_miss: float = 0.0
    camera_dropout: float = 0.0
    camera_dropout_ticks: int = 5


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
    world_params: Mapping[str, Any] = field(default_factory=dict)
    #: Start pose ``(x, y, theta)`` in m, m, radians; None: the world's start.
    start: tuple[float, float, float] | None = None
    #: Teaching speed: the robot's cruise speed between waypoints, m/s.
    speed: float = 0.5
    sensors: Sensors = field(default_factory=Sensors)
    #: Seeds the suite runs this scenario with.
    seeds: tuple[int, ...] = (0, 1, 2)
    #: Extra named places of the file (``[places]``), added to the world's.
    places: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    #: The file it was loaded from ("" for one built in code).
    source: str = ""

    @property
    def family(self) -> str:
        """The world family the suite reports it under (the world's name)."""
        return self.world

    def dont_care(self, index: int) -> bool:
        """Whether part ``index`` begins a don't-care event (same label as the part before)."""
        return index > 0 and self.parts[index].label == self.parts[index - 1].label

    def robot_args(self) -> tuple[str, ...]:
        """The ``apprentice robot`` flags for this scenario's world, start, speed and noise."""
        import json
        import math

        args: list[str] = []
        for key, value in self.world_params.items():
            args += ["--world-param", f"{key}={json.dumps(value)}"]
        if self.start is not None:
            x, y, theta = self.start
            args += ["--start", f"{x!r},{y!r},{math.degrees(theta)!r}"]
        sensors = self.sensors
        args += ["--cruise", repr(self.speed), "--laser-noise", repr(sensors.laser_noise)]
        args += ["--camera-noise", repr(sensors.camera_noise)]
        args += ["--camera-miss", repr(sensors.camera_miss)]
        args += ["--camera-dropout", repr(sensors.camera_dropout)]
        args += ["--camera-dropout-ticks", str(sensors.camera_dropout_ticks)]
        return tuple(args)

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
                if isinstance(part.begins, Near | Sees)
                else None
            )
            if step is not None and step not in names:
                raise ApprenticeError(
                    f"scenario {self.name!r}: part {part.label!r} waits for step "
                    f"{step!r}, expected one of {', '.join(sorted(names))}"
                )
