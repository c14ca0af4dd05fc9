"""The robot's one task queue: waypoints to drive to and gripper actions to run in order.

Consecutive waypoints are driven as one route (planned segment by segment, followed
without stopping at the intermediate ones); the robot stops at the last waypoint before
a queued gripper action, runs the action, then drives on. Every waypoint is planned and
checked when it is queued, so a refused command changes nothing. Given the boxes it must
keep clear of, a leg that would push one is re-planned around it (:mod:`sim.box_guard`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from sim import box_guard
from sim.errors import CommandRejected
from sim.follower import PurePursuit, Route, wrap
from sim.gripper import Gripper
from sim.planner import GridPlanner
from sim.types import Box, JobProgress

XY = tuple[float, float]
Pose = tuple[float, float, float]
Boxes = Sequence[Box]

#: A waypoint in the middle of a route counts as reached this close to it, metres.
PASS_RADIUS = 0.35
#: A short straight leg to a waypoint behind the robot is driven backwards, not turned for.
REVERSE_MAX = 1.0
#: The robot counts as blocked when it has not moved this far in STALL_TIME seconds.
STALL_DISTANCE, STALL_TIME = 0.05, 3.0


@dataclass
class Job:
    """A take or put: the queue items it is made of share it, and it records how it went.

    ``box`` is the object id of the box taken or carried, ``target`` what it is put
    beside (an object id) or ``None``; ``phase`` follows the item being carried out.
    """

    id: int
    kind: str
    box: str
    target: str | None = None
    phase: str = "driving"
    reason: str = ""

    @property
    def finished(self) -> bool:
        """True once it is done, failed or cancelled."""
        return self.phase in ("done", "failed", "cancelled")


@dataclass
class WaypointTask:
    """Drive to ``goal`` along ``path`` (planned from the position before it in the queue).

    ``reverse``: ``True`` drives the leg backwards, ``False`` forwards, ``None`` decides
    (a short straight leg to a point behind the robot is backed along, see REVERSE_MAX).
    """

    goal: XY
    path: list[XY]
    reverse: bool | None = None
    job: Job | None = None
    phase: str = "driving"
    #: Planned around boxes: driven as planned (not re-planned box-blind at its start).
    detour: bool = False


@dataclass
class HeadingTask:
    """Turn on the spot to face ``theta`` (radians) once stopped: a waypoint's final heading."""

    theta: float
    job: Job | None = None
    phase: str = "turning"


@dataclass
class GripperTask:
    """Run a gripper action once the robot has stopped at the waypoints queued before it.

    ``expect`` (a close of a take): the box that must be held once the paddles closed;
    if it is not, the take fails and the rest of it is dropped.
    """

    action: str
    started: bool = False
    expect: str | None = None
    job: Job | None = None
    phase: str = "gripping"


@dataclass
class WaitTask:
    """Hold still for ``seconds`` of sim time once the robot has stopped (a teacher's pause)."""

    seconds: float
    until: float | None = None
    job: Job | None = None  # never part of a take or put
    phase: str = "waiting"


Task = WaypointTask | HeadingTask | GripperTask | WaitTask

#: A final heading counts as reached within this, radians (about 1.5 degrees).
HEADING_TOLERANCE = 0.025


class Navigator:
    """Owns the task queue, the active route and the path follower."""

    def __init__(self, planner: GridPlanner, follower: PurePursuit) -> None:
        self.planner = planner
        self.follower = follower
        self.queue: deque[Task] = deque()
        self.route: Route | None = None
        self._route_tasks = 0  # waypoint tasks at the queue front covered by the route
        self._s = 0.0
        self.tasks_done = 0
        self.blocked = False
        self._stall_pose: Pose = (math.inf, math.inf, 0.0)
        self._stall_time = 0.0
        self.job: Job | None = None  # the latest take or put
        self._jobs = 0
        #: The boxes routes keep clear of when they start (set by the simulation).
        self.loose_boxes: Callable[[], Sequence[Box]] | None = None

    # --- commands --------------------------------------------------------------------

    def append(
        self, points: Sequence[XY], pose: Pose, *, heading: float | None = None, boxes: Boxes = ()
    ) -> None:
        """Queue ``points`` after everything queued; refuse them all if one cannot be reached.

        ``heading``: turn on the spot to face it at the last point (radians). ``boxes``:
        keep clear of these (no waypoint on one, legs re-planned around them).
        """
        start = next(
            (t.goal for t in reversed(self.queue) if isinstance(t, WaypointTask)), pose[:2]
        )
        tasks = self._plan(points, start, boxes)
        extend_route = self.route is not None and self._route_tasks == len(self.queue)
        self.queue.extend(tasks)
        if extend_route and self.route is not None:
            for task in tasks:
                self.route.markers.append(self.route.extend(task.path))
            self._route_tasks += len(tasks)
        if heading is not None:
            self.queue.append(HeadingTask(_finite_heading(heading)))

    def replace(
        self, points: Sequence[XY], pose: Pose, *, heading: float | None = None, boxes: Boxes = ()
    ) -> None:
        """Drop the queue and drive to ``points`` instead (refused as a whole, as append)."""
        tasks = self._plan(points, pose[:2], boxes)
        theta = None if heading is None else _finite_heading(heading)
        self.clear()
        self.queue.extend(tasks)
        if theta is not None:
            self.queue.append(HeadingTask(theta))

    def queue_gripper(self, action: str) -> None:
        """Queue a gripper action after the waypoints already queued."""
        self.queue.append(GripperTask(action))

    def queue_wait(self, seconds: float) -> None:
        """Queue a wait of ``seconds`` after everything queued."""
        self.queue.append(WaitTask(seconds))

    def start_job(
        self, kind: str, box: str, tasks: Sequence[Task], target: str | None = None
    ) -> Job:
        """Drop the queue and carry out ``tasks`` as one take or put (see :class:`Job`)."""
        self.clear("replaced by a new " + kind)
        self._jobs += 1
        job = Job(self._jobs, kind, box, target, phase=tasks[0].phase if tasks else "done")
        for task in tasks:
            task.job = job
        self.queue.extend(tasks)
        self.job = job
        return job

    def clear(self, why: str = "stopped: the queue was cleared") -> None:
        """Drop every queued task; the robot brakes to a stop where it is."""
        if self.job is not None and not self.job.finished:
            self.job.phase, self.job.reason = "cancelled", why
        self.queue.clear()
        self.route = None
        self._route_tasks = 0

    def _plan(self, points: Sequence[XY], start: XY, boxes: Boxes = ()) -> list[WaypointTask]:
        """Plan each point from the one before; the label numbers points within the command."""
        tasks = []
        for i, goal in enumerate(points):
            label = f"waypoint {i + 1}"
            for value in goal:
                if not math.isfinite(value):
                    raise CommandRejected(f"{label} has a coordinate that is not a finite number")
            path = self.planner.plan(start, goal, label=label)
            detour = False
            if boxes:
                path, detour = box_guard.guard_leg(path, boxes, label, self.planner)
            tasks.append(WaypointTask(goal, path, detour=detour))
            start = goal
        return tasks

    # --- state -----------------------------------------------------------------------

    @property
    def pending_waypoints(self) -> int:
        """How many waypoints are queued (the one being driven to included)."""
        return sum(isinstance(t, WaypointTask) for t in self.queue)

    def waypoints(self) -> list[XY]:
        """The queued waypoints, in order."""
        return [t.goal for t in self.queue if isinstance(t, WaypointTask)]

    def remaining_path(self, max_points: int = 200) -> list[XY]:
        """The route still to drive (empty when not driving)."""
        return [] if self.route is None else self.route.remaining(self._s, max_points)

    @property
    def driving(self) -> bool:
        """True while a route is being followed."""
        return self.route is not None

    @property
    def busy(self) -> bool:
        """True while tasks are queued or a route is active."""
        return bool(self.queue) or self.route is not None

    def job_progress(self) -> JobProgress | None:
        """How the latest take or put goes (``None``: there was none)."""
        job = self.job
        if job is None:
            return None
        return JobProgress(
            id=job.id,
            kind=job.kind,  # type: ignore[arg-type]
            box=job.box,
            phase=job.phase,  # type: ignore[arg-type]
            reason=job.reason,
            target=job.target,
        )

    # --- control ---------------------------------------------------------------------

    def update(self, pose: Pose, t: float, dt: float, gripper: Gripper, moving: bool) -> XY:
        """Advance the queue by one control period; return the body velocity ``(v, omega)``."""
        if self.route is None and self.queue:
            front = self.queue[0]
            self._enter(front)
            if isinstance(front, WaypointTask):
                self._start_route(pose, t)
            elif isinstance(front, WaitTask):
                if front.until is None and not moving and abs(self.follower.speed) < 1e-3:
                    front.until = t + front.seconds
                elif front.until is not None and t >= front.until - 1e-9:
                    self.queue.popleft()
                    self.tasks_done += 1
            elif isinstance(front, HeadingTask):
                return self._turn(front, pose, dt)
            elif not front.started:
                if not moving and abs(self.follower.speed) < 1e-3:
                    gripper.start(front.action)
                    front.started = True
            elif not gripper.busy:
                if front.expect is not None and gripper.holding != front.expect:
                    caught = f"caught {gripper.holding}" if gripper.holding else "caught nothing"
                    self._fail(
                        front,
                        f"the gripper closed but {caught}: {front.expect} was "
                        "not between the paddles",
                    )
                else:
                    self._pop()
        if self.route is None:
            self.blocked = False
            v, w = self.follower.brake(dt)
            return v, w
        route = self.route
        # Never project past the next stop corner: where the route doubles back, the leg
        # after the corner runs over the one before it, and the nearest point would jump
        # there, so the robot would turn back short of the corner's waypoint.
        window = min(1.0, route.next_stop(self._s) - self._s)
        self._s = route.project(pose[:2], self._s, window=window)
        v, w, self._s, arrived = self.follower.command(pose, route, self._s, dt)
        # Intermediate waypoints are passed, not stopped at.
        while self._route_tasks > 1 and route.markers:
            front = self.queue[0]
            assert isinstance(front, WaypointTask)  # the route covers waypoints only
            goal = front.goal
            near = math.hypot(goal[0] - pose[0], goal[1] - pose[1]) < PASS_RADIUS
            if not (self._s >= route.markers[0] - 0.15 and near):
                break
            self._finish_waypoint()
            route.markers.pop(0)
        if arrived:
            while self._route_tasks:
                self._finish_waypoint()
            self.route = None
        self._watch_stall(pose, t)
        return v, w

    def _enter(self, task: Task) -> None:
        """The task at the queue front is being carried out: its job is in its phase."""
        if task.job is not None and not task.job.finished:
            task.job.phase = task.phase

    def _pop(self) -> None:
        """The front task is done; a job whose last task it was is done too."""
        task = self.queue.popleft()
        self.tasks_done += 1
        job = task.job
        if job is not None and not job.finished and not any(t.job is job for t in self.queue):
            job.phase = "done"

    def _fail(self, task: Task, reason: str) -> None:
        """The job of ``task`` cannot go on: drop the rest of it and say why."""
        job = task.job
        self._pop()
        if job is not None:
            self.queue = deque(t for t in self.queue if t.job is not job)
            job.phase, job.reason = "failed", reason

    def _turn(self, task: HeadingTask, pose: Pose, dt: float) -> XY:
        """Come to rest, then turn on the spot until facing ``task.theta``."""
        error = wrap(task.theta - pose[2])
        follower = self.follower
        if abs(follower.speed) > 1e-3:
            return follower.brake(dt)
        if abs(error) < HEADING_TOLERANCE and abs(follower.omega) < 0.05:
            self._pop()
            return follower.brake(dt)
        # Proportional, with a floor so the last degrees do not take for ever.
        wanted = math.copysign(min(follower.limits.max_omega, max(0.12, 2.0 * abs(error))), error)
        return follower.turn(wanted, dt)

    def _finish_waypoint(self) -> None:
        self._pop()
        self._route_tasks -= 1

    def _start_route(self, pose: Pose, t: float) -> None:
        """Join the waypoints at the queue front into one route from where the robot is."""
        tasks: list[WaypointTask] = []
        for task in self.queue:
            if not isinstance(task, WaypointTask) or (tasks and task.job is not tasks[0].job):
                break
            tasks.append(task)
        here = pose[:2]
        if self.loose_boxes is not None and tasks[0].job is None:
            box_guard.clear_route(tasks, here, self.loose_boxes(), self.planner)
        try:  # re-plan the first leg from the actual pose (the robot stops a little off)
            if tasks[0].detour:
                raise CommandRejected("planned around boxes: keep that path")
            first = self.planner.plan(here, tasks[0].goal)
        except CommandRejected:
            first = [here, *tasks[0].path[1:]]
        route = Route(first)
        goal = tasks[0].goal
        bearing = wrap(math.atan2(goal[1] - here[1], goal[0] - here[0]) - pose[2])
        if tasks[0].reverse is not None:
            route.reverse = tasks[0].reverse
        else:
            # Backing off (say from a box just put down) rather than turning on the spot
            # next to it: the robot reverses to that one waypoint, stops, then drives on.
            route.reverse = (
                len(first) == 2 and route.length <= REVERSE_MAX and abs(bearing) > math.radians(120)
            )
        if route.reverse:
            tasks = tasks[:1]
        route.markers.append(route.length)
        for task in tasks[1:]:
            route.markers.append(route.extend(task.path))
        self.route, self._route_tasks, self._s = route, len(tasks), 0.0
        self._stall_pose, self._stall_time = pose, t

    def _watch_stall(self, pose: Pose, t: float) -> None:
        """Flag the robot as blocked when it has hardly moved for a while on a route."""
        last = self._stall_pose
        moved = math.hypot(pose[0] - last[0], pose[1] - last[1])
        turned = abs(wrap(pose[2] - last[2]))
        if moved > STALL_DISTANCE or turned > 0.2:  # turning on the spot is progress too
            self._stall_pose, self._stall_time, self.blocked = pose, t, False
        elif t - self._stall_time > STALL_TIME:
            self.blocked = True


def _finite_heading(theta: float) -> float:
    if not math.isfinite(theta):
        raise CommandRejected(f"the final heading must be a finite number of radians, got {theta}")
    return wrap(theta)
