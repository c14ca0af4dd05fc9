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
fetch the cache once more, so they still print, in order.
"""

from __future__ import annotations

import argparse
import contextlib
import json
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
from protocol.events import MEMORY, Event, EventId, EventLedger, conflict_text, event_id
from protocol.messages import (
    MAX_PAYLOAD_BYTES,
    Boundary,
    DemoEnded,
    DemoEvent,
    DemoStarted,
    DemoSummary,
    SegmentStream,
    decode,
    encode,
    to_builtins,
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
from services.segmenter import methods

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


def format_event(event: Event) -> list[str]:
    """The readable line(s) for one event (a summary gets one more line per segment)."""
    head = f"{event.robot} {event.demo} "
    if isinstance(event, Boundary):
        return [
            f"{head} boundary {event.index} at t={event.t:.2f} s  "
            f"{'+'.join(event.features) or '-'}  score {event.score:.2f}"
        ]
    if isinstance(event, DemoStarted):
        names = ", ".join(spec.name for spec in event.features) or "no features"
        label = f" ({event.name})" if event.name else ""
        return [f"{head} started{label} at t={event.t:.2f} s  {names} at {event.rate:g} Hz"]
    if isinstance(event, DemoEnded):
        where = f"  log {event.log}" if event.log else ""
        return [f"{head} ended at t={event.t:.2f} s after {event.frames} frames{where}"]
    lines = [
        f"{head} summary  {len(event.boundaries)} boundaries, {len(event.segments)} segments, "
        f"t={event.t_start:.2f}-{event.t_end:.2f} s  (method {methods.label(event.params)}: "
        f"{methods.describe(event.params)})"
    ]
    for segment in event.segments:
        lines.append(
            f"    segment {segment.index}  t={segment.t_start:.2f}-{segment.t_end:.2f} s  "
            f"{'+'.join(segment.features) or '-'}"
        )
    return lines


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
        for key in (keys.demo_key(config.robot), keys.boundaries_key(config.robot)):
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
        log.info("watching boundaries and demonstration events of %s", config.robot)
        return _print_loop(
            inbox, partial(cached_boundaries, session), config, stop, deadline, out, err
        )
    finally:
        for listener in listeners:
            listener.undeclare()
        for subscriber in subscribers:
            subscriber.undeclare()


#: The history burst is over once no event came for HISTORY_QUIET s (or after HISTORY_MAX).
HISTORY_QUIET, HISTORY_MAX = 0.3, 2.0
_KIND_ORDER = {DemoStarted: 0, Boundary: 1, DemoEnded: 2, DemoSummary: 3}


def event_time(event: Event) -> tuple[float, int, int]:
    """Sort key of an event: its sim time, then started < boundary < ended < summary."""
    t = event.t_end if isinstance(event, DemoSummary) else event.t
    index = event.index if isinstance(event, Boundary) else 0
    return t, _KIND_ORDER[type(event)], index


class _Printer:
    """Prints each event once, and reports events that contradict one already printed.

    Boundaries and the summary after them come in band on one key, in order, so nothing
    is held. The same event twice (a restarted segmenter publishes a demonstration again)
    is printed once; the same event with other content (two segmenters with different
    parameters on one robot) is a conflict: reported on stderr, never merged silently.
    """

    def __init__(
        self,
        config: WatchConfig,
        out: TextIO,
        refetch: Callable[[str], list[Boundary]] | None = None,
        err: TextIO | None = None,
    ) -> None:
        self._config = config
        self._out = out
        self._err = err or sys.stderr
        self._refetch = refetch
        self._refetched: set[tuple[str, str]] = set()
        self.seen = EventLedger(MEMORY)  # to tell duplicates from conflicts
        self.boundaries = 0
        self.conflicts: list[EventId] = []

    def event(self, event: Event, now: float = 0.0) -> None:
        """Print ``event`` unless it was printed before; report it if it contradicts that."""
        verdict = self.seen.judge(event)
        if verdict == "conflict":
            key = event_id(event)
            self._conflict(key, self.seen.first(key) or b"", encode(event))
        if verdict != "new":
            return
        if isinstance(event, Boundary):
            self._fill_gap(event)
        self._print(event)

    def release(self, now: float) -> None:
        """Nothing is held any more (kept for the loop's sake)."""

    def _conflict(self, key: EventId, first: bytes, other: bytes) -> None:
        self.conflicts.append(key)
        print(
            f"apprentice watch: warning: CONFLICT: {conflict_text(key)}: kept "
            f"{first.decode()}, other {other.decode()}",
            file=self._err,
            flush=True,
        )

    def _fill_gap(self, boundary: Boundary) -> None:
        """Boundary k came but not 1..k-1: fetch them from the cache (once per demo).

        Zenoh 1.10's advanced subscriber can drop history that a live sample overtook
        while it was joining; the publisher's cache still has it.
        """
        demo = (boundary.robot, boundary.demo)
        if self._refetch is None or demo in self._refetched:
            return
        earlier = {
            (boundary.robot, boundary.demo, f"boundary {i}") for i in range(1, boundary.index)
        }
        if earlier <= self.seen.keys():
            return
        self._refetched.add(demo)
        cached = [
            b
            for b in self._refetch(boundary.robot)
            if b.demo == boundary.demo and b.index < boundary.index
        ]
        for b in sorted(cached, key=lambda b: b.index):
            self._print(b)

    def _print(self, event: Event) -> None:
        if not self.seen.record(event):
            return
        self.boundaries += isinstance(event, Boundary)
        if self._config.json:
            print(json.dumps(to_builtins(event), separators=(",", ":")), file=self._out, flush=True)
        else:
            print("\n".join(format_event(event)), file=self._out, flush=True)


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
    printer = _Printer(config, out, refetch, err)
    # History comes from several caches over two keys, in no order across them: gather
    # the first burst and print it in time order, then live events as they come.
    history: list[Event] | None = []
    started = last = time.monotonic()
    while not stop.is_set():
        now = time.monotonic()
        if history is not None and (now - last > HISTORY_QUIET or now - started > HISTORY_MAX):
            for earlier in sorted(history, key=event_time):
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
        if event is not None and history is not None:
            history.append(event)
            last = time.monotonic()
        elif event is not None:
            printer.event(event, time.monotonic())
    for earlier in sorted(history or [], key=event_time):  # stopped while gathering
        printer.event(earlier, time.monotonic())
    return printer.boundaries


_WARNINGS = Throttle(log)


def _decode(key: str, payload: bytes, err: TextIO) -> Event | None:
    try:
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
        "summary with segments) as they arrive, one readable line each or JSON lines. "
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
