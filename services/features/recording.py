"""One demonstration being recorded: its id, its feature log file, its frame count.

The log is :mod:`protocol.featurelog`'s format (a header line, then one frame per line).
The log is the record: a frame is published only once its whole line is in the file
(:meth:`Recording.add` returns the frames that are). Each line goes to the file in one
unbuffered write, so ``apprentice segment`` can read a log while it grows and a crash
loses at most the line being written. A write that fails (disk full, I/O error) is
undone back to the last whole line, reported once and then throttled with a count, and
its frame waits, with those after it, until a write succeeds again: recording resumes
when space returns, with nothing published that is not in the log. Past
:data:`MAX_WAITING` waiting frames the oldest are given up: their numbers are missing
from the log and from the bus alike, so both show the same gap.

When a demonstration ends, a small ``<robot>-<demo>.ended.json`` beside the log holds its
``DemoEnded``: a log without one was left open by a feature service that died, and is
closed from the log by the next one (:mod:`.recovery`).
"""

from __future__ import annotations

import logging
from collections import deque
from pathlib import Path

from protocol.bus import Throttle
from protocol.errors import ApprenticeError
from protocol.messages import DemoEnded, FeatureFrame, FeatureLogHeader, FeatureSpec, encode

log = logging.getLogger("apprentice.features")

#: Frames kept waiting for a failed log to take them again (ten minutes at 10 Hz).
MAX_WAITING = 6_000


def log_path(log_dir: Path, robot: str, demo: str) -> Path:
    """Where the feature log of ``demo`` goes: ``<log_dir>/<robot>-<demo>.features.jsonl``."""
    return log_dir / f"{robot}-{demo}.features.jsonl"


def ended_path(log: Path) -> Path:
    """The end marker beside the log ``log`` (``<robot>-<demo>.ended.json``)."""
    return log.with_name(log.name.removesuffix(".features.jsonl") + ".ended.json")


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
        self.frames = 0  # frames in the log
        self.given_up = 0  # frames that never made it to the log (nor the bus)
        #: The announced start (DemoStarted.t): the tick of the first frame.
        self.started_t: float | None = None
        self.last_t: float | None = None  # time of the last frame in the log
        self.path = log_path(log_dir, robot, demo)
        self._waiting: deque[FeatureFrame] = deque()
        self._failures = 0  # failed writes since the last success
        self._throttle = Throttle(log)
        header = FeatureLogHeader(robot=robot, rate=rate, features=features, demo=demo, name=name)
        try:
            log_dir.mkdir(parents=True, exist_ok=True)
            # "x": never overwrite a recording, even one another process just wrote.
            # Unbuffered: each line is one write, undone whole if it fails.
            self._out = open(self.path, "xb", buffering=0)  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise ApprenticeError(f"cannot write the feature log {self.path}: {exc}") from None
        self._size = 0
        try:
            self._write(encode(header) + b"\n")
        except OSError as exc:
            self._out.close()
            self.path.unlink(missing_ok=True)
            raise ApprenticeError(f"cannot write the feature log {self.path}: {exc}") from None
        self._closed = False

    @property
    def waiting(self) -> int:
        """Frames waiting for the log to take them."""
        return len(self._waiting)

    def add(self, frame: FeatureFrame) -> list[FeatureFrame]:
        """Queue ``frame`` for the log; the frames now safely in it, oldest first."""
        if self._closed:
            raise ApprenticeError(f"the feature log {self.path} is already closed")
        self._waiting.append(frame)
        if len(self._waiting) > MAX_WAITING:
            lost = self._waiting.popleft()
            self.given_up += 1
            self._throttle.warn(
                "log/given-up",
                f"{self.path}: gave up frame seq {lost.seq} (t={lost.t:.2f}) after "
                f"{MAX_WAITING} frames waited for the log: missing from the log and the bus",
            )
        return self.retry()

    def retry(self) -> list[FeatureFrame]:
        """Write what waits, until a write fails; the frames now in the log, oldest first."""
        done: list[FeatureFrame] = []
        while self._waiting and not self._closed:
            frame = self._waiting[0]
            try:
                self._write(encode(frame) + b"\n")
            except OSError as exc:
                self._failed(exc)
                break
            self._waiting.popleft()
            self.frames += 1
            self.last_t = frame.t
            done.append(frame)
        if done and self._failures:
            log.warning(
                "%s: writable again after %d failed write(s); %d frame(s) written late",
                self.path,
                self._failures,
                len(done),
            )
            self._failures = 0
        return done

    def close(self, ended: DemoEnded | None = None) -> None:
        """Close the log (idempotent), giving up frames still waiting; mark its end.

        ``ended``: the demonstration's end, written beside the log (see the module); left
        out when it may not have reached anyone, so the next service closes it again.
        """
        if self._closed:
            return
        self._closed = True
        if self._waiting:
            self.given_up += len(self._waiting)
            log.warning(
                "%s: closed with %d frame(s) the log never took: missing from the log and the bus",
                self.path,
                len(self._waiting),
            )
            self._waiting.clear()
        self._out.close()
        if ended is not None:
            write_ended(self.path, ended)

    def _write(self, line: bytes) -> None:
        """Append ``line`` whole, or raise with the file as it was before."""
        written = 0
        try:
            while written < len(line):
                count = self._out.write(line[written:])
                if not count:
                    raise OSError(f"short write ({written} of {len(line)} bytes)")
                written += count
        except OSError:
            # Whatever part of the line reached the file is cut off: the log ends on a
            # whole line (truncating frees space, so it works on a full disk too).
            try:
                self._out.truncate(self._size)
                self._out.seek(self._size)
            except OSError as exc:
                log.error("%s: cannot cut a torn line off: %s", self.path, exc)
            raise
        self._size += written

    def _failed(self, exc: OSError) -> None:
        self._failures += 1
        self._throttle.warn(
            "log/write",
            f"cannot write the feature log {self.path}: {exc}; {len(self._waiting)} frame(s) "
            f"wait, unpublished, for it to take them again ({self._failures} failed write(s))",
        )


def write_ended(log_file: Path, ended: DemoEnded) -> bool:
    """Write the end marker of ``log_file``; False (and a warning) if it cannot be written."""
    try:
        ended_path(log_file).write_bytes(encode(ended) + b"\n")
    except OSError as exc:
        log.warning("cannot mark %s as ended: %s (the next start closes it again)", log_file, exc)
        return False
    return True
