"""The hand-off from Zenoh callbacks to a worker, and the checks on what comes in."""

from __future__ import annotations

import logging
import queue
import threading
from collections import deque
from typing import Generic, TypeVar

import zenoh

from protocol.bus.basics import Throttle

log = logging.getLogger("apprentice.bus")

T = TypeVar("T")


class Inbox(Generic[T]):
    """A FIFO from Zenoh callbacks to one worker, bounded by count and by bytes.

    :meth:`offer` checks both bounds *before* queueing and refuses (never blocks) what
    does not fit: the item is counted in :attr:`dropped` and a throttled warning names
    the inbox and the limit. The worker takes items with :meth:`get`.
    """

    def __init__(
        self,
        name: str,
        *,
        max_items: int,
        max_bytes: int,
        throttle: Throttle | None = None,
    ) -> None:
        if max_items < 1 or max_bytes < 1:
            raise ValueError(f"inbox {name}: bounds must be positive")
        self.name = name
        self.max_items = max_items
        self.max_bytes = max_bytes
        self._throttle = throttle or Throttle(log)
        self._items: deque[tuple[T, int]] = deque()
        self._bytes = 0
        self._ready = threading.Condition(threading.Lock())
        self.dropped = 0  # refused because full
        self.accepted = 0

    def __len__(self) -> int:
        return len(self._items)

    @property
    def bytes(self) -> int:
        """Bytes held now (as the producers declared them)."""
        return self._bytes

    def offer(self, item: T, size: int = 0) -> bool:
        """Queue ``item`` of ``size`` bytes if both bounds allow; False (counted) if not."""
        with self._ready:
            if len(self._items) >= self.max_items or self._bytes + size > self.max_bytes:
                self.dropped += 1
                dropped, held, count = self.dropped, self._bytes, len(self._items)
                full = False
            else:
                self._items.append((item, size))
                self._bytes += size
                self.accepted += 1
                self._ready.notify()
                full = True
        if not full:
            self._throttle.warn(
                f"inbox/{self.name}",
                f"inbox {self.name} full ({count} of {self.max_items} items, {held} of "
                f"{self.max_bytes} bytes): dropped a {size}-byte item ({dropped} dropped so "
                "far); the worker is behind or the bus is flooded",
            )
        return full

    def get(self, timeout: float | None = None) -> T:
        """The oldest item; waits up to ``timeout`` s, then raises ``queue.Empty``."""
        with self._ready:
            if not self._items and not self._ready.wait_for(lambda: bool(self._items), timeout):
                raise queue.Empty
            item, size = self._items.popleft()
            self._bytes -= size
            return item

    def get_nowait(self) -> T:
        """The oldest item, or ``queue.Empty`` at once."""
        return self.get(timeout=0.0)

    def drain(self, limit: int | None = None) -> list[T]:
        """Up to ``limit`` items (all if ``None``) at once, oldest first, without waiting."""
        with self._ready:
            n = len(self._items) if limit is None else min(limit, len(self._items))
            out = [self._items.popleft() for _ in range(n)]
            self._bytes -= sum(size for _, size in out)
        return [item for item, _ in out]


def payload_of(sample: zenoh.Sample | zenoh.Query, limit: int) -> bytes | None:
    """The payload's bytes, or ``None`` (without copying it) when longer than ``limit``."""
    payload = sample.payload
    if payload is None:
        return b""
    if len(payload) > limit:
        return None
    return payload.to_bytes()


def exact_key_problem(query: zenoh.Query, key: str) -> str | None:
    """Why ``query`` must be refused for not naming ``key`` exactly, or ``None``.

    A query on ``apprentice/@v2/*/cmd/demo`` reaches every robot's queryable at once: a
    command must name one robot (a ``*`` once ended every robot's demonstration).
    """
    asked = str(query.key_expr)
    if asked == key:
        return None
    return f"commands must name one robot: asked on {asked!r}, this queryable serves {key!r}"
