"""Where the mirror's recording goes: a file, a served viewer, a running viewer, a new one.

:func:`open_recording` builds one :class:`MirrorStream` with every requested sink at once
(``set_sinks``), so ``--save`` and ``--serve`` run together, and turns what Rerun reports
only as a log line (a port in use, no display) into an :class:`ApprenticeError` that says
what to do instead. A saved recording is size-capped (Rerun's file sink has no rotation
of its own): once ``FILE.rrd`` reaches ``max_mb`` it continues in ``FILE.0001.rrd``, then
``FILE.0002.rrd`` ..., and only the newest ``keep`` files stay; after a full disk it
continues in the next file too (:mod:`.diskfull`). Each file begins with the static scene
and the layout, so it opens on its own; all share one recording id (one timeline).
"""

from __future__ import annotations

import logging
import math
import re
import subprocess
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import quote

import rerun as rr

from protocol.errors import ApprenticeError
from services.mirror.diskfull import SpaceWatch, mend
from services.mirror.viewers import check_viewer_ports as check_viewer_ports
from services.mirror.viewers import serve, server_executable, spawn_viewer

log = logging.getLogger("apprentice.mirror")

APPLICATION_ID = "apprentice"
VIEWER_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")
#: A saved recording continues in a new file once its file reaches this many MB ...
DEFAULT_MAX_MB = 64.0
#: ... and the newest this many files of it are kept: at most about 512 MB on disk.
DEFAULT_KEEP = 8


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
    #: Size of one file of ``save`` in MB before the next begins; 0: one file, no cap.
    max_mb: float = DEFAULT_MAX_MB
    #: Files of ``save`` kept (the newest); older ones are deleted.
    keep: int = DEFAULT_KEEP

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
        if not (self.max_mb >= 0 and math.isfinite(self.max_mb)):
            raise ApprenticeError(
                f"--record-max-mb expects a size in MB >= 0 (0: no cap), got {self.max_mb:g}"
            )
        if self.keep < 1:
            raise ApprenticeError(f"--record-keep expects 1 or more files, got {self.keep}")
        for flag, port in (("--web-port", self.web_port), ("--grpc-port", self.grpc_port)):
            if not 0 < port < 65536:
                raise ApprenticeError(f"{flag} expects a TCP port 1-65535, got {port}")
        if self.serve and self.web_port == self.grpc_port:
            raise ApprenticeError(
                f"--web-port and --grpc-port must differ, both are {self.web_port}"
            )


def send_blueprint(
    recording: rr.RecordingStream, blueprint: Any, *, make_active: bool, make_default: bool
) -> None:
    """Send ``blueprint`` to ``recording``'s sinks, as ``RecordingStream.send_blueprint``.

    rerun-sdk (0.46) builds each blueprint in a native blueprint stream of its own and
    never drops it: every call left two threads and their memory behind (about 2 MB for
    the mirror's layout of 64 features), so a mirror whose layout kept changing grew by
    gigabytes. This does the same, then disconnects that stream and has Rerun clean up
    the orphaned one. An SDK without the internals used here gets its own call.
    """
    try:
        from rerun import bindings
        from rerun.recording_stream import get_application_id

        stream = rr.RecordingStream._from_native(
            bindings.new_blueprint(
                application_id=get_application_id(recording) or APPLICATION_ID,
                make_default=False,
                make_thread_default=False,
                default_enabled=True,
            )
        )
        stream.set_time("blueprint", sequence=0)
        blueprint.to_blueprint()._log_to_stream(stream)
        storage = stream.memory_recording().storage
    except (AttributeError, ImportError):  # another SDK version: its own call, leak or not
        rr.RecordingStream.send_blueprint(
            recording, blueprint, make_active=make_active, make_default=make_default
        )
        return
    bindings.send_blueprint(storage, make_active, make_default, recording=recording.to_native())
    bindings.disconnect(recording=stream.to_native())
    del storage, stream
    bindings.flush_and_cleanup_orphaned_recordings()


class MirrorStream(rr.RecordingStream):
    """The recording stream the mirror draws into, remembering what a new file needs.

    Rerun sends a sink attached by ``set_sinks`` only what is logged after it, so a new
    file would lack the map and the layout. This stream keeps the last static row of
    each entity and archetype (a static ``Clear`` forgets the entity's), the last
    blueprint and the recording's name, and :meth:`switch_sinks` sends them again. What
    it keeps is bounded by the entities the mirror draws (robots and features are capped).
    """

    def __init__(self, application_id: str) -> None:
        super().__init__(application_id)
        self._static: dict[str, dict[str, tuple[Any, tuple[Any, ...]]]] = {}
        self._blueprint: Any = None
        self._name: str | None = None

    def log(
        self,
        entity_path: Any,
        entity: Any,
        *extra: Any,
        static: bool = False,
        strict: bool | None = None,
    ) -> None:
        """``RecordingStream.log``; a static row is also kept for the next file."""
        super().log(entity_path, entity, *extra, static=static, strict=strict)
        if static:
            path = str(entity_path)
            if isinstance(entity, rr.Clear):
                self._static.pop(path, None)  # a new file never had it
            else:
                rows = self._static.setdefault(path, {})
                rows[type(entity).__name__] = (entity, extra)

    def send_blueprint(
        self, blueprint: Any, *, make_active: bool = True, make_default: bool = True
    ) -> None:
        """``RecordingStream.send_blueprint`` without its leak; the blueprint is kept for
        the next file (see :func:`send_blueprint`)."""
        send_blueprint(self, blueprint, make_active=make_active, make_default=make_default)
        self._blueprint = blueprint

    def send_recording_name(self, name: str) -> None:
        """``RecordingStream.send_recording_name``; the name is kept for the next file."""
        super().send_recording_name(name)
        self._name = name

    @property
    def static_rows(self) -> int:
        """How many static rows a new file begins with."""
        return sum(len(rows) for rows in self._static.values())

    def switch_sinks(self, *sinks: Any) -> None:
        """Replace the sinks (a replaced file is finished, footer and all), then send the
        new ones the name, every static row and the layout, so a new file stands alone.

        The layout is sent as the default only: a viewer that follows live keeps the
        layout its user arranged.
        """
        self.set_sinks(*sinks)
        if self._name is not None:
            super().send_recording_name(self._name)
        for path, rows in list(self._static.items()):
            for entity, extra in rows.values():
                super().log(path, entity, *extra, static=True)
        if self._blueprint is not None:
            send_blueprint(self, self._blueprint, make_active=False, make_default=True)


#: How often (s) the size of the file being written is looked at.
SIZE_CHECK_PERIOD = 1.0


class Segments:
    """The files of one saved recording: ``FILE.rrd``, ``FILE.0001.rrd``, ``FILE.0002.rrd``...

    ``max_bytes`` (0: no cap) is the size a file may reach, footer included: Rerun writes
    an index of the file's chunks when it finishes it, which adds about a third again,
    so the next file begins once the size written so far, times the growth the last file
    had on finishing, reaches the cap. The size is looked at once per
    :data:`SIZE_CHECK_PERIOD`, so a file ends up to a second's worth of data over it.
    Only the newest ``keep`` files are kept.
    """

    def __init__(self, first: Path, max_bytes: int, keep: int) -> None:
        self.first = first
        self.max_bytes = max_bytes
        self.keep = keep
        self.number = 0
        self.kept: deque[Path] = deque([first])
        self.removed: list[Path] = []  # deleted as the oldest beyond keep
        self.growth = 1.0  # final size / size before finishing, of the last file finished
        self._checked = -math.inf
        self._written = 0
        self.space = SpaceWatch.starting(first, server_executable())  # see .diskfull

    def path(self, number: int) -> Path:
        """The file of segment ``number`` (0 is ``FILE.rrd`` itself)."""
        if number == 0:
            return self.first
        return self.first.with_name(f"{self.first.stem}.{number:04d}{self.first.suffix}")

    @property
    def current(self) -> Path:
        """The file being written."""
        return self.kept[-1]

    def stale(self) -> list[Path]:
        """Later files of an earlier recording to ``FILE.rrd`` (they would read as this
        recording's continuation)."""
        pattern = re.compile(
            rf"{re.escape(self.first.stem)}\.\d{{4,}}{re.escape(self.first.suffix)}"
        )
        return sorted(p for p in self.first.parent.iterdir() if pattern.fullmatch(p.name))

    def full(self, now: float | None = None) -> bool:
        """Whether the current file has reached the cap (looked at once a period)."""
        if not self.max_bytes:
            return False
        now = time.monotonic() if now is None else now
        if now - self._checked < SIZE_CHECK_PERIOD:
            return False
        self._checked = now
        try:
            self._written = self.current.stat().st_size
        except OSError:  # not created yet
            return False
        return self._written * self.growth >= self.max_bytes

    def advance(self) -> Path:
        """The next file's path, now the current one."""
        self.number += 1
        self.kept.append(self.path(self.number))
        return self.current

    def finished(self, path: Path) -> None:
        """``path`` (the file before the current one) is finished: learn its growth."""
        try:
            size = path.stat().st_size
        except OSError:
            return
        if self._written > 0:
            self.growth = min(max(size / self._written, 1.0), 3.0)

    def prune(self) -> list[Path]:
        """Delete the oldest files beyond ``keep``; returns them."""
        gone: list[Path] = []
        while len(self.kept) > self.keep:
            old = self.kept.popleft()
            old.unlink(missing_ok=True)
            gone.append(old)
        self.removed += gone
        return gone


@dataclass
class Recording:
    """The open recording and a line per sink saying where to find it."""

    stream: MirrorStream
    where: list[str]
    web_url: str | None = None
    server: subprocess.Popen[bytes] | None = None  # the viewer server of --serve
    files: Segments | None = None  # the files of --save
    live: tuple[Any, ...] = ()  # the sinks besides the file, attached again with a new file

    def rotate_if_full(self, now: float | None = None) -> bool:
        """Begin the next file once the current one reached the cap, or once space came
        back after a full disk; True when it did. Call from the thread that logs; a caller
        then draws again what is not static (:meth:`services.mirror.core.Mirror.restate`).
        """
        if self.files is None:
            return False
        torn = self.files.space.room_again(now)  # a full disk killed the file sink
        if not torn and not self.files.full(now):
            return False
        done = self.files.current
        new = self.files.advance()
        self.stream.switch_sinks(rr.FileSink(new), *self.live)
        if torn:
            mend(done, server_executable())
        else:
            self.files.finished(done)
        gone = self.files.prune()
        log.info(
            "recording file %s %s: continuing in %s%s",
            done,
            "was torn by a full disk" if torn else f"reached {self.files.max_bytes / 1e6:.0f} MB",
            new,
            f" (deleted the oldest: {', '.join(str(p) for p in gone)})" if gone else "",
        )
        return True

    def close(self) -> None:
        """Flush every sink and close them: the .rrd file is complete after this.

        A viewer that cannot be reached makes the flush fail after a few seconds; the file
        sink is still finished by ``disconnect``. ``--serve``'s server stops last.
        """
        try:
            self.stream.flush(timeout_sec=30.0)
        except RuntimeError as exc:
            log.warning("could not deliver everything to a viewer: %s", exc)
        self.stream.disconnect()
        if self.files is not None:
            self.files.space.release()  # finished whole: no mending needed
        if self.server is not None:
            self.server.terminate()
            try:
                self.server.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.server.kill()
                self.server.wait()


def open_recording(config: OutputConfig, *, name: str) -> Recording:
    """A recording stream with every sink of ``config`` attached (call before logging)."""
    config.check()
    stream = MirrorStream(APPLICATION_ID)
    sinks: list[Any] = []
    where: list[str] = []
    web_url = None
    files = None
    if config.save is not None:
        files = Segments(config.save, round(config.max_mb * 1e6), config.keep)
        for old in files.stale():
            old.unlink(missing_ok=True)
            log.info("deleted %s, a later file of an earlier recording to %s", old, config.save)
        sinks.append(rr.FileSink(config.save))
        if files.max_bytes:
            later = f"{files.path(1).name}, {files.path(2).name}, ..."
            where.append(
                f"saving to {config.save} (continued in {later} every {config.max_mb:g} MB; "
                f"the newest {config.keep} files kept)"
            )
        else:
            where.append(f"saving to {config.save}")
    server = None
    if config.serve:
        server, grpc_url = serve(config.bind, config.web_port, config.grpc_port)
        sinks.append(rr.GrpcSink(grpc_url))
        # A wildcard bind is not an address a browser can open: announce loopback instead.
        host = "127.0.0.1" if config.bind in ("0.0.0.0", "::") else config.bind
        web_url = f"http://{host}:{config.web_port}/?url={quote(grpc_url, safe=':/')}"
        where.append(
            f"serving the web viewer at {web_url} (gRPC at {grpc_url}; both bound to {config.bind})"
        )
    if config.spawn:
        if config.serve:
            spawn_viewer([f"rerun+http://127.0.0.1:{config.grpc_port}/proxy"])
            where.append("spawned a viewer connected to the server")
        else:
            spawn_viewer(["--port", str(config.grpc_port)])
            url = f"rerun+http://127.0.0.1:{config.grpc_port}/proxy"
            sinks.append(rr.GrpcSink(url))
            where.append(f"spawned a viewer listening at {url}")
    if config.viewer_url is not None:
        sinks.append(rr.GrpcSink(config.viewer_url))
        where.append(f"streaming to the viewer at {config.viewer_url}")
    try:
        stream.set_sinks(*sinks)
    except (RuntimeError, ValueError) as exc:
        if server is not None:
            server.kill()
        raise ApprenticeError(f"cannot open the mirror's outputs: {exc}") from None
    stream.send_recording_name(name)
    live = tuple(sinks[1:] if config.save is not None else sinks)
    return Recording(stream, where, web_url, server, files, live)
