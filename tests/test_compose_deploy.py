"""The compose deployment's own tools: the router's healthcheck and the persisted .env.

``deploy/router.py --check`` (the router's compose healthcheck) must pass against a live
router that enforces the deployment's dictionary, over TCP and TLS, and fail when the
router is not there or does not take the dictionary's watcher. ``deploy/dotenv.py``
(called by ``deploy/compose-up.sh``) must keep TLS on across later calls until
``--no-tls``, and keep every setting that shapes the configuration.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
from pathlib import Path
from types import ModuleType

import pytest
import zenoh
from conftest import free_port

from protocol import security

REPO = Path(__file__).resolve().parents[1]


def load(name: str) -> ModuleType:
    """``deploy/NAME.py`` as a module (deploy/ is scripts, not a package)."""
    spec = importlib.util.spec_from_file_location(f"deploy_{name}", REPO / "deploy" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


router = load("router")
dotenv = load("dotenv")


def router_config(tmp_path: Path, dictionary: Path, *, tls: bool = False) -> Path:
    """deploy/zenohd[-tls].json5 on a free port, with its files in ``tmp_path``."""
    name = "zenohd-tls.json5" if tls else "zenohd.json5"
    conf = zenoh.Config.from_file(str(REPO / "deploy" / name))
    scheme = "tls" if tls else "tcp"
    conf.insert_json5("listen/endpoints", json.dumps([f"{scheme}/127.0.0.1:{free_port()}"]))
    conf.insert_json5("transport/auth/usrpwd/dictionary_file", json.dumps(str(dictionary)))
    if tls:
        certs = tmp_path / "tls"
        subprocess.run(["sh", str(REPO / "deploy" / "make-certs.sh"), str(certs)], check=True)
        for key, file in (
            ("listen_certificate", "router.pem"),
            ("listen_private_key", "router-key.pem"),
            ("root_ca_certificate", "ca.pem"),
        ):
            conf.insert_json5(f"transport/link/tls/{key}", json.dumps(str(certs / file)))
    path = tmp_path / name
    path.write_text(str(conf))
    return path


@pytest.mark.parametrize("tls", [False, True], ids=["tcp", "tls"])
def test_the_router_healthcheck_passes_only_against_its_router(tmp_path: Path, tls: bool) -> None:
    if tls and shutil.which("openssl") is None:
        pytest.skip("openssl makes the test certificates")
    store = security.Credentials(tmp_path / "secrets")
    store.create()
    path = router_config(tmp_path, store.dictionary, tls=tls)
    assert router.check(str(path)) == 1  # nobody listens yet
    with zenoh.open(zenoh.Config.from_file(str(path))):
        assert router.check(str(path)) == 0
        # A dictionary whose watcher the router does not know: refused, unhealthy.
        other = security.Credentials(tmp_path / "other")
        other.create()
        text = path.read_text().replace(str(store.dictionary), str(other.dictionary))
        forged = tmp_path / "forged.json5"
        forged.write_text(text)
        assert router.check(str(forged)) == 1


def test_the_router_healthcheck_says_what_is_wrong(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dictionary = tmp_path / "users.txt"
    dictionary.write_text("robot:x\n")
    path = router_config(tmp_path, dictionary)
    assert router.check(str(path)) == 1
    assert "has no 'watcher' user" in capsys.readouterr().err
    assert router.main(["--check"]) == 2


def write(tmp_path: Path, *extra: str) -> None:
    for name in ("compose.yaml", *extra):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("services: {}\n")


def test_tls_stays_on_in_dotenv_until_no_tls(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    write(tmp_path, "deploy/tls.yaml", "deploy/second-robot.yaml")
    env = tmp_path / ".env"
    env.write_text("# mine\nMY_SETTING=1\n")

    def run(*args: str, **environ: str) -> dict[str, str]:
        assert dotenv.main([str(env), "compose.yaml", *args], env=environ) == 0
        return dict(dotenv.parse(env.read_text()))

    assert run()["COMPOSE_FILE"] == "compose.yaml"
    assert run("-f", "deploy/tls.yaml")["COMPOSE_FILE"] == "compose.yaml:deploy/tls.yaml"
    # A later call without -f keeps TLS; another file joins it.
    assert run()["COMPOSE_FILE"] == "compose.yaml:deploy/tls.yaml"
    kept = run(
        "-f", "deploy/second-robot.yaml", APPRENTICE_ZENOH_PORT="7500", APPRENTICE_DOTENV="0"
    )
    assert kept["COMPOSE_FILE"] == "compose.yaml:deploy/tls.yaml:deploy/second-robot.yaml"
    assert kept["APPRENTICE_ZENOH_PORT"] == "7500" and "APPRENTICE_DOTENV" not in kept
    off = run("--no-tls")
    assert off["COMPOSE_FILE"] == "compose.yaml:deploy/second-robot.yaml"
    assert off["APPRENTICE_ZENOH_PORT"] == "7500"  # kept from before
    assert off["MY_SETTING"] == "1" and "# mine" in env.read_text()
    assert env.read_text().count("COMPOSE_FILE=") == 1


def test_dotenv_refuses_what_compose_could_not_read(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    write(tmp_path)
    env = tmp_path / ".env"
    assert dotenv.main([str(env), "compose.yaml", "-f", "missing.yaml"], env={}) == 1
    assert dotenv.main([str(env), "compose.yaml"], env={"APPRENTICE_X": "it's"}) == 1
    assert not env.exists()
    # A file kept from before that is gone (deploy/local-router.yaml) is dropped.
    env.write_text("COMPOSE_FILE=compose.yaml:deploy/local-router.yaml\n")
    assert dotenv.main([str(env), "compose.yaml"], env={}) == 0
    assert dotenv.parse(env.read_text())["COMPOSE_FILE"] == "compose.yaml"
