"""``apprentice health``: 0 when the service's liveliness token is on the bus, 1 when not.

Over real Zenoh: in-process peers declare the tokens, the check runs in-process
(``main``) or as the CLI a container healthcheck runs, configured by environment only.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
import zenoh
from conftest import free_port

from protocol import keys
from protocol.errors import ApprenticeError
from protocol.session import ZenohOptions, open_session
from services import health

REPO = Path(__file__).resolve().parents[1]


def check(endpoint: str, *args: str) -> int:
    """``apprentice health`` in-process against the bus at ``endpoint``."""
    return health.main([*args, "--connect", endpoint, "--no-multicast"])


def test_alive_service_passes_and_says_so(
    peers: Callable[[], zenoh.Session], zenoh_endpoint: str, capsys: pytest.CaptureFixture[str]
) -> None:
    server = peers()
    token = server.liveliness().declare_token(keys.alive_key("r1", "robot"))
    try:
        assert check(zenoh_endpoint, "--service", "robot", "--timeout", "10") == 0
    finally:
        token.undeclare()
    assert "robot service of robot r1 is alive" in capsys.readouterr().out


def test_missing_service_fails_naming_the_key(
    peers: Callable[[], zenoh.Session], zenoh_endpoint: str, capsys: pytest.CaptureFixture[str]
) -> None:
    server = peers()
    # Another robot's segmenter and this robot's robot do not make r1's segmenter alive.
    tokens = [
        server.liveliness().declare_token(keys.alive_key("r2", "segmenter")),
        server.liveliness().declare_token(keys.alive_key("r1", "robot")),
    ]
    try:
        code = check(zenoh_endpoint, "--service", "segmenter", "--timeout", "1")
    finally:
        for token in tokens:
            token.undeclare()
    assert code == 1
    err = capsys.readouterr().err
    assert "segmenter service of robot r1 is not alive" in err
    assert keys.alive_key("r1", "segmenter") in err


def test_a_token_that_appears_within_the_timeout_passes(
    peers: Callable[[], zenoh.Session], zenoh_endpoint: str
) -> None:
    server = peers()
    declared: list[zenoh.LivelinessToken] = []
    timer = threading.Timer(
        1.0,
        lambda: declared.append(server.liveliness().declare_token(keys.alive_key("r1", "mirror"))),
    )
    timer.start()
    try:
        started = time.monotonic()
        assert check(zenoh_endpoint, "--service", "mirror", "--timeout", "15") == 0
        assert time.monotonic() - started >= 0.9  # it waited for the token, not before
    finally:
        timer.join()
        for token in declared:
            token.undeclare()


def test_any_robot_matches_per_robot_and_wildcard_tokens(
    peers: Callable[[], zenoh.Session], zenoh_endpoint: str
) -> None:
    server = peers()
    tokens = [
        server.liveliness().declare_token(keys.alive_key("r2", "segmenter")),  # one per robot
        server.liveliness().declare_token(keys.alive_key("*", "mirror")),  # a mirror of all
    ]
    try:
        assert check(zenoh_endpoint, "--service", "segmenter", "--robot", "*") == 0
        assert check(zenoh_endpoint, "--service", "mirror", "--robot", "*") == 0
    finally:
        for token in tokens:
            token.undeclare()


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(SystemExit):
        health.build_parser().parse_args(["--service", "toaster"])
    with pytest.raises(ApprenticeError, match="invalid robot id"):
        health.HealthConfig(service="robot", robot="R 1")
    with pytest.raises(ApprenticeError, match="--timeout"):
        health.HealthConfig(service="robot", timeout=0)


def test_cli_with_only_the_container_environment(tmp_path: Path) -> None:
    """As a compose healthcheck runs it: client mode through a router, robot from the env."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = open_session(
        ZenohOptions(listen=(endpoint,), multicast=False, extra={"mode": "router"})
    )
    service = open_session(ZenohOptions(mode="client", connect=(endpoint,)))
    token = service.liveliness().declare_token(keys.alive_key("r2", "features"))
    env = dict(
        os.environ,
        APPRENTICE_ZENOH_MODE="client",
        APPRENTICE_ZENOH_CONNECT=endpoint,
        APPRENTICE_ZENOH_NO_MULTICAST="1",
        APPRENTICE_ZENOH_CONFIG=str(REPO / "deploy" / "zenoh-client.json5"),
        APPRENTICE_ROBOT="r2",
    )
    argv = [sys.executable, "-m", "services.cli", "health", "--service"]
    try:
        alive = subprocess.run(
            [*argv, "features", "--timeout", "20"], env=env, capture_output=True, text=True
        )
        missing = subprocess.run(
            [*argv, "robot", "--timeout", "1"], env=env, capture_output=True, text=True
        )
    finally:
        token.undeclare()
        service.close()
        router.close()
    assert alive.returncode == 0, alive.stderr
    assert missing.returncode == 1 and "robot service of robot r2 is not alive" in missing.stderr


def test_an_unreachable_router_fails_within_the_timeout() -> None:
    """The deployment's client config retries the router forever; the check must not."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    env = dict(
        os.environ,
        APPRENTICE_ZENOH_MODE="client",
        APPRENTICE_ZENOH_CONNECT=endpoint,  # nobody listens there
        APPRENTICE_ZENOH_CONFIG=str(REPO / "deploy" / "zenoh-client.json5"),
    )
    argv = [sys.executable, "-m", "services.cli", "health", "--service", "robot"]
    run = subprocess.run(
        [*argv, "--timeout", "1"], env=env, capture_output=True, text=True, timeout=30
    )
    assert run.returncode == 1
    assert f"nothing listens at {endpoint}" in run.stderr and ".rs:" not in run.stderr
    assert "credentials" not in run.stderr  # nobody there is not a password problem
