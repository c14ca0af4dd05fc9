"""``apprentice up`` takes the shared Zenoh flags that fit a router it hosts itself.

``-l/--listen`` (where its router listens), ``-e/--connect`` (other routers to join),
``-c/--config`` (a Zenoh config file to start from); a bad endpoint or a missing file is a
clear error. Its router joins another router for real over loopback.
"""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest
from conftest import free_port

from protocol.errors import ApprenticeError
from protocol.session import ZenohOptions, open_session, zenoh_config
from services.launch.up import UpConfig, build_parser, config_from_args, router_options


def up_config(argv: list[str]) -> UpConfig:
    return config_from_args(build_parser().parse_args(argv))


def test_short_and_long_zenoh_flags_reach_the_router_config(tmp_path: Path) -> None:
    file = tmp_path / "router.json5"
    file.write_text('{ "adminspace": { "enabled": false } }')
    config = up_config(
        [
            "-l",
            "tcp/127.0.0.1:7501",
            "-e",
            "tcp/127.0.0.1:7601",
            "--connect",
            "tcp/127.0.0.1:7602",
            "-c",
            str(file),
        ]
    )
    assert config.listen == "tcp/127.0.0.1:7501"
    assert config.routers == ("tcp/127.0.0.1:7601", "tcp/127.0.0.1:7602")
    conf = zenoh_config(router_options(config))
    assert json.loads(conf.get_json("mode")) == "router"  # the file cannot make it a peer
    assert json.loads(conf.get_json("connect/endpoints")) == list(config.routers)
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7501"]
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("adminspace/enabled")) is False  # from the file
    assert up_config(["--zenoh-config", str(file)]).zenoh_config == file  # the alias


def test_a_bad_connect_endpoint_or_a_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ApprenticeError, match=r"--connect '127.0.0.1:7447' is not a Zenoh"):
        up_config(["-e", "127.0.0.1:7447"])
    config = up_config(["-c", str(tmp_path / "missing.json5")])
    with pytest.raises(ApprenticeError, match="does not exist"):
        zenoh_config(router_options(config))
    with pytest.raises(SystemExit):  # up hosts the bus: no --mode
        build_parser().parse_args(["-m", "client"])


def test_ups_router_joins_another_router() -> None:
    other_port, up_port = free_port(), free_port()
    other = open_session(
        ZenohOptions(
            listen=(f"tcp/127.0.0.1:{other_port}",), multicast=False, extra={"mode": "router"}
        )
    )
    config = up_config(["-l", f"tcp/127.0.0.1:{up_port}", "-e", f"tcp/127.0.0.1:{other_port}"])
    ups = open_session(router_options(config))
    got = threading.Event()
    try:
        sub = other.declare_subscriber("apprentice/test/join", lambda _s: got.set())
        deadline = time.monotonic() + 10.0
        while not got.is_set() and time.monotonic() < deadline:
            ups.put("apprentice/test/join", b"hello")  # until the routers have met
            got.wait(0.1)
        sub.undeclare()
        assert got.is_set(), "a put through up's router never reached the other router"
    finally:
        ups.close()
        other.close()
