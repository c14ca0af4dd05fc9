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
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from protocol import keys
from protocol.bus import poll
from protocol.errors import ApprenticeError, ProtocolError
from protocol.messages import LabelStream, SegmentLabel, decode
from protocol.session import ZenohOptions, open_session
from services.demo.runner.script import scenario_places
from services.demo.runner.teacher import TeacherConfig, run_teacher
from services.demo.scenario import builtin, schema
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
        return schema.load(Path(name))
    return builtin.get(name)


@contextmanager
def stack(
    scenario: Scenario,
    out_dir: Path,
    *,
    seed: int = 0,
    robot: str = "r1",
    segmenter_args: Sequence[str] = (),
) -> Iterator[orchestrate.Running]:
    """The robot, feature and segmenter services of ``scenario``, in-process, on their own bus."""
    args = (tuple(segmenter_args), scenario.robot_args())
    launch = orchestrate.DemoRun(
        scenario.world,
        out_dir,
        robot,
        seed,
        mirror=False,
        segmenter_args=args[0],
        robot_args=args[1],
    )
    with orchestrate.start(launch, in_process=True) as running:
        yield running


class Skills:
    """A skills service on its own session beside ``running``, and the labels it published.

    A context manager: the service starts on entry and stops (session closed) on exit.
    """

    def __init__(self, running: orchestrate.Running, config: SkillsConfig) -> None:
        self.running, self.config = running, config
        self.heard: list[SegmentLabel] = []
        self._stop = threading.Event()
        self._session = open_session(
            ZenohOptions(mode="peer", connect=(running.endpoint,), multicast=False)
        )
        self._thread = threading.Thread(
            target=run, args=(self._session, config, self._stop), name="skills", daemon=True
        )
        self._listener = running.session.declare_subscriber(
            keys.labels_key(config.robot), functools.partial(_collect, self.heard)
        )

    def __enter__(self) -> Skills:
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        self._thread.join(timeout=10.0)
        self._listener.undeclare()
        self._session.close()


def drive(
    running: orchestrate.Running,
    scenario: Scenario,
    stop: threading.Event,
    *,
    robot: str = "r1",
    skills: bool = True,
) -> TeacherResult:
    """The scripted teacher's run of ``scenario`` (waiting for the skills service too)."""
    services = (*running.services, "skills") if skills else running.services
    return run_teacher(
        running.session,
        scenario,
        scenario_places(scenario),
        TeacherConfig(robot=robot, services=services),
        None,
        stop,
        check=running.check,
    )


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
        before = len(Repertoire.load(store / "repertoire.json").data.demos)
        out_dir = store / "runs" / label
        with (
            stack(
                scenario, out_dir, seed=seed, robot=robot, segmenter_args=segmenter_args
            ) as running,
            Skills(running, SkillsConfig(robot=robot, store=store)) as skills,
        ):
            result = drive(running, scenario, stop, robot=robot)
            record_id = _wait_learned(store, before, learn_timeout)
        truth_dir = store / "truth"
        truth_dir.mkdir(parents=True, exist_ok=True)
        (truth_dir / f"{record_id}.json").write_text(
            json.dumps({"scenario": label, "parts": [list(p) for p in result.parts]}, indent=1)
            + "\n"
        )
        log.info("%s: taught as %s", label, record_id)
        taught.append(Taught(label, record_id, result, list(skills.heard)))
    return taught


def _collect(heard: list[SegmentLabel], sample: zenoh.Sample) -> None:
    try:  # the labels key also carries renames (BehaviorRenamed), in band
        message = decode(sample.payload.to_bytes(), LabelStream)
    except ProtocolError as exc:
        log.warning("dropped a malformed label: %s", exc)
        return
    if isinstance(message, SegmentLabel):
        heard.append(message)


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
