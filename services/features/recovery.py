"""Closing the demonstrations a dead feature service left open, from their logs.

A demonstration's log gets its end marker (:func:`~services.features.recording.ended_path`)
once its ``DemoEnded`` was published to someone. A log without one was left open: its
service was killed (``kill -9``, a killed ``apprentice up``), or ended it with nobody to
tell. :func:`recover_open_logs` reads each such log of a robot (up to its last whole
line) and returns the demonstration again as the stream a segmenter follows: its
``DemoStarted``, every frame in the log, and a ``DemoEnded`` that counts them. Published
by the next feature service, it lets a segmenter that still has the demonstration open
take the frames it missed and finish it as ended, and one that never saw it (a restarted
``apprentice up``) segment it whole: either way live equals ``apprentice segment`` on
the log, and the demonstration gets its summary.
"""

from __future__ import annotations

import logging
from pathlib import Path

from protocol.errors import ApprenticeError
from protocol.featurelog import FeatureLogError, iter_log
from protocol.messages import DemoEnded, DemoStarted, FeatureFrame
from services.features.recording import ended_path, write_ended

log = logging.getLogger("apprentice.features")

#: Frames read back from one open log at most (an hour at 10 Hz, the publisher's cache).
MAX_RECOVERED_FRAMES = 36_000

Recovered = DemoStarted | FeatureFrame | DemoEnded


def open_logs(log_dir: Path, robot: str) -> list[Path]:
    """The logs of ``robot`` in ``log_dir`` without an end marker, oldest first."""
    if not log_dir.is_dir():
        return []
    found = [
        path for path in log_dir.glob(f"{robot}-*.features.jsonl") if not ended_path(path).exists()
    ]
    return sorted(found, key=lambda path: (path.stat().st_mtime, path.name))


def recover_log(path: Path) -> list[Recovered]:
    """``path``'s demonstration as a stream: start, frames, end ([] if it is unreadable)."""

    def torn(error: FeatureLogError) -> None:
        log.warning("%s: ignored: the log ends at the line before", error)

    try:
        header, lines = iter_log(path, on_torn=torn)
        frames: list[FeatureFrame] = []
        for frame in lines:
            frames.append(frame)
            if len(frames) >= MAX_RECOVERED_FRAMES:
                break
    except (OSError, ApprenticeError) as exc:
        log.warning("left-open log %s cannot be read back (%s): left as it is", path, exc)
        return []
    if header.demo is None:
        return []
    if not frames:
        log.info("left-open log %s has no frames: marked ended", path)
        write_ended(path, DemoEnded(robot=header.robot, demo=header.demo, t=0.0, frames=0))
        return []
    first, last = frames[0], frames[-1]
    started = DemoStarted(
        robot=header.robot,
        demo=header.demo,
        t=first.t,
        rate=header.rate,
        features=list(header.features),
        name=header.name,
        seq=first.seq,
    )
    ended = DemoEnded(
        robot=header.robot,
        demo=header.demo,
        t=last.t,
        frames=len(frames),
        log=str(path),
        seq=last.seq + 1,
    )
    return [started, *frames, ended]


def recover_open_logs(log_dir: Path, robot: str) -> list[Recovered]:
    """Every left-open demonstration of ``robot`` as streams, to publish (see the module)."""
    out: list[Recovered] = []
    for path in open_logs(log_dir, robot):
        stream = recover_log(path)
        if stream:
            log.warning(
                "%s was left open (its feature service died): closing it from its log (%d frames)",
                path,
                len(stream) - 2,
            )
        out += stream
    return out


def report_open_logs(log_dir: Path, robot: str) -> int:
    """Say which demonstrations of ``robot`` the last run left open; how many.

    ``apprentice up`` calls it as it starts: its feature service closes them from their
    logs (:func:`recover_open_logs`), so their summaries come once the segmenter is up.
    """
    found = open_logs(log_dir, robot)
    if found:
        log.warning(
            "%d demonstration(s) left open by the last run (%s): the feature service closes "
            "them from their logs as it starts",
            len(found),
            ", ".join(path.name for path in found),
        )
    return len(found)
