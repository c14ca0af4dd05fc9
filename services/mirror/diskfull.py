"""A saved recording through a full disk: a new file once space returns, the torn one mended.

Rerun's file sink stops for good when a write fails, and the file it leaves has no footer
(``rerun rrd verify``: "Missing RRD footer"). :class:`SpaceWatch` looks at the free space
of the recording's folder once per :data:`CHECK_PERIOD`: once it ran out, and then came
back, the recording continues in the next file segment (as when a file reaches its size
cap), and :func:`mend` rewrites the torn file from what can be read of it (``rerun rrd
merge``), so every kept ``.rrd`` verifies; so is the file a killed mirror left. Reported
once when space runs out, once when it is back.
"""

from __future__ import annotations

import fcntl
import logging
import os
import re
import shutil
import subprocess
import threading
import time
from pathlib import Path

log = logging.getLogger("apprentice.mirror")

#: How often (wall s) the free space is looked at.
CHECK_PERIOD = 1.0
#: Less free than this: the file sink's writes are failing (or about to).
STARVED_BYTES = 1 << 20
#: At least this free again: the recording continues in a new file.
ROOM_BYTES = 8 << 20
#: How long the torn file's size must stay still (its sink finished) before it is mended.
SETTLE = 1.0


class SpaceWatch:
    """Tells when the folder of a recording ran out of space and then had room again."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.starved = False
        self._checked = -CHECK_PERIOD
        self._lock: int | None = None  # held while this recording lives
        self._lock_file = folder / ".unused.lock"

    @classmethod
    def starting(cls, first: Path, rerun: str | None) -> SpaceWatch:
        """The watch of the recording to ``first``; mends what a killed mirror left.

        Each recording holds a lock on ``FILE.rrd.lock`` while its mirror lives. A file
        of the folder whose recording's lock nobody holds, that does not verify, was left
        unfinished by a mirror that was killed: it is mended on a helper thread.
        """
        watch = cls(first.parent)
        watch._lock_file = _lock_path(first)
        watch._lock = _hold(watch._lock_file)
        others = [p for p in first.parent.glob("*.rrd") if _lock_path(p) != watch._lock_file]
        for lock in sorted({_lock_path(p) for p in others}) if rerun is not None else []:
            fd = _take_abandoned(lock)  # held while mending: no other mirror mends it too
            if fd is not None:
                files = [p for p in others if _lock_path(p) == lock]
                threading.Thread(
                    target=_mend_if_torn, args=(files, lock, fd, rerun), name="mend-rrd"
                ).start()
        return watch

    def release(self) -> None:
        """The recording was finished whole: drop its lock (nothing to mend later)."""
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None
            self._lock_file.unlink(missing_ok=True)

    def room_again(self, now: float | None = None) -> bool:
        """True once, when space came back after running out (looked at once a period)."""
        now = time.monotonic() if now is None else now
        if now - self._checked < CHECK_PERIOD:
            return False
        self._checked = now
        try:
            free = shutil.disk_usage(self.folder).free
        except OSError:
            return False
        if not self.starved and free < STARVED_BYTES:
            self.starved = True
            log.warning(
                "the disk of %s is full (%d bytes free): the recording file is cut here; "
                "it continues in a new file when space returns",
                self.folder,
                free,
            )
        elif self.starved and free >= ROOM_BYTES:
            self.starved = False
            return True
        return False


def mend(path: Path, rerun: str | None) -> threading.Thread | None:
    """Rewrite the torn ``path`` from what can be read of it, on a helper thread."""
    if rerun is None:
        log.warning("%s was torn by a full disk and no rerun binary can mend it", path)
        return None
    thread = threading.Thread(target=_mend, args=(path, rerun), name="mend-rrd")
    thread.start()
    return thread


def _lock_path(path: Path) -> Path:
    """The lock of the recording ``path`` belongs to (``FILE.0003.rrd``: ``FILE.rrd.lock``)."""
    stem = re.sub(r"\.\d{4,}$", "", path.stem)
    return path.with_name(f"{stem}{path.suffix}.lock")


def _hold(lock: Path) -> int | None:
    try:
        fd = os.open(lock, os.O_CREAT | os.O_RDWR, 0o644)
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return None
    return fd  # kept open (and locked) for the life of the process


def _take_abandoned(lock: Path) -> int | None:
    """The lock ``lock``, locked, if no living mirror holds it (else None)."""
    if not lock.exists():
        return None  # not written by a mirror that locks: leave it alone
    try:
        fd = os.open(lock, os.O_RDWR)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None  # held: its mirror lives (or another mirror is mending it)
    return fd


def _mend_if_torn(paths: list[Path], lock: Path, fd: int, rerun: str) -> None:
    try:
        for path in paths:
            try:
                verify = subprocess.run(
                    [rerun, "rrd", "verify", str(path)], capture_output=True, timeout=300
                )
            except (OSError, subprocess.TimeoutExpired):
                continue
            if verify.returncode != 0 or b"Verification failed" in verify.stderr:
                log.warning("%s was left unfinished (its mirror was killed?): mending it", path)
                _mend(path, rerun)
        lock.unlink(missing_ok=True)  # looked at once: not again
    finally:
        os.close(fd)


def _mend(path: Path, rerun: str) -> None:
    last = -1
    while True:  # the old sink may still be finishing the file
        try:
            size = path.stat().st_size
        except OSError:
            return
        if size == last:
            break
        last = size
        time.sleep(SETTLE)
    mended = path.with_name(path.name + ".mending")
    try:
        done = subprocess.run(
            [rerun, "rrd", "merge", str(path), "-o", str(mended)],
            capture_output=True,
            timeout=300,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        log.warning("cannot mend the torn %s: %s", path, exc)
        return
    if done.returncode != 0 or not mended.is_file():
        mended.unlink(missing_ok=True)
        err = done.stderr.decode(errors="replace").strip()[-300:]
        log.warning("cannot mend the torn %s: %s", path, err)
        return
    os.replace(mended, path)
    log.info("mended %s: it opens and verifies again", path)
