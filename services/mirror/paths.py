"""Entity paths of the mirror, one builder per robot, so the scene, the blueprint and
the tests name every entity the same way (see the table in :mod:`services.mirror`)."""

from __future__ import annotations

from dataclasses import dataclass

import rerun as rr

#: The Rerun timeline every temporal entity is logged on: simulation seconds.
TIMELINE = "sim_time"


@dataclass(frozen=True)
class RobotPaths:
    """Entity paths under ``/<robot>``, following the protocol's key names."""

    robot: str

    def _path(self, *parts: str) -> str:
        return "/" + "/".join(rr.escape_entity_path_part(p) for p in (self.robot, *parts))

    @property
    def root(self) -> str:
        """Everything of this robot."""
        return self._path()

    @property
    def map(self) -> str:
        """Parent of the static map entities."""
        return self._path("map")

    @property
    def walls(self) -> str:
        """Walls as 2-D line strips (static)."""
        return self._path("map", "walls")

    @property
    def obstacles(self) -> str:
        """Round obstacles as circles (static)."""
        return self._path("map", "obstacles")

    @property
    def objects(self) -> str:
        """Boxes in their color where the map placed them (static)."""
        return self._path("map", "objects")

    @property
    def bounds(self) -> str:
        """The drivable rectangle (static)."""
        return self._path("map", "bounds")

    @property
    def robot_pose(self) -> str:
        """The robot as an arrow along its heading."""
        return self._path("robot")

    @property
    def path(self) -> str:
        """The path driven: a segment per 5 cm, shown from the start up to the cursor."""
        return self._path("path")

    @property
    def plan(self) -> str:
        """The planned path still to drive."""
        return self._path("plan")

    @property
    def waypoints(self) -> str:
        """Pending waypoints, numbered in driving order."""
        return self._path("waypoints")

    @property
    def boundaries(self) -> str:
        """Boundaries of the current demonstration: numbered black hollow squares on the path."""
        return self._path("boundaries")

    @property
    def scan(self) -> str:
        """Laser hits in the world frame."""
        return self._path("scan")

    @property
    def detections(self) -> str:
        """Objects the camera model sees, in the world frame, in their color."""
        return self._path("detections")

    @property
    def gripper(self) -> str:
        """Parent of the gripper entities."""
        return self._path("gripper")

    @property
    def gripper_open(self) -> str:
        """1 while the paddles are open, 0 when closed."""
        return self._path("gripper", "open")

    @property
    def gripper_raised(self) -> str:
        """1 while the lift is raised, 0 when lowered."""
        return self._path("gripper", "raised")

    @property
    def gripper_state(self) -> str:
        """A text line each time the gripper changes (open/closed, raised/lowered, held box)."""
        return self._path("gripper", "state")

    @property
    def events(self) -> str:
        """Text log of demonstration and boundary events."""
        return self._path("events")

    @property
    def labels(self) -> str:
        """Text log of each segment's behavior, at the time the segment began (issue 19)."""
        return self._path("labels")

    @property
    def spatial(self) -> tuple[str, ...]:
        """The map view's top entities (each gets the y-up transform, see drawing.y_up)."""
        return (
            self.map,
            self.robot_pose,
            self.path,
            self.plan,
            self.waypoints,
            self.boundaries,
            self.scan,
            self.detections,
        )

    def feature(self, name: str) -> str:
        """The time series of one salient feature."""
        return self._path("features", name)

    def candidates(self, name: str) -> str:
        """Candidate points of one feature, drawn on its series."""
        return self._path("candidates", name)

    def boundary_marks(self, name: str) -> str:
        """Boundaries marked on one feature's series (square markers)."""
        return self._path("boundary_marks", name)
