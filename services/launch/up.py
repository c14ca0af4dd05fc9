"""``apprentice up``: robot, features, segmenter, mirror and skills on this machine, supervised.

``up`` hosts the bus: its own Zenoh session is a router listening on ``--listen``, and
every service is a child process (``python -m services.cli <service>``) connecting to it
as a client, multicast off: the topology of ``compose.yaml`` (router + clients) on one
machine. Restarting a service never takes the bus down, a restarted service's history
queries reach every publisher through the router at once (in a mesh of peers they could
miss one not connected yet), and other shells (``apprentice console``, ``apprentice
watch``) join by connecting to the same endpoint.
It says "ready" once every service's liveliness token is on the bus, restarts a child
that dies (``--max-restarts``, with doubling backoff), and on Ctrl-C or SIGTERM stops
them all: SIGTERM, then SIGKILL after ``--grace`` seconds (see :mod:`services.launch.supervisor`).
"""

from __future__ import annotations

import logging
import queue
import sys
import threading
import time
from collections.abc import Callable, Sequence

import zenoh

from protocol import keys, security
from protocol.bus import Presence, service_name
from protocol.errors import ApprenticeError
from protocol.session import ENV_PREFIX, ZenohOptions, open_session, stop_event
from services.features import recovery
from services.launch import launcher
from services.launch.supervisor import ChildSpec, RestartPolicy, Supervisor
from services.launch.up_config import UpConfig
from services.launch.up_flags import build_parser, config_from_args
from services.logs import setup_logging
from services.mirror.viewers import check_viewer_ports
from services.segmenter import shards
from services.segmenter.params import params_from_args

log = logging.getLogger("apprentice.up")

#: The services ``up`` runs, in start order (the robot first: the others ask it for its map).
SERVICES = launcher.SERVICES

_VIEWER_LINE = "Rerun web viewer: "


class _Output:
    """Children's lines to stderr, prefixed with the service name; notes the viewer URL."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.viewer_url: str | None = None

    def __call__(self, name: str, line: str) -> None:
        if _VIEWER_LINE in line:
            self.viewer_url = line.split(_VIEWER_LINE, 1)[1].strip()
        with self._lock:
            sys.stderr.write(f"{name:>9} | {line}\n")
            sys.stderr.flush()


def banner(config: UpConfig, viewer_url: str | None) -> str:
    """What ``up`` prints when every service is alive: where to connect from elsewhere."""
    join = f"--robot {config.robot} --connect {config.connect} --no-multicast"
    secured = ", authenticated" if config.secured else ""
    lines = [
        f"apprentice up: ready: {', '.join(config.services)} of robot {config.robot} are alive "
        f"(world {config.world}, bus {config.endpoint}{secured})",
        f"  console:  {config.join_env('console')}apprentice console {join}",
        f"  watch:    {config.join_env('watcher')}apprentice watch {join}",
    ]
    if config.serve:
        lines.append(f"  viewer:   {viewer_url or config.viewer_url}")
    lines += [
        f"  logs:     {config.out / 'logs'} (feature logs), "
        f"{config.out / 'recordings'} (Rerun recordings)"
        + (f", {config.out / 'skills'} (behaviors)" if config.skills else ""),
        "Ctrl-C stops everything.",
    ]
    return "\n".join(lines)


def _service_command(config: UpConfig, service: str) -> Callable[[int], list[str]]:
    """The argv factory of one service: this Python running ``services.cli``."""

    def argv(start: int) -> list[str]:
        return launcher.command(config.service_argv(service, start))

    return argv


def _shard_command(config: UpConfig, n: int) -> Callable[[int], list[str]]:
    """The argv factory of shard ``n`` of the segmenter (``--segmenters``)."""

    def argv(start: int) -> list[str]:
        segmenter = config.service_argv("segmenter", start)
        return launcher.command(shards.shard_argv(segmenter, f"{config.robot}-{n}"))

    return argv


def child_env(config: UpConfig, service: str) -> dict[str, str | None]:
    """A service's environment changes: no inherited bus settings; its identity if secured."""
    # Children take their bus from their flags only; our environment must not add to them.
    names = ("MODE", "CONNECT", "LISTEN", "NO_MULTICAST", "CONFIG")
    env: dict[str, str | None] = {ENV_PREFIX + name: None for name in names}
    env.update(dict.fromkeys((security.ENV_USER, security.ENV_PASSWORD, security.ENV_TLS_CA)))
    env[security.ENV_PASSWORD_FILE] = None
    if config.secured:
        store = security.Credentials(config.credentials_dir)
        ca = config.tls / "ca.pem" if config.tls is not None else None
        env.update(security.client_env(service, store.password_file(service), ca))
    elif config.tls is not None:
        env[security.ENV_TLS_CA] = str(config.tls / "ca.pem")
    return env


def router_options(config: UpConfig) -> ZenohOptions:
    """The Zenoh options of up's own session: a router on ``--listen``, secured if asked."""
    # A router, not a peer: it routes between its clients (see the module docstring).
    # ZenohOptions.mode only offers what services may be; extra entries override it.
    extra: dict[str, object] = {"mode": "router"}
    tls = config.tls_files
    if config.secured:
        store = security.Credentials(config.credentials_dir)
        store.create()  # once: later runs keep the same passwords
        extra.update(security.router_settings(store.dictionary, tls))
    elif tls is not None:
        extra.update(security.tls_listen_settings(tls))
    return ZenohOptions(
        connect=config.routers,
        listen=(config.endpoint,),
        multicast=False,
        config_file=config.zenoh_config,
        extra=extra,
    )


def watch_services(
    session: zenoh.Session, robot: str
) -> tuple[Presence, queue.SimpleQueue[tuple[str, bool]]]:
    """A watcher of ``robot``'s services and the queue of their comings and goings."""
    changes: queue.SimpleQueue[tuple[str, bool]] = queue.SimpleQueue()
    presence = Presence(
        session,
        keys.alive_key(robot),
        parse=service_name,
        on_change=lambda service, alive: changes.put((service, alive)),  # never blocks
    )
    return presence, changes


def run(session: zenoh.Session, config: UpConfig, stop: threading.Event) -> int:
    """Supervise the services until ``stop`` is set; 1 when a service exhausted its restarts."""
    (config.out / "logs").mkdir(parents=True, exist_ok=True)
    (config.out / "recordings").mkdir(parents=True, exist_ok=True)
    services = config.services
    recovery.report_open_logs(config.out / "logs", config.robot)  # closed by features
    output = _Output()
    specs = [
        ChildSpec(name, _service_command(config, name), env=child_env(config, name))
        for name in services
        if name != "segmenter" or config.segmenters == 1
    ]
    if config.segmenters > 1:  # shards (services.segmenter.shards), supervised one by one
        specs += [
            ChildSpec(f"segmenter-{n}", _shard_command(config, n), child_env(config, "segmenter"))
            for n in range(1, config.segmenters + 1)
        ]
    policy = RestartPolicy(max_restarts=config.max_restarts, grace=config.grace)
    supervisor = Supervisor(specs, policy, output)
    presence, changes = watch_services(session, config.robot)
    log.info(
        "Zenoh router listening on %s (%s); starting %s",
        config.endpoint,
        "authenticated, access-controlled" if config.secured else "open: loopback only",
        ", ".join(services),
    )
    supervisor.start()
    try:
        _watch(config, supervisor, presence, changes, output, stop)
    finally:
        log.info("stopping %s", ", ".join(services))
        supervisor.stop()
        presence.close()
    if supervisor.failed:
        log.error("stopped because %s", supervisor.failed)
        return 1
    log.info("every service stopped")
    return 0


def _watch(
    config: UpConfig,
    supervisor: Supervisor,
    presence: Presence,
    changes: queue.SimpleQueue[tuple[str, bool]],
    output: _Output,
    stop: threading.Event,
) -> None:
    """The supervision loop: restarts, readiness, presence changes, until stop or failure."""
    services = config.services
    ready = False
    complete = False
    started = time.monotonic()
    warned = False
    while not stop.is_set() and supervisor.failed is None:
        supervisor.poll()
        while not changes.empty():
            service, alive = changes.get()
            if service in services and ready:
                log.info("%s of %s is %s", service, config.robot, "alive" if alive else "gone")
        missing = presence.missing(services)
        if not missing and not complete:
            if not ready:
                print(banner(config, output.viewer_url), flush=True)
                ready = True
            else:
                log.info("every service is alive again")
            complete = True
        elif missing:
            complete = False
            if not ready and not warned and time.monotonic() - started > config.ready_timeout:
                log.warning(
                    "not ready after %g s: still no liveliness from %s (see their log lines)",
                    config.ready_timeout,
                    ", ".join(missing),
                )
                warned = True
        stop.wait(0.1)


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv``, open the listening session and supervise until Ctrl-C or SIGTERM."""
    p = build_parser()
    args = p.parse_args(list(sys.argv[1:] if argv is None else argv))
    setup_logging(args.log_level)
    params_from_args(args, p)  # a bad segmentation flag is a usage error here, not in a child
    config = config_from_args(args)
    stop = stop_event()
    if config.serve:  # a busy viewer port fails now, not after the mirror's restarts
        try:
            check_viewer_ports(config.bind, config.web_port, config.grpc_port)
        except ApprenticeError as exc:
            raise ApprenticeError(f"{exc}, or run without the viewer: --no-viewer") from None
    # A busy --listen port is said by open_session: another process holds it, pick another.
    with open_session(router_options(config)) as session:
        return run(session, config, stop)


if __name__ == "__main__":
    raise SystemExit(main())
