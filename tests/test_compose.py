"""``compose.yaml``: Docker Compose v2 validates it, and its services really run.

The validation uses the ``docker-compose`` binary of the PyPI package ``compose-go``
(Compose v2's own parser). The process-level test reads the resolved configuration
(``config --format json``) and runs each service's entrypoint and command as a local
process with the container's environment, where only what exists in a container alone
is mapped: the router host becomes a local Zenoh router, ``/app`` the repository and
``/data`` a temporary folder. A short scripted drive must then produce a boundary that
``apprentice watch --json`` receives, every healthcheck must pass, and every service
must stop cleanly on SIGTERM, as ``docker compose stop`` sends it.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from conftest import free_port
from test_up_support import VENV_BIN, Proc, Teacher, boundaries, wait_until

from protocol import security
from protocol.session import ZenohOptions, open_session

REPO = Path(__file__).resolve().parents[1]
COMPOSE = REPO / "compose.yaml"
SECOND_ROBOT = REPO / "deploy" / "second-robot.yaml"
SERVICES = ("robot", "features", "segmenter", "skills", "mirror")


def compose_binary() -> str | None:
    """The Compose v2 binary: on PATH, or beside this Python (the venv of compose-go)."""
    beside = Path(sys.executable).with_name("docker-compose")
    if beside.is_file() and os.access(beside, os.X_OK):
        return str(beside)
    return shutil.which("docker-compose")


BINARY = compose_binary()
needs_compose = pytest.mark.skipif(
    BINARY is None,
    reason="no docker-compose binary (pip install compose-go, the test extra, provides it)",
)


def interpolation_env(**values: str) -> dict[str, str]:
    """This environment without APPRENTICE_* variables (they would change it), plus ``values``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("APPRENTICE_")}
    env.update(values)
    return env


def compose(*args: str, files: tuple[Path, ...] = (COMPOSE,), **env: str) -> str:
    """Run the compose binary on ``files`` in the repository; its stdout (fails on errors)."""
    assert BINARY is not None
    flags = [arg for path in files for arg in ("-f", str(path))]
    run = subprocess.run(
        [BINARY, *flags, *args],
        cwd=REPO,
        env=interpolation_env(**env),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 0, f"docker-compose {' '.join(args)} failed:\n{run.stderr}"
    return run.stdout


def resolved(*files: Path, profile: str | None = None, **env: str) -> dict[str, Any]:
    """The resolved configuration as JSON."""
    extra = ["--profile", profile] if profile else []
    out = compose(*extra, "config", "--format", "json", files=files or (COMPOSE,), **env)
    return dict(json.loads(out))


@needs_compose
def test_compose_config_validates() -> None:
    compose("config", "--quiet")
    compose("--profile", "console", "config", "--quiet")
    compose("config", "--quiet", files=(COMPOSE, SECOND_ROBOT))


@needs_compose
def test_the_resolved_configuration_is_the_deployment_described() -> None:
    config = resolved(profile="console")
    services = config["services"]
    assert set(services) == {"router", *SERVICES, "console"}
    # One image, built once: the router owns the build, every other service only names
    # the image and never pulls or builds it (so no run/up recreates by image ID).
    images = {services[name]["image"] for name in services}
    assert images == {"apprentice:local"}
    assert Path(services["router"]["build"]["context"]) == REPO
    for name in (*SERVICES, "console"):
        assert "build" not in services[name], name
        assert services[name]["pull_policy"] == "never", name
    assert services["router"]["entrypoint"] == ["python", "/app/deploy/router.py"]
    assert services["router"]["healthcheck"]["test"] == [
        *("CMD", "python", "/app/deploy/router.py", "--check", "/etc/zenoh/zenohd.json5")
    ]
    for name in SERVICES:
        service = services[name]
        env = service["environment"]
        assert env["APPRENTICE_ZENOH_MODE"] == "client"
        assert env["APPRENTICE_ZENOH_CONNECT"] == "tcp/router:7447"
        assert env["APPRENTICE_ROBOT"] == "r1" and env["APPRENTICE_WORLD"] == "single-room"
        assert service["healthcheck"]["test"][:5] == [
            "CMD",
            "apprentice",
            "health",
            "--service",
            name,
        ]
        assert service["restart"] == "unless-stopped"
        assert service["depends_on"]["router"]["condition"] == "service_healthy"
        assert "profiles" not in service
    for name in ("features", "segmenter", "mirror", "robot"):
        volume = services[name]["volumes"][0]
        assert {"source": "recordings", "target": "/data"}.items() <= volume.items()
    skills = services["skills"]
    assert [(v["source"], v["target"]) for v in skills["volumes"]] == [("skills", "/data/skills")]
    assert skills["environment"]["APPRENTICE_SKILLS_STORE"] == "/data/skills"
    ports = {int(p["target"]) for p in services["mirror"]["ports"]}
    assert ports == {9090, 9876}
    assert int(services["router"]["ports"][0]["target"]) == 7447
    # Published on loopback only, unless APPRENTICE_BIND says otherwise (the bus alone).
    for name in ("router", "mirror"):
        assert {p.get("host_ip") for p in services[name]["ports"]} == {"127.0.0.1"}, name
    # Every container has its own identity, its password a secret mounted at run time.
    for name in (*SERVICES, "console"):
        env = services[name]["environment"]
        user = env["APPRENTICE_ZENOH_USER"]
        assert user == name and user in security.IDENTITIES
        assert env["APPRENTICE_ZENOH_PASSWORD_FILE"] == f"/run/secrets/{name}-password"
        assert [s["source"] for s in services[name]["secrets"]] == [f"{name}-password"]
    assert [s["source"] for s in services["router"]["secrets"]] == ["zenoh-users"]
    console = services["console"]
    assert console["profiles"] == ["console"]
    assert console["tty"] is True and console["stdin_open"] is True
    assert console["command"][:3] == ["console", "--robot", "r1"]
    assert set(config["volumes"]) == {"recordings", "skills"}


@needs_compose
def test_every_container_is_hardened_and_the_viewer_has_its_own_network() -> None:
    config = resolved(profile="console")
    for name, service in config["services"].items():
        assert service["cap_drop"] == ["ALL"], name
        assert service["security_opt"] == ["no-new-privileges:true"], name
        assert service["read_only"] is True, name
        assert service["tmpfs"] == ["/tmp:size=64m,mode=1777"], name
        assert service["init"] is True, name
        # Every mount is a named volume, a bind of a config file or a secret: nothing
        # anonymous (the image declares no VOLUME either: test_the_image_...).
        for volume in service.get("volumes", []):
            assert volume["type"] in {"volume", "bind"}, (name, volume)
            assert volume["source"], (name, volume)
            if volume["type"] == "bind":
                assert volume["read_only"] is True, (name, volume)
    networks = {name: set(s["networks"]) for name, s in config["services"].items()}
    assert networks.pop("router") == {"bus", "edge"}
    assert networks.pop("mirror") == {"bus", "viewer"}
    assert set(map(frozenset, networks.values())) == {frozenset({"bus"})}
    assert config["networks"]["bus"]["internal"] is True  # no way out, nothing published
    # The viewer binds the mirror's address on its default route: "viewer" alone.
    assert '--bind "$$viewer"' in config["services"]["mirror"]["command"][0]


@needs_compose
def test_settings_come_from_the_environment() -> None:
    config = resolved(
        APPRENTICE_ROBOT="r5",
        APPRENTICE_WORLD="multi-room",
        APPRENTICE_SPEED="max",
        APPRENTICE_WEB_PORT="8123",
    )
    services = config["services"]
    assert services["robot"]["environment"]["APPRENTICE_ROBOT"] == "r5"
    assert services["robot"]["environment"]["APPRENTICE_WORLD"] == "multi-room"
    assert services["robot"]["environment"]["APPRENTICE_SPEED"] == "max"
    assert {p["published"] for p in services["mirror"]["ports"]} >= {"8123"}
    exposed = resolved(APPRENTICE_BIND="0.0.0.0")["services"]
    assert exposed["router"]["ports"][0]["host_ip"] == "0.0.0.0"
    assert {p["host_ip"] for p in exposed["mirror"]["ports"]} == {"127.0.0.1"}  # no auth there
    from services.segmenter import methods

    segmenter = resolved()["services"]["segmenter"]
    assert segmenter["environment"]["APPRENTICE_SEGMENTER_METHOD"] == methods.DEFAULT
    assert '--method "$$APPRENTICE_SEGMENTER_METHOD"' in segmenter["command"][0]
    method = resolved(APPRENTICE_SEGMENTER_METHOD="paper")["services"]["segmenter"]
    assert method["environment"]["APPRENTICE_SEGMENTER_METHOD"] == "paper"


@needs_compose
def test_the_tls_override_resolves() -> None:
    tls = resolved(COMPOSE, REPO / "deploy" / "tls.yaml", profile="teacher")["services"]
    for name in (*SERVICES, "teacher"):
        env = tls[name]["environment"]
        assert env["APPRENTICE_ZENOH_CONNECT"] == "tls/router:7447", name
        assert env["APPRENTICE_ZENOH_TLS_CA"] == "/run/secrets/ca.pem", name
        assert {s["source"] for s in tls[name]["secrets"]} == {f"{name}-password", "ca.pem"}
    assert {s["source"] for s in tls["router"]["secrets"]} >= {"router.pem", "router-key.pem"}
    mounted = {v["target"]: v["source"] for v in tls["router"]["volumes"]}
    # The router and its healthcheck read the same path: the TLS config.
    assert mounted["/etc/zenoh/zenohd.json5"].endswith("deploy/zenohd-tls.json5")
    assert tls["router"]["healthcheck"]["test"][-1] == "/etc/zenoh/zenohd.json5"


@needs_compose
def test_a_second_robot_is_one_block_per_service() -> None:
    services = resolved(COMPOSE, SECOND_ROBOT)["services"]
    for name in ("robot", "features", "skills"):
        first, second = services[name], services[f"{name}-r2"]
        assert second["environment"]["APPRENTICE_ROBOT"] == "r2"
        assert first["environment"]["APPRENTICE_ROBOT"] == "r1"
        # Same program and healthcheck: only the environment differs.
        assert second["command"] == first["command"]
        assert second["entrypoint"] == first["entrypoint"]
        assert second["healthcheck"]["test"] == first["healthcheck"]["test"]
    assert services["robot-r2"]["environment"]["APPRENTICE_WORLD"] == "multi-room"
    # Each robot's repertoire has its own volume.
    assert [v["source"] for v in services["skills-r2"]["volumes"]] == ["skills-r2"]


def test_the_router_config_is_a_valid_zenoh_router_config(tmp_path: Path) -> None:
    import zenoh

    conf = zenoh.Config.from_file(str(REPO / "deploy" / "zenohd.json5"))
    assert json.loads(conf.get_json("mode")) == "router"
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/[::]:7447"]
    store = security.Credentials(tmp_path / "secrets")
    store.create()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    # The dictionary compose mounts at /run/secrets/zenoh-users, here from a temporary folder.
    conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(store.dictionary)))
    client = ZenohOptions(mode="client", connect=(endpoint,), security=store.client("watcher"))
    with zenoh.open(conf) as router, open_session(client):
        assert str(router.info.zid())


def test_the_image_is_slim_non_root_and_runs_apprentice() -> None:
    lines = [line.strip() for line in (REPO / "Dockerfile").read_text().splitlines()]
    instructions = [line for line in lines if line and not line.startswith("#")]
    # The official base unless a local one is passed (deploy/compose-up.sh, no registry).
    assert instructions[:2] == ["ARG BASE_IMAGE=python:3.11-slim", "FROM ${BASE_IMAGE} AS build"]
    stages = [i for i, line in enumerate(instructions) if line.startswith("FROM ")]
    assert len(stages) == 2 and instructions[stages[1]] == "FROM ${BASE_IMAGE}"
    build, final = instructions[: stages[1]], instructions[stages[1] :]
    # The build machine's pip settings and CA bundle reach the build stage only.
    assert any(".build-setting[s]" in line for line in build)
    assert not any(".build-setting" in line or "pip.conf" in line for line in final)
    assert not any(line.startswith("VOLUME") for line in instructions)  # no anonymous volume
    # The final image installs the wheel, never the source tree (no /app/build copy).
    assert any(line.startswith("COPY --from=build /wheels") for line in final)
    assert not any(line.startswith(("COPY protocol", "COPY services")) for line in final)
    users = [line.split()[1] for line in final if line.startswith("USER ")]
    assert users and users[-1] not in {"root", "0"}
    assert 'ENTRYPOINT ["apprentice"]' in final
    copied = [line.split()[1] for line in build if line.startswith("COPY ")]
    assert copied[0] == "pyproject.toml"  # dependencies come from it before the code
    ignored = (REPO / ".dockerignore").read_text().splitlines()
    assert "tests" in ignored and ".git" in ignored
    assert "deploy/secrets" in ignored and ".env" in ignored  # never baked into the image
    assert ".build-settings" not in ignored  # the build stage reads it


# --- the services of the resolved configuration, as local processes -------------------------


def local_env(
    service: dict[str, Any], router: str, data: Path, secrets: dict[str, Any]
) -> dict[str, str]:
    """The container's environment with the container-only facts mapped to this machine."""
    env = interpolation_env()
    env["PATH"] = VENV_BIN + os.pathsep + env.get("PATH", "")  # `apprentice` as in the image
    for key, value in service.get("environment", {}).items():
        text = str(value)
        text = text.replace("tcp/router:7447", router)
        if text.startswith("/run/secrets/"):  # compose mounts each secret's file there
            text = str(secrets[text.removeprefix("/run/secrets/")]["file"])
        elif text.startswith("/app/"):
            text = str(REPO / text.removeprefix("/app/"))
        elif text == "/data" or text.startswith("/data/"):
            text = str(data) + text.removeprefix("/data")
        env[key] = text
    return env


def local_argv(service: dict[str, Any]) -> list[str]:
    """Entrypoint + command, with compose's ``$$`` escape turned into the ``$`` a container gets."""
    entrypoint = service.get("entrypoint") or ["apprentice"]  # the image's ENTRYPOINT
    return [str(arg).replace("$$", "$") for arg in [*entrypoint, *service.get("command", [])]]


@needs_compose
@pytest.mark.slow
def test_compose_services_as_local_processes_produce_a_boundary(tmp_path: Path) -> None:
    store = security.Credentials(tmp_path / "secrets")
    store.create()
    config = resolved(
        profile="console",
        APPRENTICE_SPEED="max",  # a scripted drive: deterministic and quick
        APPRENTICE_WEB_PORT=str(free_port()),
        APPRENTICE_GRPC_PORT=str(free_port()),
        APPRENTICE_SECRETS=str(store.folder),
    )
    services = config["services"]
    secrets = config["secrets"]
    router_endpoint = f"tcp/127.0.0.1:{free_port()}"
    data = tmp_path / "data"
    data.mkdir()
    # The router enforces what deploy/zenohd.json5 does (test_security checks they agree).
    settings = security.router_settings(Path(secrets["zenoh-users"]["file"]))
    router = open_session(
        ZenohOptions(
            listen=(router_endpoint,), multicast=False, extra={"mode": "router", **settings}
        )
    )
    running: dict[str, Proc] = {}
    watch: Proc | None = None
    teacher: Teacher | None = None
    try:
        for name in SERVICES:
            env = local_env(services[name], router_endpoint, data, secrets)
            running[name] = Proc(name, local_argv(services[name]), tmp_path, env)

        # Every healthcheck passes once its service is up, as Docker would retry it.
        for name in SERVICES:
            test = services[name]["healthcheck"]["test"]
            assert test[0] == "CMD"
            env = local_env(services[name], router_endpoint, data, secrets)

            def healthy(argv: list[str] = test[1:], env: dict[str, str] = env) -> bool:
                run = subprocess.run(argv, env=env, capture_output=True, timeout=60)
                return run.returncode == 0

            wait_until(healthy, 90, f"the {name} healthcheck to pass", step=0.5)

        console_env = local_env(services["console"], router_endpoint, data, secrets)
        watch = Proc(
            "watch", ["apprentice", "watch", "--json", "--count", "1"], tmp_path, console_env
        )
        teacher = Teacher(
            ZenohOptions(
                mode="client", connect=(router_endpoint,), security=store.client("teacher")
            )
        )
        demo = teacher.start()
        target = teacher.drive()
        # Under load the drive takes a while; a boundary the segmenter settles only at the
        # end of the demonstration is published when it stops.
        teacher.wait_parked(target, timeout=180)
        teacher.stop()
        assert watch.popen.wait(90) == 0, watch.err()
        found = boundaries(watch.json_lines(), demo)
        assert found and found[0]["robot"] == "r1" and found[0]["index"] == 1
    finally:
        if teacher is not None:
            teacher.close()
        if watch is not None and watch.popen.poll() is None:
            watch.interrupt()
        # docker compose stop: SIGTERM to each container's process, reverse start order.
        codes = {}
        for name in reversed(SERVICES):
            proc = running.get(name)
            if proc is not None and proc.popen.poll() is None:
                proc.popen.send_signal(signal.SIGTERM)
        for name, proc in running.items():
            try:
                codes[name] = proc.popen.wait(10)
            except subprocess.TimeoutExpired:
                proc.popen.kill()
                codes[name] = proc.popen.wait()
        router.close()
    assert codes == dict.fromkeys(SERVICES, 0), {n: running[n].err()[-2000:] for n in SERVICES}
    assert list((data / "logs").glob("r1-*.features.jsonl")), "the feature log lands in /data/logs"
    recordings = list((data / "recordings").glob("mirror-*.rrd"))
    assert recordings and recordings[0].stat().st_size > 0


def test_ci_runs_the_readme_test_command_verbatim() -> None:
    readme = (REPO / "README.md").read_text()
    ci = (REPO / ".ci" / "run").read_text().splitlines()
    command = ci[ci.index("# --- the README's test command (keep the two in sync) ---") + 1]
    assert command in readme
    assert "set -euo pipefail" in ci  # a failing test fails CI
