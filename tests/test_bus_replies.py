"""The bus kit's "first usable reply" (``get_one``), map fetch (``fetch_map``) and its
retrying form (``wait_for_map``), over real Zenoh with rogue queryables beside the robot.

A rogue reply (an error, a malformed payload, a map of another robot) must neither win
by coming first nor hide the robot's reply: Zenoh's default reply consolidation keeps
only one reply per key, which once let whichever came last replace the robot's map.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

import pytest
import zenoh

from protocol import keys
from protocol.bus import Throttle, fetch_map, get_one, poll, wait_for_map
from protocol.errors import ApprenticeError
from protocol.messages import Bounds, Pose2D, WorldMap, encode
from protocol.session import JSON

WAIT = 10.0
NONE = zenoh.ConsolidationMode.NONE


def world(robot: str = "r1", name: str = "real") -> WorldMap:
    return WorldMap(robot=robot, world=name, bounds=Bounds(-5, -5, 5, 5), start=Pose2D(0, 0, 0))


def serve(session: zenoh.Session, key: str, answer: Callable[[zenoh.Query], None]) -> Any:
    """A queryable on ``key`` answering with ``answer`` (in the callback: it never blocks)."""

    def handle(query: zenoh.Query) -> None:
        with query:
            answer(query)

    return session.declare_queryable(key, handle)


def serving(client: zenoh.Session, key: str, count: int) -> bool:
    """Whether ``count`` queryables on ``key`` answer ``client`` (declarations take a moment)."""
    return poll(lambda: len(list(client.get(key, timeout=1.0, consolidation=NONE))) >= count, WAIT)


def rogues(session: zenoh.Session, key: str) -> list[Any]:
    """Three queryables beside the robot's: an error, garbage, another robot's map."""
    return [
        serve(session, key, lambda q: q.reply_err(b"no map for you")),
        serve(session, key, lambda q: q.reply(key, b'{"type": "map", "robot": [[[[')),
        serve(session, key, lambda q: q.reply(key, encode(world("r2", "fake")), encoding=JSON)),
    ]


def test_rogue_replies_neither_win_nor_hide_the_robots_map(
    peers: Callable[[], zenoh.Session], caplog: pytest.LogCaptureFixture
) -> None:
    robot, rogue, client = peers(), peers(), peers()
    key = keys.map_key("r1")
    declared = [*rogues(rogue, key)]
    declared.append(serve(robot, key, lambda q: q.reply(key, encode(world()), encoding=JSON)))
    throttle = Throttle(logging.getLogger("test.replies"), interval=0.0)
    try:
        assert serving(client, key, 4)
        with caplog.at_level(logging.WARNING, "test.replies"):
            for _ in range(5):  # the replies' order varies from query to query
                got = fetch_map(client, "r1", timeout=WAIT, throttle=throttle)
                assert got is not None and got.world == "real"
    finally:
        for entity in declared:
            entity.undeclare()
    # Whatever came before the robot's map was skipped saying why.
    for record in caplog.records:
        assert any(
            why in record.message
            for why in ("answered with an error", "malformed reply", "names robot 'r2'")
        ), record.message


def test_no_usable_reply_is_none_and_accept_can_refuse(
    peers: Callable[[], zenoh.Session], caplog: pytest.LogCaptureFixture
) -> None:
    robot, client = peers(), peers()
    key = keys.map_key("r1")
    declared = rogues(robot, key)
    try:
        assert serving(client, key, 3)
        with caplog.at_level(logging.WARNING, "apprentice.bus"):
            assert fetch_map(client, "r1", timeout=2.0) is None
            assert get_one(client, keys.map_key("r9"), WorldMap, timeout=0.3) is None  # nobody
        declared.append(serve(robot, key, lambda q: q.reply(key, encode(world()), encoding=JSON)))
        assert serving(client, key, 4)
        with caplog.at_level(logging.WARNING, "apprentice.bus"):
            refused = fetch_map(
                client,
                "r1",
                timeout=2.0,
                accept=lambda m: "too small a world",
                throttle=Throttle(logging.getLogger("apprentice.bus"), interval=0.0),
            )
        assert refused is None and "too small a world" in caplog.text
    finally:
        for entity in declared:
            entity.undeclare()


def test_wait_for_map_asks_again_until_the_robot_answers(
    peers: Callable[[], zenoh.Session],
) -> None:
    robot, client = peers(), peers()
    key = keys.map_key("r1")
    misses: list[int] = []
    declared: list[Any] = []

    def robot_joins(attempt: int) -> None:
        misses.append(attempt)
        if attempt == 3:  # the robot starts after the third miss
            declared.append(
                serve(robot, key, lambda q: q.reply(key, encode(world()), encoding=JSON))
            )

    try:
        got = wait_for_map(
            client, "r1", timeout=WAIT * 3, retry=0.05, query_timeout=1.0, on_miss=robot_joins
        )
    finally:
        for entity in declared:
            entity.undeclare()
    assert got is not None and got.world == "real"
    assert misses[:3] == [1, 2, 3]


def test_wait_for_map_gives_up_on_timeout_stop_and_check(
    peers: Callable[[], zenoh.Session],
) -> None:
    client = peers()
    assert wait_for_map(client, "r1", timeout=0.3, retry=0.05, query_timeout=0.1) is None
    stop = threading.Event()
    stop.set()
    assert wait_for_map(client, "r1", stop=stop) is None  # stopped: no query at all

    def died() -> None:
        raise ApprenticeError("the robot process exited")

    with pytest.raises(ApprenticeError, match="exited"):
        wait_for_map(client, "r1", timeout=WAIT, check=died)
    stopper = threading.Timer(0.3, stop.set)
    stop.clear()
    stopper.start()
    try:  # no timeout: only the stop event ends it
        assert wait_for_map(client, "r1", stop=stop, retry=0.05, query_timeout=0.1) is None
    finally:
        stopper.join()
