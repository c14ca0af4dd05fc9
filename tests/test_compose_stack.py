"""Helpers of the real compose test (tests/test_compose_docker.py): no tests here.

:class:`Stack` is one compose deployment in a copy of this clone (so ``deploy/compose-up.sh``
writes that copy's ``.env``, as in a user's clone), under its own project name and ports.
Every ``docker compose`` call after the first ``compose-up.sh`` is *plain*: no ``-f``, no
``COMPOSE_*`` and no ``APPRENTICE_*`` variable, so all it knows comes from the ``.env``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

from conftest import free_port

from protocol import security

REPO = Path(__file__).resolve().parents[1]
SERVICES = ("router", "robot", "features", "segmenter", "skills", "mirror")
#: Seconds to wait for a docker command; the first compose-up.sh builds the images.
SLOW = 1500


def docker_available() -> bool:
    """Whether a Docker engine answers here."""
    if shutil.which("docker") is None:
        return False
    run = subprocess.run(["docker", "info"], capture_output=True, timeout=60)
    return run.returncode == 0


def clean_env() -> dict[str, str]:
    """This environment without the variables that would steer compose (a plain shell)."""
    return {k: v for k, v in os.environ.items() if not k.startswith(("APPRENTICE_", "COMPOSE_"))}


def copy_clone(target: Path) -> Path:
    """The clone's files (tracked and new, not ignored) copied to ``target``: a fresh clone."""
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=REPO,
        capture_output=True,
        check=True,
    ).stdout.split(b"\0")
    for name in filter(None, (n.decode() for n in listed)):
        source = REPO / name
        if source.is_file():
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target / name)
    return target


def docker(*args: str, timeout: float = 120) -> str:
    """``docker ARGS``'s stdout (fails on an error)."""
    run = subprocess.run(["docker", *args], capture_output=True, text=True, timeout=timeout)
    assert run.returncode == 0, f"docker {' '.join(args)}: {run.stderr[-2000:]}"
    return run.stdout


class Stack:
    """One compose project in its own copy of the clone, with its own ports."""

    def __init__(self, tmp_path: Path) -> None:
        self.root = copy_clone(tmp_path / "clone")
        self.project = f"apprentice-test-{os.getpid()}"
        self.zenoh_port = free_port()
        self.web_port = free_port()
        self.secrets = security.Credentials(self.root / "deploy" / "secrets")
        #: Every volume a container of the stack was seen with (tests add them).
        self.volumes: set[str] = set()
        # What the first compose-up.sh is given; it keeps all of it in .env.
        self.settings = dict(
            COMPOSE_PROJECT_NAME=self.project,
            APPRENTICE_ZENOH_PORT=str(self.zenoh_port),
            APPRENTICE_WEB_PORT=str(self.web_port),
            APPRENTICE_GRPC_PORT=str(free_port()),
            APPRENTICE_SPEED="max",  # scripted drives: quick and deterministic
        )

    def up(self, *args: str, first: bool = False) -> str:
        """``deploy/compose-up.sh ARGS`` (the first time with the settings); its output."""
        env = dict(clean_env(), **(self.settings if first else {}))
        run = subprocess.run(
            ["sh", "deploy/compose-up.sh", *args],
            cwd=self.root,
            env=env,
            capture_output=True,
            text=True,
            timeout=SLOW,
        )
        assert run.returncode == 0, (
            f"compose-up failed:\n{run.stdout[-4000:]}\n{run.stderr[-4000:]}"
        )
        return run.stdout

    def compose(self, *args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
        """A plain ``docker compose ARGS`` in the clone: everything else comes from .env."""
        return subprocess.run(
            ["docker", "compose", *args],
            cwd=self.root,
            env=clean_env(),
            capture_output=True,
            text=True,
            timeout=timeout,
        )

    def dotenv(self) -> str:
        """The clone's .env, as compose-up.sh left it."""
        return (self.root / ".env").read_text()

    def ps(self) -> dict[str, dict[str, Any]]:
        """``docker compose ps``: one row per running service."""
        run = self.compose("ps", "--format", "json")
        assert run.returncode == 0, run.stderr
        text = run.stdout.strip()
        rows = (
            json.loads(text) if text.startswith("[") else [json.loads(x) for x in text.splitlines()]
        )
        return {row["Service"]: row for row in rows}

    def containers(self) -> dict[str, dict[str, Any]]:
        """``docker inspect`` of every container of the project, by service."""
        label = f"label=com.docker.compose.project={self.project}"
        ids = docker("ps", "-aq", "--filter", label).split()
        found = json.loads(docker("inspect", *ids)) if ids else []
        return {c["Config"]["Labels"]["com.docker.compose.service"]: c for c in found}

    def identities(self) -> dict[str, tuple[str, str]]:
        """Each service's container id and start time: changed if recreated or restarted."""
        return {s: (c["Id"], c["State"]["StartedAt"]) for s, c in self.containers().items()}

    def left_behind(self) -> dict[str, list[str]]:
        """Containers, networks and volumes still labelled with this project."""
        label = f"label=com.docker.compose.project={self.project}"
        return {
            "containers": docker("ps", "-aq", "--filter", label).split(),
            "networks": docker("network", "ls", "-q", "--filter", label).split(),
            "volumes": docker("volume", "ls", "-q", "--filter", label).split(),
        }

    def tls_ca(self) -> Path:
        """The CA compose-up.sh made for deploy/tls.yaml."""
        return self.root / "deploy" / "secrets" / "tls" / "ca.pem"

    def host_env(self, user: str, tls: bool = False) -> dict[str, str]:
        """The host's environment joining this stack's bus as ``user``."""
        ca = self.tls_ca() if tls else None
        return dict(clean_env(), **security.client_env(user, self.secrets.password_file(user), ca))

    def endpoint(self, tls: bool = False) -> str:
        """The bus as the host reaches it (the router's published port, loopback)."""
        return f"{'tls' if tls else 'tcp'}/127.0.0.1:{self.zenoh_port}"
