"""Helpers of the deployment tests: processes with logs to files, and a scripted teacher.

No tests here. :class:`Proc` runs a command with its output in files the test can poll;
:class:`Teacher` drives a short demonstration over the bus with ``protocol.session.request``,
exactly as the console would.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import psutil
import zenoh

from protocol import keys
from protocol.errors import ApprenticeError
from protocol.messages import DemoCommand, Point, RobotState, WaypointsCommand, decode
from protocol.session import ZenohOptions, open_session, request

#: Hallway, out into the room, south-east: the hallway exit gives a boundary.
DRIVE = ((3.8, 1.8), (6.3, 1.8), (7.8, 0.75))
FEATURES = ("wall.left", "wall.right")
VENV_BIN = str(Path(sys.executable).parent)


def wait_until(check: Callable[[], Any], timeout: float, what: str, step: float = 0.05) -> Any:
    """Poll ``check`` until it returns something truthy; fail naming ``what`` after ``timeout``."""
    deadline = time.monotonic() + timeout
    while True:
        value = check()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(step)


class Proc:
    """A command run in the background, stdout and stderr each in a file under ``folder``."""

    def __init__(
        self,
        name: str,
        argv: Sequence[str],
        folder: Path,
        env: Mapping[str, str] | None = None,
    ) -> None:
        self.name = name
        self.out_path = folder / f"{name}.out"
        self.err_path = folder / f"{name}.err"
        full_env = dict(os.environ if env is None else env)
        full_env["PATH"] = VENV_BIN + os.pathsep + full_env.get("PATH", "")
        full_env["PYTHONUNBUFFERED"] = "1"
        with open(self.out_path, "wb") as out, open(self.err_path, "wb") as err:
            self.popen = subprocess.Popen(
                list(argv), stdin=subprocess.DEVNULL, stdout=out, stderr=err, env=full_env
            )

    @property
    def pid(self) -> int:
        """The process id."""
        return self.popen.pid

    def out(self) -> str:
        """Everything printed to stdout so far."""
        return self.out_path.read_text(errors="replace")

    def err(self) -> str:
        """Everything printed to stderr so far."""
        return self.err_path.read_text(errors="replace")

    def json_lines(self) -> list[dict[str, Any]]:
        """The complete JSON lines of stdout so far."""
        lines = self.out().splitlines(keepends=True)
        return [json.loads(line) for line in lines if line.endswith("\n") and line.strip()]

    def wait_for(self, text: str, timeout: float, stream: str = "out") -> None:
        """Wait until ``text`` appears in stdout (or ``stream="err"``); fail if it exits first."""

        def seen() -> bool:
            if text in (self.out() if stream == "out" else self.err()):
                return True
            if self.popen.poll() is not None:
                raise AssertionError(
                    f"{self.name} exited with {self.popen.returncode} before printing {text!r}:\n"
                    f"{self.err()[-3000:]}"
                )
            return False

        wait_until(seen, timeout, f"{text!r} from {self.name}")

    def interrupt(self, timeout: float = 20.0) -> int:
        """SIGINT, then wait; SIGKILL if it does not exit within ``timeout``. Its exit code."""
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait()
            raise AssertionError(f"{self.name} ignored SIGINT for {timeout:g} s") from None

    def descendants(self) -> list[psutil.Process]:
        """Every process below this one now."""
        try:
            return psutil.Process(self.pid).children(recursive=True)
        except psutil.NoSuchProcess:
            return []


def gone(processes: Sequence[psutil.Process]) -> bool:
    """Whether none of ``processes`` is still running (zombies awaiting reaping count as gone)."""
    for proc in processes:
        try:
            if proc.is_running() and proc.status() != psutil.STATUS_ZOMBIE:
                return False
        except psutil.NoSuchProcess:
            continue
    return True


def kill_all(processes: Sequence[psutil.Process]) -> None:
    """SIGKILL what is left of ``processes`` (cleanup after a failed test)."""
    for proc in processes:
        with contextlib.suppress(psutil.NoSuchProcess):
            proc.kill()


class Teacher:
    """A scripted teacher on its own session: start a demonstration, drive, stop."""

    def __init__(self, options: ZenohOptions, robot: str = "r1") -> None:
        self.robot = robot
        self.session = open_session(options)
        self._lock = threading.Lock()
        self._state: RobotState | None = None
        self._subscriber = self.session.declare_subscriber(keys.state_key(robot), self._on_state)

    def _on_state(self, sample: zenoh.Sample) -> None:
        state = decode(sample.payload.to_bytes(), RobotState)
        with self._lock:
            self._state = state

    def state(self) -> RobotState | None:
        """The newest robot state."""
        with self._lock:
            return self._state

    def command(self, name: str, message: object, timeout: float = 20.0) -> str | None:
        """Send a command, retrying while nobody answers yet; the reply's demo id."""
        deadline = time.monotonic() + timeout
        while True:
            reply = request(self.session, keys.cmd_key(self.robot, name), message, timeout=2.0)
            if reply.accepted:
                return reply.demo
            if time.monotonic() > deadline:
                raise ApprenticeError(f"cmd/{name} refused: {reply.reason}")
            time.sleep(0.2)

    def start(self, features: Sequence[str] = FEATURES) -> str:
        """Start a demonstration recording ``features``; its id."""
        wait_until(self.state, 30.0, "the robot's first state")
        demo = self.command("demo", DemoCommand(action="start", features=list(features)))
        assert demo, "the feature service named no demonstration id"
        return demo

    def drive(self, points: Sequence[tuple[float, float]] = DRIVE) -> int:
        """Queue the whole drive at once; the task count the robot must reach."""
        state = self.state()
        assert state is not None
        target = state.tasks_done + len(points)
        command = WaypointsCommand(action="append", points=[Point(x=x, y=y) for x, y in points])
        self.command("waypoints", command)
        return target

    def wait_parked(self, target: int, timeout: float = 60.0) -> float:
        """Wait until ``target`` tasks are done and sim time stopped; that sim time."""

        def done() -> bool:
            state = self.state()
            if state is None or state.tasks_pending or state.nav != "idle":
                return False
            return state.tasks_done >= target

        wait_until(done, timeout, f"the robot to finish its {target} tasks")
        last = -1.0
        while True:  # the robot brakes for a few ticks after its last task
            state = self.state()
            assert state is not None
            if state.t == last:
                return last
            last = state.t
            time.sleep(0.3)

    def stop(self) -> str | None:
        """Stop the demonstration."""
        return self.command("demo", DemoCommand(action="stop"))

    def close(self) -> None:
        """Undeclare and close the session."""
        self._subscriber.undeclare()
        self.session.close()


def boundaries(events: Sequence[dict[str, Any]], demo: str) -> list[dict[str, Any]]:
    """The boundary events of ``demo`` among watch's JSON lines."""
    return [e for e in events if e.get("type") == "boundary" and e.get("demo") == demo]


def summary(events: Sequence[dict[str, Any]], demo: str) -> dict[str, Any] | None:
    """The demo-summary event of ``demo`` among watch's JSON lines, if printed yet."""
    found = [e for e in events if e.get("type") == "demo-summary" and e.get("demo") == demo]
    return found[0] if found else None


def essentials(boundary: dict[str, Any]) -> tuple[int, float, tuple[str, ...]]:
    """What must match between an online and an offline boundary: index, time, features."""
    return boundary["index"], round(boundary["t"], 6), tuple(sorted(boundary["features"]))
