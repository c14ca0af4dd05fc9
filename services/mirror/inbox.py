"""The hand-off from Zenoh callbacks to the mirror's one worker thread.

Callbacks run on Zenoh's shared dispatch thread and must not block, so they only store
the raw payload here. High-rate sensor data go into ring buffers per robot and key that
keep the newest samples: the latest scan and detections only (they are redrawn whole
each tick), but the last couple of thousand states, because the path and the place of
each boundary are drawn from the poses, and a robot running ``--max-speed`` sends
states in bursts. Everything else (feature frames, candidates, boundaries, lifecycle)
goes into a FIFO so none is lost or reordered. The worker takes a batch at a time.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass
from typing import Any

#: Ring depth per sensor kind, in the order a batch hands them over: poses first, since
#: scans, detections and boundaries are drawn from them.
RING_DEPTH = {"state": 2000, "detections": 1, "scan": 1}


@dataclass(frozen=True)
class Item:
    """One thing for the worker: its kind, the Zenoh key it came on, and its payload."""

    kind: str
    key: str
    payload: Any


#: Events (FIFO) waiting for the worker, by count and by bytes; distinct ring keys kept.
MAX_EVENTS = 200_000
MAX_EVENT_BYTES = 256 << 20
MAX_RINGS = 3 * 256


class EventRings:
    """A FIFO of events plus ring buffers of sensor samples, with a wake-up for the worker.

    Everything is bounded before it is stored: the FIFO by count and bytes (a full FIFO
    drops the new event and counts it in :attr:`overflowed`), the rings by depth and by
    how many keys they cover (a sample of a key past :data:`MAX_RINGS` is dropped).
    """

    def __init__(
        self,
        capacity: int = MAX_EVENTS,
        max_bytes: int = MAX_EVENT_BYTES,
        max_rings: int = MAX_RINGS,
    ) -> None:
        self._capacity = capacity
        self._max_bytes = max_bytes
        self._max_rings = max_rings
        self._lock = threading.Lock()
        self._events: deque[Item] = deque()
        self._bytes = 0
        self._rings: dict[tuple[str, str], deque[Item]] = {}
        self._ready = threading.Event()
        self.overflowed = 0  # events dropped because the worker fell this far behind
        self.replaced = 0  # sensor samples pushed out of their ring before being drawn
        self.refused_rings = 0  # sensor samples of one key too many

    @property
    def bytes(self) -> int:
        """Payload bytes in the FIFO now."""
        return self._bytes

    def put(self, kind: str, key: str, payload: Any) -> None:
        """Queue an event (never blocks; drops it and counts when the FIFO is full)."""
        size = len(payload) if isinstance(payload, bytes) else 0
        with self._lock:
            if len(self._events) >= self._capacity or self._bytes + size > self._max_bytes:
                self.overflowed += 1
            else:
                self._events.append(Item(kind, key, payload))
                self._bytes += size
        self._ready.set()

    def put_ring(self, kind: str, key: str, payload: Any) -> None:
        """Keep the newest ``RING_DEPTH[kind]`` samples of ``kind`` on ``key``."""
        with self._lock:
            ring = self._rings.get((kind, key))
            if ring is None:
                if len(self._rings) >= self._max_rings:
                    self.refused_rings += 1
                    return
                ring = self._rings[(kind, key)] = deque(maxlen=RING_DEPTH[kind])
            if len(ring) == ring.maxlen:
                self.replaced += 1
            ring.append(Item(kind, key, payload))
        self._ready.set()

    def wait(self, timeout: float) -> bool:
        """Block until something arrived or ``timeout`` passed; True when something did."""
        return self._ready.wait(timeout)

    def take(self) -> list[Item]:
        """Everything stored: sensor samples (states first), then the events in arrival order."""
        order = list(RING_DEPTH)
        with self._lock:
            self._ready.clear()
            rings = sorted(self._rings.items(), key=lambda kv: order.index(kv[0][0]))
            self._rings = {}
            events = list(self._events)
            self._events.clear()
            self._bytes = 0
        return [item for _, ring in rings for item in ring] + events
