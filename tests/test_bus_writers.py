"""One writer per robot, through liveliness: a second robot or segmenter service for the
same id refuses to start; two that claim it at once both warn loudly."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

import pytest
import zenoh
from test_segmenter_service_support import segmenter_running, wait_until

from protocol import keys
from protocol.bus import WriterGuard
from protocol.errors import ApprenticeError
from protocol.session import ZenohOptions, open_session
from services.robot.config import RobotConfig
from services.robot.service import run as run_robot
from services.segmenter.service import SegmenterConfig
from services.segmenter.service import run as run_segmenter


def alive(session: zenoh.Session, robot: str, service: str) -> bool:
    replies = session.liveliness().get(keys.writer_key(robot, service), timeout=1.0)
    return any(r.ok is not None for r in replies)


def test_a_second_segmenter_for_a_robot_refuses_to_start(
    peers: Callable[[], zenoh.Session],
) -> None:
    # Two segmenters with different parameters once published conflicting boundaries.
    first, second = peers(), peers()
    with segmenter_running(first, SegmenterConfig(robot="r1")):
        assert wait_until(lambda: alive(second, "r1", "segmenter"))
        with pytest.raises(ApprenticeError, match=r"another segmenter service .* robot r1"):
            run_segmenter(second, SegmenterConfig(robot="r1"), threading.Event())
        # Another robot's segmenter is fine.
        with segmenter_running(second, SegmenterConfig(robot="r2")):
            assert wait_until(lambda: alive(first, "r2", "segmenter"))


def test_a_second_robot_service_for_an_id_refuses_to_start(
    peers: Callable[[], zenoh.Session],
) -> None:
    # Two robots with the same id once both executed every command.
    first, second = peers(), peers()
    stop = threading.Event()
    thread = threading.Thread(
        target=run_robot, args=(first, RobotConfig(max_speed=True), stop), daemon=True
    )
    thread.start()
    try:
        assert wait_until(lambda: alive(second, "r1", "robot"))
        with pytest.raises(ApprenticeError, match=r"another robot service .* robot r1"):
            run_robot(second, RobotConfig(max_speed=True), threading.Event())
    finally:
        stop.set()
        thread.join(10.0)
    assert not thread.is_alive()


def test_two_writers_that_claim_at_once_both_warn_loudly(
    peers: Callable[[], zenoh.Session], caplog: pytest.LogCaptureFixture
) -> None:
    a_session, b_session = peers(), peers()
    conflicts: list[tuple[str, str]] = []
    a = WriterGuard(a_session, "*", "segmenter", logging.getLogger("test.a"))
    b = WriterGuard(
        b_session,
        "r1",
        "segmenter",
        logging.getLogger("test.b"),
        on_conflict=lambda robot, zid: conflicts.append((robot, zid)),
    )
    try:
        with caplog.at_level(logging.WARNING):
            a.claim_robot("r1")  # neither checks first: both claim r1 at the same time
            b.claim_robot("r1")
            assert wait_until(lambda: bool(a.others.get("r1")) and bool(b.others.get("r1")))
            assert wait_until(lambda: len({r.name for r in caplog.records}) == 2)
        loud = [r.getMessage() for r in caplog.records]
        assert all("ANOTHER SEGMENTER FOR ROBOT r1 IS ON THE BUS" in m for m in loud)
        assert conflicts == [("r1", str(a_session.zid()))]
    finally:
        a.close()
        b.close()


def test_a_second_segmenter_joining_a_router_just_opened_refuses_to_start(
    zenoh_endpoint: str,
) -> None:
    """Against ``up``'s router a freshly opened peer's first liveliness query came back
    at once and empty (the router's tables still coming in), so a second segmenter
    started beside ``up``'s only warned; the claim now also reads its watch's history."""
    router = open_session(
        ZenohOptions(listen=(zenoh_endpoint,), multicast=False, extra={"mode": "router"})
    )
    client = ZenohOptions(mode="client", connect=(zenoh_endpoint,), multicast=False)
    first = open_session(client)
    try:
        with segmenter_running(first, SegmenterConfig(robot="r1")):
            assert wait_until(lambda: alive(router, "r1", "segmenter"))
            for _ in range(3):  # a fresh session each time: the race is at its start
                late = open_session(ZenohOptions(connect=(zenoh_endpoint,), multicast=False))
                refused: list[ApprenticeError] = []
                stop = threading.Event()

                def second(
                    session: zenoh.Session = late,
                    stop: threading.Event = stop,
                    refused: list[ApprenticeError] = refused,
                ) -> None:
                    try:
                        run_segmenter(session, SegmenterConfig(robot="r1"), stop)
                    except ApprenticeError as error:
                        refused.append(error)

                thread = threading.Thread(target=second, daemon=True)
                thread.start()
                thread.join(10.0)  # a refusal returns at once; serving would run on
                stop.set()
                thread.join(10.0)
                late.close()
                assert refused, "the second segmenter served instead of refusing"
                assert "another segmenter service" in str(refused[0])
    finally:
        first.close()
        router.close()
