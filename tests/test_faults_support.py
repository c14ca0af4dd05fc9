"""The stack the fault tests break: a router and every service as its own process.

No tests here. :class:`Stack` runs a Zenoh router (restartable on its port), the robot,
feature, segmenter and mirror services as ``apprentice <service>`` subprocesses
connected to it, ``apprentice watch --json`` to see what a user sees, and a scripted
:class:`~test_up_support.Teacher`. :func:`judge` holds a finished demonstration to the
ground truth: the feature log on disk and ``apprentice segment`` run over it.
"""

from __future__ import annotations

import contextlib
import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from conftest import free_port
from test_up_support import Proc, Teacher, boundaries, essentials, summary, wait_until

from protocol.session import ZenohOptions

APPRENTICE = [sys.executable, "-m", "services.cli"]
SERVICES = ("robot", "features", "segmenter", "mirror")
#: Every demonstration has its summary this soon after its fault cleared (the issue's bar).
SUMMARY_WITHIN = 5.0

_ROUTER = """
import json, signal, sys, threading, zenoh
stop = threading.Event()
for sig in (signal.SIGINT, signal.SIGTERM):
    signal.signal(sig, lambda *_: stop.set())
conf = zenoh.Config()
conf.insert_json5("mode", '"router"')
conf.insert_json5("listen/endpoints", json.dumps([sys.argv[1]]))
conf.insert_json5("scouting/multicast/enabled", "false")
with zenoh.open(conf):
    print("router up", flush=True)
    stop.wait()
"""


class Stack:
    """A router and the four services on their own processes, outputs under ``out``."""

    def __init__(self, folder: Path, out: Path, *, speed: float = 5.0) -> None:
        self.folder = folder
        self.out = out
        self.speed = speed
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.procs: dict[str, Proc] = {}
        self.starts: dict[str, int] = {}
        self.router: Proc | None = None
        self.watch: Proc | None = None
        self.teacher: Teacher | None = None

    def argv(self, service: str) -> list[str]:
        """``apprentice <service> ...`` as ``apprentice up`` would start it."""
        common = ["--robot", "r1", "--mode", "client", "--connect", self.endpoint]
        common += ["--no-multicast", "--log-level", "INFO"]
        extra = {
            "robot": ["--world", "single-room", "--seed", "0", "--speed", f"{self.speed:g}"],
            "features": ["--log-dir", str(self.out / "logs")],
            "segmenter": [],
            "mirror": ["--save", str(self.out / "recordings" / f"r1-{self.starts[service]}.rrd")],
        }[service]
        return [*APPRENTICE, service, *extra, *common]

    def start_router(self) -> None:
        """Start (or restart) the router on the stack's endpoint."""
        number = self.starts.get("router", 0) + 1
        self.starts["router"] = number
        self.router = Proc(
            f"router-{number}", [sys.executable, "-c", _ROUTER, self.endpoint], self.folder
        )
        self.router.wait_for("router up", 30)

    def start(self, service: str) -> Proc:
        """Start (or restart) ``service``; its process."""
        self.starts[service] = self.starts.get(service, 0) + 1
        (self.out / "recordings").mkdir(parents=True, exist_ok=True)
        proc = Proc(f"{service}-{self.starts[service]}", self.argv(service), self.folder)
        self.procs[service] = proc
        return proc

    def up(self) -> None:
        """Router, services, watch and teacher; returns once the robot streams state."""
        self.start_router()
        for service in SERVICES:
            self.start(service)
        self.watch = Proc(
            "watch",
            [*APPRENTICE, "watch", "--json", "--connect", self.endpoint, "--no-multicast"],
            self.folder,
        )
        options = ZenohOptions(mode="client", connect=(self.endpoint,), multicast=False)
        self.teacher = Teacher(options)
        wait_until(self.teacher.state, 90, "the robot's first state")
        self.wait_alive(SERVICES)

    def wait_alive(self, services: tuple[str, ...], timeout: float = 60.0) -> None:
        """Wait until each of ``services`` logged that it is up."""
        marks = {
            "robot": "robot r1 in world",
            "features": "got the map of world",
            "segmenter": "segmenter for r1",
            "mirror": "saving to",
        }
        for service in services:
            self.procs[service].wait_for(marks[service], timeout, stream="err")

    def kill(self, service: str) -> None:
        """SIGKILL ``service`` and reap it."""
        proc = self.procs[service].popen
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)

    @contextmanager
    def stopped(self, service: str) -> Iterator[None]:
        """``service`` frozen with SIGSTOP for the body, then SIGCONT."""
        proc = self.procs[service].popen
        proc.send_signal(signal.SIGSTOP)
        try:
            yield
        finally:
            proc.send_signal(signal.SIGCONT)

    def down(self) -> None:
        """Stop everything (SIGINT, then SIGKILL), the router last."""
        if self.teacher is not None:
            self.teacher.close()
        for proc in [*self.procs.values(), self.watch]:
            if proc is not None and proc.popen.poll() is None:
                proc.popen.send_signal(signal.SIGCONT)
                _interrupt(proc)
        if self.router is not None:
            _interrupt(self.router)

    def events(self) -> list[dict[str, Any]]:
        """What watch printed so far."""
        assert self.watch is not None
        return self.watch.json_lines()


def _interrupt(proc: Proc) -> None:
    with contextlib.suppress(AssertionError):  # killed after the timeout: nothing is left
        proc.interrupt(timeout=20)


def wait_summary(stack: Stack, demo: str, timeout: float = SUMMARY_WITHIN) -> dict[str, Any]:
    """The final (not interrupted) summary of ``demo`` once watch printed it."""

    def final() -> dict[str, Any] | None:
        found = [
            e
            for e in stack.events()
            if e.get("type") == "demo-summary"
            and e.get("demo") == demo
            and not e.get("reason", "").startswith("interrupted")
        ]
        return found[-1] if found else None

    return wait_until(final, timeout, f"the summary of {demo}")


def offline(log: Path) -> dict[str, Any]:
    """``apprentice segment --json`` over ``log``."""
    run = subprocess.run(
        [*APPRENTICE, "segment", "--json", str(log)],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    result: dict[str, Any] = json.loads(run.stdout)
    return result


def log_frames(log: Path) -> list[dict[str, Any]]:
    """The whole frame lines of a feature log (a torn last line is not one)."""
    lines = log.read_bytes().split(b"\n")[1:-1]
    return [json.loads(line) for line in lines if line.strip()]


def judge(stack: Stack, demo: str, found: dict[str, Any]) -> dict[str, Any]:
    """:func:`judge_log` of ``demo`` in the stack's output folder, as watch saw it."""
    return judge_log(stack.out, stack.events(), demo, found)


def judge_log(
    out: Path, events: list[dict[str, Any]], demo: str, found: dict[str, Any]
) -> dict[str, Any]:
    """Hold ``demo``'s summary ``found`` to its log under ``out``; what was measured.

    Live boundaries (watch's ``events``), the summary's and ``apprentice segment``'s on
    the log are the same; every frame in the log was used, and the numbers the summary
    lists as missed are not in the log.
    """
    log = out / "logs" / f"r1-{demo}.features.jsonl"
    frames = log_frames(log)
    expected = offline(log)
    want = [essentials(b) for b in expected["boundaries"]]
    assert [essentials(b) for b in found["boundaries"]] == want, (found, expected)
    live = [essentials(b) for b in boundaries(events, demo)]
    assert live == want, (live, want)
    assert found["frames"] == len(frames) == expected["frames"], (found["frames"], len(frames))
    in_log = {f["seq"] for f in frames}
    missed = {g["seq"] + i for g in found.get("gaps", []) for i in range(g["count"])}
    assert not in_log & missed, sorted(in_log & missed)[:10]
    return {"frames": len(frames), "boundaries": len(want), "missed": len(missed)}


def demo_started(stack: Stack, demo: str) -> bool:
    """Whether watch printed ``demo``'s start."""
    return any(e.get("type") == "demo-started" and e.get("demo") == demo for e in stack.events())


def now() -> float:
    """The wall clock the 5 s bar is measured with."""
    return time.monotonic()


__all__ = ["Stack", "judge", "judge_log", "now", "summary", "wait_summary"]
