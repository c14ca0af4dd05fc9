"""Zenoh's errors reach the user as a cause and a remedy, never as a Rust source path.

One test per path through :mod:`protocol.zenoh_errors`: nothing listening, a host that
does not resolve, a busy port, an address not of this machine, a secured router refusing
a client, a bad configuration (file, flag value, unknown key).
"""

from __future__ import annotations

import socket
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh
from conftest import free_port

from protocol import security
from protocol.errors import ApprenticeError
from protocol.session import ZenohOptions, open_session, zenoh_config
from protocol.zenoh_errors import clean, probe


def refused(options: ZenohOptions) -> str:
    """The message ``open_session(options)`` fails with (a session that opens fails the test)."""
    with pytest.raises(ApprenticeError) as caught:
        open_session(options).close()
    text = str(caught.value)
    assert ".rs:" not in text and "/root/.cargo" not in text, text
    return text


def test_a_client_with_nothing_to_connect_to_is_told_nothing_listens() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    text = refused(ZenohOptions(mode="client", connect=(endpoint,), multicast=False))
    assert text.startswith(f"nothing listens at {endpoint}")
    assert "start the router" in text
    assert "credentials" not in text and "password" not in text


def test_a_host_that_does_not_resolve_is_named() -> None:
    endpoint = "tcp/no-such-host.invalid:7447"
    text = refused(ZenohOptions(mode="client", connect=(endpoint,), multicast=False))
    assert "'no-such-host.invalid' does not resolve" in text


def test_a_busy_port_says_another_process_holds_it() -> None:
    with socket.socket() as holder:
        holder.bind(("127.0.0.1", 0))
        holder.listen()
        endpoint = f"tcp/127.0.0.1:{holder.getsockname()[1]}"
        text = refused(ZenohOptions(listen=(endpoint,), multicast=False))
    assert text.startswith(f"cannot listen on {endpoint}: another process holds that port")
    assert "--listen" in text


def test_an_address_not_of_this_machine_cannot_be_listened_on() -> None:
    endpoint = f"tcp/192.0.2.1:{free_port()}"  # TEST-NET-1: never a local address
    text = refused(ZenohOptions(listen=(endpoint,), multicast=False))
    assert "is not an address of this machine" in text


@pytest.fixture
def secured_router(tmp_path: Path) -> Iterator[tuple[str, security.Credentials]]:
    store = security.Credentials(tmp_path / "secrets")
    store.create()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    extra = {"mode": "router", **security.router_settings(store.dictionary)}
    router = open_session(ZenohOptions(listen=(endpoint,), multicast=False, extra=extra))
    yield endpoint, store
    router.close()


def test_a_secured_router_refusing_a_client_points_at_the_identity(
    secured_router: tuple[str, security.Credentials],
) -> None:
    endpoint, _ = secured_router
    bare = refused(ZenohOptions(mode="client", connect=(endpoint,), multicast=False))
    assert f"{endpoint} answered but refused this session" in bare
    assert "refuses clients without credentials" in bare
    wrong = security.ClientSecurity(user="console", password="not-the-password")
    text = refused(
        ZenohOptions(mode="client", connect=(endpoint,), multicast=False, security=wrong)
    )
    assert "check the password of bus identity 'console'" in text
    assert "nothing listens" not in text


def test_a_bad_config_file_names_the_place_not_the_source(tmp_path: Path) -> None:
    broken = tmp_path / "zenoh.json5"
    broken.write_text("{ mode: peer, connect: ")
    with pytest.raises(ApprenticeError) as caught:
        zenoh_config(ZenohOptions(config_file=broken))
    text = str(caught.value)
    assert text.startswith(f"invalid Zenoh configuration ({broken})") and ".rs:" not in text
    assert "expected array" in text


def test_a_bad_value_or_key_is_zenohs_message_alone() -> None:
    with pytest.raises(ApprenticeError) as caught:
        zenoh_config(ZenohOptions(extra={"no/such/key": 1}))
    assert str(caught.value) == "invalid Zenoh configuration (the flags): unknown key"
    with pytest.raises(ApprenticeError) as caught:
        zenoh_config(ZenohOptions(extra={"scouting/multicast/enabled": "maybe"}))
    assert ".rs:" not in str(caught.value) and "Json5Err" not in str(caught.value)


def test_clean_keeps_the_message_and_its_position() -> None:
    raw = (
        'Json5Err(Message { msg: "unknown variant `banana`, expected one of `router`, `peer`, '
        '`client`", location: Some(Location { line: 1, column: 1 }) }) at '
        "/root/.cargo/git/checkouts/zenoh-9c599d5ef3e0480e/cc83980/zenoh/src/api/config.rs:86."
    )
    assert clean(raw) == (
        "unknown variant banana, expected one of router, peer, client (line 1, column 1)"
    )


def test_probe_tells_listening_from_refused() -> None:
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        assert probe(f"tcp/127.0.0.1:{server.getsockname()[1]}") == "listening"
    assert probe(f"tcp/127.0.0.1:{free_port()}") == "refused"
    assert probe("unixsock-stream//tmp/zenoh.sock") == "unknown"


def test_zenoh_itself_still_reports_a_source_path() -> None:
    """The reason for this module: if Zenoh stops doing so, clean() is a no-op, not wrong."""
    with pytest.raises(zenoh.ZError) as caught:
        zenoh.Config().insert_json5("no/such/key", "1")
    assert clean(str(caught.value)) == "unknown key"
