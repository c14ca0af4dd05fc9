"""Teach scripted demonstrations with the skills service listening, over real Zenoh.

For each scenario: the robot, feature and segmenter services start in-process (as
``apprentice demo --in-process`` starts them), the skills service runs beside them on
its own session, the scripted teacher drives the scenario, and once the skills
service has learned the demonstration its ground truth is written to the store
(``truth/<id>.json``) so purity can be measured again offline.
"""

from __future__ import annotations

import functools
import json
import logging
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from protocol import keys
from protocol.bus import poll
from protocol.errors import ApprenticeError, ProtocolError
from protocol.messages import SegmentLabel, decode
from protocol.session import ZenohOptions, open_session
from services.demo.runner.script import scenario_places
from services.demo.runner.teacher import TeacherConfig, run_teacher
from services.demo.scenario import builtin
from services.demo.scenario.model import Scenario
from services.demo.truth import TeacherResult
from services.launch import orchestrate
from services.skills.purity import Part
from services.skills.repertoire import Repertoire
from services.skills.service import SkillsConfig, run

log = logging.getLogger("apprentice.skills")


@dataclass(frozen=True)
class Taught:
    """One taught scenario: the teacher's result and the id the repertoire stored it as."""

    scenario: str
    record_id: str
    result: TeacherResult
    #: The labels the skills service published on the bus during the run, in arrival order.
    labels: list[SegmentLabel] = field(default_factory=list)


def resolve(name: str) -> Scenario:
    """A built-in scenario by name, or a scenario file (``*.toml``) by path."""
    if name.endswith(".toml"):
        from services.demo.scenario import schema

        return schema.load(Path(name))
    return builtin.get(name)


def teach(
    names: Sequence[str | Scenario],
    store: Path,
    *,
    seed: int = 0,
    robot: str = "r1",
    segmenter_args: Sequence[str] = (),
    stop: threading.Event | None = None,
    learn_timeout: float = 20.0,
) -> list[Taught]:
    """Run each scenario in ``names`` with the skills service; return what was taught."""
    stop = stop or threading.Event()
    taught: list[Taught] = []
    for name in names:
        if stop.is_set():
            break
        scenario = resolve(name) if isinstance(name, str) else name
        label = scenario.name
        launch = orchestrate.DemoRun(
            world=scenario.world,
            out_dir=store / "runs" / label,
            robot=robot,
            seed=seed,
            mirror=False,
            segmenter_args=tuple(segmenter_args),
            robot_args=scenario.robot_args(),
        )
        before = len(Repertoire.load(store / "repertoire.json").data.demos)
        with orchestrate.start(launch, in_process=True) as running:
            skills_stop = threading.Event()
            session = open_session(
                ZenohOptions(mode="peer", connect=(running.endpoint,), multicast=False)
            )
            config = SkillsConfig(robot=robot, store=store)
            thread = threading.Thread(
                target=run, args=(session, config, skills_stop), name="skills", daemon=True
            )
            heard: list[SegmentLabel] = []
            listener = running.session.declare_subscriber(
                keys.labels_key(robot), functools.partial(_collect, heard)
            )
            thread.start()
            try:
                result = run_teacher(
                    running.session,
                    scenario,
                    scenario_places(scenario),
                    TeacherConfig(robot=robot, services=(*launch.services, "skills")),
                    None,
                    stop,
                    check=running.check,
                )
                record_id = _wait_learned(store, before, learn_timeout)
            finally:
                skills_stop.set()
                thread.join(timeout=10.0)
                listener.undeclare()
                session.close()
        truth_dir = store / "truth"
        truth_dir.mkdir(parents=True, exist_ok=True)
        (truth_dir / f"{record_id}.json").write_text(
            json.dumps({"scenario": label, "parts": [list(p) for p in result.parts]}, indent=1)
            + "\n"
        )
        log.info("%s: taught as %s", label, record_id)
        taught.append(Taught(label, record_id, result, list(heard)))
    return taught


def _collect(heard: list[SegmentLabel], sample: zenoh.Sample) -> None:
    try:
        heard.append(decode(sample.payload.to_bytes(), SegmentLabel))
    except ProtocolError as exc:
        log.warning("dropped a malformed label: %s", exc)


def _wait_learned(store: Path, before: int, timeout: float) -> str:
    path = store / "repertoire.json"
    learned: list[str] = []

    def grew() -> bool:
        demos = Repertoire.load(path).data.demos if path.exists() else []
        learned[:] = [d.id for d in demos[before:]]
        return bool(learned)

    if not poll(grew, timeout, interval=0.1):
        raise ApprenticeError(f"the skills service learned nothing within {timeout:g} s")
    return learned[-1]


def load_truth(store: Path) -> dict[str, list[Part]]:
    """Ground-truth parts of every taught demonstration in ``store`` (by record id)."""
    out: dict[str, list[Part]] = {}
    for path in sorted((store / "truth").glob("*.json")):
        data = json.loads(path.read_text())
        out[path.stem] = [(str(a), float(b), float(c)) for a, b, c in data["parts"]]
    return out
