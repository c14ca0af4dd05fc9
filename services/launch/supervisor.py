"""Run a few child processes, restart those that die, and stop them all without leftovers.

Used by ``apprentice up``; nothing here knows about Zenoh or the services. Each child
runs in its own session (so its own process group): a Ctrl-C in the terminal reaches
only the supervisor, which then stops the children in order, and a stop signal sent to
the group reaches whatever the child started too. On Linux a child also gets
``PR_SET_PDEATHSIG`` (SIGTERM), so even a supervisor killed with SIGKILL leaves none
behind. Every line a child prints is handed to an ``output`` callback with its name.

Call :meth:`Supervisor.start`, then :meth:`Supervisor.poll` regularly from the thread
that started the children (the parent-death signal is tied to that thread), then
:meth:`Supervisor.stop`.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import IO

from protocol.bus import poll

log = logging.getLogger("apprentice.up")

#: argv of the child for its n-th start (0 for the first), so a restart can differ (a new file).
ArgvFactory = Callable[[int], Sequence[str]]
#: Where a child's output goes, line by line: ``write(service, line)``.
LineSink = Callable[[str, str], None]

# Runs before the child's real program: ask the kernel for SIGTERM when the parent dies,
# check the parent did not die already, then become the real program (same pid).
_WITH_PARENT_DEATH = (
    "import ctypes, os, signal, sys\n"
    "ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)\n"
    "if os.getppid() != int(sys.argv[1]): sys.exit(70)\n"
    "os.execvp(sys.argv[2], sys.argv[2:])\n"
)


@dataclass(frozen=True)
class RestartPolicy:
    """When a dead child is started again, and how long a stopping child may take."""

    max_restarts: int = 5
    backoff: float = 0.5
    backoff_max: float = 10.0
    stable_after: float = 60.0
    grace: float = 5.0

    def __post_init__(self) -> None:
        if self.max_restarts < 0:
            raise ValueError(f"max_restarts must be 0 or more, got {self.max_restarts}")
        if not (self.backoff >= 0 and self.backoff_max >= self.backoff and self.grace >= 0):
            raise ValueError("backoff, backoff_max and grace must be >= 0, backoff_max >= backoff")

    def delay(self, restarts: int) -> float:
        """Seconds to wait before restart number ``restarts + 1`` (doubling, capped)."""
        return float(min(self.backoff_max, self.backoff * (2**restarts)))


@dataclass(frozen=True)
class ChildSpec:
    """One supervised program: a name for logs, its argv per start, environment changes.

    ``env`` is applied on top of the supervisor's environment; a ``None`` value removes
    that variable.
    """

    name: str
    argv: ArgvFactory
    env: Mapping[str, str | None] | None = None


@dataclass
class _Child:
    spec: ChildSpec
    proc: subprocess.Popen[bytes] | None = None
    reader: threading.Thread | None = None
    starts: int = 0
    restarts: int = 0
    started_at: float = 0.0
    restart_at: float | None = None


@dataclass
class Supervisor:
    """Starts, watches, restarts and stops the children of ``specs``."""

    specs: Sequence[ChildSpec]
    policy: RestartPolicy = field(default_factory=RestartPolicy)
    output: LineSink | None = None
    failed: str | None = None
    _children: list[_Child] = field(default_factory=list)

    def start(self) -> None:
        """Start every child, in order."""
        self._children = [_Child(spec) for spec in self.specs]
        for child in self._children:
            self._spawn(child)

    def pids(self) -> dict[str, int]:
        """The pid of every child running now, by name."""
        return {c.spec.name: c.proc.pid for c in self._children if c.proc is not None}

    def restarts(self) -> dict[str, int]:
        """How many times each child was restarted since it last ran stably."""
        return {c.spec.name: c.restarts for c in self._children}

    def poll(self, now: float | None = None) -> None:
        """Reap children that exited, schedule and perform restarts; sets :attr:`failed`."""
        now = time.monotonic() if now is None else now
        for child in self._children:
            if child.proc is not None:
                if not _exited(child.proc):
                    continue
                code = _reap_group(child.proc)
                self._reaped(child)
                self._died(child, code, now)
            if child.restart_at is not None and now >= child.restart_at and self.failed is None:
                child.restart_at = None
                self._spawn(child)

    def stop(self) -> None:
        """SIGTERM every child's process group, SIGKILL what is left after the grace period."""
        running = [c for c in self._children if c.proc is not None]
        for child in reversed(running):  # reverse start order: consumers go first
            _signal_group(child.proc, signal.SIGTERM)  # type: ignore[arg-type]
        deadline = time.monotonic() + self.policy.grace
        for child in reversed(running):
            proc = child.proc
            assert proc is not None
            poll(functools.partial(_exited, proc), deadline - time.monotonic(), interval=0.02)
            if not _exited(proc):
                log.warning(
                    "%s did not stop within %g s of SIGTERM: killing it",
                    child.spec.name,
                    self.policy.grace,
                )
            _reap_group(proc)
            self._reaped(child)
        for child in self._children:
            child.restart_at = None

    def _spawn(self, child: _Child) -> None:
        argv = [str(arg) for arg in child.spec.argv(child.starts)]
        env = dict(os.environ)
        for key, value in (child.spec.env or {}).items():
            if value is None:
                env.pop(key, None)
            else:
                env[key] = value
        env["PYTHONUNBUFFERED"] = "1"  # lines reach the log as they are printed
        if sys.platform.startswith("linux"):
            argv = [sys.executable, "-c", _WITH_PARENT_DEATH, str(os.getpid()), *argv]
        log.debug("starting %s: %s", child.spec.name, " ".join(argv))
        child.proc = subprocess.Popen(
            argv,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
        )
        child.starts += 1
        child.started_at = time.monotonic()
        assert child.proc.stdout is not None
        child.reader = threading.Thread(
            target=self._forward,
            args=(child.spec.name, child.proc.stdout),
            name=f"up-{child.spec.name}-output",
            daemon=True,
        )
        child.reader.start()

    def _forward(self, name: str, stream: IO[bytes]) -> None:
        with stream:
            for raw in stream:
                line = raw.decode(errors="replace").rstrip("\n")
                if self.output is not None:
                    self.output(name, line)

    def _reaped(self, child: _Child) -> None:
        if child.reader is not None:
            child.reader.join(timeout=2.0)  # the pipe closes with the process
        child.reader = None
        child.proc = None

    def _died(self, child: _Child, code: int, now: float) -> None:
        name = child.spec.name
        how = _describe_exit(code)
        if now - child.started_at >= self.policy.stable_after:
            child.restarts = 0  # it ran fine for a while: this is a new failure, not a loop
        if child.restarts >= self.policy.max_restarts:
            log.error(
                "%s %s; not restarting it again (%d restart(s), the limit of --max-restarts)",
                name,
                how,
                child.restarts,
            )
            self.failed = f"{name} {how} after {child.restarts} restart(s)"
            return
        delay = self.policy.delay(child.restarts)
        child.restarts += 1
        child.restart_at = now + delay
        log.warning(
            "%s %s; restarting it in %.1f s (restart %d of at most %d)",
            name,
            how,
            delay,
            child.restarts,
            self.policy.max_restarts,
        )


def _describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"was killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with code {code}"


def _exited(proc: subprocess.Popen[bytes]) -> bool:
    """Whether the child has exited, without reaping it (its pid stays its group's id)."""
    if proc.returncode is not None:
        return True
    if not hasattr(os, "waitid"):  # no waitid (macOS): reaping at once is the best we can do
        return proc.poll() is not None
    try:
        info = os.waitid(os.P_PID, proc.pid, os.WEXITED | os.WNOHANG | os.WNOWAIT)
    except ChildProcessError:
        return proc.poll() is not None
    return info is not None


def _reap_group(proc: subprocess.Popen[bytes]) -> int:
    """SIGKILL whatever is left in the child's process group, then reap it; its exit code.

    Signalled before reaping: while the leader is an unreaped zombie its pid cannot be
    reused, so the signal reaches only the child's own group (its stragglers, if any).
    """
    _signal_group(proc, signal.SIGKILL)
    return proc.wait()


def _signal_group(proc: subprocess.Popen[bytes], sig: int) -> None:
    # The child leads its own session, so its pid is its process group id; once reaped,
    # that id could be anyone's, so a reaped child is never signalled.
    if proc.returncode is not None:
        return
    with contextlib.suppress(ProcessLookupError):  # already gone
        os.killpg(proc.pid, sig)
