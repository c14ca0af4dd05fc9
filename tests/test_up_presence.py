"""``up`` and ``health`` see a service come and go through the bus kit's presence watcher.

Real Zenoh peers declare and undeclare the services' liveliness tokens; ``up``'s
supervision loop runs with a stand-in for its process supervisor (no child processes:
those are ``test_up.py``'s end-to-end test), ``health`` runs as its CLI entry point.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

import pytest
import zenoh

from protocol import keys
from protocol.bus import poll
from services import health
from services.launch import up

WAIT = 10.0


class _NoChildren:
    """What ``up._watch`` asks of its supervisor, without processes: nothing ever fails."""

    failed: str | None = None

    def poll(self) -> None:
        """Nothing to reap."""


def test_up_sees_a_service_go_and_come_back(
    peers: Callable[[], zenoh.Session],
    capsys: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    services, bus = peers(), peers()
    presence, changes = up.watch_services(bus, "r1")
    stop = threading.Event()
    printed: list[str] = []

    def out() -> str:
        printed.append(capsys.readouterr().out)
        return "".join(printed)

    watch = threading.Thread(
        target=up._watch,
        args=(up.UpConfig(), _NoChildren(), presence, changes, up._Output(), stop),  # type: ignore[arg-type]
        daemon=True,
    )
    tokens = {s: services.liveliness().declare_token(keys.alive_key("r1", s)) for s in up.SERVICES}
    try:
        with caplog.at_level(logging.INFO, "apprentice.up"):
            watch.start()
            assert poll(lambda: "ready:" in out(), WAIT)
            tokens.pop("segmenter").undeclare()
            assert poll(lambda: "segmenter of r1 is gone" in caplog.text, WAIT)
            assert "every service is alive again" not in caplog.text
            tokens["segmenter"] = services.liveliness().declare_token(
                keys.alive_key("r1", "segmenter")
            )
            assert poll(lambda: "every service is alive again" in caplog.text, WAIT)
            assert "segmenter of r1 is alive" in caplog.text
    finally:
        stop.set()
        watch.join(WAIT)
        presence.close()
        for token in tokens.values():
            token.undeclare()
    assert not watch.is_alive()
    assert out().count("ready:") == 1  # the banner once, not again after the restart


def test_health_passes_while_the_service_is_on_the_bus_and_fails_after(
    peers: Callable[[], zenoh.Session], zenoh_endpoint: str
) -> None:
    server = peers()
    argv = ["--service", "features", "--connect", zenoh_endpoint, "--no-multicast"]
    token = server.liveliness().declare_token(keys.alive_key("r1", "features"))
    try:
        assert health.main([*argv, "--timeout", "10"]) == 0
    finally:
        token.undeclare()
    assert health.main([*argv, "--timeout", "1"]) == 1  # gone: its token went with it
