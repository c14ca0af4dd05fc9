"""The bus kit: small helpers every service, the console and the tests share.

Use these instead of writing the loop again:

- :func:`poll`: the one bounded wait for a condition (no bare sleeps elsewhere);
- :class:`Throttle`: the one throttled logger (one warning per kind of trouble, then a
  count), so a flood of bad input cannot flood the log (both in ``basics``);
- :class:`Presence` / :func:`alive_now`: who is on the bus (liveliness), watched or
  asked once; :class:`WriterGuard`: one writer per robot, through liveliness;
  :func:`advanced_publishers` / :func:`advanced_subscribers` and
  :func:`wait_for_publishers`: who this session can see on a key, so a late joiner can
  wait for them (all in ``live``, whose docstring is Presence's contract);
- :class:`Inbox`: the hand-off from Zenoh callbacks to a worker, bounded by count and
  bytes before queueing, with a drop counter; :func:`payload_of` refuses a huge payload
  without copying it (``inbox``);
- :func:`get_one` / :func:`fetch_map` / :func:`wait_for_map`: the first *usable* reply
  to a query (a rogue reply cannot win by being first), the map fetch everyone shares
  and its retrying form (``query``);
- beside the kit, :mod:`protocol.client` (it needs :mod:`protocol.session`, which needs
  this kit): :func:`~protocol.client.query_map`, :func:`~protocol.client.wait_alive`,
  :func:`~protocol.client.start_demo`, a client's steps (map, services alive, a
  demonstration started).
"""

from protocol.bus.advanced import (
    ADV_PUB,
    ADV_SUB,
    advanced_publishers,
    advanced_subscribers,
    wait_for_publishers,
)
from protocol.bus.basics import Throttle, poll
from protocol.bus.inbox import Inbox, exact_key_problem, payload_of
from protocol.bus.live import (
    Parse,
    Presence,
    WriterGuard,
    alive_now,
    service_name,
)
from protocol.bus.query import fetch_map, get_one, wait_for_map

__all__ = [
    "ADV_PUB",
    "ADV_SUB",
    "Inbox",
    "Parse",
    "Presence",
    "Throttle",
    "WriterGuard",
    "advanced_publishers",
    "advanced_subscribers",
    "alive_now",
    "exact_key_problem",
    "fetch_map",
    "get_one",
    "payload_of",
    "poll",
    "service_name",
    "wait_for_map",
    "wait_for_publishers",
]
