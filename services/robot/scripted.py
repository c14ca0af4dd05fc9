"""A robot driven in-process: a script's commands run in a ``Simulation``, no bus.

What dry runs and previews use (``apprentice demo --dry-run``, the route designer's view
of which boxes are in sight when): the robot service's own translation
(:mod:`services.robot.translate`) applied to a ``Simulation`` beside it, so the states
read back are the messages the service would publish. The rooms above pass protocol
commands in and read protocol states out; only this module touches the simulator.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from protocol.messages import Pose2D, RobotState, ScriptCommand
from services.robot.translate import sim_command, sim_errors, sim_pose, state_message
from sim.sensors import CameraNoise
from sim.simulation import CONTROL_PERIOD, Simulation
from sim.types import Pause
from sim.worlds import load


@dataclass(frozen=True)
class Camera:
    """The camera's noise model (see :class:`sim.sensors.CameraNoise`; zero: exact)."""

    noise: float = 0.0
    miss: float = 0.0
    dropout: float = 0.0
    dropout_ticks: int = 5


@dataclass(frozen=True)
class Setup:
    """Which world, where the robot starts, how fast it drives and how noisy it senses."""

    world: str
    params: Mapping[str, Any] = field(default_factory=dict)
    start: Pose2D | None = None
    seed: int = 0
    cruise: float = 0.5
    laser_noise: float = 0.01
    camera: Camera = Camera()


class ScriptedRobot:
    """A ``Simulation`` of ``setup`` with ``commands`` queued (paused, queued, resumed, as
    the scripted teacher does over the bus), stepped by the caller."""

    #: One control period, s: :meth:`step` advances whole periods.
    PERIOD = CONTROL_PERIOD

    def __init__(self, setup: Setup, commands: Sequence[ScriptCommand], robot: str = "r1") -> None:
        self.robot = robot
        c = setup.camera
        with sim_errors():  # a bad world parameter or a refused command, as the project's error
            world = load(setup.world, **dict(setup.params))
            if setup.start is not None:
                world = dataclasses.replace(world, start=sim_pose(setup.start))
            self._sim = Simulation(
                world,
                seed=setup.seed,
                cruise=setup.cruise,
                laser_noise=setup.laser_noise,
                camera_noise=CameraNoise(c.noise, c.miss, c.dropout, c.dropout_ticks),
            )
            self._sim.command(Pause(paused=True))
            for command in commands:
                self._sim.command(sim_command(command))
            self._sim.command(Pause(paused=False))

    @property
    def t(self) -> float:
        """Simulation time, s."""
        return self._sim.t

    @property
    def busy(self) -> bool:
        """Whether the robot still has work (a task queued, a gripper moving, braking)."""
        return self._sim.busy

    @property
    def tasks_done(self) -> int:
        """How many queued tasks the robot has finished."""
        return self._sim.navigator.tasks_done

    def step(self, seconds: float) -> None:
        """Advance ``seconds`` of simulation time (rounded to whole control periods)."""
        self._sim.step(round(seconds / self.PERIOD))

    def state(self) -> RobotState:
        """The robot's state now, as the robot service would publish it."""
        return state_message(self._sim, self.robot)

    def in_view(self) -> tuple[str, ...]:
        """The ids of the boxes the camera reports now, sorted."""
        return tuple(sorted(d.object_id for d in self._sim.detections()))
