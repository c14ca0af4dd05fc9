"""Between the simulation's plain types (:mod:`sim.types`) and the wire (:mod:`protocol.messages`).

``sim`` knows nothing of the bus; this module is the one place that turns what it
reports into messages (``wire_*``) and what a teacher sends into what it takes
(``sim_*``). It runs at the service boundary, at the publication rates (state at 20 Hz,
scan and detections at 10 Hz), never inside a control step. The ``*_message`` functions
and :func:`command` do it for a running :class:`~sim.simulation.Simulation`, as the
robot service does. :func:`sim_errors` turns the simulation's own errors into the
project's, for entry points that catch those.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager

import msgspec
import numpy as np

from protocol import messages as wire
from protocol.errors import ApprenticeError
from sim import types as st
from sim.errors import SimulationError
from sim.simulation import Simulation
from sim.worlds.base import World

#: The commands the simulation itself carries out (take, put and velocity are the
#: robot service's, built on it).
WireCommand = (
    wire.WaypointsCommand
    | wire.StopCommand
    | wire.PauseCommand
    | wire.GripperCommand
    | wire.WaitCommand
)


#: The errors raised on purpose, by the simulation or the rest of Apprentice: a command
#: that raises one is refused with its message, and the robot runs on.
REFUSALS: tuple[type[Exception], ...] = (SimulationError, ApprenticeError)


class SimulationRefused(ApprenticeError):
    """The simulation refused a world, a parameter or a command: its error, as the project's."""


@contextmanager
def sim_errors() -> Iterator[None]:
    """Re-raise a :class:`~sim.errors.SimulationError` inside as :class:`SimulationRefused`."""
    try:
        yield
    except SimulationError as exc:
        raise SimulationRefused(str(exc)) from exc


# --- values -------------------------------------------------------------------------


def wire_point(p: st.Point) -> wire.Point:
    """A sim point as a message point."""
    return wire.Point(p.x, p.y)


def sim_point(p: wire.Point) -> st.Point:
    """A message point as a sim point."""
    return st.Point(p.x, p.y)


def wire_pose(p: st.Pose) -> wire.Pose2D:
    """A sim pose as a message pose."""
    return wire.Pose2D(p.x, p.y, p.theta)


def sim_pose(p: wire.Pose2D) -> st.Pose:
    """A message pose as a sim pose."""
    return st.Pose(p.x, p.y, p.theta)


def wire_bounds(b: st.Bounds) -> wire.Bounds:
    """Sim bounds as message bounds."""
    return wire.Bounds(b.xmin, b.ymin, b.xmax, b.ymax)


def sim_bounds(b: wire.Bounds) -> st.Bounds:
    """Message bounds as sim bounds."""
    return st.Bounds(b.xmin, b.ymin, b.xmax, b.ymax)


def wire_wall(w: st.Wall) -> wire.Wall:
    """A sim wall as a message wall."""
    return wire.Wall(w.x1, w.y1, w.x2, w.y2, w.thickness)


def sim_wall(w: wire.Wall) -> st.Wall:
    """A message wall as a sim wall."""
    return st.Wall(w.x1, w.y1, w.x2, w.y2, w.thickness)


def wire_obstacle(o: st.Obstacle) -> wire.Obstacle:
    """A sim obstacle as a message obstacle."""
    return wire.Obstacle(o.x, o.y, o.radius)


def sim_obstacle(o: wire.Obstacle) -> st.Obstacle:
    """A message obstacle as a sim obstacle."""
    return st.Obstacle(o.x, o.y, o.radius)


def wire_box(b: st.Box) -> wire.MapObject:
    """A sim box as a map object."""
    return wire.MapObject(b.object_id, b.color, b.x, b.y, b.size)


def sim_box(o: wire.MapObject) -> st.Box:
    """A map object as a sim box."""
    return st.Box(o.object_id, o.color, o.x, o.y, o.size)


def wire_detection(d: st.Detection) -> wire.Detection:
    """A sim detection as a message detection."""
    return wire.Detection(d.object_id, d.color, d.bearing, d.distance)


def sim_detection(d: wire.Detection) -> st.Detection:
    """A message detection as a sim detection."""
    return st.Detection(d.object_id, d.color, d.bearing, d.distance)


def wire_gripper(g: st.GripperStatus) -> wire.GripperState:
    """The sim gripper status as the message's gripper state."""
    return wire.GripperState(open=g.open, raised=g.raised, holding=g.holding)


def sim_gripper(g: wire.GripperState) -> st.GripperStatus:
    """A message gripper state as the sim gripper status."""
    return st.GripperStatus(g.open, g.raised, g.holding)


def wire_job(j: st.JobProgress) -> wire.TaskStatus:
    """A take's or put's progress as the message's task status."""
    return wire.TaskStatus(j.id, j.kind, j.box, j.phase, j.reason, j.target)


def sim_job(s: wire.TaskStatus) -> st.JobProgress:
    """A message task status as a take's or put's progress."""
    return st.JobProgress(s.id, s.kind, s.box, s.phase, s.reason, s.target)


# --- what the robot reports ---------------------------------------------------------


def wire_state(robot: str, s: st.RobotStatus) -> wire.RobotState:
    """The :class:`~protocol.messages.RobotState` of robot ``robot`` for status ``s``."""
    return wire.RobotState(
        robot=robot,
        t=s.t,
        pose=wire_pose(s.pose),
        v=s.v,
        omega=s.omega,
        gripper=wire_gripper(s.gripper),
        nav=s.nav,
        waypoints=[wire.Point(x, y) for x, y in s.waypoints],
        path=[wire.Point(x, y) for x, y in s.path],
        tasks_done=s.tasks_done,
        tasks_pending=s.tasks_pending,
        paused=s.paused,
        task=None if s.job is None else wire_job(s.job),
    )


def sim_status(m: wire.RobotState) -> st.RobotStatus:
    """A :class:`~protocol.messages.RobotState` as the sim status it reports."""
    return st.RobotStatus(
        t=m.t,
        pose=sim_pose(m.pose),
        v=m.v,
        omega=m.omega,
        gripper=sim_gripper(m.gripper),
        nav=m.nav,
        waypoints=[(p.x, p.y) for p in m.waypoints],
        path=[(p.x, p.y) for p in m.path],
        tasks_done=m.tasks_done,
        tasks_pending=m.tasks_pending,
        paused=m.paused,
        job=None if m.task is None else sim_job(m.task),
    )


def wire_scan(robot: str, s: st.LaserScan) -> wire.Scan:
    """The :class:`~protocol.messages.Scan` of robot ``robot`` for laser scan ``s``."""
    return wire.Scan(
        robot=robot,
        t=s.t,
        angle_min=s.angle_min,
        angle_increment=s.angle_increment,
        range_max=s.range_max,
        ranges=s.ranges.tolist(),  # one C pass to Python floats
    )


def sim_scan(m: wire.Scan) -> st.LaserScan:
    """A :class:`~protocol.messages.Scan` as a laser scan."""
    ranges = np.asarray(m.ranges, dtype=np.float64)
    return st.LaserScan(m.t, m.angle_min, m.angle_increment, m.range_max, ranges)


def wire_detections(robot: str, t: float, seen: Iterable[st.Detection]) -> wire.Detections:
    """The :class:`~protocol.messages.Detections` of robot ``robot`` at sim time ``t``."""
    return wire.Detections(robot=robot, t=t, objects=[wire_detection(d) for d in seen])


def wire_map(robot: str, world: World, boxes: Sequence[st.Box] | None = None) -> wire.WorldMap:
    """The :class:`~protocol.messages.WorldMap` of ``world`` (``boxes``: where they are now)."""
    return wire.WorldMap(
        robot=robot,
        world=world.name,
        bounds=wire_bounds(world.bounds),
        start=wire_pose(world.start),
        walls=[wire_wall(w) for w in world.walls],
        obstacles=[wire_obstacle(o) for o in world.obstacles],
        objects=[wire_box(b) for b in (world.objects if boxes is None else boxes)],
    )


def sim_world(m: wire.WorldMap) -> World:
    """The :class:`~sim.worlds.base.World` a map describes (its geometry, boxes and start;
    a map carries no named places). Its bounds are the walls' own."""
    return World(
        name=m.world,
        walls=tuple(sim_wall(w) for w in m.walls),
        obstacles=tuple(sim_obstacle(o) for o in m.obstacles),
        objects=tuple(sim_box(o) for o in m.objects),
        start=sim_pose(m.start),
    )


def wire_places(world: World) -> dict[str, wire.Point]:
    """The world's named places as message points (what a teacher's waypoints are made of)."""
    return {name: wire_point(p) for name, p in world.places.items()}


# --- what a teacher asks ------------------------------------------------------------


def sim_command(c: WireCommand) -> st.Command:
    """A teacher's command as the simulation's.

    Raises :class:`SimulationRefused` for a message that is not one of :data:`WireCommand`.
    """
    if isinstance(c, wire.WaypointsCommand):
        return st.Waypoints(c.action, tuple(sim_point(p) for p in c.points), c.heading)
    if isinstance(c, wire.StopCommand):
        return st.Stop()
    if isinstance(c, wire.PauseCommand):
        return st.Pause(c.paused)
    if isinstance(c, wire.GripperCommand):
        return st.Grip(c.action, c.queued)
    if isinstance(c, wire.WaitCommand):
        return st.Wait(c.seconds)
    raise SimulationRefused(
        f"unknown command {type(c).__name__}: expected WaypointsCommand, StopCommand, "
        "PauseCommand, GripperCommand or WaitCommand"
    )


def wire_command(c: st.Command) -> WireCommand:
    """A simulation command as the teacher's message."""
    if isinstance(c, st.Waypoints):
        return wire.WaypointsCommand(
            action=c.action, points=[wire_point(p) for p in c.points], heading=c.heading
        )
    if isinstance(c, st.Stop):
        return wire.StopCommand()
    if isinstance(c, st.Pause):
        return wire.PauseCommand(paused=c.paused)
    if isinstance(c, st.Grip):
        return wire.GripperCommand(action=c.action, queued=c.queued)
    return wire.WaitCommand(seconds=c.seconds)


# --- a running simulation, as the robot service publishes and commands it -----------


def state_message(sim: Simulation, robot: str) -> wire.RobotState:
    """The robot's state now."""
    return wire_state(robot, sim.status())


def scan_message(sim: Simulation, robot: str) -> wire.Scan:
    """A fresh laser scan."""
    return wire_scan(robot, sim.laser_scan())


def detections_message(sim: Simulation, robot: str) -> wire.Detections:
    """The boxes the camera sees now."""
    return wire_detections(robot, sim.t, sim.detections())


def map_message(
    sim: Simulation, robot: str, taught: Sequence[wire.MapObject] | None = None
) -> wire.WorldMap:
    """The world map with the boxes where they are now (``taught``: those boxes instead)."""
    if taught is not None:
        return msgspec.structs.replace(wire_map(robot, sim.world, []), objects=list(taught))
    return wire_map(robot, sim.world, sim.boxes())


def command(sim: Simulation, c: WireCommand) -> None:
    """Carry out a teacher's command; raises the simulation's ``CommandRejected`` saying
    why not (a refused command changes nothing)."""
    sim.command(sim_command(c))
