"""The robot service's typed configuration (what ``apprentice robot`` parses its flags into)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from protocol.keys import validate_robot
from sim.errors import SimError
from sim.robot import MAX_SPEED
from sim.worlds import WORLDS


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
    #: In --max-speed, commands arriving within this wall time of each other are applied
    #: at the same sim instant (a scripted teacher's burst is not split by stepping).
    settle: float = 0.05
    #: In --max-speed, held back this long (wall s) without any new feature frame, the
    #: robot steps on to its next scan and warns, so a wedged feature service cannot stop it.
    hold_timeout: float = 10.0

    def __post_init__(self) -> None:
        validate_robot(self.robot)
        if self.world not in WORLDS:
            raise SimError(f"unknown world {self.world!r}: expected one of {', '.join(WORLDS)}")
        if not 0.0 < self.speed <= 1000.0:
            raise SimError(f"speed must be in (0, 1000] (a real-time factor), got {self.speed}")
        if not 0.0 < self.lead <= 60.0:
            raise SimError(f"lead must be in (0, 60] sim seconds, got {self.lead}")
        if self.settle < 0.0 or self.hold_timeout <= 0.0:
            raise SimError(
                f"settle must be >= 0 and hold_timeout > 0 wall seconds, got {self.settle} "
                f"and {self.hold_timeout}"
            )
        if not 0.0 < self.cruise <= MAX_SPEED:
            raise SimError(f"cruise must be in (0, {MAX_SPEED}] m/s, got {self.cruise}")
