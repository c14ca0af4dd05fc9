"""The Zenoh router of compose.yaml: a router session reading a zenohd config file.

compose.yaml runs it from the project image with ``deploy/zenohd.json5`` (or
``zenohd-tls.json5``): zenoh-python loads the same configuration as ``zenohd`` (listen
endpoints, user/password dictionary, access control, TLS), so the router enforces the
same rules, and its version is the zenoh pinned in pyproject.toml, the clients' own.

    python deploy/router.py /etc/zenoh/zenohd.json5           # the router
    python deploy/router.py --check /etc/zenoh/zenohd.json5   # its healthcheck

``--check`` joins the router as a client, the way every service does: over its first
listen endpoint on this host, as the ``watcher`` identity of the dictionary it checks
clients against, with its own CA for ``tls/`` endpoints. It exits 0 once that client
session sees the router, 1 otherwise (refused, not listening, no answer in 5 s).
"""

from __future__ import annotations

import json
import signal
import sys
import threading
from pathlib import Path
from typing import Any

import zenoh

#: The identity the healthcheck joins as: the one that may only subscribe.
CHECK_USER = "watcher"
CHECK_TIMEOUT_MS = 5000


def _get(conf: zenoh.Config, key: str) -> Any:
    try:
        return json.loads(conf.get_json(key))
    except (zenoh.ZError, ValueError):
        return None


def check_config(conf: zenoh.Config) -> zenoh.Config:
    """A client configuration that reaches the router of ``conf`` on this host."""
    endpoints = _get(conf, "listen/endpoints") or []
    if not endpoints:
        raise ValueError("the configuration has no listen/endpoints")
    proto, _, address = str(endpoints[0]).partition("/")
    port = address.rsplit(":", 1)[-1]
    client = zenoh.Config()
    client.insert_json5("mode", '"client"')
    client.insert_json5("connect/endpoints", json.dumps([f"{proto}/localhost:{port}"]))
    client.insert_json5("scouting/multicast/enabled", "false")
    client.insert_json5("connect/timeout_ms", json.dumps(CHECK_TIMEOUT_MS))
    client.insert_json5("connect/exit_on_failure", "true")
    dictionary = _get(conf, "transport/auth/usrpwd/dictionary_file")
    if dictionary:
        users = dict(
            line.split(":", 1) for line in Path(dictionary).read_text().splitlines() if ":" in line
        )
        if CHECK_USER not in users:
            raise ValueError(f"{dictionary} has no {CHECK_USER!r} user")
        client.insert_json5("transport/auth/usrpwd/user", json.dumps(CHECK_USER))
        client.insert_json5("transport/auth/usrpwd/password", json.dumps(users[CHECK_USER]))
    ca = _get(conf, "transport/link/tls/root_ca_certificate")
    if proto == "tls" and ca:
        client.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(ca))
    return client


def check(path: str) -> int:
    """Exit code of the healthcheck of the router configured by ``path``."""
    try:
        client = check_config(zenoh.Config.from_file(path))
        with zenoh.open(client) as session:
            routers = list(session.info.routers_zid())
    except (zenoh.ZError, OSError, ValueError) as exc:
        print(f"router: unhealthy: {exc}", file=sys.stderr)
        return 1
    if not routers:
        print("router: unhealthy: connected, but no router answered", file=sys.stderr)
        return 1
    print(f"router {routers[0]} healthy")
    return 0


def serve(path: str) -> int:
    """Open the router described by ``path`` and keep it up until SIGTERM or SIGINT."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    zenoh.init_log_from_env_or("info")
    try:
        session = zenoh.open(zenoh.Config.from_file(path))
    except zenoh.ZError as exc:
        print(f"router: cannot start from {path}: {exc}", file=sys.stderr)
        return 1
    with session:
        print(f"router {session.info.zid()} up ({path})", flush=True)
        stop.wait()
    return 0


def main(argv: list[str]) -> int:
    """``[--check] CONFIG.json5``: run the router, or check the running one."""
    if len(argv) == 2 and argv[0] == "--check":
        return check(argv[1])
    if len(argv) == 1 and not argv[0].startswith("-"):
        return serve(argv[0])
    print("usage: python deploy/router.py [--check] CONFIG.json5", file=sys.stderr)
    return 2


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
