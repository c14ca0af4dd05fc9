"""The teacher's bus side: a summary that overtakes its last boundary is waited out."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import zenoh

from protocol import keys
from protocol.messages import Boundary, encode
from services.demo.teacher import _Bus


def _boundary(index: int, t: float) -> Boundary:
    return Boundary(
        robot="r1",
        demo="demo-1",
        index=index,
        t=t,
        features=["wall.left"],
        candidates=[],
        score=1.0,
        quorum=1,
    )


def test_wait_boundaries_waits_for_a_late_boundary(peers: Callable[[], zenoh.Session]) -> None:
    listener, publisher = peers(), peers()
    bus = _Bus(listener, "r1")
    try:
        pub = publisher.declare_publisher(keys.boundaries_key("r1"))
        deadline = time.monotonic() + 10.0
        while not bus.boundaries_of("demo-1"):  # discovery: until the first one is through
            assert time.monotonic() < deadline, "boundary 1 never arrived"
            pub.put(encode(_boundary(1, 1.0)))
            time.sleep(0.05)
        late = threading.Timer(0.3, lambda: pub.put(encode(_boundary(2, 5.0))))
        late.start()
        found = bus.wait_boundaries("demo-1", {1, 2}, timeout=5.0)
        late.join()
        assert [b.index for b in found] == [1, 2]
        # One that never comes: the wait ends at the timeout with what arrived.
        started = time.monotonic()
        found = bus.wait_boundaries("demo-1", {1, 2, 3}, timeout=0.3)
        assert [b.index for b in found] == [1, 2] and time.monotonic() - started >= 0.3
        pub.undeclare()
    finally:
        bus.close()
