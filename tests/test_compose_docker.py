"""``docker compose`` for real, as a user runs it from a fresh clone.

Runs wherever a Docker engine answers (``.ci/run`` provides one); skipped otherwise. In a
copy of this clone (tests/test_compose_stack.py), under its own project name and ports:

1. ``deploy/compose-up.sh`` brings the stack up: every service, the router and the skills
   service included, ``(healthy)``, all from one image (one build), every container
   hardened (no capabilities, no privilege gain, read-only root, non-root user) with
   named volumes only.
2. The README's ``docker compose run --rm teacher`` gives boundaries that ``apprentice
   watch`` on the host receives, with the skills service's labels, and it
   recreates and restarts nothing; neither does a plain ``docker compose up``.
3. The viewer answers on the host's loopback and nowhere in the compose network.
4. ``deploy/compose-up.sh -f deploy/tls.yaml``: TLS, and it stays on for the plain
   commands after it (teacher, up): every container on ``tls/``, the host's ``tcp/``
   refused, the host's TLS watch served; again nothing recreated by a ``run``.
5. ``docker compose down --volumes`` leaves no container, network or volume (labelled or
   anonymous): only the image.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from test_compose_stack import SERVICES, Stack, docker, docker_available
from test_up_support import Proc, boundaries, wait_until

pytestmark = [
    pytest.mark.slow,
    # A first run builds the base and project images: minutes, not the suite's 300 s.
    pytest.mark.timeout(2400),
    pytest.mark.skipif(not docker_available(), reason="no Docker engine (.ci/run starts one)"),
]

#: Its own tag: another build (another clone's test) cannot retag it under the stack.
IMAGE = f"apprentice:test-{os.getpid()}"
#: Inside the compose network: the viewer's ports on the mirror (refused) and the router.
PROBE = """
import json, socket, sys
out = {}
for host, port in (("mirror", int(sys.argv[1])), ("mirror", int(sys.argv[2])), ("router", 7447)):
    try:
        socket.create_connection((host, port), timeout=5).close()
        out[f"{host}:{port}"] = "open"
    except OSError as exc:
        out[f"{host}:{port}"] = type(exc).__name__
print(json.dumps(out))
"""


def assert_healthy(stack: Stack) -> None:
    rows = stack.ps()
    state = {name: (rows[name]["State"], rows[name].get("Health", "")) for name in rows}
    assert state == dict.fromkeys(SERVICES, ("running", "healthy")), state


def assert_hardened(stack: Stack) -> None:
    containers = stack.containers()
    assert set(containers) == set(SERVICES)
    # One image for all: built once.
    assert len({c["Image"] for c in containers.values()}) == 1
    named = {f"{stack.project}_recordings", f"{stack.project}_skills"}
    for name, c in containers.items():
        host = c["HostConfig"]
        assert host["CapDrop"] == ["ALL"], name
        assert "no-new-privileges:true" in host["SecurityOpt"], name
        assert host["ReadonlyRootfs"] is True, name
        assert set(host["Tmpfs"]) == {"/tmp"}, name
        assert host["Privileged"] is False, name
        assert c["Config"]["User"] == "apprentice", name
        for mount in c["Mounts"]:
            if mount["Type"] == "volume":  # named, never anonymous
                stack.volumes.add(mount["Name"])
                assert mount["Name"] in named, (name, mount)
            else:
                assert mount["Type"] == "bind" and mount["RW"] is False, (name, mount)
    skills = {m["Destination"]: m["Name"] for m in containers["skills"]["Mounts"] if m.get("Name")}
    assert skills == {"/data/skills": f"{stack.project}_skills"}


def assert_image_clean(stack: Stack) -> None:
    """Nothing of the build machine in the image: no pip settings, its base's CA bundle."""
    base = dict(line.split("=", 1) for line in stack.dotenv().splitlines() if "=" in line)
    base_image = base["APPRENTICE_BASE_IMAGE"].strip("'")
    script = (
        "ls -d /etc/pip.conf /tmp/build /app/build /app/protocol 2>/dev/null; pip config list;"
        " sha256sum /etc/ssl/certs/ca-certificates.crt"
    )
    image = stack.containers()["robot"]["Image"]
    out = docker("run", "--rm", "--entrypoint", "sh", image, "-c", script)
    lines = out.splitlines()
    assert not [line for line in lines if line.startswith("/")], out  # none of those paths
    pip = lines[:-1]  # pip config list: only the image's own PIP_* settings
    assert not [line for line in pip if "index" in line and "no-index" not in line], out
    assert not [line for line in pip if "find-links" in line or "cert" in line], out
    bundle = "sha256sum /etc/ssl/certs/ca-certificates.crt"
    original = docker("run", "--rm", "--entrypoint", "sh", base_image, "-c", bundle)
    assert lines[-1] == original.strip(), "the image's CA bundle is not its base's"


def host_watch(stack: Stack, tmp_path: Path, name: str, tls: bool = False) -> Proc:
    argv = [sys.executable, "-m", "services.cli", "watch", "--json", "--mode", "client"]
    argv += ["--connect", stack.endpoint(tls), "--no-multicast"]
    return Proc(name, argv, tmp_path, stack.host_env("watcher", tls))


def teach(stack: Stack, tmp_path: Path, tls: bool = False) -> str:
    """The README's teacher, plain; its boundaries at the host's watch, its labels too."""
    before = stack.identities()
    watch = host_watch(stack, tmp_path, f"watch-{'tls' if tls else 'tcp'}", tls)
    try:
        teacher = stack.compose("run", "--rm", "teacher")
        assert teacher.returncode == 0, teacher.stdout[-3000:] + teacher.stderr[-3000:]
        taught = [json.loads(line) for line in teacher.stdout.splitlines() if line.startswith("{")]
        assert taught and taught[0]["type"] == "boundary"
        demo = str(taught[0]["demo"])
        found = wait_until(lambda: boundaries(watch.json_lines(), demo), 60, "the host's watch")
        assert [b["index"] for b in found] == [b["index"] for b in taught]

        # The skills service labels each closed segment, and the host's watch prints each:
        # one per boundary, and the last after the summary (the segment the end closed).
        def labels() -> set[int]:
            events = watch.json_lines()
            return {
                int(e["index"])
                for e in events
                if e.get("type") == "segment-label" and e.get("demo") == demo
            }

        wanted = set(range(1, len(taught) + 2))
        wait_until(lambda: labels() >= wanted, 60, "the labels at the host's watch")
        assert labels() == wanted
    finally:
        watch.interrupt()
    assert stack.identities() == before, "docker compose run --rm teacher recreated a container"
    return demo


def assert_viewer_only_on_loopback(stack: Stack) -> None:
    ports = stack.settings["APPRENTICE_WEB_PORT"], stack.settings["APPRENTICE_GRPC_PORT"]
    with urllib.request.urlopen(f"http://127.0.0.1:{ports[0]}/", timeout=30) as page:
        assert page.status == 200
    probe = stack.compose(
        *("run", "--rm", "--no-deps", "--entrypoint", "python", "teacher", "-c", PROBE, *ports)
    )
    assert probe.returncode == 0, probe.stderr[-2000:]
    seen = json.loads(probe.stdout.strip().splitlines()[-1])
    assert seen == {
        f"mirror:{ports[0]}": "ConnectionRefusedError",
        f"mirror:{ports[1]}": "ConnectionRefusedError",
        "router:7447": "open",  # the network itself works: only the viewer is closed
    }, seen


def assert_tls_everywhere(stack: Stack) -> None:
    assert "COMPOSE_FILE='compose.yaml:deploy/tls.yaml'" in stack.dotenv()
    for name, c in stack.containers().items():
        env = dict(e.split("=", 1) for e in c["Config"]["Env"])
        if name == "router":
            config = {m["Destination"]: m["Source"] for m in c["Mounts"]}
            assert config["/etc/zenoh/zenohd.json5"].endswith("deploy/zenohd-tls.json5")
        else:
            assert env["APPRENTICE_ZENOH_CONNECT"] == "tls/router:7447", name
    for tls, code in ((False, 1), (True, 0)):  # the host: tcp/ refused, tls/ served
        argv = [sys.executable, "-m", "services.cli", "health", "--service", "robot"]
        argv += ["--mode", "client", "--connect", stack.endpoint(tls), "--no-multicast"]
        run = subprocess.run(
            argv, env=stack.host_env("watcher", tls), capture_output=True, timeout=60
        )
        assert run.returncode == code, (tls, run.stderr[-2000:])


def test_compose_from_a_fresh_clone(tmp_path: Path) -> None:
    stack = Stack(tmp_path)
    stack.settings["APPRENTICE_IMAGE"] = IMAGE
    timings = {}
    try:
        started = time.monotonic()
        stack.up(first=True)
        timings["up"] = time.monotonic() - started
        assert "COMPOSE_FILE='compose.yaml'" in stack.dotenv()
        assert_healthy(stack)
        assert_hardened(stack)
        assert_image_clean(stack)
        started = time.monotonic()
        first = teach(stack, tmp_path)
        timings["teacher"] = time.monotonic() - started
        assert_viewer_only_on_loopback(stack)
        before = stack.identities()
        up = stack.compose("up", "--detach", "--wait")
        assert up.returncode == 0, up.stderr[-3000:]
        assert stack.identities() == before, "a plain docker compose up recreated a container"

        started = time.monotonic()
        stack.up("-f", "deploy/tls.yaml")  # the settings come from .env now
        timings["tls up"] = time.monotonic() - started
        assert_tls_everywhere(stack)
        assert_healthy(stack)
        assert teach(stack, tmp_path, tls=True) != first
        before = stack.identities()
        up = stack.compose("up", "--detach", "--wait")
        assert up.returncode == 0, up.stderr[-3000:]
        assert stack.identities() == before, "a plain docker compose up left TLS"
        assert_tls_everywhere(stack)
        assert_hardened(stack)
    finally:
        down = stack.compose("down", "--volumes", "--remove-orphans")
        left = stack.left_behind()
        volumes = set(docker("volume", "ls", "-q").split())
        image = subprocess.run(["docker", "image", "rm", IMAGE], capture_output=True, text=True)
        print(f"compose test timings (s): {timings}", file=sys.stderr)
    assert down.returncode == 0, down.stderr
    assert left == {"containers": [], "networks": [], "volumes": []}
    # Nor any other volume a container of the stack had (none anonymous, checked above).
    assert stack.volumes and not stack.volumes & volumes
    # Only the image stayed (removed now: its layers stay in the build cache).
    assert image.returncode == 0, image.stderr
