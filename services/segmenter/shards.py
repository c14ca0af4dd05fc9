"""Segmenter shards: several processes share the robots of one bus, Zenoh the only link.

``apprentice segmenter --robot '*' --shard NAME`` runs one shard. Each declares a
liveliness token ``keys.shard_key("segmenter", NAME, zid)`` (distinct per process, so
killing one removes its token), watches the other shards' tokens and the robots on the
bus (the advanced publishers of their features keys), and serves the robots it owns: a
robot belongs to the shard with the highest rendezvous score ``hash(name, robot)``
among the shards alive. Every shard computes the same owner from the same view, and a
shard that joins or goes moves only its own share of the robots.

One writer per robot at every instant, also while shards change:

- a shard *drops* a robot as soon as another shard owns it in its view: it undeclares the
  robot's feature subscriber, then its outputs, then its writer token
  (:class:`~protocol.bus.WriterGuard`), in that order;
- a shard *takes* a robot it owns only once no other session's writer token for that
  robot is alive (the old owner dropped it, or died and its tokens went with its
  session), and only after :data:`SETTLE` s of watching, so a shard that just started
  does not act on a partial view. A robot written by a session that is not a shard (a
  segmenter started for that robot alone) is never taken.

Handover without loss: the new owner subscribes to the robot's features with history (an
advanced subscriber, as a restarted segmenter does), so the open demonstration comes
again from the feature service's cache from its ``DemoStarted`` on; what that history
missed, the tracker asks the replayer for. The core is deterministic, so the new owner
reaches the same boundaries with the same numbers and publishes them again into its own
cache (a late subscriber gets whole demonstrations; a live one sees boundaries it had,
with the same ``(demo, index)``).

Input: no Python runs per sample on Zenoh's threads. Each owned robot has its own
advanced subscriber with a FIFO channel handler, drained on the worker every
:data:`DRAIN` s (measured in ``benchmarks/fleet_receive.py``: 4.4 % of a core per 1,000
frames/s, against 10.7 % for a ``*`` subscriber with a callback and an inbox).
"""

from __future__ import annotations

import gc
import hashlib
import logging
import threading
import time
from collections.abc import Iterable
from typing import Any, Protocol

import zenoh
import zenoh.ext as zext

from protocol import keys
from protocol.bus import ADV_PUB, Inbox, Presence, Throttle, WriterGuard, payload_of
from protocol.errors import KeyFormatError
from protocol.messages import MAX_PAYLOAD_BYTES
from services.segmenter.replay import Item

log = logging.getLogger("apprentice.segmenter.shards")


class Served(Protocol):
    """What a shard drives of the segmenter's processing side (``service._Service``)."""

    throttle: Throttle
    guard: WriterGuard

    @property
    def trackers(self) -> dict[str, Any]: ...

    def tracker(self, robot: str, now: float | None = None) -> Any: ...

    def handle(self, item: Item, now: float) -> None: ...

    def tick(self, now: float, sources: frozenset[str] | None = None) -> None: ...

    def forget(self, robot: str) -> None: ...


#: How often the worker drains the robots' channels, seconds (adds at most this to lag).
DRAIN = 0.01
#: How often ownership is checked, seconds.
REBALANCE = 0.1
#: How long a new shard watches before it takes any robot, seconds.
SETTLE = 1.0
#: Samples a robot's channel holds (a whole cached demonstration may come at once).
FEED_CAPACITY = 1 << 17
#: How often the worker moves what it holds out of the cyclic collector's reach, seconds.
FREEZE_EVERY = 5.0
#: The service whose shards these are.
SERVICE = "segmenter"


def score(shard: str, robot: str) -> int:
    """The rendezvous score of ``robot`` on the shard named ``shard`` (same in every process)."""
    digest = hashlib.blake2b(f"{shard}\0{robot}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "big")


def owner(robot: str, members: Iterable[str]) -> str | None:
    """The shard (``name/zid``) that owns ``robot`` among ``members``, or None if none.

    The score hashes the name only, so a shard restarted under its name gets its robots
    back; two shards alive under one name are told apart by their session ids.
    """
    return max(
        members, key=lambda member: (score(member.split("/")[0], robot), member), default=None
    )


def member_of(key: str) -> str:
    """``name/zid`` of a segmenter :func:`~protocol.keys.shard_key` (raises if not one)."""
    service, shard, zid = keys.parse_shard_key(key)
    if service != SERVICE:
        raise KeyFormatError(f"a shard token of {service!r}, not of the segmenter: {key!r}")
    return f"{shard}/{zid}"


def publishing_robot(key: str) -> str:
    """The robot of an advanced publisher's token on its features key (raises if not one)."""
    head, found, _ = str(key).partition(f"/{ADV_PUB}/")
    if not found:
        raise KeyFormatError(f"not an advanced publisher's token: {key!r}")
    return keys.parse_features_key(head)


def shard_argv(argv: list[str], name: str) -> list[str]:
    """A ``segmenter`` command line for one robot turned into shard ``name``'s (``up``)."""
    out = list(argv)
    at = out.index("--robot")
    out[at + 1 : at + 2] = [keys.ANY_ROBOT, "--shard", name]
    return out


def served_by(session: zenoh.Session, robot: str = "*", timeout: float = 1.0) -> dict[str, str]:
    """robot -> name of the shard that writes its segmentation now (``""``: not a shard).

    From the writer tokens and the shard tokens, watched (a liveliness query right after
    the session opens can be answered at once and empty): waits up to ``timeout`` s for a
    writer, then briefly for the shard tokens of the writers seen.
    """

    def writer(key: str) -> str:
        found, _, zid = keys.parse_writer_key(key)
        return f"{found}/{zid}"

    with (
        Presence(session, keys.writer_key(robot, SERVICE), parse=writer) as writers,
        Presence(session, keys.shard_key(SERVICE), parse=member_of) as members,
    ):
        writers.wait_for(lambda alive: bool(alive), timeout)

        def named(alive: frozenset[str]) -> bool:  # the watch's lock is held: no alive()
            return {w.split("/")[1] for w in writers.alive()} <= {m.split("/")[1] for m in alive}

        members.wait_for(named, min(timeout, 0.5))
        names = {m.split("/")[1]: m.split("/")[0] for m in members.alive()}
        return {r: names.get(z, "") for r, z in (w.split("/") for w in sorted(writers.alive()))}


def describe(served: dict[str, str]) -> str:
    """``served_by``'s answer in words: one robot's shard, or how many robots each serves."""
    if len(served) == 1:
        ((robot, name),) = served.items()
        return f"robot {robot} served by shard {name}" if name else f"robot {robot} unsharded"
    counts: dict[str, int] = {}
    for name in served.values():
        counts[name or "(unsharded)"] = counts.get(name or "(unsharded)", 0) + 1
    parts = ", ".join(f"{name} {count}" for name, count in sorted(counts.items()))
    return f"{len(served)} robots served: {parts}" if served else "no robot served"


class Feeds:
    """One advanced subscriber per served robot, each with a channel the worker drains."""

    def __init__(self, session: zenoh.Session, inbox: Inbox[Item], service: Served) -> None:
        self._session = session
        self._inbox = inbox
        self._service = service
        # robot -> features key, subscriber, miss listener, channel
        self._feeds: dict[str, tuple[str, Any, Any, Any]] = {}

    @property
    def robots(self) -> set[str]:
        """The robots subscribed to now."""
        return set(self._feeds)

    def __contains__(self, robot: str) -> bool:
        return robot in self._feeds

    def open(self, robot: str) -> None:
        """Subscribe to ``robot``'s features, with history and miss detection."""
        key = keys.features_key(robot)
        subscriber = zext.declare_advanced_subscriber(
            self._session,
            key,
            zenoh.handlers.FifoChannel(FEED_CAPACITY),
            history=zext.HistoryConfig(detect_late_publishers=True),
            recovery=zext.RecoveryConfig(heartbeat=True, periodic_queries=None),
            subscriber_detection=True,
        )

        def on_miss(miss: zext.Miss) -> None:
            self._inbox.offer(("miss", key, miss.nb))

        listener = subscriber.sample_miss_listener(on_miss)
        self._feeds[robot] = (key, subscriber, listener, subscriber.handler)

    def close(self, robot: str) -> None:
        """Unsubscribe from ``robot`` (what its channel still holds is discarded)."""
        found = self._feeds.pop(robot, None)
        if found is not None:
            _, subscriber, listener, _ = found
            listener.undeclare()
            subscriber.undeclare()

    def close_all(self) -> None:
        for robot in list(self._feeds):
            self.close(robot)

    def drain(self) -> list[tuple[str, Item]]:
        """Every sample waiting in the channels, as ``(robot, item)`` (oversized refused)."""
        items: list[tuple[str, Item]] = []
        for robot, (key, _, _, channel) in self._feeds.items():
            while (sample := channel.try_recv()) is not None:
                payload = payload_of(sample, MAX_PAYLOAD_BYTES)
                if payload is None:
                    self._service.throttle.warn(
                        "oversized",
                        f"payload of {len(sample.payload)} bytes on {key} exceeds "
                        f"{MAX_PAYLOAD_BYTES} bytes: dropped",
                    )
                    continue
                items.append((robot, ("frame", key, payload)))
        return items


class Shard:
    """This shard's token, and its view of the shards and robots alive."""

    def __init__(self, session: zenoh.Session, name: str) -> None:
        zid = str(session.zid())
        self.me = f"{name}/{zid}"
        self.started = time.monotonic()
        self._token = session.liveliness().declare_token(keys.shard_key(SERVICE, name, zid))
        self.members = Presence(
            session, keys.shard_key(SERVICE), parse=member_of, on_change=self._member
        )
        self.robots = Presence(
            session, f"{keys.features_key(keys.ANY_ROBOT)}/{ADV_PUB}/**", parse=publishing_robot
        )
        self._members: frozenset[str] = frozenset()
        self._owners: dict[str, str | None] = {}  # robot -> owner, for self._members
        self._view: tuple[frozenset[str], frozenset[str]] | None = None
        self._mine: frozenset[str] = frozenset()

    def _member(self, member: str, alive: bool) -> None:
        if member != self.me:
            log.info("shard %s %s", member, "joined" if alive else "left")

    def owner(self, robot: str) -> str | None:
        """The owner of ``robot`` among the shards alive now (cached per set of shards)."""
        members = self.members.alive() | {self.me}
        if members != self._members:
            self._members, self._owners = members, {}
        found = self._owners.get(robot, "")
        if found == "":
            found = self._owners[robot] = owner(robot, members)
        return found

    def mine(self) -> frozenset[str]:
        """The robots on the bus this shard owns in its current view (cached per view)."""
        robots = self.robots.alive()
        view = (self.members.alive(), robots)
        if view != self._view:
            self._view = view
            self._mine = frozenset(r for r in robots if self.owner(r) == self.me)
        return self._mine

    def close(self) -> None:
        self.members.close()
        self.robots.close()
        self._token.undeclare()


def rebalance(shard: Shard, feeds: Feeds, service: Served, now: float) -> None:
    """Drop the robots another shard owns; take the owned ones no other session writes."""
    mine = shard.mine()
    on_bus = shard.robots.alive()
    for robot in sorted(feeds.robots - mine):
        moved = shard.owner(robot) != shard.me
        if moved or (robot not in on_bus and robot not in service.trackers):
            feeds.close(robot)  # first: no more input, so nothing more is published
            service.forget(robot)  # its outputs, then its writer token
            if moved:
                log.info("%s: handed over (another shard owns it now)", robot)
    if now - shard.started < SETTLE:
        return
    others = service.guard.others
    for robot in sorted(mine - feeds.robots):
        if others.get(robot):
            continue  # the old owner still writes it: wait for its token to go
        feeds.open(robot)
        service.tracker(robot, now)  # token, publishers and writer token now
        log.info("%s: taken by shard %s", robot, shard.me)


def serve(
    session: zenoh.Session,
    name: str,
    service: Served,
    inbox: Inbox[Item],
    stop: threading.Event,
) -> None:
    """Run shard ``name`` of the segmenter until ``stop`` is set; undeclares what it made."""
    shard = Shard(session, name)
    feeds = Feeds(session, inbox, service)
    log.info("segmenter shard %s: serving the robots it owns", shard.me)
    next_tick = next_freeze = time.monotonic()
    try:
        while not stop.is_set():
            now = time.monotonic()
            for robot, item in [(keys.robot_of(i[1]), i) for i in inbox.drain()] + feeds.drain():
                if robot not in feeds:
                    continue  # a replay of a robot handed over meanwhile
                try:
                    service.handle(item, now)
                except Exception:  # a bug must not take every robot down with it
                    log.exception("internal error on %s: message dropped", item[1])
            if now >= next_tick:
                service.tick(now)
                rebalance(shard, feeds, service, now)
                next_tick = now + REBALANCE
            if now >= next_freeze:
                # Hundreds of robots' windows are millions of long-lived objects: a full
                # collection over them stalled every robot for 0.3-0.5 s (lag p99). Frozen,
                # they are freed by reference counting as before, only not scanned.
                gc.freeze()
                next_freeze = now + FREEZE_EVERY
            stop.wait(DRAIN)
    finally:
        feeds.close_all()
        shard.close()
