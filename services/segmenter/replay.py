"""Fetching a robot's cached feature stream again, for a segmenter that joined late.

The inbox items the segmenter service's callbacks hand to its worker are defined here
too (:data:`Item`), as a replay is one of them.
"""

from __future__ import annotations

import threading
import time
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

# (kind, key, payload) as the callbacks hand them over; kind "miss" carries a count,
# "replay" a list of cached payloads of the key.
Item = tuple[str, str, Any]


class Replayer:
    """Fetches a robot's cached feature stream on a helper thread, never on the worker.

    One fetch per robot at a time, at most :data:`MAX_REPLAYS` at once, at most one per
    robot per :data:`REPLAY_EVERY` seconds: a flood of unknown demonstration ids costs a
    few fetches, not a stall (20 unknown ids once delayed every robot's boundaries 38 s).
    """

    def __init__(self, session: zenoh.Session, inbox: Inbox[Item], throttle: Throttle) -> None:
        self._session = session
        self._inbox = inbox
        self._throttle = throttle
        self._lock = threading.Lock()
        self._busy: set[str] = set()
        self._last: dict[str, float] = {}
        self.started = 0

    def replay(self, robot: str) -> None:
        now = time.monotonic()
        with self._lock:
            if (
                robot in self._busy
                or len(self._busy) >= MAX_REPLAYS
                or now - self._last.get(robot, -REPLAY_EVERY) < REPLAY_EVERY
            ):
                return
            self._busy.add(robot)
            self._last[robot] = now
            while len(self._last) > 4096:
                self._last.pop(next(iter(self._last)))
            self.started += 1
        threading.Thread(
            target=self._fetch, args=(robot,), name=f"replay-{robot}", daemon=True
        ).start()

    def done(self, key: str) -> None:
        """The replay of ``key`` was handed to the trackers."""
        with self._lock:
            self._busy.discard(keys.robot_of(key))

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
            with self._lock:
                self._busy.discard(robot)
