"""Shared fixtures: in-process Zenoh peers on free loopback ports, multicast off."""

from __future__ import annotations

import socket
from collections.abc import Callable, Iterator

import pytest
import zenoh

from protocol.session import ZenohOptions, open_session


def free_port() -> int:
    """A TCP port the OS says is free on 127.0.0.1 right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@pytest.fixture
def zenoh_endpoint() -> str:
    """A fresh loopback endpoint for one test's bus."""
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def peer_options(zenoh_endpoint: str) -> Callable[[bool], ZenohOptions]:
    """Options for peers of one test's bus: the first listens, the others connect."""

    def make(listen: bool = False) -> ZenohOptions:
        if listen:
            return ZenohOptions(mode="peer", listen=(zenoh_endpoint,), multicast=False)
        return ZenohOptions(mode="peer", connect=(zenoh_endpoint,), multicast=False)

    return make


@pytest.fixture
def peers(peer_options: Callable[[bool], ZenohOptions]) -> Iterator[Callable[[], zenoh.Session]]:
    """A factory of connected in-process peers; the first one listens. All are closed after."""
    opened: list[zenoh.Session] = []

    def make() -> zenoh.Session:
        session = open_session(peer_options(not opened))
        opened.append(session)
        return session

    yield make
    for session in reversed(opened):
        session.close()
