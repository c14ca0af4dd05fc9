"""The presence watcher and the one-shot liveliness look-up of the bus kit, over real Zenoh.

Tokens declared before the watcher count (history), later ones wake a waiter, a token
that goes is gone, ``on_change`` fires once per transition of a name, a rogue token
cannot break it and neither can a listener that raises.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

import pytest
import zenoh

from protocol import keys
from protocol.bus import Presence, alive_now, poll, service_name

WAIT = 10.0


def test_sees_tokens_from_before_and_after_and_their_going(
    peers: Callable[[], zenoh.Session],
) -> None:
    service, watcher = peers(), peers()
    robot = service.liveliness().declare_token(keys.alive_key("r1", "robot"))
    changes: list[tuple[str, bool]] = []
    with Presence(
        watcher, keys.alive_key("r1"), parse=service_name, on_change=lambda *c: changes.append(c)
    ) as presence:
        assert presence.wait_for("robot", WAIT)  # declared before the watcher: history
        assert presence.missing(["robot", "features", "mirror"]) == ["features", "mirror"]
        features = service.liveliness().declare_token(keys.alive_key("r1", "features"))
        assert presence.wait_for(lambda alive: {"robot", "features"} <= alive, WAIT)
        robot.undeclare()
        assert presence.wait_for(lambda alive: "robot" not in alive, WAIT)
        assert presence.alive() == frozenset({"features"})
        features.undeclare()
        assert presence.wait_for(lambda alive: not alive, WAIT)
        assert poll(lambda: len(changes) == 4, WAIT)
    assert changes == [("robot", True), ("features", True), ("robot", False), ("features", False)]


def test_a_name_goes_only_with_its_last_token(peers: Callable[[], zenoh.Session]) -> None:
    service, watcher = peers(), peers()
    changes: list[tuple[str, bool]] = []
    # Every robot's segmenter, named by service: two tokens, one name.
    with Presence(
        watcher,
        keys.alive_key("*", "segmenter"),
        parse=service_name,
        on_change=lambda *c: changes.append(c),
    ) as presence:
        one = service.liveliness().declare_token(keys.alive_key("r1", "segmenter"))
        two = service.liveliness().declare_token(keys.alive_key("r2", "segmenter"))
        assert poll(lambda: len(alive_now(watcher, keys.alive_key("*", "segmenter"))) == 2, WAIT)
        assert presence.wait_for("segmenter", WAIT)
        one.undeclare()
        assert poll(lambda: len(alive_now(watcher, keys.alive_key("*", "segmenter"))) == 1, WAIT)
        assert not presence.wait_for(lambda alive: not alive, 0.3)  # r2's still counts
        two.undeclare()
        assert presence.wait_for(lambda alive: not alive, WAIT)
    assert changes == [("segmenter", True), ("segmenter", False)]


def test_a_rogue_token_and_a_failing_listener_do_not_break_it(
    peers: Callable[[], zenoh.Session], caplog: pytest.LogCaptureFixture
) -> None:
    rogue, watcher = peers(), peers()
    seen: list[tuple[str, bool]] = []

    def listener(name: str, alive: bool) -> None:
        seen.append((name, alive))
        if name == "robot":
            raise RuntimeError("a listener bug")

    with (
        caplog.at_level(logging.WARNING, "apprentice.bus"),
        Presence(watcher, keys.alive_key("r1"), parse=service_name, on_change=listener) as presence,
    ):
        # Not an alive_key a service could declare: parse refuses it, so it is ignored.
        bogus = rogue.liveliness().declare_token(f"{keys.PREFIX}/r1/alive/nonsense")
        robot = rogue.liveliness().declare_token(keys.alive_key("r1", "robot"))
        assert presence.wait_for("robot", WAIT)
        mirror = rogue.liveliness().declare_token(keys.alive_key("r1", "mirror"))
        assert presence.wait_for("mirror", WAIT)  # still working after the listener raised
        assert presence.alive() == frozenset({"robot", "mirror"})
        for token in (bogus, robot, mirror):
            token.undeclare()
    assert ("robot", True) in seen and ("mirror", True) in seen
    assert "presence listener" in caplog.text and "a listener bug" in caplog.text


def test_without_parse_the_names_are_the_token_keys(peers: Callable[[], zenoh.Session]) -> None:
    service, watcher = peers(), peers()
    key = keys.alive_key("r1", "skills")
    token = service.liveliness().declare_token(key)
    try:
        with Presence(watcher, keys.alive_key("r1")) as presence:
            assert presence.wait_for(key, WAIT)
            assert presence.alive() == frozenset({key})
    finally:
        token.undeclare()


def test_alive_now_asks_once_and_filters_with_parse(peers: Callable[[], zenoh.Session]) -> None:
    service, asker = peers(), peers()
    tokens = [
        service.liveliness().declare_token(keys.alive_key("r1", "robot")),
        service.liveliness().declare_token(keys.alive_key("r1", "features")),
        service.liveliness().declare_token(f"{keys.PREFIX}/r1/alive/nonsense"),
    ]
    try:
        # Each token reaches the asker on its own: wait until all three are in, then
        # the parsed answer must keep the two service tokens and drop the third.
        everything = {
            keys.alive_key("r1", "robot"),
            keys.alive_key("r1", "features"),
            f"{keys.PREFIX}/r1/alive/nonsense",
        }
        assert poll(lambda: alive_now(asker, keys.alive_key("r1"), timeout=1.0) == everything, WAIT)
        parsed = alive_now(asker, keys.alive_key("r1"), parse=service_name, timeout=1.0)
        assert parsed == {"robot", "features"}
        assert alive_now(asker, keys.alive_key("r2"), timeout=0.3) == set()
    finally:
        for token in tokens:
            token.undeclare()


def test_wait_for_times_out_and_close_is_safe_twice_and_late(
    peers: Callable[[], zenoh.Session],
) -> None:
    watcher = peers()
    presence = Presence(watcher, keys.alive_key("r1"), parse=service_name)
    assert not presence.wait_for("robot", 0.2)
    assert not presence.wait_for("robot", -1.0)  # a spent deadline: answers at once
    presence.close()
    presence.close()
    late = Presence(watcher, keys.alive_key("r2"), parse=service_name)
    watcher.close()
    late.close()  # after the session: logged at debug, not raised


def test_wait_for_is_woken_by_a_token_from_another_thread(
    peers: Callable[[], zenoh.Session],
) -> None:
    service, watcher = peers(), peers()
    declared: list[zenoh.LivelinessToken] = []
    with Presence(watcher, keys.alive_key("r1"), parse=service_name) as presence:
        later = threading.Timer(
            0.2,
            lambda: declared.append(
                service.liveliness().declare_token(keys.alive_key("r1", "segmenter"))
            ),
        )
        later.start()
        try:
            assert presence.wait_for("segmenter", WAIT)
        finally:
            later.join()
            for token in declared:
                token.undeclare()
