"""The access list against what each service really declares on the bus.

Each service's real ``run`` goes up on its own peer; a watcher reads, from liveliness,
the advanced publishers it declared (``<key>/@adv/pub/<zid>/...``) and its service
tokens (``alive/<service>``). Those must be exactly what ``protocol.security`` lets its
identity put and declare: a key the list allows that no service publishes (the
segmenter on ``demo``, through which a DemoEnded was once forged) is an error too.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
import zenoh
from test_security import bus, credentials
from test_up_support import wait_until

from protocol import keys, security
from services.features.service import FeaturesConfig
from services.features.service import run as run_features
from services.mirror.outputs import OutputConfig
from services.mirror.service import MirrorConfig
from services.mirror.service import run as run_mirror
from services.segmenter.service import SegmenterConfig
from services.segmenter.service import run as run_segmenter

ROBOT = "r1"
__all__ = ["bus", "credentials"]  # the secured-bus fixtures of the security tests


@contextmanager
def running(run: Callable[..., None], session: zenoh.Session, config: Any) -> Iterator[None]:
    stop = threading.Event()
    thread = threading.Thread(target=run, args=(session, config, stop), daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join(timeout=30)


def declared(watcher: zenoh.Session, zid: str) -> tuple[set[str], set[str]]:
    """(advanced publisher keys, service tokens) of the session ``zid``, as wildcards."""
    advanced: set[str] = set()
    tokens: set[str] = set()
    # `@v2` and `@adv` are verbatim chunks: no wildcard covers them, so both are asked.
    replies = [
        reply
        for wanted in (f"{keys.PREFIX}/**", f"{keys.PREFIX}/**/@adv/**")
        for reply in watcher.liveliness().get(wanted, timeout=5.0)
    ]
    for reply in replies:
        if reply.ok is None:
            continue
        key = str(reply.ok.key_expr)
        if "/@adv/pub/" in key:
            publisher, rest = key.split("/@adv/pub/", 1)
            if rest.split("/", 1)[0] == zid:
                advanced.add(wildcard(publisher))
        elif "/alive/" in key:
            tokens.add(keys.parse_alive_key(key)[1])
    return advanced, tokens


def wildcard(key: str) -> str:
    """``key`` with its robot as ``*``, as the access list writes it."""
    return keys.PREFIX + "/*/" + key.removeprefix(keys.PREFIX + "/").split("/", 1)[1]


def configs(tmp_path: Path) -> dict[str, tuple[Callable[..., None], Any]]:
    return {
        "features": (run_features, FeaturesConfig(robot=ROBOT, log_dir=tmp_path / "logs")),
        "segmenter": (run_segmenter, SegmenterConfig(robot=ROBOT)),
        "mirror": (
            run_mirror,
            MirrorConfig(robot=ROBOT, outputs=OutputConfig(save=tmp_path / "m.rrd"), map_retry=0.1),
        ),
    }


@pytest.mark.parametrize("service", ["features", "segmenter", "mirror"])
def test_the_access_list_is_what_the_service_declares(
    peers: Callable[[], zenoh.Session], tmp_path: Path, service: str
) -> None:
    watcher, server = peers(), peers()
    run, config = configs(tmp_path)[service]
    identity = security.IDENTITIES[service]
    with running(run, server, config):
        zid = str(server.zid())
        wait_until(lambda: service in declared(watcher, zid)[1], 30, f"the {service} token")
        want = set(identity.advanced)
        wait_until(lambda: declared(watcher, zid)[0] >= want, 30, "its publishers")
        advanced, tokens = declared(watcher, zid)
    assert advanced == want, f"{service}: declares {sorted(advanced)}, allowed {sorted(want)}"
    assert tokens == set(identity.tokens)


def test_the_segmenter_cannot_put_on_demo(bus: tuple[str, Any]) -> None:
    # A DemoEnded forged through the segmenter's identity was once printed by watch.
    _, client = bus
    listener = client("watcher")
    got: list[bytes] = []
    key = keys.demo_key(ROBOT)
    sub = listener.declare_subscriber(key, lambda s: got.append(s.payload.to_bytes()))
    segmenter, features = client("segmenter"), client("features")
    time.sleep(0.3)
    segmenter.put(key, b"from-segmenter")
    features.put(key, b"from-features")
    wait_until(lambda: b"from-features" in got, 5, "the feature service's event")
    time.sleep(0.3)
    sub.undeclare()
    assert got == [b"from-features"]
