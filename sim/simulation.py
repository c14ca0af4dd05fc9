"""One simulated robot in one world: MuJoCo model and data, sensors, gripper, task queue.

:class:`Simulation` is everything the robot service needs and nothing of Zenoh or the
wire: it takes and returns the plain types of :mod:`sim.types` (the robot service
translates them to messages), so a scenario can also drive it in-process::

    sim = Simulation(load("single-room"), seed=0)
    sim.command(Waypoints("append", (Point(3.0, 1.8),)))
    sim.run_until_idle(timeout=30.0)
    sim.status().pose
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import mujoco
import numpy as np
import numpy.typing as npt

from sim.box_guard import loose_boxes
from sim.errors import CommandRejected, SimError
from sim.follower import Limits, PurePursuit
from sim.gripper import Gripper
from sim.navigation import GripperTask, Navigator
from sim.planner import GridPlanner
from sim.robot import MAX_SPEED, MAX_WHEEL_SPEED, WHEEL_BASE, WHEEL_RADIUS
from sim.sensors import Camera, CameraNoise, Laser
from sim.types import (
    Box,
    Command,
    Detection,
    Grip,
    LaserScan,
    NavMode,
    Pause,
    Pose,
    RobotStatus,
    Stop,
    Wait,
    Waypoints,
)
from sim.worlds.base import World

#: Control period of the follower and the gripper, s; also the step of sim time.
CONTROL_PERIOD = 0.025
#: At most this many points of the planned path go into a status.
MAX_PATH_POINTS = 200


class Simulation:
    """Steps the physics and runs the robot's controllers; sensors and commands on demand."""

    def __init__(
        self,
        world: World,
        *,
        seed: int = 0,
        cruise: float = 0.5,
        max_speed: float = MAX_SPEED,
        laser_noise: float = 0.01,
        camera_noise: CameraNoise | None = None,
    ) -> None:
        if not 0.0 < cruise <= max_speed <= MAX_SPEED:
            raise SimError(
                f"speeds must satisfy 0 < cruise ({cruise}) <= max_speed ({max_speed}) "
                f"<= {MAX_SPEED} m/s"
            )
        self.world = world
        self.model = world.model()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._substeps = max(1, round(CONTROL_PERIOD / m.opt.timestep))
        if abs(self._substeps * m.opt.timestep - CONTROL_PERIOD) > 1e-9:
            raise SimError(
                f"timestep {m.opt.timestep} s does not divide the control period {CONTROL_PERIOD} s"
            )
        self._chassis = m.body("chassis").id
        self._base_qpos = m.joint("base").qposadr[0]
        self._base_dof = m.joint("base").dofadr[0]
        self._wheels = (m.actuator("wheel_left").id, m.actuator("wheel_right").id)
        self._boxes = [obj.object_id for obj in world.objects]
        self._place_robot(world.start)
        self.gripper = Gripper(m, self.data, self._boxes)
        if not 0.0 <= laser_noise <= 0.5:
            raise SimError(f"laser_noise must be in [0, 0.5] m, got {laser_noise}")
        self.laser = Laser(m, self.data, noise=laser_noise, rng=np.random.default_rng(seed))
        # Its own stream (seed, 1): camera noise never shifts the laser's draws.
        self.camera = Camera(
            m,
            self.data,
            [(o.object_id, o.color) for o in world.objects],
            noise=camera_noise,
            rng=np.random.default_rng([seed, 1]),
        )
        self.planner = GridPlanner(world.bounds, world.walls, world.obstacles)
        limits = Limits(cruise=cruise, max_speed=max_speed)
        self.navigator = Navigator(self.planner, PurePursuit(limits))
        self.navigator.loose_boxes = lambda: loose_boxes(
            self.boxes(), self.gripper.holding, later=False
        )
        self.ticks = 0
        self.paused = False  # Pause: brake and start no queued task
        # A velocity command (services/robot/velocity.py): (v, w) at time t, None once lapsed.
        self.override: Callable[[float], tuple[float, float] | None] | None = None

    def _place_robot(self, start: Pose) -> None:
        q = self._base_qpos
        self.data.qpos[q : q + 3] = [start.x, start.y, WHEEL_RADIUS]
        self.data.qpos[q + 3 : q + 7] = [math.cos(start.theta / 2), 0, 0, math.sin(start.theta / 2)]
        # Positions only changed: mj_forward fills xpos/site frames so sensors read right at t=0.
        mujoco.mj_forward(self.model, self.data)

    # --- time ------------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Simulation time, s (counted in control periods, so ticks land on exact values)."""
        return round(self.ticks * CONTROL_PERIOD, 9)

    def step(self, periods: int = 1) -> None:
        """Advance ``periods`` control periods: controllers, then physics substeps."""
        for _ in range(periods):
            pose = self.pose_tuple()
            v_now, _ = self.velocity()
            forced = self.override(self.t) if self.override is not None else None
            if forced is not None:
                v, w = forced
            elif self.paused:  # hold still; the queue waits for the resume
                v, w = self.navigator.follower.brake(CONTROL_PERIOD)
            else:
                v, w = self.navigator.update(
                    pose, self.t, CONTROL_PERIOD, self.gripper, moving=abs(v_now) > 0.02
                )
            self._drive(v, w)
            self.gripper.update(CONTROL_PERIOD)
            # nstep runs the substeps in C with the controls held (a zero-order hold).
            mujoco.mj_step(self.model, self.data, self._substeps)
            self.ticks += 1

    def advance(self, seconds: float) -> None:
        """Advance by ``seconds`` of simulation time (rounded to control periods)."""
        self.step(max(0, round(seconds / CONTROL_PERIOD)))

    def run_until_idle(self, timeout: float) -> bool:
        """Step until the robot has no work left; False if ``timeout`` sim seconds ran out."""
        end = self.t + timeout
        while self.busy:
            if self.t >= end:
                return False
            self.step()
        return True

    @property
    def busy(self) -> bool:
        """True while the robot has work: tasks queued, driving, braking, gripper moving."""
        queue_busy = self.navigator.busy and not self.paused  # a paused queue is no work
        forced = self.override is not None and self.override(self.t) is not None
        return (
            queue_busy or forced or self.gripper.busy or abs(self.navigator.follower.speed) > 1e-3
        )

    def _drive(self, v: float, w: float) -> None:
        """Set the wheel velocity servos for body velocity ``(v, w)``, scaled into limits."""
        left = (v - w * WHEEL_BASE / 2) / WHEEL_RADIUS
        right = (v + w * WHEEL_BASE / 2) / WHEEL_RADIUS
        scale = max(1.0, abs(left) / MAX_WHEEL_SPEED, abs(right) / MAX_WHEEL_SPEED)
        self.data.ctrl[self._wheels[0]] = left / scale
        self.data.ctrl[self._wheels[1]] = right / scale

    # --- robot state -----------------------------------------------------------------

    def pose_tuple(self) -> tuple[float, float, float]:
        """``(x, y, theta)`` of the axle centre."""
        x, y = self.data.xpos[self._chassis][:2]
        w, qx, qy, qz = self.data.xquat[self._chassis]
        theta = math.atan2(2 * (w * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        return float(x), float(y), theta

    def pose(self) -> Pose:
        """The robot's planar pose."""
        return Pose(*self.pose_tuple())

    def velocity(self) -> tuple[float, float]:
        """``(v, omega)``: forward speed (m/s) and yaw rate (rad/s) of the base."""
        qvel = self.data.qvel[self._base_dof : self._base_dof + 6]
        theta = self.pose_tuple()[2]
        # A free joint's linear velocity is in the world frame, its angular one in the body's.
        v = qvel[0] * math.cos(theta) + qvel[1] * math.sin(theta)
        return float(v), float(qvel[5])

    def status(self) -> RobotStatus:
        """What the robot reports about itself at this instant."""
        v, w = self.velocity()
        nav = self.navigator
        mode: NavMode = "blocked" if nav.blocked else "driving" if nav.driving else "idle"
        return RobotStatus(
            t=self.t,
            pose=self.pose(),
            v=v,
            omega=w,
            gripper=self.gripper.status(),
            nav=mode,
            waypoints=nav.waypoints(),
            path=nav.remaining_path(MAX_PATH_POINTS),
            tasks_done=nav.tasks_done,
            tasks_pending=len(nav.queue),
            paused=self.paused,
            job=nav.job_progress(),
        )

    def scan(self) -> npt.NDArray[np.float64]:
        """One laser scan (ranges in metres, from the robot's pose, noisy)."""
        return self.laser.scan()

    def laser_scan(self) -> LaserScan:
        """A fresh scan with its time and beam geometry."""
        laser = self.laser
        return LaserScan(
            self.t, laser.angle_min, laser.angle_increment, laser.range_max, self.scan()
        )

    def detections(self) -> list[Detection]:
        """The boxes the camera sees now (the held box is not reported)."""
        return self.camera.detections(self.pose_tuple(), exclude=self.gripper.holding)

    def object_positions(self) -> dict[str, tuple[float, float, float]]:
        """Where every box is now, ``(x, y, z)`` of its centre."""
        return {
            name: tuple(float(c) for c in self.data.body(name).xpos)  # type: ignore[misc]
            for name in self._boxes
        }

    def boxes(self) -> list[Box]:
        """The world's boxes where they are now (the world's own are where they started)."""
        now = self.object_positions()
        return [
            dataclasses.replace(o, x=now[o.object_id][0], y=now[o.object_id][1])
            for o in self.world.objects
        ]

    # --- commands --------------------------------------------------------------------

    def command(self, command: Command) -> None:
        """Carry out a teacher command; raise :class:`CommandRejected` saying why not.

        A refused command changes nothing: the current plan keeps running.
        """
        nav = self.navigator
        pose = self.pose_tuple()
        if isinstance(command, Stop):
            nav.clear()
            self.override = None  # a velocity command stops too
        elif isinstance(command, Pause):
            self.paused = command.paused
        elif isinstance(command, Waypoints):
            points = command.points
            if command.action == "clear":
                nav.clear()
            elif not points:
                raise CommandRejected(
                    f"waypoints {command.action} needs at least one point "
                    "(use action 'clear' to drop the queue)"
                )
            else:  # keep clear of the boxes it does not hold (sim.box_guard)
                append = command.action == "append"
                later = append and any(
                    isinstance(t, GripperTask) or getattr(t, "job", None) for t in nav.queue
                )
                boxes = loose_boxes(self.boxes(), self.gripper.holding, later=later)
                if append:
                    nav.append(points, pose, heading=command.heading, boxes=boxes)
                else:
                    nav.replace(points, pose, heading=command.heading, boxes=boxes)
        elif isinstance(command, Grip):
            self._gripper(command)
        elif isinstance(command, Wait):
            nav.queue_wait(command.seconds)
        else:
            raise CommandRejected(
                f"unknown command {type(command).__name__}: expected Waypoints, Stop, Pause, "
                "Grip or Wait (sim.types)"
            )

    def _gripper(self, command: Grip) -> None:
        holding = self.gripper.holding
        if not command.queued:
            if command.action == "close" and holding is not None:
                raise CommandRejected(f"already holding {holding}: open the gripper first")
            self.gripper.start(command.action)
            return
        # A queued close must come after an open (or an open gripper): predict the paddles.
        closed = not self.gripper.status().open
        for task in self.navigator.queue:
            if isinstance(task, GripperTask) and task.action in ("open", "close"):
                closed = task.action == "close"
        if command.action == "close" and closed:
            what = f"holding {holding}" if holding else "closed"
            raise CommandRejected(
                f"the gripper will still be {what} when this close runs: queue an open first"
            )
        self.navigator.queue_gripper(command.action)
