"""``apprentice segment FILE``: segment a recorded feature log offline.

Reads the log (``protocol.featurelog``: a header line, then one JSON feature frame per
line), runs the same core as the online service, and prints the boundaries as a table
and a segment summary, or with ``--json`` one :class:`~protocol.messages.DemoSummary`
object. A bad line stops it with the file name and line number and a non-zero exit.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from protocol import cli_flags
from protocol.errors import ApprenticeError
from protocol.featurelog import iter_log
from protocol.messages import (
    DemoSummary,
    FeatureFrame,
    FeatureLogHeader,
    SegmenterParams,
    encode,
)
from services.logs import add_log_level_argument, setup_logging
from services.segmenter import methods
from services.segmenter.core import Result, Segmenter, boundary_message, segments_of
from services.segmenter.params import add_param_arguments, params_from_args

log = logging.getLogger("apprentice.segmenter")


class SegmentError(ApprenticeError):
    """The feature log cannot be read at all (missing, a directory, unreadable)."""


@dataclass(frozen=True)
class SegmentConfig:
    """What ``apprentice segment`` was asked to do."""

    path: Path
    params: SegmenterParams = field(default_factory=SegmenterParams)
    json: bool = False


@dataclass(frozen=True)
class Segmentation:
    """A segmented log: its header, frame count and span, and the core's result."""

    path: Path
    header: FeatureLogHeader
    frames: int
    t_start: float
    t_end: float
    params: SegmenterParams
    result: Result

    def summary(self) -> DemoSummary:
        """The result as the message the online segmenter publishes when a demo ends."""
        demo = self.header.demo or self.path.name.split(".")[0] or "offline"
        robot = self.header.robot
        return DemoSummary(
            robot=robot,
            demo=demo,
            t_start=self.t_start,
            t_end=self.t_end,
            boundaries=[boundary_message(robot, demo, b) for b in self.result.boundaries],
            segments=segments_of(self.result.boundaries, self.t_start, self.t_end),
            params=self.params,
            frames=self.frames,
        )


class _Span:
    """Passes frames through, counting them and keeping the first and last time."""

    def __init__(self, frames: Iterable[FeatureFrame]) -> None:
        self._frames = frames
        self.count = 0
        self.first = 0.0
        self.last = 0.0

    def __iter__(self) -> Iterator[FeatureFrame]:
        for frame in self._frames:
            if not self.count:
                self.first = frame.t
            self.last = frame.t
            self.count += 1
            yield frame


def segment_log(path: Path, params: SegmenterParams | None = None) -> Segmentation:
    """Read and segment the feature log at ``path`` (a bad line raises with its number)."""
    if not path.is_file():
        what = "is a directory" if path.is_dir() else "does not exist"
        raise SegmentError(f"{path} {what}: expected a feature log file (.features.jsonl)")
    try:
        header, frames = iter_log(path)
    except OSError as exc:
        raise SegmentError(f"cannot read {path}: {exc.strerror or exc}") from None
    params = params or SegmenterParams()
    segmenter = Segmenter.from_params(header.features, params)
    span = _Span(frames)
    result = segmenter.run(span)
    log.debug("%s: %d frames, %d candidates", path, span.count, len(result.candidates))
    return Segmentation(
        path=path,
        header=header,
        frames=span.count,
        t_start=span.first,
        t_end=span.last,
        params=params,
        result=result,
    )


# --- output -----------------------------------------------------------------------------------


def format_report(seg: Segmentation) -> str:
    """The human-readable report: what was read, the boundaries table, the segments."""
    header = seg.header
    p = seg.params
    features = ", ".join(
        f"{f.name} [{f.low:g}, {f.high:g}]{' ' + f.unit if f.unit else ''}" for f in header.features
    )
    lines = [
        f"{seg.path}: robot {header.robot}, demonstration {header.demo or '-'}, "
        f"{seg.frames} frames at {header.rate:g} Hz, t = {seg.t_start:.2f} .. {seg.t_end:.2f} s",
        f"features: {features}",
        f"method: {methods.label(p)} ({methods.describe(p)})",
        "",
    ]
    boundaries = seg.result.boundaries
    if not boundaries:
        lines.append(f"no boundaries ({len(seg.result.candidates)} candidates, none agreed)")
    else:
        plural = "boundary" if len(boundaries) == 1 else "boundaries"
        lines.append(f"{len(boundaries)} {plural} ({len(seg.result.candidates)} candidates):")
        lines += _table(
            ("#", "t (s)", "features", "score", "quorum"),
            [
                (str(b.index), f"{b.t:.2f}", ", ".join(b.features), f"{b.score:.2f}", str(b.quorum))
                for b in boundaries
            ],
            right=(True, True, False, True, True),
        )
    segments = segments_of(boundaries, seg.t_start, seg.t_end)
    lines += ["", f"{len(segments)} segment{'s' if len(segments) != 1 else ''}:"]
    lines += _table(
        ("#", "start (s)", "end (s)", "length (s)", "begins with"),
        [
            (
                str(s.index),
                f"{s.t_start:.2f}",
                f"{s.t_end:.2f}",
                f"{s.t_end - s.t_start:.2f}",
                ", ".join(s.features) or "(start)",
            )
            for s in segments
        ],
        right=(True, True, True, True, False),
    )
    return "\n".join(lines)


def _table(head: Sequence[str], rows: Sequence[Sequence[str]], right: Sequence[bool]) -> list[str]:
    widths = [max(len(cell) for cell in column) for column in zip(head, *rows, strict=True)]

    def line(cells: Sequence[str]) -> str:
        return (
            "  "
            + "  ".join(
                cell.rjust(w) if r else cell.ljust(w)
                for cell, w, r in zip(cells, widths, right, strict=True)
            ).rstrip()
        )

    return [line(head), *(line(row) for row in rows)]


# --- command line -------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``apprentice segment``."""
    parser = argparse.ArgumentParser(
        prog="apprentice segment",
        description="Segment a recorded feature log offline with the same core as the online "
        "segmenter (the results are identical), and print its behavior boundaries and segments.",
        formatter_class=cli_flags.HelpFormatter,
    )
    parser.add_argument("file", type=Path, metavar="FILE", help="feature log (.features.jsonl)")
    parser.add_argument(
        "--json",
        action="store_true",
        help="print one JSON object (a demo-summary message: boundaries, segments, params)",
    )
    add_param_arguments(parser)
    add_log_level_argument(parser)
    cli_flags.normalize(parser)  # the project's help and --version
    return parser


def parse_config(argv: Sequence[str]) -> SegmentConfig:
    """Arguments to a config; bad parameter values exit with a usage message."""
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(args.log_level)
    params = params_from_args(args, parser)
    return SegmentConfig(path=args.file, params=params, json=args.json)


def run(config: SegmentConfig, out: TextIO) -> None:
    """Segment the log and write the report (or JSON) to ``out``."""
    seg = segment_log(config.path, config.params)
    if config.json:
        out.write(encode(seg.summary()).decode() + "\n")
    else:
        out.write(format_report(seg) + "\n")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``apprentice segment``."""
    run(parse_config(sys.argv[1:] if argv is None else argv), sys.stdout)
    return 0
