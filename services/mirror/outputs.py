"""Where the mirror's recording goes: a file, a served viewer, a running viewer, a new one.

:func:`open_recording` builds one :class:`rerun.RecordingStream` with every requested
sink at once (``set_sinks``), so ``--save`` and ``--serve`` can run together, and turns
what Rerun reports only as a log line (a port in use, no display to open a window on)
into an :class:`ApprenticeError` that says what to do instead.
"""

from __future__ import annotations

import logging
import os
import shutil
import socket
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import quote

import rerun as rr

from protocol.errors import ApprenticeError

log = logging.getLogger("apprentice.mirror")

APPLICATION_ID = "apprentice"
VIEWER_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")


@dataclass(frozen=True)
class OutputConfig:
    """The sinks of one mirror run; at least one must be chosen."""

    save: Path | None = None
    serve: bool = False
    bind: str = "0.0.0.0"
    web_port: int = 9090
    grpc_port: int = 9876
    viewer_url: str | None = None
    spawn: bool = False

    def check(self) -> None:
        """Raise ApprenticeError naming the flag when the choice cannot work."""
        if not (self.save or self.serve or self.viewer_url or self.spawn):
            raise ApprenticeError(
                "choose where the mirror goes: --save FILE.rrd, --serve, "
                "--connect-viewer URL or --spawn (several may be combined)"
            )
        if self.save is not None:
            if self.save.suffix != ".rrd":
                raise ApprenticeError(f"--save expects a file ending in .rrd, got {self.save}")
            if not self.save.parent.is_dir():
                raise ApprenticeError(
                    f"--save {self.save}: directory {self.save.parent} does not exist"
                )
        if self.viewer_url is not None and (
            not self.viewer_url.startswith(VIEWER_SCHEMES) or not self.viewer_url.endswith("/proxy")
        ):
            raise ApprenticeError(
                f"--connect-viewer expects a Rerun viewer URL such as "
                f"rerun+http://127.0.0.1:9876/proxy (scheme one of {', '.join(VIEWER_SCHEMES)}, "
                f"path /proxy), got {self.viewer_url!r}"
            )
        for flag, port in (("--web-port", self.web_port), ("--grpc-port", self.grpc_port)):
            if not 0 < port < 65536:
                raise ApprenticeError(f"{flag} expects a TCP port 1-65535, got {port}")
        if self.serve and self.web_port == self.grpc_port:
            raise ApprenticeError(
                f"--web-port and --grpc-port must differ, both are {self.web_port}"
            )


@dataclass
class Recording:
    """The open recording and a line per sink saying where to find it."""

    stream: rr.RecordingStream
    where: list[str]
    web_url: str | None = None

    def close(self) -> None:
        """Flush every sink and close them: the .rrd file is complete after this.

        A viewer that cannot be reached makes the flush fail after a few seconds; the
        file sink is still flushed and finished by ``disconnect``.
        """
        try:
            self.stream.flush(timeout_sec=30.0)
        except RuntimeError as exc:
            log.warning("could not deliver everything to a viewer: %s", exc)
        self.stream.disconnect()


def _check_port_free(host: str, port: int, flag: str) -> None:
    # Rerun's gRPC server only logs a bind failure; find out before handing it the port.
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError as exc:
            raise ApprenticeError(
                f"cannot serve on {host}:{port} ({exc.strerror}): pick another port with {flag}"
            ) from None


def viewer_executable() -> str | None:
    """The ``rerun`` viewer that came with rerun-sdk: on PATH, or beside this Python."""
    found = shutil.which("rerun")
    if found:
        return found
    beside = Path(sys.executable).with_name("rerun")
    return str(beside) if beside.is_file() and os.access(beside, os.X_OK) else None


def has_display() -> bool:
    """Whether a native window can open here (always assumed off Linux)."""
    if not sys.platform.startswith("linux"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _spawn_viewer(args: list[str]) -> None:
    exe = viewer_executable()
    if exe is None:
        raise ApprenticeError(
            "--spawn needs the Rerun viewer executable 'rerun' (installed with rerun-sdk) "
            "on PATH or beside this Python; use --serve and open the printed URL instead"
        )
    if not has_display():
        raise ApprenticeError(
            "--spawn needs a display, but neither DISPLAY nor WAYLAND_DISPLAY is set (a "
            "headless machine?): use --serve and open the printed URL in a browser, or "
            "--save FILE.rrd and open it later with 'rerun FILE.rrd'"
        )
    # Detached like rr.spawn: the viewer outlives the mirror so the picture stays up.
    proc = subprocess.Popen(
        [exe, *args],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    try:
        code = proc.wait(timeout=1.5)
    except subprocess.TimeoutExpired:
        return  # still running: the window is up
    err = proc.stderr.read().decode(errors="replace").strip() if proc.stderr else ""
    raise ApprenticeError(f"the Rerun viewer exited at once with code {code}: {err[-500:]}")


def open_recording(config: OutputConfig, *, name: str) -> Recording:
    """A recording stream with every sink of ``config`` attached (call before logging)."""
    config.check()
    stream = rr.RecordingStream(APPLICATION_ID)
    sinks: list[Any] = []
    where: list[str] = []
    web_url = None
    if config.save is not None:
        sinks.append(rr.FileSink(config.save))
        where.append(f"saving to {config.save}")
    if config.serve:
        _check_port_free(config.bind, config.grpc_port, "--grpc-port")
        server = rr.GrpcServerSink(bind_ip=config.bind, port=config.grpc_port)
        sinks.append(server)
        try:
            rr.serve_web_viewer(web_port=config.web_port, open_browser=False, connect_to=server.uri)
        except RuntimeError as exc:
            raise ApprenticeError(
                f"cannot serve the web viewer on port {config.web_port} ({exc}): "
                "pick another port with --web-port"
            ) from None
        # A wildcard bind is not an address a browser can open: announce loopback instead.
        host = "127.0.0.1" if config.bind in ("0.0.0.0", "::") else config.bind
        grpc_url = f"rerun+http://{host}:{config.grpc_port}/proxy"
        web_url = f"http://{host}:{config.web_port}/?url={quote(grpc_url, safe=':/')}"
        where.append(f"serving the web viewer at {web_url} (gRPC at {grpc_url})")
    if config.spawn:
        if config.serve:
            _spawn_viewer([f"rerun+http://127.0.0.1:{config.grpc_port}/proxy"])
            where.append("spawned a viewer connected to the server")
        else:
            _spawn_viewer(["--port", str(config.grpc_port)])
            url = f"rerun+http://127.0.0.1:{config.grpc_port}/proxy"
            sinks.append(rr.GrpcSink(url))
            where.append(f"spawned a viewer listening at {url}")
    if config.viewer_url is not None:
        sinks.append(rr.GrpcSink(config.viewer_url))
        where.append(f"streaming to the viewer at {config.viewer_url}")
    try:
        stream.set_sinks(*sinks)
    except (RuntimeError, ValueError) as exc:
        raise ApprenticeError(f"cannot open the mirror's outputs: {exc}") from None
    stream.send_recording_name(name)
    return Recording(stream, where, web_url)
