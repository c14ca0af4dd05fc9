"""Rate and time gates of the feature service: demonstration starts, robot clock jumps."""

from __future__ import annotations

from collections import deque


class StartLimiter:
    """At most ``limit`` accepted starts in any ``window`` wall seconds.

    A flood of ``cmd/demo`` start/stop pairs once made 819 log files in a minute; past the
    limit a start is refused (retryable) and nothing is created.
    """

    def __init__(self, limit: int, window: float) -> None:
        self.limit = limit
        self.window = window
        self._times: deque[float] = deque()

    def wait(self, now: float) -> float:
        """0 if a start may go ahead at ``now``, else how many seconds until one may."""
        while self._times and now - self._times[0] >= self.window:
            self._times.popleft()
        if len(self._times) < self.limit:
            return 0.0
        return self.window - (now - self._times[0])

    def took(self, now: float) -> None:
        """Count an accepted start."""
        self._times.append(now)


#: A robot message this many sim seconds away from the last one of its kind is a jump.
MAX_JUMP = 30.0
#: A jump is taken only once the old clock has been silent this many wall seconds while
#: messages on the new clock kept coming (a restarted robot's do).
JUMP_QUIET = 1.0
#: Messages on the new clock needed (the first included) before it is taken.
JUMP_CONFIRM = 2


class TimeGate:
    """Refuses a robot message whose time jumps, until the new clock is confirmed.

    Confirmed means: :data:`JUMP_CONFIRM` messages on the new clock, and none on the old
    one for :data:`JUMP_QUIET` wall seconds. A restarted robot's clock really goes back to
    0 and its old clock falls silent; spoofed scans at ``t=1e9``, even several back to
    back, come while the real robot keeps talking, so they never end a recording (two
    once did, the second taken as confirmation of the first).
    """

    def __init__(self, max_jump: float = MAX_JUMP, quiet: float = JUMP_QUIET) -> None:
        self.max_jump = max_jump
        self.quiet = quiet
        self._last: dict[str, tuple[float, float]] = {}  # kind -> (sim t, wall time)
        self._candidate: dict[str, tuple[float, int]] = {}  # kind -> (sim t, messages)

    def admit(self, kind: str, t: float, now: float = 0.0) -> bool:
        """Whether a message of ``kind`` at sim time ``t``, wall time ``now``, may go on."""
        last = self._last.get(kind)
        if last is None or abs(t - last[0]) <= self.max_jump:
            self._last[kind] = (t, now)
            self._candidate.pop(kind, None)
            return True
        candidate = self._candidate.get(kind)
        count = 1
        if candidate is not None and abs(t - candidate[0]) <= self.max_jump:
            count = candidate[1] + 1
        if count >= JUMP_CONFIRM and now - last[1] >= self.quiet:
            self._last[kind] = (t, now)  # confirmed: the clock really moved
            del self._candidate[kind]
            return True
        self._candidate[kind] = (t, count)
        return False
