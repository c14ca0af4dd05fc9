"""What the mirror draws for one robot, message by message (Rerun only, no Zenoh).

:class:`RobotScene` keeps the little state drawing needs: the poses seen (a boundary
is drawn where the robot was at the boundary's time, which lies seconds in the past
when the boundary arrives: see :mod:`services.mirror.squares`), and each feature's
recent values (to put candidate and boundary markers on its series once the frames of
their time have arrived).
"""

from __future__ import annotations

import logging
import math
from collections import Counter

import rerun as rr

from protocol.boxes import box_name
from protocol.bus import Throttle
from protocol.labelbook import LabelBook
from protocol.messages import (
    GRASP_OFFSET,
    MAX_FEATURES,
    Detections,
    FeatureFrame,
    FeatureSpec,
    FeatureSpecs,
    GripperState,
    MapObject,
    Point,
    Pose2D,
    RobotState,
    Scan,
    WorldMap,
)
from services.mirror import drawing
from services.mirror.history import PoseHistory, SeriesHistory
from services.mirror.paths import RobotPaths
from services.mirror.segmentation import (
    Segmentation,
    _bump,
    _SeriesMark,
)
from services.mirror.squares import BoundarySquares

log = logging.getLogger("apprentice.mirror")

#: How far (s) the pose used for a scan or detections may be from their time.
SENSOR_POSE_GAP = 0.1
#: A robot that moved less than this (m, rad) since its last drawn pose stands still.
IDLE_MOVE, IDLE_TURN = 0.002, 0.003
#: While it stands still, each kind of sample is drawn once per this many sim seconds.
IDLE_PERIOD = 2.0
#: The path gets a new segment once the robot moved this far (m): fine enough to see,
#: and a log call per state at walking speed would cost more than the rest of the tick.
PATH_STEP = 0.05


class RobotScene(Segmentation):
    """Draws one robot's map, motion, sensors, features and segmentation into ``recording``."""

    def __init__(self, recording: rr.RecordingStream, robot: str) -> None:
        self.rec = recording
        self.robot = robot
        self._warn = Throttle(log)  # this scene's own: another mirror's warnings are not its
        self.paths = RobotPaths(robot)
        #: Features shown: the last selection announced, in its order, plus any a frame
        #: names; the spec is None for a feature no announcement described.
        self.features: dict[str, FeatureSpec | None] = {}
        self._specs: dict[str, FeatureSpec] = {}
        self._selection: set[str] = set()  # the names the last announcement selected
        self.layout_changed = True
        self.world: str | None = None
        for entity in self.paths.spatial:  # world y-up, as the console and path.png
            self.rec.log(entity, drawing.y_up(), static=True)
        # Styles that do not change: logged once, so each sample logs only its geometry.
        self.rec.log(self.paths.robot_pose, drawing.robot_style(robot), static=True)
        self.rec.log(self.paths.path, drawing.path_style(), static=True)
        self.rec.log(self.paths.scan, drawing.scan_style(), static=True)
        self._poses = PoseHistory()
        self._series: dict[str, SeriesHistory] = {}
        self._last_frame_t: float | None = None
        self._series_marks: list[_SeriesMark] = []
        #: Messages drawn, by kind: what a status line or a test can watch.
        self.counts: Counter[str] = Counter()
        self._last_t: float | None = None
        self._path_end: tuple[float, float] | None = None
        self._plan: tuple[tuple[Point, ...], tuple[Point, ...]] | None = None
        self._gripper: GripperState | None = None
        self._gripper_t: float | None = None  # time of the last state (the step's corner)
        self._gripper_since: float | None = None  # time the gripper took its last state
        self._demos_started: dict[str | None, int] = {}
        self._frames: dict[str | None, int] = {}
        self._squares = BoundarySquares(recording, self.paths.boundaries, robot)
        #: True while the robot stands still: states, scans, detections and frames outside a
        #: demonstration are then drawn once per IDLE_PERIOD, so an idle run stays small.
        self.idle = False
        self._drawn_pose: Pose2D | None = None
        self._idle_logged: dict[str, float] = {}
        self._seen_ids: tuple[str, ...] = ()
        self._boxes: dict[str, MapObject] = {}  # where each box stands, as last drawn
        self.labels = LabelBook()  # each segment's behavior, renamed in place
        self.path_from: float | None = None  # the current demonstration's start

    # --- helpers -----------------------------------------------------------------------------

    def _announce(self, specs: list[FeatureSpec]) -> None:
        """A selection was announced: its features, in its order, are the series shown."""
        self._selection = {spec.name for spec in specs}
        specs = [spec for spec in specs if self._series_of(spec.name) is not None]
        for spec in specs:
            if self._specs.get(spec.name) != spec:
                self._specs[spec.name] = spec
                unit = f" [{spec.unit}]" if spec.unit else ""
                self.rec.log(
                    self.paths.feature(spec.name),
                    rr.SeriesLines(names=f"{spec.name}{unit}", widths=2.0),
                    static=True,
                )
        shown: dict[str, FeatureSpec | None] = {spec.name: spec for spec in specs}
        if shown != self.features:
            self.features = shown
            self.layout_changed = True

    def _known_feature(self, name: str) -> bool:
        """A frame or candidate names ``name``: show it even if no selection announced it.

        False when it is not shown (see :meth:`_series_of`).
        """
        series = self._series_of(name)
        if series is None:
            return False
        self._series[name] = self._series.pop(name)  # the most recently named last
        if name not in self.features:
            self.features[name] = self._specs.get(name)
            self.layout_changed = True
        return True

    def _series_of(self, name: str) -> SeriesHistory | None:
        """The value history of ``name``, created (with its series' styles) on first use.

        A robot has at most :data:`MAX_FEATURES` series, so made-up names cannot grow
        its panels: past that, a new name takes the place of the one named longest ago
        outside the last announced selection, or is not drawn (None) when there is none.
        """
        series = self._series.get(name)
        if series is None:
            if len(self._series) >= MAX_FEATURES and not self._evict():
                self._warn.warn(
                    f"features/{self.robot}",
                    f"feature {name!r} of robot {self.robot} not drawn: it already has "
                    f"{MAX_FEATURES} feature series, the most a selection can have",
                )
                return None
            series = self._series[name] = SeriesHistory()
            if name not in self._specs:
                self.rec.log(self.paths.feature(name), rr.SeriesLines(names=name), static=True)
            self.rec.log(
                self.paths.candidates(name),
                rr.SeriesPoints(
                    names=f"{name} candidates",
                    markers="circle",
                    marker_sizes=5.0,
                    colors=(240, 120, 30),
                ),
                static=True,
            )
            self.rec.log(
                self.paths.boundary_marks(name),
                rr.SeriesPoints(
                    names="boundaries", markers="square", marker_sizes=7.0, colors=(0, 0, 0)
                ),
                static=True,
            )
        return series

    def _evict(self) -> bool:
        """Forget the series named longest ago that the last selection does not hold."""
        victim = next((n for n in self._series if n not in self._selection), None)
        if victim is None:
            return False
        self._warn.warn(
            f"evict/{self.robot}",
            f"robot {self.robot} has {MAX_FEATURES} feature series: {victim!r}, outside the "
            "selection, gives way to a new one",
        )
        del self._series[victim]
        self._specs.pop(victim, None)
        if self.features.pop(victim, ...) is not ...:
            self.layout_changed = True
        for entity in (
            self.paths.feature(victim),
            self.paths.candidates(victim),
            self.paths.boundary_marks(victim),
        ):
            self.rec.log(entity, rr.Clear(recursive=False), static=True)
        return True

    # --- robot service -----------------------------------------------------------------------

    def on_map(self, world: WorldMap) -> None:
        """Draw the walls, obstacles, boxes and bounds once, as static entities."""
        self.counts["maps"] += 1
        self.world = world.world
        self.rec.log(self.paths.walls, drawing.walls(world), static=True)
        self.rec.log(self.paths.obstacles, drawing.obstacles(world), static=True)
        # Temporal, not static: a box taken or put down moves (see _move_boxes).
        self._boxes = {o.object_id: o for o in world.objects}
        self._at(self._last_t or 0.0)
        self.rec.log(self.paths.objects, drawing.objects(world))
        self.rec.log(self.paths.bounds, drawing.bounds(world), static=True)
        log.info(
            "drew the map of robot %s: world %s, %d walls, %d obstacles, %d objects",
            self.robot,
            world.world,
            len(world.walls),
            len(world.obstacles),
            len(world.objects),
        )

    def on_state(self, state: RobotState) -> None:
        """Move the robot, extend its path, redraw plan and waypoints when they change."""
        self.counts["states"] += 1
        t, pose = state.t, state.pose
        if self._last_t is not None and t < self._last_t - 1e-9:
            self._warn.warn(
                f"time-back/{self.robot}",
                f"sim time of robot {self.robot} went back from {self._last_t:.2f} s to "
                f"{t:.2f} s (robot restarted?): starting a new path",
            )
            self._poses = PoseHistory()
            self._path_end = None
        self._last_t = t
        self._poses.add(t, pose.x, pose.y, pose.theta)
        self._at(t)
        last = self._drawn_pose
        self.idle = (
            last is not None
            and abs(pose.x - last.x) < IDLE_MOVE
            and abs(pose.y - last.y) < IDLE_MOVE
            and abs(pose.theta - last.theta) < IDLE_TURN
        )
        if not self.idle or self._due("state", t):
            self.rec.log(self.paths.robot_pose, drawing.robot(pose))
            self._drawn_pose = pose
        here = (pose.x, pose.y)
        if self._path_end is None:
            self._path_end = here
        elif max(abs(here[0] - self._path_end[0]), abs(here[1] - self._path_end[1])) >= PATH_STEP:
            self.rec.log(self.paths.path, drawing.path_segment(self._path_end, here))
            self._path_end = here
        plan = (tuple(state.path), tuple(state.waypoints))
        if plan != self._plan:
            self._plan = plan
            self.rec.log(self.paths.plan, drawing.plan(state.path))
            self.rec.log(self.paths.waypoints, drawing.waypoints(state.waypoints))
        if state.gripper != self._gripper:
            self._move_boxes(pose, state.gripper.holding)
            self._draw_gripper(t, state.gripper)
        self._gripper_t = t
        self._squares.place(self._poses, final=False)

    def _move_boxes(self, pose: Pose2D, holding: str | None) -> None:
        """A box was taken (hide it) or let go (it stands where the paddles held it)."""
        before = self._gripper.holding if self._gripper is not None else None
        if holding == before or not self._boxes:
            return
        if before is not None and before in self._boxes:
            box = self._boxes[before]
            x = pose.x + GRASP_OFFSET * math.cos(pose.theta)
            y = pose.y + GRASP_OFFSET * math.sin(pose.theta)
            self._boxes[before] = MapObject(box.object_id, box.color, x, y, box.size)
        shown = [b for name, b in self._boxes.items() if name != holding]
        self.rec.log(self.paths.objects, drawing.boxes(shown))

    def _draw_gripper(self, t: float, g: GripperState) -> None:
        """Steps of the gripper series (the old value held until now), and a text line."""
        last = self._gripper
        held = self._gripper_t
        if last is not None and held is not None and (self._gripper_since or 0.0) < held < t:
            self._at(held)
            self.rec.log(self.paths.gripper_open, rr.Scalars(1.0 if last.open else 0.0))
            self.rec.log(self.paths.gripper_raised, rr.Scalars(1.0 if last.raised else 0.0))
        self._at(t)
        self.rec.log(self.paths.gripper_open, rr.Scalars(1.0 if g.open else 0.0))
        self.rec.log(self.paths.gripper_raised, rr.Scalars(1.0 if g.raised else 0.0))
        text = f"gripper {'open' if g.open else 'closed'}, {'raised' if g.raised else 'lowered'}"
        if g.holding:
            text += f", holding {box_name(g.holding)}"
        self.rec.log(self.paths.gripper_state, rr.TextLog(text, level="DEBUG"))
        self._gripper, self._gripper_since = g, t

    def _due(self, kind: str, t: float) -> bool:
        """While the robot stands still: True once per :data:`IDLE_PERIOD` per kind."""
        last = self._idle_logged.get(kind)
        if last is not None and 0.0 <= t - last < IDLE_PERIOD:
            return False
        self._idle_logged[kind] = t
        return True

    def _pose_near(self, t: float) -> Pose2D | None:
        near = self._poses.nearest(t, SENSOR_POSE_GAP)
        return None if near is None else Pose2D(*near)

    def on_scan(self, scan: Scan) -> None:
        """Draw the laser hits in the world frame (needs a pose within 0.1 s of the scan)."""
        self.counts["scans"] += 1
        pose = self._pose_near(scan.t)
        if pose is None:
            log.debug(
                "scan of %s at t=%.2f: no pose near that time yet, not drawn", self.robot, scan.t
            )
            return
        if self.idle and not self._due("scan", scan.t):
            return  # standing still: the same wall, give or take the laser's noise
        self._at(scan.t)
        self.rec.log(self.paths.scan, drawing.scan_points(scan, pose))

    def on_detections(self, seen: Detections) -> None:
        """Draw the objects in view where the camera model places them."""
        self.counts["detections"] += 1
        pose = self._pose_near(seen.t)
        if pose is None:
            return
        seen_ids = tuple(d.object_id for d in seen.objects)
        if self.idle and seen_ids == self._seen_ids and not self._due("detections", seen.t):
            return
        self._seen_ids = seen_ids
        self._at(seen.t)
        self.rec.log(self.paths.detections, drawing.detections(seen.objects, pose))

    # --- feature service ---------------------------------------------------------------------

    def on_specs(self, specs: FeatureSpecs) -> None:
        """Name each selected feature's series with its unit and note its range."""
        self.counts["specs"] += 1
        self._announce(list(specs.selected))

    def on_frame(self, frame: FeatureFrame) -> None:
        """One point on each feature's series; a ``None`` value leaves a gap."""
        self.counts["frames"] += 1
        _bump(self._frames, frame.demo)
        self._at(frame.t)
        # Every frame of a demonstration is drawn; between them, a still robot's once a while.
        thin = frame.demo is None and self.idle and not self._due("frame", frame.t)
        for name, value in frame.values.items():
            if not self._known_feature(name):
                continue
            if value is not None:
                self._series[name].add(frame.t, value)
            if thin:
                continue
            if value is None:
                self.rec.log(self.paths.feature(name), rr.Scalars.cleared())
            else:
                self.rec.log(self.paths.feature(name), rr.Scalars(value))
        self._last_frame_t = frame.t
        self._draw_series_marks(final=False)

    def restate(self) -> None:
        """A new recording file began: draw again, at the latest time, what changes rarely
        but must show at once (the boxes, the robot, its plan and waypoints); the static
        rows are sent again by the stream itself."""
        if self._last_t is None and not self._boxes:
            return
        self._at(self._last_t or 0.0)
        if self._boxes:
            holding = self._gripper.holding if self._gripper is not None else None
            shown = [b for name, b in self._boxes.items() if name != holding]
            self.rec.log(self.paths.objects, drawing.boxes(shown))
        if self._drawn_pose is not None:
            self.rec.log(self.paths.robot_pose, drawing.robot(self._drawn_pose))
        if self._plan is not None:
            path, waypoints = self._plan
            self.rec.log(self.paths.plan, drawing.plan(path))
            self.rec.log(self.paths.waypoints, drawing.waypoints(waypoints))

    def finish(self) -> None:
        """Place every boundary and marker still waiting (the mirror is stopping)."""
        self._draw_series_marks(final=True)
        self._squares.place(self._poses, final=True)
