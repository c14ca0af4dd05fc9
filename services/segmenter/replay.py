"""Replays of a robot's cached feature stream, fetched off the segmenter's worker thread.

A tracker that sees frames of a demonstration whose ``DemoStarted`` it never saw asks
:meth:`Replayer.replay` once per demonstration id; a helper thread fetches the feature
service's cache and offers it to the inbox as one ``("replay", key, payloads)`` item.

The fetch is one query to the advanced publishers' cache queryables (``<key>/@adv/pub/**``,
replies accepted on the stream's own key): it ends when the caches have answered (5,000
cached frames in about 20 ms) and holds no live frame. A short-lived advanced subscriber
(``fetch_history``) instead waits for a 0.3 s pause that a 10 Hz stream never makes, so
every replay took its full 2 s and 4 at a time, 200 robots took minutes; and it can lose
its history to a live sample that overtakes it (zenoh 1.10). Live frames that come while a
replay is on its way are kept (:meth:`Replayer.keep`) and handed over after it, so a frame
published between the cache's answer and the replay's turn is not lost either.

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
from protocol.bus import ADV_PUB, Inbox, Throttle

#: How long a replay of a robot's cached stream may take, seconds.
HISTORY_TIMEOUT = 2.0
#: Replays at once, and at most one per robot per this many seconds; bytes per replay.
MAX_REPLAYS = 4
REPLAY_EVERY = 5.0
REPLAY_BYTES = 32 << 20
#: Queries per replay when the caches do not answer (an error, a timeout, nothing).
ATTEMPTS = 3
#: Live frames kept per robot while its replay is on its way.
MAX_KEPT = 100_000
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
        self._kept: dict[str, list[bytes]] = {}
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

    def keep(self, key: str, payload: bytes) -> None:
        """Hold a live frame of ``key`` if a replay of it is on its way (see :meth:`done`)."""
        if not self._busy and not self._waiting:
            return  # the usual case, without a lock or a key parse
        robot = keys.robot_of(key)
        with self._lock:
            if robot in self._busy or robot in self._waiting:
                kept = self._kept.setdefault(robot, [])
                if len(kept) < MAX_KEPT:
                    kept.append(payload)

    def done(self, key: str) -> list[bytes]:
        """The replay of ``key`` is being handed to the trackers: the next waiting one starts.

        Returns the live frames kept meanwhile, to hand over after the replay (the trackers
        drop the ones the replay already had, by number).
        """
        robot = keys.robot_of(key)
        with self._lock:
            kept = self._kept.pop(robot, [])
        self._finish(robot)
        return kept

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
            if robot not in self._waiting:
                self._kept.pop(robot, None)
            following = None
            if self._waiting and len(self._busy) < MAX_REPLAYS:
                following, _ = self._waiting.popitem(last=False)
                self._start(following, time.monotonic())
        if following is not None:
            self._spawn(following)

    def _fetch(self, robot: str) -> None:
        key = keys.features_key(robot)
        replay: list[bytes] = []
        size = 0
        for attempt in range(1, ATTEMPTS + 1):  # an error or no answer at all: ask again
            answered, replay, size = self._ask(key)
            if answered:
                break
            self._throttle.warn(
                "replay", f"replay of {key}: no answer from its cache (attempt {attempt})"
            )
        if not self._inbox.offer(("replay", key, replay), size):
            self._finish(robot)

    def _ask(self, key: str) -> tuple[bool, list[bytes], int]:
        """One query to the caches on ``key``: (answered without error, payloads, bytes)."""
        payloads: dict[str, list[bytes]] = {}  # per cache (replier), each in its order
        size = 0
        failed = False
        lock = threading.Lock()
        over = threading.Event()

        def on_reply(reply: zenoh.Reply) -> None:
            nonlocal size, failed
            if reply.ok is None:
                failed = True  # an error (a timeout): the caches may not all have answered
                return
            if str(reply.ok.key_expr) != key or size > REPLAY_BYTES:
                return  # a stranger's key, or enough
            payload = reply.ok.payload.to_bytes()
            with lock:
                payloads.setdefault(str(reply.replier_id), []).append(payload)
                size += len(payload)

        try:
            self._session.get(
                f"{key}/{ADV_PUB}/**",
                zenoh.handlers.Callback(on_reply, over.set),
                timeout=HISTORY_TIMEOUT,
                consolidation=zenoh.ConsolidationMode.NONE,
                accept_replies=zenoh.ReplyKeyExpr.ANY,
            )
            over.wait(HISTORY_TIMEOUT + 1.0)
        except zenoh.ZError as exc:
            self._throttle.warn("replay", f"replay of {key} failed: {exc}")
            failed = True
        with lock:
            found = [p for cache in payloads.values() for p in cache]
        return over.is_set() and not failed and bool(found), found, size
