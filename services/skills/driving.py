"""Drive the robot through a task model's steps, from what the robot itself perceives.

The performer joins the bus like any other client. It rebuilds the context track from
the robot's state, scan and detections (:class:`~services.skills.recorder.ContextRecorder`),
starts a demonstration on the feature service (so the segmenter segments the performance
and the skills service labels it), and runs the task's steps in order. Each step first
situates itself (:class:`~services.skills.stepping.Situate`), then its controller
(:mod:`services.skills.controllers`) sends a :class:`VelocityCommand` per tick until the
step has ended (:class:`~services.skills.stepping.Ending`); when a controller reaches its
goal, the step's gripper actions run. Under ``--max-speed`` the robot steps in lockstep.

The robot's map is asked for once, for the names of its boxes; where the boxes are comes
from the task's taught layout only, never from the simulation (a performing robot's map
carries the taught layout too: ``apprentice robot --taught-map``).
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import zenoh

from protocol import keys
from protocol.client import query_map, start_demo
from protocol.errors import ApprenticeError, ProtocolError
from protocol.messages import (
    DemoCommand,
    Detection,
    Detections,
    GripperCommand,
    RobotState,
    Scan,
    VelocityCommand,
    decode,
)
from protocol.session import request
from services.skills.controllers import Context, Controller
from services.skills.recorder import ContextRecorder
from services.skills.stepping import Ending, Situate
from services.skills.task import Step, Task
from services.skills.track import TrackSample

log = logging.getLogger("apprentice.skills")

TICK = 0.1
#: A step that has not ended after this many times its taught duration (+ 15 s) fails.
STEP_TIMEOUT_FACTOR = 3.0


@dataclass
class Performance:
    """What one performance did (as the performer saw it; the verdict is the world's)."""

    steps_done: int
    failure: str = ""
    path: list[tuple[float, float, float]] = field(default_factory=list)
    t_end: float = 0.0
    demo: str = ""
    labels: list[str] = field(default_factory=list)
    #: What the performer noticed: boxes not where taught, searches, how steps ended.
    notes: list[str] = field(default_factory=list)


class Inputs:
    """The robot's messages, queued by callbacks, consumed by the performing thread."""

    def __init__(self, session: zenoh.Session, robot: str) -> None:
        self.raw: queue.Queue[tuple[str, bytes]] = queue.Queue()
        self.recorder = ContextRecorder(rate=1.0 / TICK)
        self.detections: dict[int, list[Detection]] = {}
        self.state: RobotState | None = None
        self.sub = session.declare_subscriber(
            keys.robot_topics_key(robot),
            lambda s: self.raw.put((str(s.key_expr), s.payload.to_bytes())),
        )

    def pump(self, timeout: float) -> None:
        """Take in what arrived (waiting up to ``timeout`` for the first item)."""
        try:
            items = [self.raw.get(timeout=timeout)]
        except queue.Empty:
            items = []
        while True:
            try:
                items.append(self.raw.get_nowait())
            except queue.Empty:
                break
        now = time.monotonic()
        for key, payload in items:
            chunk = key.rsplit("/", 1)[-1]
            try:
                if chunk == "state":
                    self.state = decode(payload, RobotState)
                    self.recorder.on_state(self.state, now)
                elif chunk == "scan":
                    self.recorder.on_scan(decode(payload, Scan), now)
                elif chunk == "detections":
                    d = decode(payload, Detections)
                    self.detections[round(d.t * 1e6)] = list(d.objects)
                    self.recorder.on_detections(d, now)
            except ProtocolError as exc:
                log.warning("dropped a malformed message on %s: %s", key, exc)
        self.recorder.poll(now)

    def sample_after(self, t: float, timeout: float = 10.0) -> TrackSample:
        """The first track sample later than ``t`` (raises if none comes in ``timeout``)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            later = [x for x in self.recorder.between(t + 1e-5, float("inf")) if x.t > t + 1e-6]
            if later:
                return later[0]
            self.pump(0.02)
        raise ApprenticeError(f"no robot tick after t={t:.2f} s within {timeout:g} s")

    def close(self) -> None:
        """Undeclare the subscriber."""
        self.sub.undeclare()


class Driver:
    """One performance on one session: sends commands, takes in the ticks."""

    def __init__(self, session: zenoh.Session, robot: str, stop: threading.Event) -> None:
        self.session, self.robot, self.stop = session, robot, stop
        self.inputs = Inputs(session, robot)
        self.velocity_key = keys.velocity_cmd_key(robot)
        self.sample: TrackSample | None = None
        self.path: list[tuple[float, float, float]] = []

    def tick(self, v: float, w: float) -> TrackSample:
        """Drive at ``(v, w)`` for one tick; the next sample."""
        reply = request(
            self.session, self.velocity_key, VelocityCommand(v=v, omega=w, duration=TICK)
        )
        if not reply.accepted:
            raise ApprenticeError(f"velocity command refused: {reply.reason}")
        assert self.sample is not None
        self.sample = self.inputs.sample_after(self.sample.t)
        self.path.append((self.sample.t, self.sample.x, self.sample.y))
        return self.sample

    def detections(self) -> list[Detection]:
        """What the camera saw at the current sample."""
        assert self.sample is not None
        return self.inputs.detections.get(round(self.sample.t * 1e6), [])

    def grip(self, action: str) -> None:
        """Run one gripper action, keeping sim time going until it is done."""
        command = GripperCommand(action=action)  # type: ignore[arg-type]
        reply = request(self.session, keys.cmd_key(self.robot, "gripper"), command)
        if not reply.accepted:
            raise ApprenticeError(f"gripper {action} refused: {reply.reason}")
        want = {"close": ("open", False), "open": ("open", True), "lift": ("raised", True)}
        field_, value = want.get(action, ("raised", False))
        inputs = self.inputs
        t = inputs.state.t if inputs.state else 0.0
        for _ in range(60):
            s = inputs.state
            if s is not None and s.t > t and getattr(s.gripper, field_) == value:
                return
            stand = request(
                self.session, self.velocity_key, VelocityCommand(v=0.0, omega=0.0, duration=TICK)
            )
            if not stand.accepted:
                time.sleep(0.01)  # the gripper action is still being taken in
            latest = inputs.recorder.latest_t
            inputs.sample_after(latest if latest is not None else -1.0, timeout=10.0)
        raise ApprenticeError(f"the gripper did not {action} within 6 s")


def _situate(driver: Driver, step: Step, n: int) -> str:
    """Turn until the step's start situation holds; a failure's reason, or ''."""
    situate = Situate(step)
    assert driver.sample is not None
    t0 = driver.sample.t
    while True:
        if driver.stop.is_set():
            return "stopped"
        v, w = situate.update(driver.sample)
        if situate.phase == "done":
            return ""
        if situate.phase == "failed" or driver.sample.t - t0 > 30.0:
            return (
                f"step {n + 1} ({step.name}): its taught start situation ({situate.describe()}) "
                "was not found (a full circle turned, or 30 s)"
            )
        driver.tick(v, w)


def _run_step(driver: Driver, task: Task, n: int, ctrl: Controller, result: Performance) -> bool:
    """Run step ``n`` to its end; False if the performance ends here (``result.failure``)."""
    step = task.steps[n]
    reason = _situate(driver, step, n)
    if reason:
        result.failure = reason
        return False
    assert driver.sample is not None
    taught = {b.object_id: (b.x, b.y) for b in (task.layout.boxes if task.layout else [])}
    ending = Ending(step, driver.sample.t)
    limit = STEP_TIMEOUT_FACTOR * float(step.params.get("duration", 10.0)) + 15.0
    reached = False
    while not ending.update(driver.sample):
        if driver.stop.is_set():
            result.failure = "stopped"
            return False
        if driver.sample.t - ending.t0 > limit:
            result.failure = f"step {n + 1} ({step.name}) did not end within {limit:.0f} s"
            return False
        v, w, reached = ctrl.update(Context(driver.sample, driver.detections(), taught))
        if reached:
            break
        driver.tick(v, w)
    if ending.why:
        result.notes.append(f"step {n + 1} ({step.name}) ended: {ending.why}")
    if reached or step.then:
        for action in step.then:
            driver.grip(action)
        driver.sample = driver.inputs.sample_after(driver.sample.t - TICK)
        # The end event may need a few ticks to show (the weld engages on contact).
        for _ in range(30):
            if step.until.kind == "end" or ending.update(driver.sample):
                break
            driver.tick(0.0, 0.0)
        else:
            result.failure = f"step {n + 1} ({step.name}): {step.until.text()} never held"
            return False
    return True


def drive(
    session: zenoh.Session,
    task: Task,
    robot: str,
    name: str,
    stop: threading.Event,
    progress: Callable[[int, Step], None] | None = None,
) -> Performance:
    """Perform ``task`` with the robot ``robot`` on ``session`` (module docstring).

    ``progress(n, step)`` is called as step ``n`` (1-based) begins. ``stop`` is looked at
    every tick; on the way out the robot is sent a standstill command.
    """
    driver = Driver(session, robot, stop)
    try:
        driver.inputs.recorder.set_map(query_map(session, robot, timeout=30.0))
        command = DemoCommand(action="start", features=task.features or None, name=name)
        started = start_demo(
            session, robot, command, 30.0, request_timeout=10.0, what="the performance"
        )
        result = Performance(steps_done=0, demo=started.demo or "")
        # An idle --max-speed robot does not step: a standstill command gives the first tick.
        request(session, driver.velocity_key, VelocityCommand(v=0.0, omega=0.0, duration=TICK))
        driver.sample = driver.inputs.sample_after(-1.0, timeout=30.0)
        estimates: dict[str, tuple[float, float]] = {}
        after_drop = False
        for n, step in enumerate(task.steps):
            if stop.is_set():
                result.failure = "stopped"
                break
            later = [s for s in task.steps[n + 1 :] if isinstance(s.params.get("target"), str)]
            nxt = str(later[0].params["target"]) if later else None
            ctrl = Controller(step, nxt, after_drop, estimates=estimates)
            log.info("step %d: %s", n + 1, step.text)
            if progress is not None:
                progress(n + 1, step)
            ok = _run_step(driver, task, n, ctrl, result)
            result.notes += ctrl.notes
            if not ok:
                break
            after_drop = "open" in step.then
            result.steps_done = n + 1
        request(session, keys.cmd_key(robot, "demo"), DemoCommand(action="stop"), timeout=10.0)
        result.t_end = driver.sample.t
        result.path = driver.path
        return result
    finally:
        try:  # the robot brakes by itself once this lapses; say so at once all the same
            request(session, driver.velocity_key, VelocityCommand(v=0.0, omega=0.0, duration=TICK))
        except Exception as exc:  # a closing session: never mask the performance's own error
            log.warning("the last standstill command failed: %s", exc)
        driver.inputs.close()
