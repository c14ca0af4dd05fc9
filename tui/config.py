"""The console's typed configuration: everything below ``main`` reads this, not argparse."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from protocol.errors import ApprenticeError
from protocol.keys import validate_robot
from protocol.session import ZenohOptions


@dataclass(frozen=True)
class ConsoleConfig:
    """Which robot the console teaches and how it paces itself.

    ``refresh_hz`` is how often high-rate data (state, feature frames) is redrawn: it
    collapses to the latest value, so a fast robot never makes the screen lag.
    ``command_timeout`` bounds how long a command waits for its reply; ``map_retry``
    is the pause between attempts to fetch the map while the robot is coming up.
    """

    robot: str = "r1"
    zenoh: ZenohOptions = field(default_factory=ZenohOptions)
    refresh_hz: float = 10.0
    command_timeout: float = 5.0
    map_retry: float = 1.0
    log_file: Path | None = None

    def __post_init__(self) -> None:
        validate_robot(self.robot)
        if not 0.5 <= self.refresh_hz <= 60.0:
            raise ApprenticeError(f"refresh_hz must be within 0.5..60 Hz, got {self.refresh_hz}")
        if self.command_timeout <= 0 or self.map_retry <= 0:
            raise ApprenticeError(
                "command_timeout and map_retry must be positive, got "
                f"{self.command_timeout} and {self.map_retry}"
            )
