"""The shared Zenoh options and the command round trip over real in-process peers."""

from __future__ import annotations

import argparse
import threading
import time
from collections.abc import Callable

import pytest
import zenoh

from protocol.errors import ApprenticeError
from protocol.messages import CommandReply, GripperCommand, decode, encode
from protocol.session import (
    JSON,
    ZenohOptions,
    add_zenoh_arguments,
    options_from_args,
    request,
    zenoh_config,
)


def parse(argv: list[str]) -> ZenohOptions:
    parser = argparse.ArgumentParser()
    add_zenoh_arguments(parser)
    return options_from_args(parser.parse_args(argv))


def test_flags_become_options() -> None:
    opts = parse(["--mode", "client", "--connect", "tcp/127.0.0.1:7447", "--no-multicast"])
    assert opts == ZenohOptions(mode="client", connect=("tcp/127.0.0.1:7447",), multicast=False)
    conf = zenoh_config(opts)
    assert '"client"' in conf.get_json("mode")
    assert "tcp/127.0.0.1:7447" in conf.get_json("connect/endpoints")
    assert conf.get_json("scouting/multicast/enabled") == "false"


def test_environment_gives_defaults(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("APPRENTICE_ZENOH_MODE", "client")
    monkeypatch.setenv("APPRENTICE_ZENOH_CONNECT", "tcp/10.0.0.1:7447, tcp/10.0.0.2:7447")
    monkeypatch.setenv("APPRENTICE_ZENOH_NO_MULTICAST", "1")
    opts = parse([])
    assert opts.mode == "client"
    assert opts.connect == ("tcp/10.0.0.1:7447", "tcp/10.0.0.2:7447")
    assert not opts.multicast


def test_bad_endpoint_and_missing_file_are_clear_errors(tmp_path: object) -> None:
    with pytest.raises(ApprenticeError, match="invalid Zenoh configuration"):
        zenoh_config(ZenohOptions(connect=("not-an-endpoint",)))
    with pytest.raises(ApprenticeError, match="does not exist"):
        zenoh_config(ZenohOptions(config_file=__import__("pathlib").Path("/nonexistent.json5")))


def test_request_reaches_a_queryable_and_times_out_without_one(
    peers: Callable[[], zenoh.Session],
) -> None:
    server, client = peers(), peers()
    seen: list[GripperCommand] = []

    def serve(query: zenoh.Query) -> None:
        command = decode(query.payload.to_bytes(), GripperCommand)  # type: ignore[union-attr]
        seen.append(command)
        query.reply(query.key_expr, encode(CommandReply(accepted=True)), encoding=JSON)

    queryable = server.declare_queryable("test/cmd", serve)
    try:
        deadline = time.monotonic() + 5
        reply = CommandReply(accepted=False)
        while time.monotonic() < deadline and not reply.accepted:
            reply = request(client, "test/cmd", GripperCommand(action="close"), timeout=1.0)
        assert reply.accepted
        assert seen and seen[-1].action == "close"
        missing = request(client, "test/nobody", GripperCommand(action="open"), timeout=0.3)
        assert not missing.accepted and "no reply" in missing.reason
    finally:
        queryable.undeclare()


def test_stop_event_is_set_by_sigterm() -> None:
    import os
    import signal

    from protocol.session import stop_event

    previous = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    try:
        event = stop_event()
        os.kill(os.getpid(), signal.SIGTERM)
        assert event.wait(2.0)
    finally:
        signal.signal(signal.SIGTERM, previous[0])
        signal.signal(signal.SIGINT, previous[1])
    assert threading.current_thread() is threading.main_thread()
