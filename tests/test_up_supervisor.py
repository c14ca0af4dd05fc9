"""The supervisor under ``apprentice up``, with small real child processes.

Restarts with doubling backoff up to the limit, a child that ignores SIGTERM is killed
after the grace period together with what it started, environment changes reach the
child, and a supervisor killed with SIGKILL still leaves no child behind.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Callable
from pathlib import Path

import psutil
import pytest
from test_up_support import gone, kill_all, wait_until

from services.launch.supervisor import ChildSpec, RestartPolicy, Supervisor


def python(code: str) -> list[str]:
    """argv running ``code`` in this Python."""
    return [sys.executable, "-c", textwrap.dedent(code)]


class Lines:
    """Collects the children's output lines, by child name."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.lines: list[tuple[str, str]] = []

    def __call__(self, name: str, line: str) -> None:
        with self.lock:
            self.lines.append((name, line))

    def of(self, name: str) -> list[str]:
        with self.lock:
            return [line for who, line in self.lines if who == name]


def run_until(supervisor: Supervisor, done: Callable[[], object], timeout: float) -> None:
    """Poll the supervisor, as ``up``'s loop does, until ``done()`` is true."""

    def step() -> object:
        supervisor.poll()
        return done()

    wait_until(step, timeout, "the supervisor")


def test_policy_backoff_doubles_up_to_the_cap() -> None:
    policy = RestartPolicy(backoff=0.5, backoff_max=3.0)
    assert [policy.delay(n) for n in range(5)] == [0.5, 1.0, 2.0, 3.0, 3.0]
    with pytest.raises(ValueError, match="max_restarts"):
        RestartPolicy(max_restarts=-1)


def test_a_dying_child_is_restarted_up_to_the_limit_then_given_up() -> None:
    lines = Lines()
    starts: list[int] = []

    def argv(start: int) -> list[str]:
        starts.append(start)
        return python(f"print('start {start}'); raise SystemExit(3)")

    policy = RestartPolicy(max_restarts=2, backoff=0.05, backoff_max=0.1)
    supervisor = Supervisor([ChildSpec("flaky", argv)], policy, lines)
    supervisor.start()
    try:
        run_until(supervisor, lambda: supervisor.failed, 20)
    finally:
        supervisor.stop()
    assert starts == [0, 1, 2]  # the first start and two restarts, then no more
    wait_until(lambda: len(lines.of("flaky")) == 3, 5, "three lines")
    assert lines.of("flaky") == ["start 0", "start 1", "start 2"]
    assert supervisor.failed == "flaky exited with code 3 after 2 restart(s)"


def test_a_healthy_sibling_keeps_running_while_another_restarts() -> None:
    policy = RestartPolicy(max_restarts=1, backoff=0.05)
    sleep = "import time; time.sleep(60)"
    specs = [
        ChildSpec("steady", lambda _: python(sleep)),
        ChildSpec("once", lambda n: python(sleep if n else "raise SystemExit(1)")),
    ]
    supervisor = Supervisor(specs, policy)
    supervisor.start()
    first = supervisor.pids()
    try:
        run_until(
            supervisor, lambda: supervisor.pids().get("once", first["once"]) != first["once"], 20
        )
        assert supervisor.pids()["steady"] == first["steady"]
        assert supervisor.restarts() == {"steady": 0, "once": 1}
        assert supervisor.failed is None
        running = [psutil.Process(pid) for pid in supervisor.pids().values()]
    finally:
        supervisor.stop()
    assert gone(running)


def test_stop_kills_a_child_ignoring_sigterm_and_what_it_started(tmp_path: Path) -> None:
    pids = tmp_path / "pids"
    code = f"""
        import os, signal, subprocess, sys, time
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        grandchild = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
        open({str(pids)!r}, "w").write(f"{{os.getpid()}} {{grandchild.pid}}")
        print("ready", flush=True)
        time.sleep(60)
    """
    lines = Lines()
    supervisor = Supervisor(
        [ChildSpec("stubborn", lambda _: python(code))], RestartPolicy(grace=0.5), lines
    )
    supervisor.start()
    wait_until(lambda: "ready" in lines.of("stubborn"), 20, "the child to start")
    child, grandchild = (psutil.Process(int(p)) for p in pids.read_text().split())
    started = time.monotonic()
    supervisor.stop()
    elapsed = time.monotonic() - started
    try:
        wait_until(lambda: gone([child, grandchild]), 5, "the child and its grandchild to exit")
    finally:
        kill_all([child, grandchild])
    assert elapsed >= 0.5  # it waited the grace period before SIGKILL
    assert supervisor.pids() == {}


def test_environment_changes_reach_the_child(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("APPRENTICE_TEST_DROP", "inherited")
    lines = Lines()
    spec = ChildSpec(
        "env",
        lambda _: python(
            "import os; print(os.environ.get('APPRENTICE_TEST_DROP', '-'), "
            "os.environ['APPRENTICE_TEST_SET'])"
        ),
        env={"APPRENTICE_TEST_DROP": None, "APPRENTICE_TEST_SET": "given"},
    )
    supervisor = Supervisor([spec], RestartPolicy(max_restarts=0), lines)
    supervisor.start()
    try:
        run_until(supervisor, lambda: supervisor.failed, 20)  # it exits 0: given up at once
    finally:
        supervisor.stop()
    assert lines.of("env") == ["- given"]
    assert supervisor.failed == "env exited with code 0 after 0 restart(s)"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_supervisor_killed_with_sigkill_leaves_no_child() -> None:
    script = """
        import sys, time
        from services.launch.supervisor import ChildSpec, RestartPolicy, Supervisor
        spec = ChildSpec("sleeper", lambda _: [sys.executable, "-c", "import time; time.sleep(60)"])
        supervisor = Supervisor([spec], RestartPolicy())
        supervisor.start()
        print(supervisor.pids()["sleeper"], flush=True)
        while True:
            supervisor.poll()
            time.sleep(0.1)
    """
    parent = subprocess.Popen(
        python(script), stdout=subprocess.PIPE, text=True, cwd=Path(__file__).parents[1]
    )
    assert parent.stdout is not None
    child = psutil.Process(int(parent.stdout.readline()))
    try:
        wait_until(lambda: "time.sleep(60)" in " ".join(child.cmdline()), 10, "the child's exec")
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)
        wait_until(lambda: gone([child]), 10, "the orphaned child to exit")
    finally:
        kill_all([child])
        parent.stdout.close()
