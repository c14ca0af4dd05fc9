"""One demonstration being recorded: its id, its feature log file, its frame count.

The log is :mod:`protocol.featurelog`'s format (a header line, then one frame per line),
flushed after every frame so a crash loses at most the frame being written and
``apprentice segment`` can read a log while it grows.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import IO

from protocol.errors import ApprenticeError
from protocol.featurelog import write_frame, write_header
from protocol.messages import FeatureFrame, FeatureLogHeader, FeatureSpec


def log_path(log_dir: Path, robot: str, demo: str) -> Path:
    """Where the feature log of ``demo`` goes: ``<log_dir>/<robot>-<demo>.features.jsonl``."""
    return log_dir / f"{robot}-{demo}.features.jsonl"


class DemoIds:
    """Hands out ``demo-1``, ``demo-2`` ... skipping ids whose log already exists.

    Deterministic for a given log directory, and a restarted service never overwrites
    an earlier run's recording.
    """

    def __init__(self, log_dir: Path, robot: str) -> None:
        self._log_dir = log_dir
        self._robot = robot
        self._next = 1

    def peek(self) -> str:
        """The next free demonstration id (not taken until :meth:`take`)."""
        while True:
            demo = f"demo-{self._next}"
            if not log_path(self._log_dir, self._robot, demo).exists():
                return demo
            self._next += 1

    def take(self, demo: str) -> None:
        """Mark ``demo`` (the id :meth:`peek` gave) as used."""
        if demo == f"demo-{self._next}":
            self._next += 1


class Recording:
    """An open demonstration log; :meth:`add` appends a frame, :meth:`close` ends it."""

    def __init__(
        self,
        *,
        log_dir: Path,
        robot: str,
        demo: str,
        rate: float,
        features: list[FeatureSpec],
        name: str = "",
    ) -> None:
        self.demo = demo
        self.name = name
        self.rate = rate
        self.features = features
        self.frames = 0
        #: The announced start (DemoStarted.t): the tick of the first frame.
        self.started_t: float | None = None
        self.last_t: float | None = None
        self.path = log_path(log_dir, robot, demo)
        try:
            log_dir.mkdir(parents=True, exist_ok=True)
            # "x": never overwrite a recording, even one another process just wrote.
            self._out: IO[bytes] | None = open(self.path, "xb")  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise ApprenticeError(f"cannot write the feature log {self.path}: {exc}") from None
        header = FeatureLogHeader(robot=robot, rate=rate, features=features, demo=demo, name=name)
        self._write(lambda out: write_header(out, header))

    def add(self, frame: FeatureFrame) -> None:
        """Append ``frame`` to the log and flush it."""
        self._write(lambda out: write_frame(out, frame))
        self.last_t = frame.t
        self.frames += 1

    def close(self) -> None:
        """Close the log file (idempotent)."""
        if self._out is not None:
            self._out.close()
            self._out = None

    def _write(self, write: Callable[[IO[bytes]], None]) -> None:
        if self._out is None:
            raise ApprenticeError(f"the feature log {self.path} is already closed")
        try:
            write(self._out)
            self._out.flush()
        except OSError as exc:
            raise ApprenticeError(f"cannot write the feature log {self.path}: {exc}") from None
