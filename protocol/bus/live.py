"""Who is on the bus: liveliness tokens watched, asked once, and one writer per robot.

Part of the bus kit (:mod:`protocol.bus`, which lists every helper):

- :func:`poll`: the one bounded wait for a condition (no bare sleeps elsewhere);
- :class:`Throttle`: the one throttled logger (one warning per kind of trouble, then a
  count), so a flood of bad input cannot flood the log;
- :class:`Presence` / :func:`alive_now`: who is on the bus (liveliness), watched or
  asked once (below);
- :class:`Inbox`: the hand-off from Zenoh callbacks to a worker, bounded by count and
  bytes before queueing, with a drop counter; :func:`payload_of` refuses a huge payload
  without copying it;
- :class:`WriterGuard`: one writer per robot, through liveliness;
- :func:`get_one` / :func:`fetch_map` / :func:`wait_for_map`: the first *usable* reply
  to a query (a rogue reply cannot win by being first), the map fetch everyone shares
  and its retrying form;
- :func:`advanced_publishers` / :func:`advanced_subscribers` and
  :func:`wait_for_publishers`: who this session can see on a key (advanced publishers and
  subscribers declared with detection), so a late joiner can wait for them.

Presence (stable API: the console, ``up``, ``health``, the teacher and ``watch`` use it).
Every service declares a liveliness token (``keys.alive_key(robot, service)``):

- :class:`Presence` ``(session, key_expr, *, parse=None, on_change=None)`` keeps, up to
  date, the names of the tokens alive on ``key_expr`` (a liveliness subscriber *with
  history*, so tokens declared before it count too). ``parse`` turns a token's key into
  the name kept (default: the key itself; :func:`service_name` gives the service of an
  ``alive_key``); a token whose key ``parse`` refuses is ignored, so a rogue token cannot
  break the watcher. Thread-safe:

  - :meth:`Presence.alive` -> ``frozenset[str]``, the names alive now;
  - :meth:`Presence.missing` ``(names)`` -> those of ``names`` not alive, in order;
  - :meth:`Presence.wait_for` ``(want, timeout)`` -> ``bool``: waits (woken by each
    change, no polling) until ``want`` (a name, or a predicate on the alive set) holds,
    or ``timeout`` s pass;
  - ``on_change(name, alive)`` is called on Zenoh's callback thread when a name appears
    (``True``) or goes (``False``), once per transition; it must never block (hand work
    to a queue), and an exception it raises is logged (throttled), not propagated;
  - :meth:`Presence.close` (or ``with Presence(...) as p:``) undeclares the subscriber.

- :func:`alive_now` ``(session, key_expr, *, parse=None, timeout=1.0)`` -> ``set[str]``:
  a one-shot ``liveliness().get``, every reply drained, for a question asked once.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterable
from types import TracebackType

import zenoh

from protocol import keys
from protocol.bus.basics import Throttle
from protocol.errors import ApprenticeError

log = logging.getLogger("apprentice.bus")


#: Turns a token's key into the name the watcher keeps; raises for a key it refuses.
Parse = Callable[[str], str]


def service_name(key: str) -> str:
    """The service of an ``alive_key`` (raises :class:`~protocol.errors.KeyFormatError` if not)."""
    return keys.parse_alive_key(key)[1]


def _name(parse: Parse | None, key: str) -> str | None:
    if parse is None:
        return key
    try:
        return parse(key)
    except Exception:  # a token key that does not fit: not ours to judge, not fatal
        return None


class Presence:
    """The names of the liveliness tokens alive on ``key_expr``, kept up to date.

    See the module docstring for the contract; in short: :meth:`alive`,
    :meth:`missing`, :meth:`wait_for`, ``on_change`` (never blocks), :meth:`close`.
    Undeclare it (``close``) before its session closes.
    """

    def __init__(
        self,
        session: zenoh.Session,
        key_expr: str,
        *,
        parse: Parse | None = None,
        on_change: Callable[[str, bool], None] | None = None,
    ) -> None:
        self.key_expr = key_expr
        self._parse = parse
        self._on_change = on_change
        self._tokens: dict[str, str] = {}  # token key -> name
        self._names: Counter[str] = Counter()  # name -> tokens alive under it
        self._frozen: frozenset[str] | None = frozenset()  # the names, until they change
        self._changed = threading.Condition(threading.Lock())
        self._throttle = Throttle(log, interval=30.0)
        self._subscriber: zenoh.Subscriber[None] | None = session.liveliness().declare_subscriber(
            key_expr, self._on_token, history=True
        )

    def _on_token(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        name = _name(self._parse, key)
        if name is None:
            return
        put = sample.kind == zenoh.SampleKind.PUT
        with self._changed:
            before = name in self._names
            if put and key not in self._tokens:
                self._tokens[key] = name
                self._names[name] += 1
            elif not put and self._tokens.pop(key, None) is not None:
                self._names[name] -= 1
                if self._names[name] <= 0:
                    del self._names[name]
            after = name in self._names
            if before != after:
                self._frozen = None
            self._changed.notify_all()
        if before != after and self._on_change is not None:
            try:
                self._on_change(name, after)
            except Exception as exc:  # the watcher must survive its listener
                self._throttle.warn(
                    f"on_change/{self.key_expr}",
                    f"the presence listener on {self.key_expr} failed on {name!r}: {exc!r}",
                )

    def alive(self) -> frozenset[str]:
        """The names alive now."""
        with self._changed:
            return self._alive()

    def _alive(self) -> frozenset[str]:
        if self._frozen is None:
            self._frozen = frozenset(self._names)
        return self._frozen

    def missing(self, names: Iterable[str]) -> list[str]:
        """Those of ``names`` with no token alive now, in the order given."""
        alive = self.alive()
        return [name for name in names if name not in alive]

    def wait_for(self, want: str | Callable[[frozenset[str]], bool], timeout: float) -> bool:
        """Wait until ``want`` (a name alive, or a predicate on the alive set) holds.

        Returns whether it held within ``timeout`` s; wakes on every change, no polling.
        """
        test = (lambda alive: want in alive) if isinstance(want, str) else want
        with self._changed:
            return self._changed.wait_for(lambda: test(self._alive()), max(0.0, timeout))

    def close(self) -> None:
        """Undeclare the subscriber (again: nothing; a closed session: logged, not raised)."""
        subscriber, self._subscriber = self._subscriber, None
        if subscriber is None:
            return
        try:
            subscriber.undeclare()
        except zenoh.ZError as exc:  # the session may already be closing
            log.debug("undeclaring the presence watcher on %s failed: %s", self.key_expr, exc)

    #: The same as :meth:`close`, so a watcher sits in a list of declared Zenoh entities.
    undeclare = close

    def __enter__(self) -> Presence:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        self.close()


#: ``alive_now``: a history burst this quiet is over (when the query is slower), seconds.
ALIVE_QUIET = 0.5


def alive_now(
    session: zenoh.Session, key_expr: str, *, parse: Parse | None = None, timeout: float = 1.0
) -> set[str]:
    """The names of the tokens alive on ``key_expr``, asked once (waits up to ``timeout`` s).

    Tokens ``parse`` refuses are left out, as in :class:`Presence`. Asked two ways at once:
    a liveliness query, whose end says the answer is whole, and a liveliness subscriber
    with history (a router answers in one burst): over when the query ends, when the burst
    has been quiet for :data:`ALIVE_QUIET` s, or at ``timeout``. Replies go to a callback:
    Zenoh's default channel holds 256 and, full, blocked the ``get`` past any timeout. A
    query's cost grows with the square of the answer (10,000 tokens through a router:
    over a minute on a loaded machine); the history burst does not pay it.
    """
    found: set[str] = set()
    lock = threading.Lock()
    done = threading.Event()
    last = [time.monotonic()]

    def add(key: str) -> None:
        name = _name(parse, key)
        if name is not None:
            with lock:
                found.add(name)
                last[0] = time.monotonic()

    def on_reply(reply: zenoh.Reply) -> None:
        if reply.ok is not None:
            add(str(reply.ok.key_expr))

    def on_token(sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            add(str(sample.key_expr))

    deadline = time.monotonic() + timeout
    cancel = zenoh.CancellationToken()
    watch = session.liveliness().declare_subscriber(key_expr, on_token, history=True)
    try:
        handler = zenoh.handlers.Callback(on_reply, done.set)
        session.liveliness().get(key_expr, handler, timeout=timeout, cancellation_token=cancel)
        while not done.wait(max(0.0, min(ALIVE_QUIET / 5, deadline - time.monotonic()))):
            with lock:
                quiet = bool(found) and time.monotonic() - last[0] >= ALIVE_QUIET
            if quiet or time.monotonic() >= deadline:
                break
    finally:
        cancel.cancel()
        watch.undeclare()
    with lock:
        return set(found)


def _writer(key: str) -> str:
    """``robot/zid`` of a :func:`~protocol.keys.writer_key` (a robot id has no ``/``)."""
    robot, _, zid = keys.parse_writer_key(key)
    return f"{robot}/{zid}"


class WriterGuard:
    """One writer per robot: this session's writer token, and a watch for any other.

    :meth:`claim` (call before serving) raises :class:`~protocol.errors.ApprenticeError`
    if another session already holds ``writer_key(robot, service)``; otherwise it declares
    this session's token and watches for others. A second writer that appears later (two
    started at once) makes both log a loud error, throttled, and :attr:`others` name them;
    ``robot="*"`` watches every robot (and claims none: call :meth:`claim_robot` per robot).
    """

    def __init__(
        self,
        session: zenoh.Session,
        robot: str,
        service: str,
        logger: logging.Logger,
        *,
        on_conflict: Callable[[str, str], None] | None = None,
    ) -> None:
        self._keys = keys
        self._session = session
        self._service = service
        self._log = logger
        self._zid = str(session.zid())
        self._throttle = Throttle(logger, interval=30.0)
        self._on_conflict = on_conflict
        self._lock = threading.Lock()
        self.mine: set[str] = set()
        self.others: dict[str, set[str]] = {}  # robot -> other writers' zids
        self._tokens: dict[str, object] = {}
        self._watch = Presence(
            session, keys.writer_key(robot, service), parse=_writer, on_change=self._seen
        )

    def claim(self, robot: str, *, timeout: float = 1.0, settle: float = 0.3) -> None:
        """Refuse (ApprenticeError) if another session writes ``robot``; else claim it.

        Asked right after the session opens, a liveliness query can be answered at once
        and empty while the router's tables still come in (zenoh 1.10, a peer joining a
        router), so the watch's history counts too, and a claim that found no other
        writer waits up to ``settle`` s for one to show up there.
        """
        key = self._keys.writer_key(robot, self._service)
        mine = f"{robot}/{self._zid}"

        def others(alive: Iterable[str]) -> list[str]:
            return [w for w in alive if w.startswith(f"{robot}/") and w != mine]

        writers = others(alive_now(self._session, key, parse=_writer, timeout=timeout))
        if not writers and self._watch.wait_for(lambda alive: bool(others(alive)), settle):
            writers = others(self._watch.alive())
        for writer in writers:
            zid = writer.split("/")[1]
            if zid != self._zid:
                raise ApprenticeError(
                    f"another {self._service} service (session {zid}) already serves robot "
                    f"{robot}: two would both act on every command / publish conflicting "
                    "boundaries; stop it first or pick another --robot"
                )
        self.claim_robot(robot)

    def claim_robot(self, robot: str) -> None:
        """Declare this session's writer token for ``robot`` (no check; never blocks)."""
        with self._lock:
            if robot in self._tokens:
                return
            token = self._session.liveliness().declare_token(
                self._keys.writer_key(robot, self._service, self._zid)
            )
            self._tokens[robot] = token
            self.mine.add(robot)
            others = sorted(self.others.get(robot, ()))
        for zid in others:  # already seen before this claim: warn now, as they will
            self._conflict(robot, zid)

    def release(self, robot: str) -> None:
        """Undeclare the writer token for ``robot``."""
        with self._lock:
            token = self._tokens.pop(robot, None)
            self.mine.discard(robot)
        if token is not None:
            token.undeclare()  # type: ignore[attr-defined]

    def _seen(self, writer: str, alive: bool) -> None:
        robot, zid = writer.split("/")
        if zid == self._zid:
            return
        with self._lock:
            if alive:
                self.others.setdefault(robot, set()).add(zid)
            else:
                self.others.get(robot, set()).discard(zid)
            conflict = robot in self.mine and bool(self.others.get(robot))
        if conflict:
            self._conflict(robot, zid)

    def _conflict(self, robot: str, zid: str) -> None:
        self._throttle.warn(
            f"conflict/{robot}",
            f"ANOTHER {self._service.upper()} FOR ROBOT {robot} IS ON THE BUS (session "
            f"{zid}; this one is {self._zid}): both act on the same keys; stop one",
        )
        if self._on_conflict is not None:
            self._on_conflict(robot, zid)

    def close(self) -> None:
        """Undeclare the tokens and the watch."""
        for robot in list(self._tokens):
            self.release(robot)
        self._watch.close()
