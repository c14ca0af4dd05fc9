"""Fetching each robot's world map from its ``map`` queryable, retrying until it answers.

A query can take up to its timeout, which no Zenoh callback may spend, so one thread
asks for every robot that still needs a map and hands each answer to the inbox. It
says clearly, once and then every so often, whom it is waiting for.
"""

from __future__ import annotations

import logging
import threading
import time

import zenoh

from protocol.bus import Throttle, fetch_map
from protocol.keys import map_key
from protocol.messages import WorldMap
from services.mirror.inbox import EventRings

log = logging.getLogger("apprentice.mirror")


class MapFetcher:
    """Asks ``map_key(robot)`` for each wanted robot every ``retry`` s until it answers."""

    def __init__(
        self,
        session: zenoh.Session,
        inbox: EventRings,
        *,
        retry: float = 1.0,
        timeout: float = 2.0,
        remind: float = 10.0,
    ) -> None:
        self._session = session
        self._inbox = inbox
        self._retry = retry
        self._timeout = timeout
        self._remind = remind
        self._throttle = Throttle(log)  # error, malformed and other robots' map replies
        self._lock = threading.Lock()
        self._wanted: dict[str, float] = {}  # robot -> when it was last asked for (monotonic)
        self._since: dict[str, float] = {}  # robot -> when we started waiting
        self._reminded: dict[str, float] = {}
        self._wake = threading.Event()
        self._closing = False
        self._thread = threading.Thread(target=self._run, name="mirror-maps", daemon=True)

    def start(self) -> None:
        """Start the fetching thread."""
        self._thread.start()

    def close(self) -> None:
        """Stop fetching and wait for the thread (at most one query timeout)."""
        self._closing = True
        self._wake.set()
        if self._thread.is_alive():
            self._thread.join()

    def want(self, robot: str) -> None:
        """Fetch ``robot``'s map (again: a robot that restarted may load another world)."""
        now = time.monotonic()
        with self._lock:
            self._wanted[robot] = now
            self._since.setdefault(robot, now)
        self._wake.set()

    def _run(self) -> None:
        while not self._closing:
            with self._lock:
                robots = list(self._wanted)
            for robot in robots:
                if self._closing:
                    return
                asked = time.monotonic()
                world = self._fetch(robot)
                if world is not None:
                    with self._lock:
                        # Asked for again while this query ran (a restart): fetch once more.
                        if self._wanted.get(robot, asked) <= asked:
                            self._wanted.pop(robot, None)
                            self._since.pop(robot, None)
                            self._reminded.pop(robot, None)
                    self._inbox.put("map", map_key(robot), world)
                else:
                    self._note_waiting(robot)
            with self._lock:
                pending = bool(self._wanted)
            self._wake.wait(self._retry if pending else 1.0)
            self._wake.clear()

    def _fetch(self, robot: str) -> WorldMap | None:
        try:
            return fetch_map(self._session, robot, timeout=self._timeout, throttle=self._throttle)
        except zenoh.ZError as exc:  # the session is closing
            log.warning("could not query the map at %s: %s", map_key(robot), exc)
            return None

    def _note_waiting(self, robot: str) -> None:
        now = time.monotonic()
        with self._lock:
            since = self._since.get(robot, now)
            last = self._reminded.get(robot)
            if last is not None and now - last < self._remind:
                return
            self._reminded[robot] = now
        if last is None:
            log.info(
                "waiting for the map of robot %s: no answer on %s yet (is 'apprentice robot "
                "--robot %s' running?); asking every %g s",
                robot,
                map_key(robot),
                robot,
                self._retry,
            )
        else:
            log.info("still waiting for the map of robot %s after %.0f s", robot, now - since)
