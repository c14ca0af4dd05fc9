"""The recorded feature log: one JSON line per feature frame after a header line.

Line 1 is a :class:`FeatureLogHeader` (robot, demonstration, rate, feature specs);
every other line is a :class:`FeatureFrame` whose ``values`` name only features from
the header. The feature service writes these; ``apprentice segment`` reads them.

A value is a finite number within +-1e9 or ``null`` (no reading: for distances, nothing
within reach); frame times are seconds, finite, within 0..1e9 and increasing. A line
is at most 1 MiB of JSON nested at most 32 deep. A line that breaks any of these is an
error naming its line number.

A line is whole only with its newline: the writer publishes a frame once its whole line
is in the file, so a last line without one (torn by a crash or a full disk) was never
part of the record. Reading skips it with a warning (or calls ``on_torn``) and ends there.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from protocol.errors import ProtocolError
from protocol.messages import (
    MAX_PAYLOAD_BYTES,
    FeatureFrame,
    FeatureLogHeader,
    decode,
    encode,
)

log = logging.getLogger("apprentice.featurelog")


class FeatureLogError(ProtocolError):
    """A feature log line that does not parse; ``line`` is its 1-based number."""

    def __init__(self, path: Path | str, line: int, message: str) -> None:
        super().__init__(f"{path}:{line}: {message}")
        self.path = str(path)
        self.line = line


@dataclass
class FeatureLog:
    """A whole feature log in memory."""

    header: FeatureLogHeader
    frames: list[FeatureFrame]


def write_header(out: IO[bytes], header: FeatureLogHeader) -> None:
    """Write the header line."""
    out.write(encode(header) + b"\n")


def write_frame(out: IO[bytes], frame: FeatureFrame) -> None:
    """Write one frame line."""
    out.write(encode(frame) + b"\n")


def write_log(path: Path | str, header: FeatureLogHeader, frames: Iterable[FeatureFrame]) -> None:
    """Write a whole log to ``path``."""
    with open(path, "wb") as out:
        write_header(out, header)
        for frame in frames:
            write_frame(out, frame)


#: Told about a torn last line (see the module docstring) instead of the default warning.
OnTorn = Callable[["FeatureLogError"], None]


def iter_log(
    path: Path | str, on_torn: OnTorn | None = None
) -> tuple[FeatureLogHeader, Iterator[FeatureFrame]]:
    """The header of the log at ``path`` and an iterator over its frames, checked line by line.

    Raises :class:`FeatureLogError` with the line number of the first bad line: longer than
    a bus payload may be, not JSON (or nested too deep), not the expected message, a
    feature missing from the header, or time going back; a torn last line ends the frames
    with a warning (or a call of ``on_torn``). Lines go through the same
    :func:`~protocol.messages.decode` as bus payloads, so nothing else escapes.
    """
    handle = open(path, "rb")  # noqa: SIM115 - closed by the frame iterator
    first = handle.readline(MAX_PAYLOAD_BYTES + 1)
    if len(first) > MAX_PAYLOAD_BYTES:
        handle.close()
        raise FeatureLogError(path, 1, f"line longer than {MAX_PAYLOAD_BYTES} bytes")
    if not first.strip():
        handle.close()
        raise FeatureLogError(path, 1, "empty file: expected a feature-log header line")
    try:
        header = decode(first, FeatureLogHeader)
    except ProtocolError as exc:
        handle.close()
        raise FeatureLogError(path, 1, f"expected a feature-log header: {exc}") from None
    return header, _frames(path, handle, header, on_torn or _warn_torn)


def _warn_torn(error: FeatureLogError) -> None:
    log.warning("%s: skipped (the rest of the log is read)", error)


def _frames(
    path: Path | str, handle: IO[bytes], header: FeatureLogHeader, on_torn: OnTorn
) -> Iterator[FeatureFrame]:
    names = {spec.name for spec in header.features}
    last_t = -1.0
    with handle:
        number = 1
        while line := handle.readline(MAX_PAYLOAD_BYTES + 1):  # bounded: no huge line in RAM
            number += 1
            if len(line) > MAX_PAYLOAD_BYTES:
                raise FeatureLogError(path, number, f"line longer than {MAX_PAYLOAD_BYTES} bytes")
            if not line.endswith(b"\n"):
                on_torn(FeatureLogError(path, number, "torn last line (no newline)"))
                return
            if not line.strip():
                continue
            try:
                frame = decode(line, FeatureFrame)
            except ProtocolError as exc:
                raise FeatureLogError(path, number, str(exc)) from None
            unknown = set(frame.values) - names
            if unknown:
                raise FeatureLogError(
                    path,
                    number,
                    f"feature(s) {', '.join(sorted(unknown))} not in the header "
                    f"(expected {', '.join(sorted(names))})",
                )
            if frame.t <= last_t:
                raise FeatureLogError(
                    path, number, f"time {frame.t} is not after the previous frame's {last_t}"
                )
            last_t = frame.t
            yield frame


def read_log(path: Path | str, on_torn: OnTorn | None = None) -> FeatureLog:
    """Read and check a whole log (see :func:`iter_log`)."""
    header, frames = iter_log(path, on_torn)
    return FeatureLog(header=header, frames=list(frames))
