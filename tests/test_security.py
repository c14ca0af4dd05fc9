"""The secured bus: user/password for every client, the access-control list, TLS.

zenoh-python sessions enforce the same ``transport/auth/usrpwd`` and ``access_control``
settings as ``zenohd``, so every rule is checked here against a real router session
(:func:`protocol.security.router_settings`) with real services as clients, and the
whole stack under ``apprentice up --secure`` (over TCP and over TLS) at the end.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh
from conftest import free_port
from test_up_support import Proc, Teacher, boundaries, wait_until

from protocol import keys, security
from protocol.errors import ApprenticeError
from protocol.messages import StopCommand
from protocol.session import ZenohOptions, open_session, request
from services.robot.config import RobotConfig

REPO = Path(__file__).resolve().parents[1]
APPRENTICE = [sys.executable, "-m", "services.cli"]

Client = Callable[..., zenoh.Session]


@pytest.fixture
def credentials(tmp_path: Path) -> security.Credentials:
    """A fresh credentials folder."""
    store = security.Credentials(tmp_path / "secrets")
    store.create()
    return store


@pytest.fixture
def bus(credentials: security.Credentials) -> Iterator[tuple[str, Client]]:
    """A secured router on a free loopback port, and a factory of clients of it (closed after)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    extra = {"mode": "router", **security.router_settings(credentials.dictionary)}
    router = open_session(ZenohOptions(listen=(endpoint,), multicast=False, extra=extra))
    opened: list[zenoh.Session] = []

    def client(user: str | None, password: str | None = None) -> zenoh.Session:
        identity = None
        if user is not None:
            identity = credentials.client(user)
            if password is not None:
                identity = security.ClientSecurity(user=user, password=password)
        options = ZenohOptions(
            mode="client",
            connect=(endpoint,),
            multicast=False,
            security=identity,
            extra={"timestamping/enabled": True},  # advanced publishers need it
        )
        session = open_session(options)
        opened.append(session)
        return session

    yield endpoint, client
    for session in reversed(opened):
        session.close()
    router.close()


def test_the_router_settings_are_a_valid_zenoh_config(credentials: security.Credentials) -> None:
    conf = zenoh.Config()
    for path, value in security.router_settings(credentials.dictionary).items():
        conf.insert_json5(path, json.dumps(value))
    acl = json.loads(conf.get_json("access_control"))
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    assert {s["id"] for s in acl["subjects"]} == set(security.IDENTITIES)
    lines = credentials.dictionary.read_text().splitlines()
    assert [line.split(":", 1)[0] for line in lines] == list(security.IDENTITIES)
    assert credentials.folder.stat().st_mode & 0o077 == 0  # nobody else on this machine


def test_the_compose_router_enforces_the_same_rules() -> None:
    conf = zenoh.Config.from_file(str(REPO / "deploy" / "zenohd.json5"))
    expected = zenoh.Config()
    expected.insert_json5("access_control", json.dumps(security.access_control()))
    assert conf.get_json("access_control") == expected.get_json("access_control")
    dictionary = json.loads(conf.get_json("transport/auth/usrpwd/dictionary_file"))
    assert dictionary.startswith("/run/secrets/")  # mounted at run time, never in an image


def test_a_client_without_credentials_or_with_a_wrong_password_is_refused(
    bus: tuple[str, Client],
) -> None:
    _, client = bus
    with pytest.raises(ApprenticeError, match="refuses clients without credentials"):
        client(None)
    with pytest.raises(ApprenticeError, match="check the password of bus identity 'console'"):
        client("console", "not-the-password")
    assert client("console").info.zid()  # the right one gets in


def test_only_the_console_and_the_teacher_may_command(bus: tuple[str, Client]) -> None:
    from services.robot.service import run

    _, client = bus
    stop = threading.Event()
    robot = client("robot")
    thread = threading.Thread(
        target=run, args=(robot, RobotConfig(max_speed=True), stop), daemon=True
    )
    thread.start()
    try:
        key = keys.cmd_key("r1", "stop")
        console = client("console")
        wait_until(
            lambda: request(console, key, StopCommand(), timeout=2.0).accepted, 30, "the robot"
        )
        assert request(client("teacher"), key, StopCommand(), timeout=2.0).accepted
        for user in ("watcher", "segmenter", "features", "mirror"):
            reply = request(client(user), key, StopCommand(), timeout=1.0)
            assert not reply.accepted and "console and teacher identities" in reply.reason, user
        # Nor may another identity serve a command in the robot's place.
        impostor = client("watcher")
        seen: list[str] = []
        queryable = impostor.declare_queryable(
            keys.cmd_key("r1", "pause"), lambda q: seen.append("q")
        )
        time.sleep(0.3)
        request(console, keys.cmd_key("r1", "pause"), StopCommand(), timeout=1.0)
        queryable.undeclare()
        assert seen == []
    finally:
        stop.set()
        thread.join(10)
    assert not thread.is_alive()


def test_each_service_puts_only_its_own_keys(bus: tuple[str, Client]) -> None:
    _, client = bus
    listener = client("segmenter")
    got: list[bytes] = []
    key = keys.features_key("r1")
    sub = listener.declare_subscriber(key, lambda s: got.append(s.payload.to_bytes()))
    owner, watcher, robot = client("features"), client("watcher"), client("robot")
    time.sleep(0.3)
    watcher.put(key, b"from-watcher")
    robot.put(key, b"from-robot")
    owner.put(key, b"from-features")
    wait_until(lambda: b"from-features" in got, 5, "the feature service's frame")
    time.sleep(0.3)
    sub.undeclare()
    assert got == [b"from-features"]


def test_credentials_come_from_the_environment(tmp_path: Path) -> None:
    secret = tmp_path / "console.password"
    secret.write_text("s3cret\n")
    env = {security.ENV_USER: "console", security.ENV_PASSWORD_FILE: str(secret)}
    identity = security.client_from_env(env)
    assert identity == security.ClientSecurity(user="console", password="s3cret")
    assert "s3cret" not in repr(identity)
    assert security.client_from_env({}) is None
    with pytest.raises(ApprenticeError, match="no password"):
        security.client_from_env({security.ENV_USER: "console"})
    with pytest.raises(ApprenticeError, match="no such file"):
        security.client_from_env({security.ENV_USER: "x", security.ENV_PASSWORD_FILE: "/nope"})


# --- the whole stack under apprentice up --secure ----------------------------------------------


def secured_up(tmp_path: Path, *extra: str) -> tuple[Proc, str, security.Credentials]:
    """``apprentice up --secure`` on a free port; (process, endpoint it prints, credentials)."""
    port = free_port()
    out = tmp_path / "out"
    up = Proc(
        "up",
        [
            *APPRENTICE,
            *("up", "--secure", "--listen", f"tcp/127.0.0.1:{port}", "--max-speed"),
            *("--out", str(out), "--no-viewer", *extra),
        ],
        tmp_path,
    )
    up.wait_for("ready:", 90)
    line = next(line for line in up.out().splitlines() if "watch:" in line)
    endpoint = line.split("--connect ", 1)[1].split()[0]
    return up, endpoint, security.Credentials(out / "secrets")


def identity_env(store: security.Credentials, user: str, ca: Path | None = None) -> dict[str, str]:
    """This environment, joining the bus as ``user``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("APPRENTICE_")}
    env.update(security.client_env(user, store.password_file(user), ca))
    return env


def drive_and_watch(
    tmp_path: Path, endpoint: str, store: security.Credentials, ca: Path | None = None
) -> dict[str, Any]:
    """The teacher drives; ``apprentice watch`` (as the watcher) must print a boundary of it."""
    watch = Proc(
        "watch",
        [
            *APPRENTICE,
            *("watch", "--json", "--count", "1", "--mode", "client"),
            *("--connect", endpoint, "--no-multicast"),
        ],
        tmp_path,
        identity_env(store, "watcher", ca),
    )
    options = ZenohOptions(
        mode="client", connect=(endpoint,), multicast=False, security=store.client("teacher", ca)
    )
    teacher = Teacher(options)
    try:
        demo = teacher.start()
        target = teacher.drive()
        teacher.wait_parked(target, timeout=180)
        teacher.stop()  # a boundary settled only at the end is published now
        try:
            code: int | None = watch.popen.wait(90)
        except subprocess.TimeoutExpired:  # say what it printed: which event never came
            code = None
        assert code == 0, f"watch exit {code}\n{watch.out()[-3000:]}\n{watch.err()[-3000:]}"
        found = boundaries(watch.json_lines(), demo)
        assert found, watch.out()
        return found[0]
    finally:
        teacher.close()
        if watch.popen.poll() is None:
            watch.interrupt()


@pytest.mark.slow
def test_a_secured_up_serves_its_members_only(tmp_path: Path) -> None:
    up, endpoint, store = secured_up(tmp_path)
    try:
        assert "authenticated" in up.out() and "APPRENTICE_ZENOH_USER=console" in up.out()
        boundary = drive_and_watch(tmp_path, endpoint, store)
        assert boundary["robot"] == "r1" and boundary["index"] == 1
        # Without credentials the same watch is refused at connect.
        env = {k: v for k, v in os.environ.items() if not k.startswith("APPRENTICE_")}
        refused = subprocess.run(
            [*APPRENTICE, "watch", "--mode", "client", "--connect", endpoint, "--no-multicast"],
            env=env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert refused.returncode != 0 and "answered but refused this session" in refused.stderr
    finally:
        assert up.interrupt() == 0, up.err()[-3000:]


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl for the certificates")
def test_a_tls_bus_works_end_to_end(tmp_path: Path) -> None:
    tls = tmp_path / "tls"
    subprocess.run(["sh", str(REPO / "deploy" / "make-certs.sh"), str(tls)], check=True, timeout=60)
    up, endpoint, store = secured_up(tmp_path, "--tls", str(tls))
    try:
        assert endpoint.startswith("tls/127.0.0.1:")
        boundary = drive_and_watch(tmp_path, endpoint, store, tls / "ca.pem")
        assert boundary["index"] == 1
        # A client that does not trust the bus's CA is refused.
        with pytest.raises(ApprenticeError, match="answered but refused this session"):
            open_session(
                ZenohOptions(
                    mode="client",
                    connect=(endpoint,),
                    multicast=False,
                    security=store.client("watcher"),
                )
            ).close()
    finally:
        assert up.interrupt() == 0, up.err()[-3000:]


@pytest.mark.parametrize(("name", "tls"), [("zenohd.json5", False), ("zenohd-tls.json5", True)])
def test_the_compose_router_files_are_the_generated_ones(name: str, tls: bool) -> None:
    text = (REPO / "deploy" / name).read_text()
    assert text == security.router_config(tls=tls), (
        f"deploy/{name} is stale: python -m protocol.security router-config"
        + (" --tls" if tls else "")
        + f" > deploy/{name}"
    )
