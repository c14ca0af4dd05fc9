"""The segmentation parameter flags, shared by ``apprentice segment`` and ``segmenter``.

Defaults are the paper's (window 5, tolerance 4 s, two features agree); ``--step-floor``
turns on the named option of :mod:`services.segmenter.options`.
"""

from __future__ import annotations

import argparse

from protocol.errors import ApprenticeError
from protocol.messages import SegmenterParams
from services.segmenter.options import STEP_FLOOR


def add_param_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--window``, ``--tolerance``, ``--min-agree`` and ``--step-floor`` to ``parser``."""
    defaults = SegmenterParams()
    group = parser.add_argument_group(
        "segmentation", "parameters of Algorithm 1 (defaults: the paper's values)"
    )
    group.add_argument(
        "--window",
        type=int,
        default=defaults.window,
        metavar="N",
        help="samples per sliding variance window (2..1000)",
    )
    group.add_argument(
        "--tolerance",
        type=float,
        default=defaults.tolerance,
        metavar="S",
        help="seconds within which candidates of different features agree (0..1000]",
    )
    group.add_argument(
        "--min-agree",
        type=int,
        default=defaults.min_agree,
        metavar="K",
        help="distinct features that must agree (fewer where fewer hold valid data)",
    )
    group.add_argument(
        "--step-floor",
        type=float,
        nargs="?",
        const=STEP_FLOOR,
        default=defaults.min_step,
        metavar="FRACTION",
        help="named option 'step-floor': a cost peak must reach the cost of a clean step of "
        f"FRACTION of the feature's range ({STEP_FLOOR:g} when given without a value; "
        "0 is the paper: no floor)",
    )


def params_from_args(
    args: argparse.Namespace, parser: argparse.ArgumentParser | None = None
) -> SegmenterParams:
    """The :class:`SegmenterParams` of parsed flags.

    A bad value exits with a usage error through ``parser``, or, without one, raises
    :class:`ApprenticeError` saying what was expected.
    """
    problems = []
    if not 2 <= args.window <= 1000:
        problems.append(f"--window must be 2..1000 samples, got {args.window}")
    if not 0.0 < args.tolerance <= 1000.0:
        problems.append(f"--tolerance must be in (0, 1000] seconds, got {args.tolerance}")
    if not 1 <= args.min_agree <= 64:
        problems.append(f"--min-agree must be 1..64 features, got {args.min_agree}")
    if not 0.0 <= args.step_floor <= 1.0:
        problems.append(f"--step-floor must be a fraction in [0, 1], got {args.step_floor}")
    if problems:
        if parser is not None:
            parser.error("; ".join(problems))
        raise ApprenticeError("invalid segmenter parameter: " + "; ".join(problems))
    return SegmenterParams(
        window=args.window,
        tolerance=args.tolerance,
        min_agree=args.min_agree,
        min_step=args.step_floor,
    )
