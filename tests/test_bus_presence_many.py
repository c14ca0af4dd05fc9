"""Every presence path of the bus kit with 10,000 liveliness tokens from another process.

``alive_now`` once hung past its timeout at 257 tokens (Zenoh's default reply channel
holds 256); :class:`Presence` once cost O(n) per token event. Here a child process
declares 10,000 ``alive_key`` tokens (a fleet's segmenters) plus writer tokens, and this
process asks, watches and claims across all of them.
"""

from __future__ import annotations

import logging
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from protocol import keys
from protocol.bus import Presence, WriterGuard, alive_now, service_name
from protocol.errors import ApprenticeError
from protocol.session import ZenohOptions, open_session

ROOT = Path(__file__).resolve().parents[1]
TOKENS = 10_000
WAIT = 120.0  # generous: the machine is shared; nothing here asserts a duration

CHILD = textwrap.dedent(
    """
    import sys
    from protocol import keys
    from protocol.session import ZenohOptions, open_session
    session = open_session(ZenohOptions(listen=(sys.argv[1],), multicast=False))
    tokens = [
        session.liveliness().declare_token(keys.alive_key(f"f{n:05d}", "segmenter"))
        for n in range(int(sys.argv[2]))
    ]
    tokens.append(
        session.liveliness().declare_token(
            keys.writer_key("f00042", "segmenter", str(session.zid()))
        )
    )
    print("ready", flush=True)
    sys.stdin.read()
    session.close()
    """
)


@pytest.fixture
def fleet(zenoh_endpoint: str) -> Iterator[zenoh.Session]:
    """A session connected to a child process holding :data:`TOKENS` tokens."""
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, zenoh_endpoint, str(TOKENS)],
        cwd=ROOT,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert child.stdout is not None and child.stdin is not None
    session = None
    try:
        assert child.stdout.readline().strip() == "ready"
        session = open_session(ZenohOptions(connect=(zenoh_endpoint,), multicast=False))
        yield session
    finally:
        # The child first: closing a session that still sees 10,000 remote tokens can take
        # longer than Zenoh's close timeout on a loaded machine.
        child.stdin.close()
        child.wait(120)
        if session is not None:
            session.close()


def robot_of_alive(key: str) -> str:
    return keys.parse_alive_key(key)[0]


def test_watch_ask_and_claim_across_10000_tokens(fleet: zenoh.Session) -> None:
    every = keys.alive_key("*", "segmenter")
    with Presence(fleet, every, parse=robot_of_alive) as presence:
        assert presence.wait_for(lambda alive: len(alive) >= TOKENS, WAIT), len(presence.alive())
        assert presence.missing(["f00000", "f09999", "nobody"]) == ["nobody"]
    asked = alive_now(fleet, every, parse=robot_of_alive, timeout=WAIT)
    assert len(asked) == TOKENS
    assert {"f00000", "f09999"} <= asked
    services = alive_now(fleet, keys.alive_key("*"), parse=service_name, timeout=WAIT)
    assert services == {"segmenter"}
    guard = WriterGuard(fleet, "*", "segmenter", logging.getLogger("test"))
    try:
        with pytest.raises(ApprenticeError, match="already serves robot f00042"):
            guard.claim("f00042", timeout=WAIT)
        guard.claim("f00043", timeout=WAIT)
        assert guard.mine == {"f00043"}
    finally:
        guard.close()
