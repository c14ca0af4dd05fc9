"""``apprentice up``: its options, and the whole local deployment driven end to end.

The end-to-end test runs ``apprentice up`` as a subprocess, watches it with
``apprentice watch --json`` in another, drives a short demonstration from a test peer,
kills the segmenter child in the middle of it, and checks that up restarts it, that the
demonstration's boundaries are complete (equal to ``apprentice segment`` on the feature
service's log), and that Ctrl-C leaves no process behind.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import psutil
import pytest
from conftest import free_port
from test_up_support import (
    Proc,
    Teacher,
    boundaries,
    essentials,
    gone,
    kill_all,
    summary,
    wait_until,
)

from protocol.errors import ApprenticeError
from protocol.session import ZenohOptions
from services.launch.up import UpConfig, banner, build_parser

APPRENTICE = [sys.executable, "-m", "services.cli"]


def test_defaults_listen_on_loopback_and_connect_the_services_there() -> None:
    config = UpConfig()
    assert config.listen == "tcp/127.0.0.1:7447"
    assert config.connect == "tcp/127.0.0.1:7447"
    argv = config.service_argv("segmenter", 0)
    assert argv[0] == "segmenter"
    assert argv[argv.index("--connect") + 1] == "tcp/127.0.0.1:7447"
    assert "--no-multicast" in argv and argv[argv.index("--mode") + 1] == "client"


def test_a_wildcard_listen_is_joined_on_loopback_secured_and_keeps_the_viewer_local() -> None:
    config = UpConfig(listen="tcp/0.0.0.0:7600", out=Path("/x"))
    assert config.connect == "tcp/127.0.0.1:7600"
    assert config.secured  # the bus leaves loopback: authentication and ACL by default
    assert config.bind == "127.0.0.1"  # the viewer has no authentication of its own
    mirror = config.service_argv("mirror", 0)
    assert mirror[mirror.index("--bind") + 1] == "127.0.0.1"
    text = banner(config, None)
    assert "tcp/127.0.0.1:7600" in text and "authenticated" in text
    assert (
        "APPRENTICE_ZENOH_USER=console APPRENTICE_ZENOH_PASSWORD_FILE=/x/secrets/console.password"
        in text
    )
    assert "APPRENTICE_ZENOH_USER=watcher" in text
    assert "viewer:   http://127.0.0.1:9090/?url=rerun%2Bhttp://127.0.0.1:9876/proxy" in text
    # An explicit choice wins either way.
    opened = UpConfig(listen="tcp/0.0.0.0:7600", secure=False)
    assert not opened.secured and opened.bind == "0.0.0.0"
    assert "APPRENTICE_ZENOH_USER" not in banner(opened, None)
    assert UpConfig(secure=True).secured and not UpConfig().secured  # loopback: zero-config
    assert UpConfig(listen="tcp/0.0.0.0:7600", viewer_bind="0.0.0.0").bind == "0.0.0.0"


def test_children_get_their_own_identity_and_nothing_of_ours() -> None:
    from services.launch.up import child_env

    secured = UpConfig(secure=True, out=Path("/x"))
    env = child_env(secured, "segmenter")
    assert env["APPRENTICE_ZENOH_USER"] == "segmenter"
    assert env["APPRENTICE_ZENOH_PASSWORD_FILE"] == "/x/secrets/segmenter.password"
    assert env["APPRENTICE_ZENOH_CONNECT"] is None and env["APPRENTICE_ZENOH_CONFIG"] is None
    opened = child_env(UpConfig(), "robot")
    assert opened["APPRENTICE_ZENOH_USER"] is None and opened["APPRENTICE_ZENOH_PASSWORD"] is None


def test_tls_listens_on_tls_and_needs_its_files(tmp_path: Path) -> None:
    config = UpConfig(listen="tcp/0.0.0.0:7600", tls=tmp_path)
    assert config.endpoint == "tls/0.0.0.0:7600" and config.connect == "tls/127.0.0.1:7600"
    with pytest.raises(ApprenticeError, match=r"make-certs\.sh"):
        _ = config.tls_files
    with pytest.raises(ApprenticeError, match="needs --tls"):
        UpConfig(listen="tls/127.0.0.1:7600")


def test_the_segmentation_flags_reach_the_segmenter() -> None:
    from services.launch.up import config_from_args
    from services.segmenter.params import params_from_args

    def segmenter(*flags: str) -> list[str]:
        return config_from_args(build_parser().parse_args(list(flags))).service_argv("segmenter", 0)

    argv = segmenter("--method", "paper", "--window", "7")
    assert argv[argv.index("--method") + 1] == "paper"
    assert argv[argv.index("--window") + 1] == "7"
    # The child parses them back into exactly the parameters asked for.
    from services.segmenter.cli import build_parser as segmenter_parser

    child = segmenter_parser().parse_args(argv[1:])
    asked = segmenter_parser().parse_args(["--method", "paper", "--window", "7"])
    assert params_from_args(child) == params_from_args(asked)
    default = segmenter()
    from services.segmenter import methods

    assert default[default.index("--method") + 1] == methods.DEFAULT  # the robust default


def test_service_arguments_follow_the_options() -> None:
    config = UpConfig(world="multi-room", robot="r7", max_speed=True, seed=3, out=Path("/x"))
    robot = config.service_argv("robot", 0)
    assert robot[:1] == ["robot"] and "--max-speed" in robot and "--speed" not in robot
    assert robot[robot.index("--world") + 1] == "multi-room"
    assert robot[robot.index("--robot") + 1] == "r7"
    assert robot[robot.index("--seed") + 1] == "3"
    features = config.service_argv("features", 0)
    assert features[features.index("--log-dir") + 1] == "/x/logs"
    # Each start of the mirror records to a new file, so a restart keeps the last recording.
    first, second = config.service_argv("mirror", 0), config.service_argv("mirror", 1)
    assert first[first.index("--save") + 1] != second[second.index("--save") + 1]
    assert "--serve" not in UpConfig(serve=False).service_argv("mirror", 0)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"listen": "127.0.0.1:7447"}, "--listen expects an endpoint"),
        ({"listen": "tcp/127.0.0.1:0"}, "fixed port"),
        ({"robot": "R 1"}, "invalid robot id"),
        ({"max_restarts": -1}, "--max-restarts"),
        ({"web_port": 70000}, "--web-port"),
        ({"speed": 0.0}, "--speed"),
    ],
)
def test_bad_options_are_refused_saying_what_was_expected(
    change: dict[str, object], message: str
) -> None:
    with pytest.raises(ApprenticeError, match=message):
        UpConfig(**change)  # type: ignore[arg-type]


def test_an_unknown_world_is_refused_listing_the_worlds() -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--world", "moon"])
    run = subprocess.run(
        [*APPRENTICE, "up", "--world", "moon"], capture_output=True, text=True, timeout=60
    )
    assert run.returncode == 2
    assert "single-room" in run.stderr and "moon" in run.stderr


@pytest.mark.slow
def test_up_watch_drive_kill_the_segmenter_and_ctrl_c(tmp_path: Path) -> None:
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    up = Proc(
        "up",
        [
            *APPRENTICE,
            "up",
            "--listen",
            endpoint,
            "--max-speed",
            "--out",
            str(tmp_path / "out"),
            "--web-port",
            str(free_port()),
            "--grpc-port",
            str(free_port()),
            "--grace",
            "5",
        ],
        tmp_path,
    )
    children: list[psutil.Process] = []
    watch: Proc | None = None
    teacher: Teacher | None = None
    try:
        up.wait_for("ready:", 90)
        text = up.out()
        assert f"apprentice watch --robot r1 --connect {endpoint} --no-multicast" in text
        assert f"apprentice console --robot r1 --connect {endpoint}" in text
        assert "viewer:   http://" in text
        children = up.descendants()
        names = {" ".join(p.cmdline()) for p in children}
        for service in ("robot", "features", "segmenter", "mirror"):
            assert any(f"services.cli {service} " in n for n in names), (service, names)

        watch = Proc(
            "watch",
            [*APPRENTICE, "watch", "--json", "--connect", endpoint, "--no-multicast"],
            tmp_path,
        )
        teacher = Teacher(ZenohOptions(mode="peer", connect=(endpoint,), multicast=False))
        demo = teacher.start()
        target = teacher.drive()

        # Kill the segmenter as soon as it has published a boundary of this demonstration.
        wait_until(lambda: boundaries(watch.json_lines(), demo), 60, "a first boundary")
        segmenter = next(
            p for p in up.descendants() if "services.cli segmenter" in " ".join(p.cmdline())
        )
        segmenter.send_signal(signal.SIGKILL)
        up.wait_for("segmenter was killed by SIGKILL; restarting it", 30, stream="err")
        wait_until(
            lambda: any(
                "services.cli segmenter" in " ".join(p.cmdline()) and p.pid != segmenter.pid
                for p in up.descendants()
            ),
            30,
            "a new segmenter process",
        )
        up.wait_for("every service is alive again", 60, stream="err")

        teacher.wait_parked(target)
        teacher.stop()
        found = wait_until(lambda: summary(watch.json_lines(), demo), 60, "the demo summary")
        ended = next(
            e for e in watch.json_lines() if e["type"] == "demo-ended" and e["demo"] == demo
        )

        # Complete: the summary after the restart equals the offline segmentation of the log.
        offline = subprocess.run(
            [*APPRENTICE, "segment", "--json", ended["log"]],
            capture_output=True,
            text=True,
            timeout=60,
            check=True,
        )
        expected = json.loads(offline.stdout)
        assert expected["boundaries"], "the drive should produce at least one boundary"
        assert [essentials(b) for b in found["boundaries"]] == [
            essentials(b) for b in expected["boundaries"]
        ]
        live = boundaries(watch.json_lines(), demo)
        assert [essentials(b) for b in live] == [essentials(b) for b in expected["boundaries"]]
    finally:
        if teacher is not None:
            teacher.close()
        if watch is not None:
            watch.interrupt()
        children = children + [p for p in up.descendants() if p not in children]
        code = up.interrupt(timeout=30)
        try:
            wait_until(lambda: gone(children), 10, "every child of up to exit")
        finally:
            kill_all(children)
    assert code == 0, up.err()[-3000:]
    assert "every service stopped" in up.err()
