"""Faults under a running stack: nothing recorded is lost, live equals offline.

One stack (router, robot, features, segmenter, mirror: each its own process, as in
:mod:`test_faults_support`) serves every fault in turn, one demonstration each, so the
faults also follow each other the way they would in a long session. Each demonstration
is held to the ground truth: the feature log on disk and ``apprentice segment`` over it
(:func:`test_faults_support.judge`), and its summary must come within 5 s of the fault
clearing (or of the death). The faults: two forgeries on the open bus (a frame numbered
``seq + 1_000_000``, two scans at ``t = 1e9`` back to back), SIGSTOP of each service,
a router restart, kill -9 of each service (restarted as ``apprentice up`` would), and a
full output folder for 10 s (a tmpfs; skipped where none can be mounted).
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import msgspec
import pytest
from test_faults_support import SUMMARY_WITHIN, Stack, judge, now, wait_summary
from test_up_support import DRIVE, wait_until

from protocol import keys
from protocol.messages import FeatureFrame, Scan, decode, encode
from protocol.session import JSON

pytestmark = pytest.mark.slow

BACK = ((6.3, 1.8), (3.8, 1.8))
MEASURED: dict[str, Any] = {}


def _mount_tmpfs(where: Path, megabytes: int) -> bool:
    where.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={megabytes}m", "tmpfs", str(where)],
        capture_output=True,
        check=False,
    )
    return done.returncode == 0


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    folder = tmp_path_factory.mktemp("faults")
    out = folder / "out"
    mounted = _mount_tmpfs(out, 96)
    running = Stack(folder, out)
    running.tmpfs = mounted  # type: ignore[attr-defined]
    try:
        running.up()
        yield running
    finally:
        running.down()
        if mounted:
            subprocess.run(["umount", "-l", str(out)], check=False)


class Drive:
    """Alternates the drive out of the hallway and back, so each demonstration moves."""

    outward = True


def demonstrate(stack: Stack, fault: Callable[[], None], *, stop: bool = True) -> dict[str, Any]:
    """One demonstration with ``fault`` in its middle; its summary, judged."""
    teacher = stack.teacher
    assert teacher is not None
    demo = teacher.start()
    target = teacher.drive(DRIVE if Drive.outward else BACK)
    Drive.outward = not Drive.outward
    frames_of(stack, demo, 10)
    fault()
    if stop:
        wait_done(stack, target)
        frames_of(stack, demo, 5)  # frames after the fault reach the log
        cleared = now()
        teacher.stop()
    else:
        cleared = now()
    found = wait_summary(stack, demo, SUMMARY_WITHIN + 60 * (not stop))
    latency = round(now() - cleared, 2)
    measured = judge(stack, demo, found)
    measured["summary after (s)"] = latency
    measured["reason"] = found["reason"]
    return {"demo": demo, **measured}


def wait_done(stack: Stack, target: int, timeout: float = 90.0) -> None:
    """Wait until the robot has done ``target`` tasks and is idle (its clock runs on)."""
    assert stack.teacher is not None
    teacher = stack.teacher

    def done() -> bool:
        state = teacher.state()
        return (
            state is not None
            and not state.tasks_pending
            and state.nav == "idle"
            and state.tasks_done >= target
        )

    wait_until(done, timeout, f"the robot to finish its {target} tasks")


def frames_of(stack: Stack, demo: str, count: int, timeout: float = 60.0) -> None:
    """Wait until ``count`` more frames of ``demo`` are in its log."""
    log = stack.out / "logs" / f"r1-{demo}.features.jsonl"

    def lines() -> int:
        return log.read_bytes().count(b"\n") if log.exists() else 0

    start = lines()
    wait_until(lambda: lines() >= start + count, timeout, f"{count} frames of {demo} logged")


def latest(stack: Stack, key: str, kind: type[Any]) -> Any:
    """The next message on ``key``, decoded (from the teacher's session)."""
    assert stack.teacher is not None
    got: list[Any] = []
    sub = stack.teacher.session.declare_subscriber(
        key, lambda s: got.append(decode(s.payload.to_bytes(), kind))
    )
    try:
        wait_until(lambda: got, 30, f"a message on {key}")
    finally:
        sub.undeclare()
    return got[-1]


def record(name: str, result: dict[str, Any]) -> None:
    MEASURED[name] = result
    print(f"fault {name}: {result}")


def test_a_forged_frame_number_changes_nothing(stack: Stack) -> None:
    def forge() -> None:
        frame = latest(stack, keys.features_key("r1"), FeatureFrame)
        assert isinstance(frame, FeatureFrame) and frame.demo is not None
        forged = msgspec.structs.replace(frame, seq=frame.seq + 1_000_000, t=frame.t + 0.05)
        assert stack.teacher is not None
        stack.teacher.session.put(keys.features_key("r1"), encode(forged), encoding=JSON)

    result = demonstrate(stack, forge)
    assert result["missed"] == 0 and result["reason"] == "ended"
    record("forged seq", result)


def test_two_forged_scans_change_nothing(stack: Stack) -> None:
    def forge() -> None:
        scan = latest(stack, keys.scan_key("r1"), Scan)
        assert stack.teacher is not None
        for _ in range(2):
            forged = msgspec.structs.replace(scan, t=1e9)
            stack.teacher.session.put(keys.scan_key("r1"), encode(forged), encoding=JSON)

    result = demonstrate(stack, forge)
    assert result["missed"] == 0 and result["reason"] == "ended"
    record("two forged scans", result)


@pytest.mark.parametrize(("service", "seconds"), [("robot", 3), ("segmenter", 3), ("mirror", 3)])
def test_a_stopped_service_loses_nothing(stack: Stack, service: str, seconds: float) -> None:
    def freeze() -> None:
        with stack.stopped(service):
            time.sleep(seconds)

    result = demonstrate(stack, freeze)
    assert result["reason"] == "ended"
    record(f"SIGSTOP {service} {seconds} s", result)


def test_a_feature_service_stopped_past_its_lease_loses_nothing(stack: Stack) -> None:
    # 16 s: past Zenoh's 10 s lease, so its liveliness goes away and comes back: the
    # demonstration is interrupted, then resumed by the frames after the stall.
    def freeze() -> None:
        with stack.stopped("features"):
            time.sleep(16)

    result = demonstrate(stack, freeze)
    assert result["reason"] == "ended"
    record("SIGSTOP features 16 s", result)


def test_a_router_restart_loses_nothing(stack: Stack) -> None:
    def restart() -> None:
        assert stack.router is not None
        stack.router.popen.kill()
        stack.router.popen.wait(30)
        time.sleep(2)
        stack.start_router()

    result = demonstrate(stack, restart)
    assert result["reason"] == "ended"
    record("router restart", result)


@pytest.mark.parametrize("service", ["segmenter", "mirror"])
def test_a_killed_service_restarted_loses_nothing(stack: Stack, service: str) -> None:
    def kill() -> None:
        stack.kill(service)
        stack.start(service)
        stack.wait_alive((service,))

    result = demonstrate(stack, kill)
    assert result["reason"] == "ended"
    record(f"kill -9 {service}", result)


def test_a_killed_feature_service_is_closed_from_its_log(stack: Stack) -> None:
    died: list[float] = []

    def kill() -> None:
        demo = current_demo(stack)
        stack.kill("features")
        died.append(now())
        # The segmenter closes the demonstration (its source is gone) within seconds ...
        wait_until(lambda: interrupted(stack, demo), SUMMARY_WITHIN, "a summary after the death")
        died.append(now())
        stack.start("features")  # ... and the restarted service closes it from its log
        stack.wait_alive(("features",))

    result = demonstrate(stack, kill, stop=False)
    assert result["reason"] == "ended"
    result["interrupted after (s)"] = round(died[1] - died[0], 2)
    record("kill -9 features", result)


def interrupted(stack: Stack, demo: str) -> bool:
    return any(
        e.get("type") == "demo-summary"
        and e.get("demo") == demo
        and e.get("reason", "").startswith("interrupted")
        for e in stack.events()
    )


def current_demo(stack: Stack) -> str:
    started = [e["demo"] for e in stack.events() if e.get("type") == "demo-started"]
    return str(started[-1])


def test_a_full_output_folder_for_10_s_loses_no_published_frame(stack: Stack) -> None:
    if not getattr(stack, "tmpfs", False):
        pytest.skip("no tmpfs could be mounted here (needs root): the full-disk fault")
    filler = stack.out / "filler"
    before = stack.procs["features"].err().count("cannot write the feature log")

    def fill() -> None:
        with open(filler, "wb") as out, contextlib.suppress(OSError):
            while True:
                out.write(b"\0" * (1 << 20))
                out.flush()
        time.sleep(10)
        filler.unlink()

    result = demonstrate(stack, fill)
    assert result["reason"] == "ended"
    lines = stack.procs["features"].err().count("cannot write the feature log") - before
    result["write-failure lines"] = lines
    assert 1 <= lines <= 3, stack.procs["features"].err()[-3000:]
    record("full disk 10 s", result)


def test_a_killed_robot_ends_the_recording_with_its_summary(stack: Stack) -> None:
    def kill() -> None:
        stack.kill("robot")
        stack.start("robot")
        stack.wait_alive(("robot",))  # the fault clears: the robot is back

    result = demonstrate(stack, kill, stop=False)
    assert result["summary after (s)"] <= SUMMARY_WITHIN
    record("kill -9 robot", result)


def test_every_kept_recording_verifies(stack: Stack) -> None:
    folder = stack.out / "recordings"
    current = stack.procs["mirror"]
    # Files torn by the full disk or left by the killed mirror are mended on a helper
    # thread of the running mirror: each earlier file must come to verify.
    earlier = [p for p in folder.glob("*.rrd") if p.stat().st_mtime < time.time() - 5]
    wait_until(lambda: not unverified(earlier), 120, "the earlier recordings to verify", 2.0)
    current.interrupt(timeout=30)
    bad = unverified(sorted(folder.glob("*.rrd")))
    print("measured:", MEASURED)
    assert not bad, bad
    assert not list(folder.glob("*.mending"))


def unverified(paths: list[Path]) -> list[tuple[str, str]]:
    """The files among ``paths`` that ``rerun rrd verify`` refuses, with why."""
    bad = []
    for path in paths:
        verify = subprocess.run(
            [str(Path(sys.executable).parent / "rerun"), "rrd", "verify", str(path)],
            capture_output=True,
            text=True,
            check=False,
        )
        if verify.returncode != 0 or "Verification failed" in verify.stderr:
            bad.append((path.name, verify.stderr[-300:]))
    return bad
