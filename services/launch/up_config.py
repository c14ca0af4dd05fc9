"""What ``apprentice up`` starts and how it supervises it (:class:`UpConfig`)."""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

from protocol import keys, security
from protocol.errors import ApprenticeError
from services.launch import launcher

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
_ENDPOINT_RE = re.compile(
    r"^(?P<proto>tcp|udp|tls|quic)/(?P<host>\[[^\]]+\]|[^:/\[\]]+):(?P<port>\d+)$"
)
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
