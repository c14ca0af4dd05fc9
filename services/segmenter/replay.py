"""Replays of a robot's cached feature stream, fetched off the segmenter's worker thread.

A tracker that sees frames of a demonstration whose ``DemoStarted`` it never saw asks
:meth:`Replayer.replay` once per demonstration id; a helper thread fetches the feature
service's cache (:func:`~protocol.session.fetch_history`) and offers it to the inbox as
one ``("replay", key, payloads)`` item.

At most :data:`MAX_REPLAYS` fetches at once, one per robot at a time, at most one per
robot per :data:`REPLAY_EVERY` seconds: a flood of unknown demonstration ids costs a few
fetches, not a stall (20 unknown ids once delayed every robot's boundaries 38 s). An ask
beyond :data:`MAX_REPLAYS` waits in a queue and starts when a fetch ends: refused, it was
lost for good (the tracker asks once per id), which is how a ``*`` segmenter restarted
with 200 robots mid-demonstration recovered only 64 of them.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from typing import Any

import zenoh

from protocol import keys
from protocol.bus import Inbox, Throttle
from protocol.session import fetch_history

#: How long a replay of a robot's cached stream may take, seconds.
HISTORY_TIMEOUT = 2.0
#: Replays at once, and at most one per robot per this many seconds; bytes per replay.
MAX_REPLAYS = 4
REPLAY_EVERY = 5.0
REPLAY_BYTES = 32 << 20
#: A pause this long in a history burst ends it, seconds.
HISTORY_QUIET = 0.3
#: Robots whose replay may wait for a free fetch (more are dropped, with a warning).
MAX_WAITING = 4096

# (kind, key, payload) as the callbacks hand them over; kind "miss" carries a count,
# "replay" a list of cached payloads of the key.
Item = tuple[str, str, Any]


class Replayer:
    """Fetches a robot's cached feature stream on a helper thread, never on the worker."""

    def __init__(self, session: zenoh.Session, inbox: Inbox[Item], throttle: Throttle) -> None:
        self._session = session
        self._inbox = inbox
        self._throttle = throttle
        self._lock = threading.Lock()
        self._busy: set[str] = set()
        self._waiting: OrderedDict[str, None] = OrderedDict()
        self._last: dict[str, float] = {}
        self.started = 0

    def replay(self, robot: str) -> None:
        """Fetch ``robot``'s cache now, or as soon as a fetch is free."""
        now = time.monotonic()
        with self._lock:
            if (
                robot in self._busy
                or robot in self._waiting
                or now - self._last.get(robot, -REPLAY_EVERY) < REPLAY_EVERY
            ):
                return
            if len(self._busy) >= MAX_REPLAYS:
                if len(self._waiting) >= MAX_WAITING:
                    full = True
                else:
                    self._waiting[robot] = None
                    return
            else:
                full = False
                self._start(robot, now)
        if full:
            self._throttle.warn("replay-queue", f"{MAX_WAITING} replays waiting: {robot}'s dropped")
            return
        self._spawn(robot)

    def done(self, key: str) -> None:
        """The replay of ``key`` was handed to the trackers: the next waiting one starts."""
        self._finish(keys.robot_of(key))

    def _start(self, robot: str, now: float) -> None:  # with the lock held
        self._busy.add(robot)
        self._last[robot] = now
        while len(self._last) > 4096:
            self._last.pop(next(iter(self._last)))
        self.started += 1

    def _spawn(self, robot: str) -> None:
        threading.Thread(
            target=self._fetch, args=(robot,), name=f"replay-{robot}", daemon=True
        ).start()

    def _finish(self, robot: str) -> None:
        with self._lock:
            self._busy.discard(robot)
            following = None
            if self._waiting and len(self._busy) < MAX_REPLAYS:
                following, _ = self._waiting.popitem(last=False)
                self._start(following, time.monotonic())
        if following is not None:
            self._spawn(following)

    def _fetch(self, robot: str) -> None:
        key = keys.features_key(robot)
        payloads: list[bytes] = []
        size = 0

        def take(payload: bytes) -> bool:
            nonlocal size
            payloads.append(payload)
            size += len(payload)
            return size > REPLAY_BYTES

        try:
            fetch_history(self._session, key, take, timeout=HISTORY_TIMEOUT, quiet=HISTORY_QUIET)
        except zenoh.ZError as exc:
            self._throttle.warn("replay", f"replay of {key} failed: {exc}")
        if not self._inbox.offer(("replay", key, payloads), size):
            self._finish(robot)
