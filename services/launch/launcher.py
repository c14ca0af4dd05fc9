"""Every service's command line, built in one place.

``apprentice up`` (supervised child processes), ``apprentice demo`` (one process per
service) and the in-process demo (one thread per service, its argv parsed by the
service's own parser) all start the robot, feature, segmenter, mirror and skills services from
:meth:`Launch.argv`. A flag added to a service is added here once, and the three ways
of running agree by construction.

:func:`command` turns an argv into the child's full command (this Python running
``services.cli``); :func:`segmenter_flags` turns the parsed segmentation flags
(``--method NAME`` and the parameters of :mod:`services.segmenter.params`) back into
arguments for the segmenter service.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from protocol import keys
from protocol.errors import ApprenticeError
from protocol.messages import SegmenterParams
from services.segmenter.params import as_argv

#: The services of one stack, in start order (the robot first: the others ask it for its map).
SERVICES = ("robot", "features", "segmenter", "mirror", "skills")


@dataclass(frozen=True)
class Viewer:
    """Where the mirror serves the Rerun web viewer (``apprentice mirror --serve``)."""

    bind: str = "127.0.0.1"
    web_port: int = 9090
    grpc_port: int = 9876


@dataclass(frozen=True)
class Launch:
    """What to start: one robot's services, connected to one endpoint."""

    #: The endpoint every service connects to (a router's or a listening peer's).
    endpoint: str
    #: ``client`` behind a router (``up``, compose), ``peer`` beside a listening peer (``demo``).
    mode: Literal["peer", "client"] = "client"
    robot: str = "r1"
    world: str = "single-room"
    seed: int = 0
    speed: float = 1.0
    max_speed: bool = False
    #: Where the feature service writes each demonstration's feature log.
    log_dir: Path = Path("out/logs")
    #: Whether to start the mirror (Rerun).
    mirror: bool = True
    #: Whether to start the skills service (labels, repertoire), and where its store is.
    skills: bool = False
    skills_store: Path = Path("out/skills")
    viewer: Viewer | None = None
    #: Extra flags of the segmenter service (``--method NAME``, parameters; see segmenter_flags).
    segmenter_args: tuple[str, ...] = ()
    #: Extra flags of the robot service (a scenario's world parameters, start, noise).
    robot_args: tuple[str, ...] = ()
    log_level: str = "INFO"

    def __post_init__(self) -> None:
        keys.validate_robot(self.robot)

    @property
    def services(self) -> tuple[str, ...]:
        """The services this launch starts, in start order."""
        off = {"mirror": not self.mirror, "skills": not self.skills}
        return tuple(s for s in SERVICES if not off.get(s, False))

    def argv(self, service: str, *, save: Path | None = None) -> list[str]:
        """``apprentice <service> ...`` arguments (without ``apprentice``) for ``service``.

        ``save`` is the mirror's ``.rrd`` file (required for the mirror).
        """
        common = ["--robot", self.robot, "--log-level", self.log_level, "--mode", self.mode]
        common += ["--connect", self.endpoint, "--no-multicast"]
        if service == "robot":
            pace = ["--max-speed"] if self.max_speed else ["--speed", f"{self.speed:g}"]
            robot = ["robot", "--world", self.world, "--seed", str(self.seed), *self.robot_args]
            return [*robot, *pace, *common]
        if service == "features":
            return ["features", "--log-dir", str(self.log_dir), *common]
        if service == "segmenter":
            return ["segmenter", *self.segmenter_args, *common]
        if service == "mirror":
            if save is None:
                raise ApprenticeError("the mirror needs the .rrd file to save to (save=...)")
            args = ["mirror", "--save", str(save)]
            if self.viewer is not None:
                args += ["--serve", "--bind", self.viewer.bind]
                args += ["--web-port", str(self.viewer.web_port)]
                args += ["--grpc-port", str(self.viewer.grpc_port)]
            return [*args, *common]
        if service == "skills":
            # The log level is the skills command's own flag, before its subcommand.
            serve = ["skills", "--log-level", self.log_level, "serve", "--robot", self.robot]
            return [*serve, "--store", str(self.skills_store), *common[4:]]
        raise ApprenticeError(f"unknown service {service!r}: expected one of {', '.join(SERVICES)}")


def command(argv: list[str]) -> list[str]:
    """The full command of a child process running ``apprentice <argv>`` with this Python."""
    return [sys.executable, "-m", "services.cli", *argv]


def segmenter_flags(params: SegmenterParams) -> tuple[str, ...]:
    """Arguments for ``apprentice segmenter`` that run exactly ``params``.

    ``up`` and ``demo`` take the segmentation flags of
    :func:`services.segmenter.params.add_param_arguments` (``--method NAME`` and the
    parameters) and read them with :func:`~services.segmenter.params.params_from_args`;
    this is the one way back to the segmenter's command line.
    """
    return tuple(as_argv(params))
