"""A recording torn by a full disk or by a killed mirror is mended so it verifies."""

from __future__ import annotations

import subprocess
import sys
import threading
from pathlib import Path

import rerun as rr

from services.mirror.diskfull import SpaceWatch, mend
from services.mirror.viewers import server_executable

RERUN = server_executable()


def verifies(path: Path) -> bool:
    done = subprocess.run(
        [str(Path(sys.executable).parent / "rerun"), "rrd", "verify", str(path)],
        capture_output=True,
        text=True,
        check=False,
    )
    return done.returncode == 0 and "Verification failed" not in done.stderr


def torn_recording(path: Path) -> None:
    """A recording whose file lost its end (as a full disk or a SIGKILL leaves it)."""
    stream = rr.RecordingStream("apprentice")
    stream.set_sinks(rr.FileSink(path))
    for i in range(3000):
        stream.set_time("t", sequence=i)
        stream.log("x", rr.Scalars([float(i)]))
    stream.flush()
    stream.disconnect()
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def test_a_torn_file_is_mended_and_verifies(tmp_path: Path) -> None:
    path = tmp_path / "r1-1.rrd"
    torn_recording(path)
    assert not verifies(path)
    thread = mend(path, RERUN)
    assert isinstance(thread, threading.Thread)
    thread.join(120)
    assert verifies(path) and not list(tmp_path.glob("*.mending"))


def test_the_file_of_a_killed_mirror_is_mended_by_the_next(tmp_path: Path) -> None:
    first = tmp_path / "r1-1.rrd"
    torn_recording(first)
    (tmp_path / "r1-1.rrd.lock").touch()  # its lock, held by nobody now: the mirror died
    alive = tmp_path / "r1-2.rrd"
    torn_recording(alive)
    held = SpaceWatch.starting(alive, RERUN)  # a living mirror holds r1-2's lock
    watch = SpaceWatch.starting(tmp_path / "r1-3.rrd", RERUN)  # r1-1 is mended once
    for thread in threading.enumerate():
        if thread.name == "mend-rrd":
            thread.join(120)
    assert verifies(first) and not verifies(alive)  # a living mirror's file is left alone
    watch.release()
    held.release()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r1-1.rrd", "r1-2.rrd"]
