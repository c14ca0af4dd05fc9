"""The viewer processes of the mirror: checking ports, serving a web viewer, spawning one.

Moved out of :mod:`services.mirror.outputs` (which re-exports these names) so that module
stays about where a recording's bytes go.
"""

from __future__ import annotations

import logging
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections import deque
from pathlib import Path

from protocol.errors import ApprenticeError

log = logging.getLogger("apprentice.mirror")


def check_port_free(host: str, port: int, flag: str) -> None:
    """Raise ApprenticeError naming ``flag`` when ``host:port`` cannot be bound now.

    Rerun's servers only log a bind failure (and ``apprentice up`` would restart the
    mirror into the same busy port): find out before handing them the port.
    """
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError as exc:
            raise ApprenticeError(
                f"cannot serve on {host}:{port} ({exc.strerror}): something else uses that "
                f"port (another mirror or 'apprentice up'?); pick another port with {flag}"
            ) from None


def check_viewer_ports(bind: str, web_port: int, grpc_port: int) -> None:
    """Both ports of ``--serve`` free on ``bind``, or an ApprenticeError that says which."""
    check_port_free(bind, grpc_port, "--grpc-port")
    check_port_free(bind, web_port, "--web-port")


_check_port_free = check_port_free  # the name the mirror used before


def _die_with_parent() -> None:
    # The viewer server must not outlive a mirror that is killed (SIGKILL gives no
    # chance to stop it): Linux sends it SIGTERM when its parent dies.
    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


#: Memory the viewer server may use to buffer the run for viewers that join late.
SERVER_MEMORY = "512MiB"


def serve(bind: str, web_port: int, grpc_port: int) -> tuple[subprocess.Popen[bytes], str]:
    """Start Rerun's own server (gRPC and web viewer) bound to ``bind``.

    The SDK's ``serve_web_viewer`` always binds 0.0.0.0; the ``rerun`` executable binds
    both servers where it is told, so a loopback bus gets a loopback viewer. Returns the
    process and the gRPC URL the recording streams to, once it accepts connections.
    """
    exe = server_executable()
    if exe is None:
        raise ApprenticeError(
            "--serve needs the Rerun executable 'rerun' (installed with rerun-sdk) on PATH "
            "or beside this Python; use --save FILE.rrd instead"
        )
    check_viewer_ports(bind, web_port, grpc_port)
    argv = [exe, "--serve-web", "--bind", bind, "--port", str(grpc_port)]
    argv += ["--web-viewer-port", str(web_port), "--server-memory-limit", SERVER_MEMORY]
    proc = subprocess.Popen(
        argv,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
    )
    said: deque[str] = deque(maxlen=20)  # its last lines, for an error; drained for ever
    threading.Thread(target=_drain, args=(proc, said), daemon=True).start()
    host = "127.0.0.1" if bind in ("0.0.0.0", "::") else bind
    deadline = time.monotonic() + SERVER_START
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            time.sleep(0.2)  # let the drain thread catch the last lines
            text = " | ".join(said)[-500:]
            raise ApprenticeError(f"the Rerun viewer server exited with {proc.returncode}: {text}")
        try:
            with socket.create_connection((host, grpc_port), timeout=0.5):
                return proc, f"rerun+http://{host}:{grpc_port}/proxy"
        except OSError:
            time.sleep(0.1)
    proc.kill()
    proc.wait()
    raise ApprenticeError(f"the Rerun viewer server did not come up within {SERVER_START:g} s")


def _drain(proc: subprocess.Popen[bytes], said: deque[str]) -> None:
    assert proc.stderr is not None
    for raw in proc.stderr:
        line = raw.decode(errors="replace").rstrip()
        said.append(line)
        log.debug("rerun server: %s", line)


#: How long the viewer server may take to accept connections, seconds.
SERVER_START = 20.0


def server_executable() -> str | None:
    """The ``rerun`` binary itself. The ``rerun`` on PATH is a Python wrapper that runs it
    as a child: stopping the wrapper would leave the server running (and PDEATHSIG
    would not reach it), so the server is started from the binary directly."""
    try:
        import rerun_cli

        binary = Path(rerun_cli.__file__).parent / "rerun"
        if binary.is_file() and os.access(binary, os.X_OK):
            return str(binary)
    except ImportError:
        pass
    return viewer_executable()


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


def spawn_viewer(args: list[str]) -> None:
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
