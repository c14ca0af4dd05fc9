"""Performing a saved task from the console: the skills service's ``skills/cmd/perform``.

The teacher names a task model saved in the store (``STORE/tasks/<name>.json``, as
``apprentice skills task ... --out STORE/tasks/NAME.json`` writes it). The service runs
it on the live robot through :func:`services.skills.driving.drive` (the one entry into
the perform code) in a thread of its own, and publishes how it goes on
``performance_key`` as :class:`PerformanceStatus`: started, each step as it begins, then
done, failed or stopped. One performance at a time; ``stop`` ends the one running.
The performance is recorded as a demonstration named ``perform-<task>-<run>``, which the
skills service labels but does not learn from (``label_only``).
"""

from __future__ import annotations

import inspect
import logging
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import zenoh
import zenoh.ext as zext

from protocol import keys
from protocol.errors import ApprenticeError, ProtocolError
from protocol.messages import (
    CommandReply,
    PerformanceStatus,
    PerformCommand,
    PerformPhase,
    TaskInfo,
    decode,
    encode,
)
from protocol.session import JSON
from services.skills.driving import drive
from services.skills.task import Task, load_task

log = logging.getLogger("apprentice.skills")

#: The store's folder of task models.
TASKS = "tasks"
#: Statuses a late view still finds (the current performance's, and a few before).
STATUS_HISTORY = 64


def task_path(store: Path, name: str) -> Path:
    """Where the task model ``name`` is saved in ``store``."""
    return Path(store) / TASKS / f"{name}.json"


def saved_tasks(store: Path) -> list[TaskInfo]:
    """The task models saved in ``store`` (a file that is no task model is skipped, logged)."""
    found: list[TaskInfo] = []
    for path in sorted((Path(store) / TASKS).glob("*.json")):
        try:
            task = load_task(path)
        except ApprenticeError as exc:
            log.warning("skipped %s: %s", path, exc)
            continue
        names = [step.name for step in task.steps]
        found.append(TaskInfo(name=path.stem, world=task.world, steps=len(names), behaviors=names))
    return found


class Performer:
    """The perform command and the performance key of one robot's skills service."""

    def __init__(
        self,
        session: zenoh.Session,
        robot: str,
        store: Path,
        *,
        label_only: Callable[[str], None] | None = None,
    ) -> None:
        self.session, self.robot, self.store = session, robot, Path(store)
        self._label_only = label_only
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop_run = threading.Event()
        self._runs = 0
        self._publisher = zext.declare_advanced_publisher(
            session,
            keys.performance_key(robot),
            encoding=JSON,
            congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE,
            cache=zext.CacheConfig(max_samples=STATUS_HISTORY),
            publisher_detection=True,
            # Sequence numbers (and not timestamps, which the session may not make).
            sample_miss_detection=zext.MissDetectionConfig(heartbeat=None, sporadic_heartbeat=1.0),
        )
        self._queryable = session.declare_queryable(
            keys.skills_cmd_key(robot, "perform"), self._on_query
        )

    def undeclare(self) -> None:
        """Stop a performance under way, wait for it, and undeclare the keys."""
        self._stop_run.set()
        thread = self._thread
        if thread is not None:
            thread.join(timeout=5.0)
        self._queryable.undeclare()
        self._publisher.undeclare()

    @property
    def running(self) -> bool:
        """Whether a performance is under way."""
        return self._thread is not None and self._thread.is_alive()

    def _on_query(self, query: zenoh.Query) -> None:
        # Short work only (a file read, a thread started): the performance runs elsewhere.
        with query:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            try:
                command = decode(payload, PerformCommand)
                self.command(command)
            except (ProtocolError, ApprenticeError) as exc:
                log.warning("refused a perform command on %s: %s", query.key_expr, exc)
                reply = CommandReply(accepted=False, reason=str(exc))
                query.reply_err(encode(reply), encoding=JSON)
                return
            query.reply(query.key_expr, encode(CommandReply(accepted=True)), encoding=JSON)

    def command(self, command: PerformCommand) -> None:
        """Start or stop; a command that cannot be done raises saying why."""
        with self._lock:
            if command.action == "stop":
                if not self.running:
                    raise ApprenticeError("no performance is running")
                self._stop_run.set()
                return
            if self.running:
                raise ApprenticeError("a performance is already running: stop it first")
            task = self._load(command.task)
            self._runs += 1
            self._stop_run = threading.Event()
            self._thread = threading.Thread(
                target=self._perform,
                args=(command.task, task, self._runs, self._stop_run),
                name=f"apprentice-perform-{self._runs}",
                daemon=True,
            )
            self._thread.start()

    def _load(self, name: str) -> Task:
        if not name:
            raise ApprenticeError("name the task to perform")
        path = task_path(self.store, name)
        if not path.exists():
            valid = ", ".join(t.name for t in saved_tasks(self.store)) or "none yet"
            raise ApprenticeError(
                f"no task {name!r} in {self.store / TASKS}: valid are {valid} "
                "(save one with 'apprentice skills task DEMO --out "
                f"{self.store / TASKS}/NAME.json')"
            )
        return load_task(path)

    def _publish(self, status: PerformanceStatus) -> None:
        self._publisher.put(encode(status), encoding=JSON)

    def _perform(self, name: str, task: Task, run: int, stop: threading.Event) -> None:
        steps = len(task.steps)
        head: dict[str, Any] = {"robot": self.robot, "run": run, "task": name, "steps": steps}
        demo_name = f"perform-{name}-{run}"[:64]
        if self._label_only is not None:
            self._label_only(demo_name)
        self._publish(PerformanceStatus(phase="started", **head))

        def progress(n: int, step: Any) -> None:
            self._publish(
                PerformanceStatus(
                    phase="step", step=n, behavior=step.name[:64], text=step.text[:2048], **head
                )
            )

        # Branch `perform` adds drive(..., progress=); until it is on main, main's drive has
        # none and only the start and the end are published. Drop this check then.
        extra = {"progress": progress} if "progress" in inspect.signature(drive).parameters else {}
        log.info("performing task %s (%d steps) as %s", name, steps, demo_name)
        try:
            result = drive(self.session, task, self.robot, demo_name, stop, **extra)
        except (ApprenticeError, zenoh.ZError) as exc:
            # Stopped by the teacher, the robot may stop answering mid-step: still a stop.
            phase: PerformPhase = "stopped" if stop.is_set() else "failed"
            log.warning("performance of %s %s: %s", name, phase, exc)
            self._publish(PerformanceStatus(phase=phase, reason=str(exc)[:2048], **head))
            return
        phase = "stopped" if stop.is_set() else "failed" if result.failure else "done"
        log.info("performance of %s %s: %d/%d steps", name, phase, result.steps_done, steps)
        self._publish(
            PerformanceStatus(
                phase=phase,
                step=result.steps_done,
                demo=result.demo[:64],
                reason=result.failure[:2048],
                **head,
            )
        )


def serve(
    session: zenoh.Session,
    robot: str,
    store: Path,
    *,
    label_only: Callable[[str], None] | None = None,
) -> Performer:
    """Declare ``robot``'s perform command and performance key (undeclare the result)."""
    return Performer(session, robot, store, label_only=label_only)
