"""Start the services a scripted demonstration needs, over loopback Zenoh.

By default each service is its own process (``python -m services.cli <service> ...``),
exactly what a user would start by hand; with ``in_process`` each runs its
``run(session, config, stop)`` in a thread of this process on its own Zenoh session.
Either way the demo's own session listens on a free loopback port, every service
connects to it, and multicast scouting is off, so two demos never see each other.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import zenoh

from protocol.errors import ApprenticeError
from protocol.session import ZenohOptions, open_session
from services.launch import inprocess, launcher

log = logging.getLogger("apprentice.demo")

#: Services a demo starts, in start order.
SERVICES = launcher.SERVICES


def free_port() -> int:
    """A TCP port the OS says is free on 127.0.0.1 right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@dataclass(frozen=True)
class DemoRun:
    """What to start for one scenario run."""

    world: str
    out_dir: Path
    robot: str = "r1"
    seed: int = 0
    realtime: bool = False
    mirror: bool = True
    log_level: str = "WARNING"
    #: Extra flags for the segmenter service (a named option, e.g. ``--step-floor 0.1``).
    segmenter_args: tuple[str, ...] = ()
    #: Extra flags for the robot service (a scenario's world parameters, start, noise).
    robot_args: tuple[str, ...] = ()

    def stack(self, endpoint: str) -> launcher.Launch:
        """The :class:`services.launch.launcher.Launch` of this run, on the demo's own bus."""
        return launcher.Launch(
            endpoint=endpoint,
            mode="peer",
            robot=self.robot,
            world=self.world,
            seed=self.seed,
            max_speed=not self.realtime,
            log_dir=self.out_dir,
            mirror=self.mirror,
            segmenter_args=self.segmenter_args,
            robot_args=self.robot_args,
            log_level=self.log_level,
        )

    def service_args(self, endpoint: str) -> dict[str, list[str]]:
        """Each service's command-line arguments (after ``apprentice <service>``)."""
        stack = self.stack(endpoint)
        return {name: stack.argv(name, save=self.rrd)[1:] for name in stack.services}

    @property
    def rrd(self) -> Path:
        """Where the mirror saves the Rerun recording."""
        return self.out_dir / "recording.rrd"

    @property
    def services(self) -> tuple[str, ...]:
        """The services this launch starts."""
        return self.stack("").services


@dataclass
class Running:
    """Services started for one run, and the demo's own (listening) session."""

    session: zenoh.Session
    endpoint: str
    services: tuple[str, ...]
    processes: dict[str, subprocess.Popen[bytes]] = field(default_factory=dict)
    threads: dict[str, threading.Thread] = field(default_factory=dict)
    stops: dict[str, threading.Event] = field(default_factory=dict)
    logs: list[IO[bytes]] = field(default_factory=list)
    errors: dict[str, BaseException] = field(default_factory=dict)
    #: Logger levels changed for in-process services, restored when the run stops.
    levels: dict[str, int] = field(default_factory=dict)

    def check(self) -> None:
        """Raise if a service has died (a process exited, a thread raised)."""
        for name, proc in self.processes.items():
            code = proc.poll()
            if code is not None:
                raise ApprenticeError(f"the {name} service exited with code {code} (see its log)")
        for name, exc in self.errors.items():
            raise ApprenticeError(f"the {name} service failed: {exc}") from exc


@contextlib.contextmanager
def start(launch: DemoRun, in_process: bool = False) -> Iterator[Running]:
    """Start the services of ``launch``; stop them all (cleanly, in reverse) on exit."""
    launch.out_dir.mkdir(parents=True, exist_ok=True)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    session = open_session(ZenohOptions(mode="peer", listen=(endpoint,), multicast=False))
    running = Running(session=session, endpoint=endpoint, services=launch.services)
    try:
        args = launch.service_args(endpoint)
        for name in launch.services:
            if in_process:
                _start_thread(running, name, args[name])
            else:
                _start_process(running, name, args[name], launch.out_dir / "logs")
        yield running
    finally:
        _stop_all(running)
        session.close()
        for name, level in running.levels.items():  # leave the process's logging as it was
            logging.getLogger(name).setLevel(level)


def _start_process(running: Running, name: str, argv: list[str], log_dir: Path) -> None:
    log_dir.mkdir(parents=True, exist_ok=True)
    out = open(log_dir / f"{name}.log", "wb")  # noqa: SIM115 - closed in _stop_all
    running.logs.append(out)
    cmd = launcher.command([name, *argv])
    log.debug("starting %s", " ".join(cmd))
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    running.processes[name] = subprocess.Popen(
        cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env
    )


def _start_thread(running: Running, name: str, argv: list[str]) -> None:
    stop = threading.Event()
    session_opts, run = inprocess.prepare(name, argv)
    # No basicConfig runs for a thread: give the service's logger the level its flag asks.
    level = argv[argv.index("--log-level") + 1] if "--log-level" in argv else "WARNING"
    logger = logging.getLogger(f"apprentice.{name}")
    running.levels.setdefault(logger.name, logger.level)
    logger.setLevel(level)
    service_session = open_session(session_opts)

    def body() -> None:
        try:
            run(service_session, stop)
        except BaseException as exc:  # reported by Running.check, never swallowed
            running.errors[name] = exc
            log.exception("the %s service failed", name)
        finally:
            service_session.close()

    thread = threading.Thread(target=body, name=f"demo-{name}", daemon=True)
    running.threads[name] = thread
    running.stops[name] = stop
    thread.start()


def _stop_all(running: Running, timeout: float = 15.0) -> None:
    # Reverse start order: the mirror and segmenter see the last messages before the robot goes.
    for name in reversed(running.services):
        proc = running.processes.get(name)
        if proc is not None and proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        if name in running.stops:
            running.stops[name].set()
    deadline = time.monotonic() + timeout
    for name in reversed(running.services):
        proc = running.processes.get(name)
        if proc is not None:
            try:
                proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("the %s service did not stop within %g s; killing it", name, timeout)
                proc.kill()
                proc.wait()
        thread = running.threads.get(name)
        if thread is not None:
            thread.join(max(0.1, deadline - time.monotonic()))
            if thread.is_alive():
                log.warning("the %s service thread did not stop within %g s", name, timeout)
    for handle in running.logs:
        handle.close()
