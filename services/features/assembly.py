"""Pairing each tick's scan with the state and detections of the same tick.

The robot publishes state, detections and scan of a tick with equal ``t``, but on three
keys: Zenoh keeps each key's samples in order, not the order between keys, so the
detections of tick ``t`` may arrive after its scan, and those of ``t + 0.1`` before it.
A frame built from "the latest detections" would then mix ticks (a box distance one
tick early, or late, or missing). :class:`TickAssembler` instead holds a due scan until
the state and the detections stamped with its time are in, and only gives up on one
when it can never come (a newer one of that key already arrived: keys stay in order)
or after ``max_wait`` wall seconds (a robot that stopped sending it).
"""

from __future__ import annotations

import math
from collections import OrderedDict, deque
from dataclasses import dataclass
from typing import Generic, TypeVar

from protocol.messages import Detections, RobotState, Scan

# Slack when comparing a message's time with a tick: times are sums of float steps.
TICK_SLACK = 1e-6
#: Sim seconds of state and detections kept behind the newest frame.
HISTORY_SECONDS = 1.0
#: Most messages of one key kept (a bound for a robot publishing far faster than 20 Hz).
HISTORY_MAX = 256

M = TypeVar("M", RobotState, Detections)


@dataclass(frozen=True)
class Tick:
    """A due scan and the best state and detections for its time (``None``: none at all)."""

    scan: Scan
    state: RobotState | None
    detections: Detections | None


class _History(Generic[M]):
    """Recent messages of one key, by time; they arrive in time order (one publisher)."""

    def __init__(self) -> None:
        self._by_t: OrderedDict[int, M] = OrderedDict()

    def add(self, message: M) -> None:
        key = _key(message.t)
        self._by_t.pop(key, None)  # a repeat (an idle robot's periodic state) moves to the end
        self._by_t[key] = message
        while len(self._by_t) > HISTORY_MAX:
            self._by_t.popitem(last=False)

    def latest(self) -> M | None:
        return next(reversed(self._by_t.values())) if self._by_t else None

    def exact(self, t: float) -> M | None:
        return self._by_t.get(_key(t))

    def newer_than(self, t: float) -> bool:
        """Whether a message later than ``t`` arrived (so the one at ``t`` never will)."""
        latest = self.latest()
        return latest is not None and latest.t > t + TICK_SLACK

    def at_or_before(self, t: float) -> M | None:
        for message in reversed(self._by_t.values()):
            if message.t <= t + TICK_SLACK:
                return message
        return None

    def forget(self, *, before: float | None = None, after: float | None = None) -> None:
        for key, message in list(self._by_t.items()):
            if (before is not None and message.t < before) or (
                after is not None and message.t > after + TICK_SLACK
            ):
                del self._by_t[key]


class TickAssembler:
    """Turns the three keys' messages into :class:`Tick` s, one per due tick, in time order."""

    def __init__(self, *, rate: float, max_wait: float = 0.25) -> None:
        self.rate = rate
        self.max_wait = max_wait
        self._states: _History[RobotState] = _History()
        self._detections: _History[Detections] = _History()
        self._pending: deque[tuple[Scan, float]] = deque()  # (scan, wall time it came)
        self._next_due: float | None = None

    @property
    def next_tick(self) -> float | None:
        """Sim time of the next tick to come out, if it can be told."""
        if self._pending:
            return self._pending[0][0].t
        if self._next_due is not None:
            return self._next_due
        heard = [m.t for m in (self._states.latest(), self._detections.latest()) if m is not None]
        if not heard:
            return None
        return math.ceil((max(heard) - TICK_SLACK) * self.rate) / self.rate

    def add_state(self, state: RobotState, now: float) -> list[Tick]:
        """Keep ``state``; return the ticks it completes."""
        self._states.add(state)
        return self.poll(now)

    def add_detections(self, detections: Detections, now: float) -> list[Tick]:
        """Keep ``detections``; return the ticks they complete."""
        self._detections.add(detections)
        return self.poll(now)

    def add_scan(self, scan: Scan, now: float) -> list[Tick]:
        """Hold ``scan`` if its tick is due (others are dropped); return completed ticks."""
        t = scan.t
        if self._next_due is None:
            self._next_due = math.ceil((t - TICK_SLACK) * self.rate) / self.rate
        if t + TICK_SLACK >= self._next_due:
            self._next_due = (math.floor((t + TICK_SLACK) * self.rate) + 1) / self.rate
            self._pending.append((scan, now))
        return self.poll(now)

    def poll(self, now: float) -> list[Tick]:
        """Every held tick that is complete or has waited ``max_wait``, oldest first."""
        ticks: list[Tick] = []
        while self._pending:
            scan, came = self._pending[0]
            t = scan.t
            late = now - came >= self.max_wait
            state_ready, state = _match(self._states, t, late)
            detections_ready, detections = _match(self._detections, t, late)
            if not (state_ready and detections_ready):
                break
            self._pending.popleft()
            ticks.append(Tick(scan, state, detections))
            self._states.forget(before=t - HISTORY_SECONDS)
            self._detections.forget(before=t - HISTORY_SECONDS)
        return ticks

    def restart(self, t: float) -> None:
        """The robot's clock went back to ``t``: forget everything from the old clock."""
        self._pending.clear()
        self._next_due = None
        self._states.forget(after=t)
        self._detections.forget(after=t)


def _match(history: _History[M], t: float, late: bool) -> tuple[bool, M | None]:
    """``(ready, message)`` for tick ``t``: the exact one, or the best once it cannot come."""
    exact = history.exact(t)
    if exact is not None:
        return True, exact
    if history.newer_than(t) or late:
        # The newest earlier one; the registry nulls it if it is stale.
        return True, history.at_or_before(t)
    return False, None


def _key(t: float) -> int:
    """A tick's dictionary key: time in microseconds (float sums differ in the last bits)."""
    return round(t * 1e6)
