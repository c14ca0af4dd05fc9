"""The robot service's typed configuration (what ``apprentice robot`` parses its flags into)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from protocol.errors import ApprenticeError
from protocol.keys import validate_robot
from services.robot.translate import sim_errors
from sim.robot import MAX_SPEED
from sim.sensors import CameraNoise
from sim.types import Pose
from sim.worlds import WORLDS, World, load


class RobotConfigError(ApprenticeError):
    """A robot setting that cannot be used; the message says what was expected."""


@dataclass(frozen=True)
class RobotConfig:
    """How to run one simulated robot.

    ``speed`` scales real time (2.0 = twice as fast); ``max_speed`` instead steps as fast
    as the consumers allow, only while the robot has work, at most ``lead`` sim seconds
    ahead of the newest feature frame while a feature service for this robot is alive.
    """

    world: str = "single-room"
    robot: str = "r1"
    speed: float = 1.0
    max_speed: bool = False
    lead: float = 0.3
    seed: int = 0
    cruise: float = 0.5
    world_params: Mapping[str, Any] = field(default_factory=dict)
    #: Where the robot starts, ``(x, y, theta)`` (m, m, rad); None: the world's start.
    start: tuple[float, float, float] | None = None
    #: Standard deviation of the laser's range noise, m.
    laser_noise: float = 0.01
    #: The camera's detection noise model (default: exact).
    camera_noise: CameraNoise = field(default_factory=CameraNoise)
    #: In --max-speed, commands arriving within this wall time of each other are applied
    #: at the same sim instant (a scripted teacher's burst is not split by stepping).
    settle: float = 0.05
    #: In --max-speed, held back this long (wall s) without any new feature frame, the
    #: robot steps on to its next scan and warns, so a wedged feature service cannot stop it.
    hold_timeout: float = 10.0
    #: A performance's map: the boxes where they were taught (None: where they are now).
    taught_map: str | None = None
    #: Where to write the ground truth when the robot stops (a performance's verdict).
    truth_out: str | None = None

    def __post_init__(self) -> None:
        validate_robot(self.robot)
        if self.world not in WORLDS:
            raise RobotConfigError(
                f"unknown world {self.world!r}: expected one of {', '.join(WORLDS)}"
            )
        if not 0.0 < self.speed <= 1000.0:
            raise RobotConfigError(
                f"speed must be in (0, 1000] (a real-time factor), got {self.speed}"
            )
        if not 0.0 < self.lead <= 60.0:
            raise RobotConfigError(f"lead must be in (0, 60] sim seconds, got {self.lead}")
        if self.settle < 0.0 or self.hold_timeout <= 0.0:
            raise RobotConfigError(
                f"settle must be >= 0 and hold_timeout > 0 wall seconds, got {self.settle} "
                f"and {self.hold_timeout}"
            )
        if not 0.0 < self.cruise <= MAX_SPEED:
            raise RobotConfigError(f"cruise must be in (0, {MAX_SPEED}] m/s, got {self.cruise}")
        if not 0.0 <= self.laser_noise <= 0.5:
            raise RobotConfigError(f"laser noise must be in [0, 0.5] m, got {self.laser_noise}")
        if self.start is not None and not all(math.isfinite(v) for v in self.start):
            raise RobotConfigError(
                f"start must be three finite numbers x, y, theta, got {self.start}"
            )
        self.build_world()  # an unknown world parameter or a bad value fails here, named

    def build_world(self) -> World:
        """The world with ``world_params`` applied and the robot placed at ``start``."""
        with sim_errors():  # an unknown parameter or a bad value, as the project's error
            world = load(self.world, **dict(self.world_params))
        if self.start is not None:
            world = dataclasses.replace(world, start=Pose(*self.start))
        return world
