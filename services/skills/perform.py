"""``apprentice perform``: drive the robot through a task model with reactive controllers.

The performer joins the bus like any other client. It rebuilds the context track from
the robot's state, scan and detections (:class:`~services.skills.recorder.ContextRecorder`),
starts a demonstration on the feature service (so the segmenter segments the performance
and the skills service labels it), and runs the task's steps in order: each step's
controller (:mod:`services.skills.controllers`) sends a :class:`VelocityCommand` per tick
until the step's end event fires; when a controller reaches its goal, the step's gripper
actions run. Under ``--max-speed`` the robot steps in lockstep with the commands.

:func:`perform_trial` starts robot, features, segmenter and a labeling-only skills
service in-process for one run (moved boxes and start pose as robot flags) and judges it.
"""

from __future__ import annotations

import json
import logging
import math
import queue
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec
import zenoh

from protocol import keys
from protocol.bus import poll
from protocol.bus.client import query_map, start_demo, wait_alive
from protocol.errors import ApprenticeError, ProtocolError
from protocol.messages import (
    DemoCommand,
    Detection,
    Detections,
    GripperCommand,
    RobotState,
    Scan,
    VelocityCommand,
    WorldMap,
    decode,
)
from protocol.session import ZenohOptions, open_session, request
from services.launch import orchestrate
from services.skills.controllers import Context, Controller, fired
from services.skills.recorder import ContextRecorder
from services.skills.repertoire import DemoRecord, Repertoire
from services.skills.service import SkillsConfig
from services.skills.service import run as run_skills
from services.skills.task import Task, lcs
from services.skills.track import TrackSample

log = logging.getLogger("apprentice.skills")

TICK = 0.1
#: A step that has not ended after this many times its taught duration (+ 15 s) fails.
STEP_TIMEOUT_FACTOR = 3.0
#: Two boxes this close (centre to centre, metres) stand "beside" each other.
BESIDE = 0.9


@dataclass
class Performance:
    """What one performance did."""

    steps_done: int
    failure: str = ""
    path: list[tuple[float, float, float]] = field(default_factory=list)
    t_end: float = 0.0
    demo: str = ""
    boxes: dict[str, tuple[float, float]] = field(default_factory=dict)
    labels: list[str] = field(default_factory=list)


class _Inputs:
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
            for s in reversed(self.recorder.samples):
                if s.t > t + 1e-6:
                    later = [x for x in self.recorder.samples if x.t > t + 1e-6]
                    return later[0]
                break
            self.pump(0.02)
        raise ApprenticeError(f"no robot tick after t={t:.2f} s within {timeout:g} s")

    def close(self) -> None:
        """Undeclare the subscriber."""
        self.sub.undeclare()


def _boxes(world: WorldMap) -> dict[str, tuple[float, float]]:
    return {o.object_id: (o.x, o.y) for o in world.objects}


def _grip(session: zenoh.Session, inputs: _Inputs, robot: str, action: str) -> None:
    reply = request(session, keys.cmd_key(robot, "gripper"), GripperCommand(action=action))  # type: ignore[arg-type]
    if not reply.accepted:
        raise ApprenticeError(f"gripper {action} refused: {reply.reason}")
    want = {"close": ("open", False), "open": ("open", True), "lift": ("raised", True)}
    field_, value = want.get(action, ("raised", False))
    # Standstill commands keep sim time going (a --max-speed robot whose gripper is done
    # would otherwise idle) until the gripper has got there, then one more tick.
    t = inputs.state.t if inputs.state else 0.0
    for _ in range(60):
        s = inputs.state
        if s is not None and s.t > t and getattr(s.gripper, field_) == value:
            break
        stand = request(
            session,
            keys.velocity_cmd_key(robot),
            VelocityCommand(v=0.0, omega=0.0, duration=TICK),
        )
        if not stand.accepted:
            time.sleep(0.01)  # the gripper action is still being taken in
        latest = inputs.recorder.latest_t
        inputs.sample_after(latest if latest is not None else -1.0, timeout=10.0)
    else:
        raise ApprenticeError(f"the gripper did not {action} within 6 s")


def drive(
    session: zenoh.Session, task: Task, robot: str, name: str, stop: threading.Event
) -> Performance:
    """Perform ``task`` with the robot ``robot`` on ``session`` (module docstring)."""
    inputs = _Inputs(session, robot)
    velocity_key = keys.velocity_cmd_key(robot)
    try:
        inputs.recorder.set_map(query_map(session, robot, timeout=30.0))
        command = DemoCommand(action="start", features=task.features or None, name=name)
        started = start_demo(
            session, robot, command, 30.0, request_timeout=10.0, what="the performance"
        )
        result = Performance(steps_done=0, demo=started.demo or "")
        # An idle --max-speed robot does not step: a standstill command gives the first tick.
        request(session, velocity_key, VelocityCommand(v=0.0, omega=0.0, duration=TICK))
        sample = inputs.sample_after(-1.0, timeout=30.0)
        after_drop = False
        for n, step in enumerate(task.steps):
            if stop.is_set():
                result.failure = "stopped"
                break
            later = [s for s in task.steps[n + 1 :] if isinstance(s.params.get("target"), str)]
            nxt = str(later[0].params["target"]) if later else None
            ctrl = Controller(step, nxt, after_drop)
            boxes = _boxes(query_map(session, robot, timeout=10.0))
            t0 = sample.t
            duration = float(step.params.get("duration", 10.0))
            limit = STEP_TIMEOUT_FACTOR * duration + 15.0
            reached = False
            log.info("step %d: %s", n + 1, step.text)
            while True:
                if fired(step.until, sample, t0, duration) and step.until.kind != "end":
                    break
                if step.until.kind == "end" and fired(step.until, sample, t0, duration):
                    break
                if sample.t - t0 > limit:
                    result.failure = f"step {n + 1} ({step.name}) did not end within {limit:.0f} s"
                    break
                detections = inputs.detections.get(round(sample.t * 1e6), [])
                v, w, reached = ctrl.update(Context(sample, detections, boxes))
                if reached:
                    break
                reply = request(session, velocity_key, VelocityCommand(v=v, omega=w, duration=TICK))
                if not reply.accepted:
                    raise ApprenticeError(f"velocity command refused: {reply.reason}")
                sample = inputs.sample_after(sample.t)
                result.path.append((sample.t, sample.x, sample.y))
            if result.failure:
                break
            if reached or step.then:
                for action in step.then:
                    _grip(session, inputs, robot, action)
                sample = inputs.sample_after(sample.t - TICK)
                # The end event may need a few ticks to show (the weld engages on contact).
                for _ in range(30):
                    if step.until.kind == "end" or fired(step.until, sample, t0, duration):
                        break
                    request(session, velocity_key, VelocityCommand(v=0.0, omega=0.0, duration=TICK))
                    sample = inputs.sample_after(sample.t)
                else:
                    result.failure = f"step {n + 1} ({step.name}): {step.until.text()} never held"
                    break
            after_drop = "open" in step.then
            result.steps_done = n + 1
        request(session, keys.cmd_key(robot, "demo"), DemoCommand(action="stop"), timeout=10.0)
        result.t_end = sample.t
        result.boxes = _boxes(query_map(session, robot, timeout=10.0))
        return result
    finally:
        inputs.close()


def taught_sequence(task: Task, repertoire: Repertoire | None = None) -> list[str]:
    """The task's behaviors, consecutive repeats joined, by their current names.

    Behaviors are compared by id: a proposed name can change as the repertoire grows, so
    names come from ``repertoire`` (the task file's names where it has no such id).
    """
    names = {b.id: b.name for b in repertoire.behaviors} if repertoire else {}
    return _collapse([names.get(s.behavior, s.name) for s in task.steps])


def _collapse(names: Sequence[str]) -> list[str]:
    out: list[str] = []
    for name in names:
        if not out or out[-1] != name:
            out.append(name)
    return out


def performed_sequence(
    record: DemoRecord, repertoire: Repertoire, min_duration: float = 1.0
) -> list[str]:
    """The labels of a performance's segments (short ones dropped), repeats joined."""
    names = {b.id: b.name for b in repertoire.behaviors}
    return _collapse(
        [
            names.get(s.behavior, s.name or s.behavior)
            for s in record.segments
            if s.t_end - s.t_start >= min_duration
        ]
    )


def boxes_paired(boxes: dict[str, tuple[float, float]], beside: float = BESIDE) -> bool:
    """Whether each box stands within ``beside`` metres of the other box of its colour."""
    by_color: dict[str, list[tuple[float, float]]] = {}
    for box, place in boxes.items():
        by_color.setdefault(box.rsplit("-", 1)[0], []).append(place)
    return all(len(p) == 2 and math.dist(p[0], p[1]) <= beside for p in by_color.values())


@dataclass(frozen=True)
class Trial:
    """One performance run and how it was judged."""

    seed: int
    robot_args: tuple[str, ...]
    performance: Performance
    taught: list[str]
    performed: list[str]
    follows: bool
    paired: bool | None
    #: The taught sequence occurs in order within the performed one (extra steps allowed).
    contains: bool = False


def perform_trial(
    task: Task,
    store: Path,
    out_dir: Path,
    *,
    seed: int = 0,
    robot: str = "r1",
    robot_args: Sequence[str] = (),
    segmenter_args: Sequence[str] = (),
    stop: threading.Event | None = None,
) -> Trial:
    """Start the services, perform ``task`` once, and judge it (module docstring)."""
    stop = stop or threading.Event()
    repertoire = Repertoire.load(store / "repertoire.json")
    launch = orchestrate.DemoRun(
        world=task.world,
        out_dir=out_dir,
        robot=robot,
        seed=seed,
        mirror=False,
        segmenter_args=tuple(segmenter_args),
        robot_args=tuple(robot_args),
    )
    name = f"perform-{out_dir.name}"[:64]
    with orchestrate.start(launch, in_process=True) as running:
        skills_stop = threading.Event()
        session = open_session(
            ZenohOptions(mode="peer", connect=(running.endpoint,), multicast=False)
        )
        config = SkillsConfig(robot=robot, store=out_dir / "skills", learn=False)
        (out_dir / "skills").mkdir(parents=True, exist_ok=True)
        (out_dir / "skills" / "repertoire.json").write_bytes(
            (store / "repertoire.json").read_bytes()
        )
        thread = threading.Thread(
            target=run_skills, args=(session, config, skills_stop), daemon=True
        )
        thread.start()
        try:
            wait_alive(running.session, robot, (*launch.services, "skills"), 30.0, running.check)
            performance = drive(running.session, task, robot, name, stop)
            record_path = out_dir / "skills" / "performances" / f"{robot}-{name}.json"

            def recorded() -> bool:
                running.check()  # raises if a service died meanwhile
                return record_path.exists()

            poll(recorded, 30.0, interval=0.1)
        finally:
            skills_stop.set()
            thread.join(timeout=10.0)
            session.close()
    if not record_path.exists():
        raise ApprenticeError(f"the skills service labeled no performance ({record_path})")
    record = msgspec.json.decode(record_path.read_bytes(), type=DemoRecord)
    performed = performed_sequence(record, repertoire)
    performance.labels = performed
    taught = taught_sequence(task, repertoire)
    paired = boxes_paired(performance.boxes) if performance.boxes and "pick" in task.world else None
    contains = len(lcs(taught, performed)) == len(taught)
    trial = Trial(
        seed,
        tuple(robot_args),
        performance,
        taught,
        performed,
        performed == taught,
        paired,
        contains,
    )
    (out_dir / "trial.json").write_text(json.dumps(_trial_json(trial), indent=1) + "\n")
    return trial


def _trial_json(trial: Trial) -> dict[str, Any]:
    p = trial.performance
    return {
        "seed": trial.seed,
        "robot_args": list(trial.robot_args),
        "steps_done": p.steps_done,
        "failure": p.failure,
        "t_end": p.t_end,
        "taught": trial.taught,
        "performed": trial.performed,
        "follows": trial.follows,
        "contains": trial.contains,
        "boxes_paired": trial.paired,
        "boxes": {k: list(v) for k, v in p.boxes.items()},
        "path": [list(x) for x in p.path[::5]],
    }
