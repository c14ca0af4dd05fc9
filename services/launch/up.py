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

import argparse
import logging
import queue
import re
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

import zenoh

from protocol import cli_flags, keys, security
from protocol.bus import Presence, service_name
from protocol.errors import ApprenticeError
from protocol.session import ENV_PREFIX, ZenohOptions, open_session, stop_event
from services.features import recovery
from services.launch import launcher
from services.launch.supervisor import ChildSpec, RestartPolicy, Supervisor
from services.logs import add_log_level_argument, setup_logging
from services.segmenter import shards
from services.segmenter.params import add_param_arguments, params_from_args
from services.watch import HelpFormatter

log = logging.getLogger("apprentice.up")

#: The services ``up`` runs, in start order (the robot first: the others ask it for its map).
SERVICES = launcher.SERVICES

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
_ENDPOINT_RE = re.compile(
    r"^(?P<proto>tcp|udp|tls|quic)/(?P<host>\[[^\]]+\]|[^:/\[\]]+):(?P<port>\d+)$"
)
_VIEWER_LINE = "Rerun web viewer: "
_WILDCARD_HOSTS = {"0.0.0.0": "127.0.0.1", "[::]": "[::1]"}
_LOOPBACK_HOSTS = {"127.0.0.1", "localhost", "[::1]"}


@dataclass(frozen=True)
class UpConfig:
    """What ``apprentice up`` starts and how it supervises it."""

    world: str = "single-room"
    robot: str = "r1"
    listen: str = DEFAULT_LISTEN
    #: Other routers up's router connects to (``--connect``), to join a wider bus.
    routers: tuple[str, ...] = ()
    #: A Zenoh config file up's router starts from (``--config``); up's own settings win.
    zenoh_config: Path | None = None
    max_restarts: int = 5
    speed: float = 1.0
    max_speed: bool = False
    seed: int = 0
    out: Path = Path("out")
    serve: bool = True
    web_port: int = 9090
    grpc_port: int = 9876
    grace: float = 5.0
    ready_timeout: float = 60.0
    log_level: str = "INFO"
    #: Flags for the segmenter (``--method NAME``, parameters): launcher.segmenter_flags.
    segmenter_args: tuple[str, ...] = ()
    #: Segmenter processes: 1 serves this robot; more are shards sharing the bus's robots.
    segmenters: int = 1
    #: Authentication and access control: None means on exactly when the bus leaves loopback.
    secure: bool | None = None
    #: Where the credentials live (made on first use); default OUT/secrets.
    credentials: Path | None = None
    #: A folder of TLS files (deploy/make-certs.sh): the bus then listens on tls/.
    tls: Path | None = None
    #: Where the viewer binds; default the --listen host on a loopback bus, else 127.0.0.1.
    viewer_bind: str | None = None
    #: Whether to run the skills service (behavior labels; its store is OUT/skills).
    skills: bool = True

    def __post_init__(self) -> None:
        keys.validate_robot(self.robot)
        match = _ENDPOINT_RE.match(self.listen)
        if match is None:
            raise ApprenticeError(
                f"--listen expects an endpoint such as {DEFAULT_LISTEN} (tcp, udp, tls or quic, "
                f"then host:port), got {self.listen!r}"
            )
        if not 0 < int(match["port"]) < 65536:
            raise ApprenticeError(
                "--listen needs a fixed port 1-65535 (the services connect to it), "
                f"got {self.listen}"
            )
        if self.max_restarts < 0:
            raise ApprenticeError(f"--max-restarts must be 0 or more, got {self.max_restarts}")
        if self.segmenters < 1:
            raise ApprenticeError(f"--segmenters must be 1 or more, got {self.segmenters}")
        if not 0.0 < self.speed <= 1000.0:
            raise ApprenticeError(f"--speed must be in (0, 1000], got {self.speed:g}")
        for flag, port in (("--web-port", self.web_port), ("--grpc-port", self.grpc_port)):
            if not 0 < port < 65536:
                raise ApprenticeError(f"{flag} expects a TCP port 1-65535, got {port}")
        if self.grace < 0 or not self.ready_timeout > 0:
            raise ApprenticeError("--grace must be >= 0 and --ready-timeout > 0 seconds")
        if self.tls is not None and match["proto"] not in {"tcp", "tls"}:
            raise ApprenticeError(
                f"--tls needs a tcp/ or tls/ --listen endpoint, got {self.listen}"
            )
        if self.tls is None and match["proto"] == "tls":
            raise ApprenticeError("a tls/ --listen endpoint needs --tls DIR (the certificates)")

    @property
    def endpoint(self) -> str:
        """Where the router listens: ``--listen``, on ``tls/`` when ``--tls`` is given."""
        if self.tls is None:
            return self.listen
        return "tls/" + self.listen.split("/", 1)[1]

    @property
    def loopback(self) -> bool:
        """Whether the bus stays on this machine (``--listen`` on a loopback address)."""
        match = _ENDPOINT_RE.match(self.listen)
        assert match is not None
        return match["host"] in _LOOPBACK_HOSTS or match["host"].startswith("127.")

    @property
    def secured(self) -> bool:
        """Whether clients must authenticate: asked for, or the bus leaves loopback."""
        return (not self.loopback) if self.secure is None else self.secure

    @property
    def credentials_dir(self) -> Path:
        """The credentials folder (``--credentials``, default OUT/secrets)."""
        return self.credentials if self.credentials is not None else self.out / "secrets"

    @property
    def tls_files(self) -> security.TlsFiles | None:
        """The TLS files of ``--tls`` (checked to exist), or None."""
        return security.TlsFiles.in_dir(self.tls) if self.tls is not None else None

    @property
    def connect(self) -> str:
        """The endpoint the services (and other shells on this machine) connect to."""
        match = _ENDPOINT_RE.match(self.listen)
        assert match is not None
        host = _WILDCARD_HOSTS.get(match["host"], match["host"])
        proto = "tls" if self.tls is not None else match["proto"]
        return f"{proto}/{host}:{match['port']}"

    @property
    def bind(self) -> str:
        """Where the viewer servers bind (the viewer has no authentication of its own).

        ``--viewer-bind`` if given; else the host ``--listen`` names (all for 0.0.0.0)
        on an open bus, and loopback on a secured one.
        """
        if self.viewer_bind is not None:
            return self.viewer_bind
        if self.secured:
            return "127.0.0.1"
        match = _ENDPOINT_RE.match(self.listen)
        assert match is not None
        return "0.0.0.0" if match["host"] in _WILDCARD_HOSTS else match["host"].strip("[]")

    @property
    def viewer_url(self) -> str:
        """The web viewer's address, should the mirror's own announcement not be seen."""
        host = "127.0.0.1" if self.bind == "0.0.0.0" else self.bind
        grpc = quote(f"rerun+http://{host}:{self.grpc_port}/proxy", safe=":/")
        return f"http://{host}:{self.web_port}/?url={grpc}"

    def launch(self) -> launcher.Launch:
        """The services of this ``up``, as the one launcher builds them."""
        return launcher.Launch(
            endpoint=self.connect,
            mode="client",
            robot=self.robot,
            world=self.world,
            seed=self.seed,
            speed=self.speed,
            max_speed=self.max_speed,
            log_dir=self.out / "logs",
            viewer=launcher.Viewer(self.bind, self.web_port, self.grpc_port)
            if self.serve
            else None,
            segmenter_args=self.segmenter_args,
            log_level=self.log_level,
            skills=self.skills,
            skills_store=self.out / "skills",
        )

    @property
    def services(self) -> tuple[str, ...]:
        """The services this ``up`` runs, in start order."""
        return self.launch().services

    def service_argv(self, service: str, start: int) -> list[str]:
        """``apprentice <service> ...`` arguments of the ``start``-th start of ``service``."""
        # A new file per start: a restarted mirror must not overwrite the last recording.
        stamp = time.strftime("%Y%m%d-%H%M%S")
        save = self.out / "recordings" / f"{self.robot}-{stamp}-{start + 1}.rrd"
        return self.launch().argv(service, save=save)

    def join_env(self, user: str) -> str:
        """The environment prefix another shell needs to join as ``user`` ('' when open)."""
        if not self.secured:
            return ""
        store = security.Credentials(self.credentials_dir)
        parts = [
            f"{security.ENV_USER}={user}",
            f"{security.ENV_PASSWORD_FILE}={store.password_file(user)}",
        ]
        if self.tls is not None:
            parts.append(f"{security.ENV_TLS_CA}={self.tls / 'ca.pem'}")
        return " ".join(parts) + " "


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


def parser() -> argparse.ArgumentParser:
    """The argument parser of ``apprentice up``."""
    # Imported here: the robot's door to the worlds loads MuJoCo, only when up really runs.
    from services.robot.worlds import world_names

    p = argparse.ArgumentParser(
        prog="apprentice up",
        description="Start the robot, feature, segmenter, mirror and skills services on this "
        "machine as supervised child processes on one local Zenoh bus: print where to connect "
        "(console, watch, the Rerun web viewer), restart a service that dies, stop them all "
        "on Ctrl-C or SIGTERM.",
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "--world", choices=list(world_names()), default="single-room", help="world to load"
    )
    p.add_argument("--robot", default="r1", metavar="ID", help="robot id")
    p.add_argument(
        "-l",
        "--listen",
        default=DEFAULT_LISTEN,
        metavar="ENDPOINT",
        help="where up's Zenoh router listens; the services, the console and watch connect "
        "here (tcp/0.0.0.0:7447 lets other machines join)",
    )
    p.add_argument(
        "-e",
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="another Zenoh router for up's router to connect to (repeatable); up hosts the "
        "bus, so it takes no --mode",
    )
    p.add_argument(
        "-c",
        "--config",
        "--zenoh-config",
        dest="zenoh_config",
        type=Path,
        default=None,
        metavar="FILE",
        help="a Zenoh config file (JSON5) up's router starts from; its mode, listen "
        "endpoints and scouting are up's own (a router, --listen, no multicast)",
    )
    p.add_argument(
        "--segmenters",
        type=int,
        default=1,
        metavar="N",
        help="segmenter processes: 1 serves this robot; N > 1 start N shards that share every "
        "robot on the bus with any other shards (a robot moves within seconds when one dies)",
    )
    p.add_argument(
        "--max-restarts",
        type=int,
        default=5,
        metavar="N",
        help="restarts of one service (backoff 0.5 s doubling to 10 s) before up gives up; the "
        "count resets once a service has run for 60 s",
    )
    pace = p.add_mutually_exclusive_group()
    pace.add_argument("--speed", type=float, default=1.0, metavar="X", help="real-time factor")
    pace.add_argument(
        "--max-speed",
        action="store_true",
        help="simulate as fast as the feature service keeps up (scripted demonstrations)",
    )
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the laser noise")
    p.add_argument(
        "--out",
        type=Path,
        default=Path("out"),
        metavar="DIR",
        help="where feature logs (DIR/logs) and Rerun recordings (DIR/recordings) go",
    )
    p.add_argument("--no-viewer", action="store_true", help="do not serve the Rerun web viewer")
    p.add_argument(
        "--no-skills",
        action="store_true",
        help="do not run the skills service (behavior labels, the repertoire in OUT/skills)",
    )
    p.add_argument("--web-port", type=int, default=9090, metavar="P", help="web viewer port")
    p.add_argument("--grpc-port", type=int, default=9876, metavar="P", help="viewer gRPC port")
    p.add_argument(
        "--grace",
        type=float,
        default=5.0,
        metavar="S",
        help="seconds a stopping service gets after SIGTERM before SIGKILL",
    )
    p.add_argument(
        "--ready-timeout",
        type=float,
        default=60.0,
        metavar="S",
        help="seconds after which a warning names the services not alive yet",
    )
    bus = p.add_argument_group(
        "security",
        "who may use the bus: on by default when --listen leaves loopback (see README)",
    )
    secure = bus.add_mutually_exclusive_group()
    secure.add_argument(
        "--secure",
        action="store_true",
        default=None,
        help="require user/password and enforce the access-control list even on loopback",
    )
    secure.add_argument(
        "--insecure",
        dest="secure",
        action="store_false",
        default=None,
        help="an open bus even off loopback: anyone who reaches it can drive the robot",
    )
    bus.add_argument(
        "--credentials",
        type=Path,
        metavar="DIR",
        default=None,
        help="credentials folder (made on first use: users.txt, <identity>.password) "
        "[default: OUT/secrets]",
    )
    bus.add_argument(
        "--tls",
        type=Path,
        metavar="DIR",
        default=None,
        help="TLS on the bus: DIR holds ca.pem, router.pem, router-key.pem "
        "(make them with deploy/make-certs.sh DIR); the router listens on tls/",
    )
    bus.add_argument(
        "--viewer-bind",
        metavar="HOST",
        default=None,
        help="where the Rerun viewer binds; it has no authentication [default: the --listen "
        "host on an open bus, 127.0.0.1 on a secured one]",
    )
    add_param_arguments(p)
    add_log_level_argument(p)
    return p


def config_from_args(args: argparse.Namespace) -> UpConfig:
    """The typed config of parsed arguments; bad values raise :class:`ApprenticeError`."""
    return UpConfig(
        world=args.world,
        robot=args.robot,
        listen=args.listen,
        routers=tuple(cli_flags.check_endpoint(e, "--connect") for e in args.connect),
        zenoh_config=args.zenoh_config,
        max_restarts=args.max_restarts,
        speed=args.speed,
        max_speed=args.max_speed,
        seed=args.seed,
        out=args.out,
        serve=not args.no_viewer,
        web_port=args.web_port,
        grpc_port=args.grpc_port,
        grace=args.grace,
        ready_timeout=args.ready_timeout,
        log_level=args.log_level,
        segmenter_args=launcher.segmenter_flags(args),
        segmenters=args.segmenters,
        secure=args.secure,
        credentials=args.credentials,
        tls=args.tls,
        viewer_bind=args.viewer_bind,
        skills=not args.no_skills,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Parse ``argv``, open the listening session and supervise until Ctrl-C or SIGTERM."""
    p = parser()
    args = p.parse_args(list(sys.argv[1:] if argv is None else argv))
    setup_logging(args.log_level)
    params_from_args(args, p)  # a bad segmentation flag is a usage error here, not in a child
    config = config_from_args(args)
    stop = stop_event()
    if config.serve:  # a busy viewer port fails now, not after the mirror's restarts
        from services.mirror.outputs import check_viewer_ports

        try:
            check_viewer_ports(config.bind, config.web_port, config.grpc_port)
        except ApprenticeError as exc:
            raise ApprenticeError(f"{exc}, or run without the viewer: --no-viewer") from None
    options = router_options(config)
    try:
        session = open_session(options)
    except ApprenticeError as exc:
        raise ApprenticeError(
            f"{exc}\n(is another 'apprentice up' or a Zenoh router using {config.listen}? "
            "choose another endpoint with --listen)"
        ) from None
    with session:
        return run(session, config, stop)


if __name__ == "__main__":
    raise SystemExit(main())
