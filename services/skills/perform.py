"""``apprentice perform``: one trial of a task model, performed and judged by the world.

:func:`perform_trial` starts robot, features, segmenter and a labeling-only skills
service in-process for one run (moved boxes and start pose as robot flags), performs the
task (:func:`services.skills.driving.drive`) and judges it.

The robot runs in a performance mode (:mod:`services.robot.performance`): the map it
serves carries the task's taught layout, not where the boxes are now, and when it stops
it writes the ground truth. The verdict (:mod:`services.skills.verdict`) is read from
that truth after the fact; the label sequence of the segmented, labeled performance is
reported beside it as a second, weaker figure. A trial that cannot run (a layout that
cannot be built, a service that fails) is a failed trial with its reason, not an abort.
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec

from protocol.bus import poll
from protocol.client import wait_alive
from protocol.errors import ApprenticeError
from protocol.session import ZenohOptions, open_session
from services.launch import orchestrate
from services.robot.performance import save_taught_map
from services.skills.driving import Performance, drive
from services.skills.repertoire import DemoRecord, Repertoire
from services.skills.service import SkillsConfig
from services.skills.service import run as run_skills
from services.skills.task import Task, lcs
from services.skills.verdict import Verdict, judge, read_truth

log = logging.getLogger("apprentice.skills")

__all__ = ["Performance", "Trial", "drive", "failed_trial", "perform_trial", "taught_sequence"]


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


@dataclass(frozen=True)
class Trial:
    """One performance run and how it was judged."""

    seed: int
    robot_args: tuple[str, ...]
    performance: Performance
    taught: list[str]
    performed: list[str]
    #: The world's verdict (ground truth after the fact): the trial's result.
    verdict: Verdict
    #: The performed label sequence equals the taught one (the weaker, second figure).
    follows: bool = False
    #: The taught sequence occurs in order within the performed one (extra steps allowed).
    contains: bool = False

    @property
    def passed(self) -> bool:
        """Whether the world shows the task done."""
        return self.verdict.passed


def failed_trial(seed: int, robot_args: Sequence[str], task: Task, reason: str) -> Trial:
    """A trial that could not run (its reason is its verdict)."""
    return Trial(
        seed,
        tuple(robot_args),
        Performance(steps_done=0, failure="not run"),
        taught_sequence(task),
        [],
        Verdict("route" if not (task.layout and task.layout.spacing) else "boxes", False, [reason]),
    )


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
    """Start the services, perform ``task`` once, and judge it (module docstring).

    Never raises for a trial that cannot run: the returned trial fails with the reason.
    """
    try:
        trial = _perform(task, store, out_dir, seed, robot, robot_args, segmenter_args, stop)
    except ApprenticeError as exc:
        log.warning("trial %d failed: %s", seed, exc)
        trial = failed_trial(seed, robot_args, task, f"the trial could not run: {exc}")
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "trial.json").write_text(json.dumps(trial_json(trial), indent=1) + "\n")
    return trial


def _perform(
    task: Task,
    store: Path,
    out_dir: Path,
    seed: int,
    robot: str,
    robot_args: Sequence[str],
    segmenter_args: Sequence[str],
    stop: threading.Event | None,
) -> Trial:
    stop = stop or threading.Event()
    if task.layout is None:
        raise ApprenticeError("the task model has no taught layout: rebuild it (skills task)")
    repertoire = Repertoire.load(store / "repertoire.json")
    out_dir.mkdir(parents=True, exist_ok=True)
    taught_map, truth_path = out_dir / "taught-map.json", out_dir / "truth.json"
    save_taught_map(task.layout.boxes, taught_map)
    truth_path.unlink(missing_ok=True)
    launch = orchestrate.DemoRun(
        world=task.world,
        out_dir=out_dir,
        robot=robot,
        seed=seed,
        mirror=False,
        segmenter_args=tuple(segmenter_args),
        robot_args=(*robot_args, "--taught-map", str(taught_map), "--truth-out", str(truth_path)),
    )
    name = f"perform-{out_dir.name}"[:64]
    record_path = out_dir / "skills" / "performances" / f"{robot}-{name}.json"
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

            def recorded() -> bool:
                running.check()  # raises if a service died meanwhile
                return record_path.exists()

            poll(recorded, 30.0, interval=0.1)
        finally:
            skills_stop.set()
            thread.join(timeout=10.0)
            session.close()
    # The robot has stopped: its ground truth is written. Judge by it alone.
    verdict = judge(read_truth(truth_path), task.layout)
    performed: list[str] = []
    if record_path.exists():
        record = msgspec.json.decode(record_path.read_bytes(), type=DemoRecord)
        performed = performed_sequence(record, repertoire)
    performance.labels = performed
    taught = taught_sequence(task, repertoire)
    contains = len(lcs(taught, performed)) == len(taught)
    return Trial(
        seed,
        tuple(robot_args),
        performance,
        taught,
        performed,
        verdict,
        performed == taught,
        contains,
    )


def trial_json(trial: Trial) -> dict[str, Any]:
    """A trial as JSON (``trial.json`` beside its run)."""
    p = trial.performance
    return {
        "seed": trial.seed,
        "robot_args": list(trial.robot_args),
        "passed": trial.passed,
        "verdict": {
            "kind": trial.verdict.kind,
            "failed": trial.verdict.failed,
            "measured": trial.verdict.measured,
        },
        "steps_done": p.steps_done,
        "failure": p.failure,
        "notes": p.notes,
        "t_end": p.t_end,
        "taught": trial.taught,
        "performed": trial.performed,
        "follows": trial.follows,
        "contains": trial.contains,
        "path": [list(x) for x in p.path[::5]],
    }
