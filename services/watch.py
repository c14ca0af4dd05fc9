"""``apprentice watch``: print boundary and demonstration events of the bus as they arrive.

A remote, read-only subscriber: advanced subscribers with history (late-publisher
detection) and heartbeat recovery on ``boundaries_key`` and ``demo_key``, so a watcher
that joins late first prints what the publishers still hold in their caches (the
current demonstration, and earlier ones as far as the caches reach), then the live
events. The boundaries key carries each demonstration's boundaries and then its summary,
in band, so they print in order with nothing held. Events are deduplicated (a restarted
segmenter publishes a demonstration's boundaries again): boundaries by (robot, demo,
index), lifecycle events by (robot, demo, kind); one that comes again with different
content (two segmenters for one robot) is reported on stderr as a CONFLICT. Missed
samples (miss detection) are reported on stderr. Boundary k arriving
before 1..k-1 (zenoh 1.10 can drop history a live sample overtook) makes the watcher
fetch the cache once more, so they still print, in order; a summary prints, before
itself, each of its boundaries not printed yet (the last one's history can be lost the
same way, with no later boundary to notice), so each boundary prints and counts once.

The skills service's ``labels_key`` is watched the same way: each segment's behavior
label prints after the boundary that closed it, a rename as one line (:mod:`services.watch_print`).
A box the robot pushed by contact (``box_moved_key``, live only: it has no history) prints
one ``box-moved`` line.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import queue
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any, TextIO

import zenoh
import zenoh.ext as zext

from protocol import cli_flags, keys
from protocol.bus import Inbox, Throttle, alive_now, payload_of, service_name
from protocol.errors import ApprenticeError, ProtocolError
from protocol.events import Event, event_id
from protocol.messages import (
    MAX_PAYLOAD_BYTES,
    BehaviorRenamed,
    Boundary,
    BoxMoved,
    DemoEvent,
    DemoSummary,
    LabelStream,
    SegmentLabel,
    SegmentStream,
    decode,
)
from protocol.session import (
    add_zenoh_arguments,
    fetch_history,
    open_session,
    options_from_args,
    stop_event,
    wait_for_peers,
)
from services.logs import add_log_level_argument, setup_logging
from services.watch_print import (
    HISTORY_MAX,
    HISTORY_QUIET,
    Printer,
    event_time,
    format_box_moved,
    format_event,
    format_label,
    format_rename,
)

__all__ = [
    "WatchConfig",
    "event_id",
    "format_box_moved",
    "format_event",
    "format_label",
    "format_rename",
    "run",
]

#: The printer's old name (tests and the fuzz suite build it directly).
_Printer = Printer

log = logging.getLogger("apprentice.watch")


@dataclass(frozen=True)
class WatchConfig:
    """What ``apprentice watch`` prints and when it stops."""

    robot: str = "r1"
    json: bool = False
    count: int | None = None
    timeout: float | None = None

    def __post_init__(self) -> None:
        keys.validate_robot(self.robot, wildcard=True)
        if self.count is not None and self.count < 1:
            raise ApprenticeError(f"--count must be at least 1, got {self.count}")
        if self.timeout is not None and not self.timeout > 0:
            raise ApprenticeError(
                f"--timeout must be a positive number of seconds, got {self.timeout}"
            )


def run(
    session: zenoh.Session,
    config: WatchConfig,
    stop: threading.Event,
    *,
    out: TextIO | None = None,
    err: TextIO | None = None,
) -> int:
    """Print events until ``stop``, ``config.timeout`` or ``config.count`` boundaries.

    Returns how many distinct boundaries were printed.
    """
    out = out or sys.stdout
    err = err or sys.stderr
    inbox: Inbox[tuple[str, str, Any]] = Inbox(
        "watch", max_items=INBOX_ITEMS, max_bytes=INBOX_BYTES, throttle=_WARNINGS
    )

    def received(sample: zenoh.Sample) -> None:
        payload = payload_of(sample, MAX_PAYLOAD_BYTES)
        if payload is not None:
            inbox.offer(("sample", str(sample.key_expr), payload), len(payload))

    def missed(key: str) -> Callable[[zext.Miss], None]:
        def callback(miss: zext.Miss) -> None:
            inbox.offer(("miss", key, (miss.nb, str(miss.source.zid))))

        return callback

    subscribers: list[Any] = []
    listeners: list[Any] = []
    deadline = None if config.timeout is None else time.monotonic() + config.timeout
    # Joining late is the point: let gossip-found peers connect first, or their history
    # can be missed.
    wait_for_peers(session, timeout=min(2.0, config.timeout or 2.0))
    try:
        watched = (keys.demo_key, keys.boundaries_key, keys.labels_key)
        for key in (of(config.robot) for of in watched):
            subscriber = zext.declare_advanced_subscriber(
                session,
                key,
                received,
                history=zext.HistoryConfig(detect_late_publishers=True),
                recovery=zext.RecoveryConfig(heartbeat=True, periodic_queries=None),
                subscriber_detection=True,
            )
            subscribers.append(subscriber)
            listeners.append(subscriber.sample_miss_listener(missed(key)))
        subscribers.append(session.declare_subscriber(keys.box_moved_key(config.robot), received))
        log.info("watching boundaries, demonstration events and labels of %s", config.robot)
        return _print_loop(
            inbox, partial(cached_boundaries, session), config, stop, deadline, out, err
        )
    finally:
        for listener in listeners:
            listener.undeclare()
        for subscriber in subscribers:
            subscriber.undeclare()


def cached_boundaries(session: zenoh.Session, robot: str) -> list[Boundary]:
    """The boundaries of ``robot`` still in the segmenter's cache."""
    found: list[Boundary] = []

    def take(payload: bytes) -> bool:
        with contextlib.suppress(ProtocolError):
            found.append(decode(payload, Boundary))
        return False

    fetch_history(session, keys.boundaries_key(robot), take)
    return found


#: The watcher's inbox, by count and bytes.
INBOX_ITEMS = 100_000
INBOX_BYTES = 64 << 20


def _print_loop(
    inbox: Inbox[tuple[str, str, Any]],
    refetch: Callable[[str], list[Boundary]],
    config: WatchConfig,
    stop: threading.Event,
    deadline: float | None,
    out: TextIO,
    err: TextIO,
) -> int:
    printer = Printer(config, out, refetch, err)
    # History comes from several caches over two keys, in no order across them: gather
    # the first burst and print it in time order, then live events as they come.
    history: list[Event] | None = []
    started = last = time.monotonic()
    while not stop.is_set():
        now = time.monotonic()
        if history is not None and (now - last > HISTORY_QUIET or now - started > HISTORY_MAX):
            for earlier in _in_time_order(history):
                printer.event(earlier, now)
            history = None
        if config.count is not None and printer.boundaries >= config.count:
            break
        wait = 0.1 if deadline is None else min(0.1, deadline - time.monotonic())
        if wait <= 0:
            break
        try:
            kind, key, payload = inbox.get(timeout=wait)
        except queue.Empty:
            printer.release(time.monotonic())
            continue
        if kind == "miss":
            nb, source = payload
            print(
                f"apprentice watch: warning: missed {nb} sample(s) on {key} from publisher "
                f"{source}",
                file=err,
                flush=True,
            )
            continue
        event = _decode(key, payload, err)
        if isinstance(event, BoxMoved):
            printer.box_moved(event)
        elif isinstance(event, SegmentLabel | BehaviorRenamed):
            printer.label(event, time.monotonic())  # held until its boundary is out
        elif event is not None and history is not None:
            history.append(event)
            last = time.monotonic()
        elif event is not None:
            printer.event(event, time.monotonic())
    for earlier in _in_time_order(history or []):  # stopped while gathering
        printer.event(earlier, time.monotonic())
    return printer.boundaries


def _in_time_order(history: list[Event]) -> list[Event]:
    """The history burst in time order, with each summary's boundaries beside it: one
    whose own sample was lost on the way in still prints before the demo's end."""
    carried = [b for e in history if isinstance(e, DemoSummary) for b in e.boundaries]
    return sorted([*history, *carried], key=event_time)


_WARNINGS = Throttle(log)


def _decode(
    key: str, payload: bytes, err: TextIO
) -> Event | SegmentLabel | BehaviorRenamed | BoxMoved | None:
    try:
        if key.endswith("/box-moved"):
            keys.parse_box_moved_key(key)
            moved: BoxMoved = decode(payload, BoxMoved)
            return moved
        if key.endswith("/labels"):
            keys.parse_labels_key(key)
            label: SegmentLabel | BehaviorRenamed = decode(payload, LabelStream)
            return label
        if key.endswith("/boundaries"):
            keys.parse_boundaries_key(key)
            message: Event = decode(payload, SegmentStream)
            return message
        keys.parse_demo_key(key)
        event = decode(payload, DemoEvent)
        return None if isinstance(event, DemoSummary) else event  # summaries: in band
    except (ProtocolError, ApprenticeError) as exc:
        if _WARNINGS.warn(f"unreadable/{key}", ""):
            print(
                f"apprentice watch: warning: unreadable payload on {key}: {exc} "
                f"(more like it are counted, not printed, for {_WARNINGS.interval:g} s)",
                file=err,
                flush=True,
            )
        return None


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``apprentice watch``."""
    parser = argparse.ArgumentParser(
        prog="apprentice watch",
        description="Print behavior boundaries and demonstration events (started, ended, "
        "summary with segments) as they arrive, each segment's behavior label after its "
        "boundary, each rename and each box the robot pushed by contact, one readable line "
        "each or JSON lines. "
        "Joining late prints the current demonstration's history first; duplicates are "
        "dropped; missed samples are reported on stderr.",
        formatter_class=cli_flags.HelpFormatter,
    )
    parser.add_argument("--robot", default="r1", metavar="ID|*", help="robot to watch, or '*'")
    parser.add_argument(
        "--json", action="store_true", help="print each event as one JSON object per line"
    )
    parser.add_argument(
        "--count",
        type=int,
        default=None,
        metavar="N",
        help="exit 0 after N distinct boundaries (exit 1 if --timeout comes first)",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=None,
        metavar="S",
        help="exit after S seconds (without it: run until Ctrl-C)",
    )
    add_log_level_argument(parser, default="WARNING")
    add_zenoh_arguments(parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv``, join the bus and print events; 1 if ``--count`` was not reached."""
    args = build_parser().parse_args(argv)
    setup_logging(args.log_level)
    config = WatchConfig(robot=args.robot, json=args.json, count=args.count, timeout=args.timeout)
    stop = stop_event()
    options = options_from_args(args)
    with open_session(options) as session:
        if not _services_alive(session, config.robot):
            print(
                f"apprentice watch: no Apprentice service of robot {config.robot!r} is on "
                f"this bus yet ({_where(options)}): waiting. Start them with 'apprentice up', "
                "or check --connect",
                file=sys.stderr,
            )
        printed = run(session, config, stop)
        alone = not stop.is_set() and not _services_alive(session, config.robot)
    code = 0
    if alone and config.timeout is not None:
        print(
            f"apprentice watch: nothing on the bus within {config.timeout:g} s: no service "
            f"of robot {config.robot!r} was found ({_where(options)})",
            file=sys.stderr,
        )
        code = 1
    if config.count is not None and printed < config.count and not stop.is_set():
        print(
            f"apprentice watch: {printed} of {config.count} boundaries within {config.timeout:g} s",
            file=sys.stderr,
        )
        code = 1
    return code


def _services_alive(session: zenoh.Session, robot: str) -> bool:
    """Whether any service of ``robot`` (``*``: any robot) has its token on the bus."""
    return bool(alive_now(session, keys.alive_key(robot), parse=service_name))


def _where(options: Any) -> str:
    where = ", ".join(options.connect or options.listen) or "multicast scouting"
    return f"{options.mode} via {where}"


if __name__ == "__main__":
    raise SystemExit(main())
