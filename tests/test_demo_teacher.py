"""The teacher's bus side: the summary comes after its boundaries, in band on one key."""

from __future__ import annotations

import time
from collections.abc import Callable

import pytest
import zenoh

from protocol import keys
from protocol.client import query_map, start_demo, wait_alive
from protocol.errors import ApprenticeError
from protocol.messages import Boundary, CommandReply, DemoCommand, DemoSummary, encode
from protocol.session import JSON
from services.demo.runner.teacher import _Bus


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


def test_the_summary_comes_after_its_boundaries_on_one_key(
    peers: Callable[[], zenoh.Session],
) -> None:
    listener, publisher = peers(), peers()
    bus = _Bus(listener, "r1")
    try:
        pub = publisher.declare_publisher(keys.boundaries_key("r1"))
        deadline = time.monotonic() + 10.0
        while not bus.boundaries_of("demo-1"):  # discovery: until the first one is through
            assert time.monotonic() < deadline, "boundary 1 never arrived"
            pub.put(encode(_boundary(1, 1.0)))
            time.sleep(0.05)
        pub.put(encode(_boundary(2, 5.0)))
        summary = DemoSummary(
            robot="r1",
            demo="demo-1",
            t_start=0.0,
            t_end=9.0,
            boundaries=[_boundary(1, 1.0), _boundary(2, 5.0)],
            segments=[],
        )
        pub.put(encode(summary))
        assert bus.wait_event(DemoSummary, "demo-1", timeout=10.0) == summary
        # In band: once the summary is in, every boundary before it is too.
        assert [b.index for b in bus.boundaries_of("demo-1")] == [1, 2]
        pub.undeclare()
    finally:
        bus.close()


def test_discovery_names_what_is_missing_and_stops_when_check_raises(
    peers: Callable[[], zenoh.Session],
) -> None:
    services, teacher = peers(), peers()
    token = services.liveliness().declare_token(keys.alive_key("r1", "robot"))
    try:
        with pytest.raises(
            ApprenticeError, match=r"not on the bus after 0.5 s: features, segmenter"
        ):
            wait_alive(teacher, "r1", ("robot", "features", "segmenter"), 0.5)
        wait_alive(teacher, "r1", ("robot",), 10.0)  # the robot's token is enough for this

        def died() -> None:
            raise ApprenticeError("the features process exited with 1")

        with pytest.raises(ApprenticeError, match="exited with 1"):
            wait_alive(teacher, "r1", ("features",), 30.0, died)
        with pytest.raises(
            ApprenticeError, match=r"robot 'r1' did not answer its map within 0.3 s"
        ):
            query_map(teacher, "r1", 0.3)
    finally:
        token.undeclare()


def test_a_demo_start_is_retried_only_while_the_refusal_is_retryable(
    peers: Callable[[], zenoh.Session],
) -> None:
    features, teacher = peers(), peers()
    answers = [
        CommandReply(accepted=False, reason="waiting for the robot's map", retryable=True),
        CommandReply(accepted=False, reason="still waiting", retryable=True),
        CommandReply(accepted=True, demo="demo-7"),
        CommandReply(accepted=False, reason="unknown feature 'x'"),
    ]
    asked: list[int] = []

    def serve(query: zenoh.Query) -> None:
        with query:
            answer = answers[min(len(asked), len(answers) - 1)]
            asked.append(1)
            if answer.accepted:
                query.reply(query.key_expr, encode(answer), encoding=JSON)
            else:
                query.reply_err(encode(answer), encoding=JSON)

    queryable = features.declare_queryable(keys.cmd_key("r1", "demo"), serve)
    try:
        started = start_demo(teacher, "r1", DemoCommand(action="start"), 30.0)
        assert started.demo == "demo-7" and len(asked) == 3
        with pytest.raises(ApprenticeError, match=r"the demo command was refused: unknown feature"):
            start_demo(teacher, "r1", DemoCommand(action="start"), 30.0)
        assert len(asked) == 4  # not retried: it is about the command, not about now
    finally:
        queryable.undeclare()
