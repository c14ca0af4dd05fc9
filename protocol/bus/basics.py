"""The two helpers everything shares: the bounded wait and the throttled logger."""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter, OrderedDict
from collections.abc import Callable


def poll(condition: Callable[[], bool], timeout: float, *, interval: float = 0.01) -> bool:
    """Call ``condition`` every ``interval`` s until it holds or ``timeout`` s pass.

    Returns whether it held; the last check is made at the deadline, so a condition that
    comes true while the caller slept is not missed.
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(interval)
    return condition()


class Throttle:
    """One warning per kind of trouble, then at most one per ``interval`` s with a count.

    Thread-safe (Zenoh callbacks run on several threads). It remembers at most
    ``max_kinds`` kinds, forgetting the longest-quiet first, so kinds made of hostile
    input (a key, a field) cannot grow it without bound.
    """

    def __init__(
        self, logger: logging.Logger, interval: float = 10.0, *, max_kinds: int = 1024
    ) -> None:
        self._log = logger
        self.interval = interval
        self._max_kinds = max_kinds
        self._last: OrderedDict[str, float] = OrderedDict()
        self._suppressed: Counter[str] = Counter()
        self._lock = threading.Lock()
        self.total: Counter[str] = Counter()  # every warning asked for, logged or not

    def warn(
        self, kind: str, message: str, now: float | None = None, *, level: int = logging.WARNING
    ) -> bool:
        """Log ``message`` unless a warning of ``kind`` went out less than ``interval`` ago.

        ``now`` is a monotonic time (defaults to the clock); ``level`` the logging level
        (a refused command is INFO: one line per kind, then a count). Returns whether it
        was logged.
        """
        now = time.monotonic() if now is None else now
        with self._lock:
            self.total[kind.split("/", 1)[0]] += 1
            last = self._last.get(kind)
            if last is not None and now - last < self.interval:
                self._suppressed[kind] += 1
                return False
            count = self._suppressed.pop(kind, 0)
            self._last[kind] = now
            self._last.move_to_end(kind)
            while len(self._last) > self._max_kinds:
                old, _ = self._last.popitem(last=False)
                self._suppressed.pop(old, None)
        if message:  # an empty message: the caller prints it itself
            suffix = f" ({count} more like it suppressed)" if count else ""
            self._log.log(level, "%s%s", message, suffix)
        return True
