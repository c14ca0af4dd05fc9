"""The suite: many scenario files x seeds, recorded once, scored offline by every method.

``apprentice demo --suite --out DIR`` runs every shipped suite scenario
(``scenario/files/suite/*.toml``) with each of its seeds, two runs at a time, each run
the real services over loopback Zenoh exactly as ``apprentice demo --in-process`` runs
one (the services as threads of the worker: the same feature logs as processes). Each
run writes ``DIR/<scenario>/seed-<k>/``: the feature log, ``ground_truth.json``
(boundaries, don't-care times, labels), the live run's ``report.md`` and
``scores.json``. Then :func:`rescore` scores every recorded log with every method and
baseline and writes ``DIR/summary.md`` (per scenario, per world family, overall) and
``DIR/<scenario>/report.md`` (per seed).

``apprentice demo --rescore DIR`` (or :func:`rescore`) does only that last step: the
segmenter is the same streaming code offline as online, so a new method is compared on
the recorded suite without simulating again.
"""

from __future__ import annotations

import concurrent.futures
import json
import logging
import multiprocessing
import shutil
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from protocol.errors import ApprenticeError
from protocol.featurelog import read_log
from services.demo.evaluation import evaluate as evaluation
from services.demo.evaluation.evaluate import MethodScore
from services.demo.evaluation.score import Score
from services.demo.evaluation.suite_report import RunScores, Summary, write_reports
from services.demo.runner.scenario import run_scenario
from services.demo.scenario import schema, shipped
from services.demo.truth import TruthEvent
from services.logs import setup_logging

log = logging.getLogger("apprentice.demo")

#: Written next to the recorded runs; names what recorded them.
MANIFEST = "suite.json"


@dataclass(frozen=True)
class Job:
    """One scenario file with one seed, to be recorded into ``out``."""

    path: Path
    name: str
    seed: int
    out: Path


def jobs_for(paths: Sequence[Path], out: Path) -> list[Job]:
    """The scenario x seed jobs of the suite files ``paths`` (validated up front)."""
    jobs = []
    seen: dict[str, Path] = {}
    for path in paths:
        scenario = schema.load(path)
        if scenario.name in seen:
            raise ApprenticeError(
                f"scenarios {seen[scenario.name]} and {path} have the same name {scenario.name!r}"
            )
        seen[scenario.name] = path
        for seed in scenario.seeds:
            jobs.append(Job(path, scenario.name, seed, out / scenario.name / f"seed-{seed}"))
    return jobs


#: A run that fails (a service that did not come up in time on a loaded machine) is
#: recorded again from scratch, at most this many more times; every retry is reported.
RETRIES = 2

_warm: threading.Thread | None = None


def _record(job: Job, config: Any) -> tuple[str, int, float, list[str]]:
    """Worker: record one job (runs in a worker process); ``(name, seed, wall s, warnings)``."""
    setup_logging("WARNING")
    global _warm
    if _warm is None:  # once per worker process: overlap the baselines' compile with its first run
        _warm = evaluation.warm_up()
    failures: list[str] = []
    for attempt in range(RETRIES + 1):
        try:
            name, seed, seconds, warnings = _record_once(job, config)
        except ApprenticeError as exc:
            failures.append(f"attempt {attempt + 1} failed: {exc}")
            log.warning("%s seed %d: attempt %d failed: %s", job.name, job.seed, attempt + 1, exc)
            if attempt == RETRIES:
                raise ApprenticeError("; ".join(failures)) from exc
            shutil.rmtree(job.out, ignore_errors=True)
            continue
        return name, seed, seconds, failures + warnings
    raise AssertionError("unreachable")  # pragma: no cover


def _record_once(job: Job, config: Any) -> tuple[str, int, float, list[str]]:
    scenario = schema.load(job.path)
    started = time.monotonic()
    methods = evaluation.all_methods(config.methods) if config.methods else None
    # Figures for each scenario's first seed only: drawing them costs about as much as
    # a short run, and the seeds' paths look alike.
    config = replace(config, figures=config.figures and job.seed == scenario.seeds[0])
    outcome = run_scenario(
        config, scenario, job.out, job.seed, threading.Event(), methods=methods, quiet=True
    )
    run = RunScores(
        scenario=scenario.name,
        world=scenario.world,
        seed=job.seed,
        truth=len(outcome.truth_times),
        dont_care=len(outcome.dont_care_times),
        methods=outcome.methods,
    )
    scores = _scores_json(run, outcome.margin)
    (job.out / "scores.json").write_text(json.dumps(scores, indent=2) + "\n")
    return job.name, job.seed, time.monotonic() - started, outcome.warnings


def record(
    jobs: Sequence[Job], config: Any, workers: int, stop: threading.Event | None = None
) -> tuple[list[tuple[str, int, float, list[str]]], list[str]]:
    """Record every job, ``workers`` at a time in worker processes; ``(done, failures)``."""
    done: list[tuple[str, int, float, list[str]]] = []
    failures: list[str] = []
    # spawn: a forked child would inherit this process's Zenoh and MuJoCo threads.
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(workers, mp_context=context) as pool:
        futures = {pool.submit(_record, job, config): job for job in jobs}
        try:
            for future in concurrent.futures.as_completed(futures):
                job = futures[future]
                try:
                    result = future.result()
                except Exception as exc:  # one failed run must not hide the others
                    failures.append(f"{job.name} seed {job.seed}: {exc}")
                    log.error("%s seed %d failed: %s", job.name, job.seed, exc)
                    continue
                done.append(result)
                log.warning(
                    "recorded %s seed %d in %.1f s (%d/%d)",
                    result[0],
                    result[1],
                    result[2],
                    len(done) + len(failures),
                    len(jobs),
                )
                if stop is not None and stop.is_set():
                    break
        finally:
            for future in futures:
                future.cancel()
    return done, failures


def run_suite(config: Any, stop: threading.Event) -> Summary:
    """``apprentice demo --suite``: record every suite scenario x seed, then score offline."""
    started = time.monotonic()
    paths = list(config.files) or shipped.suite_paths()
    jobs = jobs_for(paths, config.out)
    # --resume: a recorded run is deterministic for its seed, so one already scored is
    # kept and only the missing ones are recorded (after an interrupted suite).
    todo = [j for j in jobs if not (config.resume and (j.out / "scores.json").is_file())]
    # Services as threads of each worker: the same logs as separate processes (checked),
    # in about 40 % of the wall time (no interpreter, MuJoCo and Zenoh start-up per run).
    worker_config = replace(config, mirror=False, in_process=True)
    recorded, failures = record(todo, worker_config, config.jobs, stop)
    record_seconds = time.monotonic() - started
    if stop.is_set():
        failures.append(f"interrupted: {len(recorded)} of {len(todo)} runs recorded")
    manifest = {
        "command": config.command,
        "workers": config.jobs,
        "runs": len(recorded),
        "kept": len(jobs) - len(todo),
        "failed": failures,
        "record_seconds": round(record_seconds, 1),
        "warnings": {f"{name} seed {seed}": w for name, seed, _, w in recorded if w},
    }
    (config.out / MANIFEST).write_text(json.dumps(manifest, indent=2) + "\n")
    folders = [job.out for job in jobs if (job.out / "scores.json").is_file()]
    runs = [load_scores(folder) for folder in folders]
    names = [m.method for m in runs[0].methods] if runs else []
    summary = write_reports(
        config.out,
        runs,
        names,
        command=config.command,
        record_seconds=record_seconds,
        failures=failures,
    )
    return summary


# --- offline scoring ---------------------------------------------------------------------


def recorded_runs(root: Path) -> list[Path]:
    """Every recorded run folder (``<scenario>/seed-<k>/`` with a ground_truth.json) in ``root``."""
    return sorted(p.parent for p in root.glob("*/seed-*/ground_truth.json"))


def load_truth(folder: Path) -> tuple[dict[str, Any], list[TruthEvent]]:
    """``ground_truth.json`` of one run and its events (boundaries and don't-cares)."""
    data = json.loads((folder / "ground_truth.json").read_text())
    events = [TruthEvent(b["t"], b["before"], b["after"], b["trigger"]) for b in data["boundaries"]]
    events += [
        TruthEvent(d["t"], d["label"], d["label"], d["trigger"], dont_care=True)
        for d in data.get("dont_care", [])
    ]
    return data, sorted(events, key=lambda e: e.t)


def score_run(
    folder: Path, methods: Sequence[evaluation.Contender], margin: float | None = None
) -> RunScores:
    """Score one recorded run folder with ``methods`` (no simulation)."""
    data, events = load_truth(folder)
    log_name = data.get("log")
    log_path = folder / log_name if log_name else next(folder.glob("*.features.jsonl"), None)
    if log_path is None or not log_path.is_file():
        raise ApprenticeError(f"{folder}: no feature log next to ground_truth.json")
    feature_log = read_log(log_path)
    use_margin = margin if margin is not None else float(data.get("margin", 2.0))
    scores, _ = evaluation.score_log(
        feature_log.header, list(feature_log.frames), events, use_margin, methods
    )
    run = _run_scores(data, events, scores)
    (folder / "scores.json").write_text(json.dumps(_scores_json(run, use_margin), indent=2) + "\n")
    return run


def _score_in_worker(folder: Path, names: Sequence[str], margin: float | None) -> RunScores:
    """Worker: :func:`score_run` with the methods called ``names`` (picklable arguments)."""
    return score_run(folder, evaluation.all_methods(list(names)), margin)


def load_scores(folder: Path) -> RunScores:
    """The :class:`RunScores` a run folder's ``scores.json`` holds."""
    data = json.loads((folder / "scores.json").read_text())
    _, events = load_truth(folder)
    methods = []
    for name, m in data["methods"].items():
        fields = {k: m[k] for k in ("precision", "recall", "f1", "margin", "found", "truth")}
        sc = Score(
            **fields,
            matched=[(a, b) for a, b in m["matched"]],
            false_positives=list(m["false_positives"]),
            missed=list(m["missed"]),
            ignored=list(m.get("ignored", [])),
        )
        methods.append(
            MethodScore(name, list(m["times"]), sc, "", list(m["delays"]), bool(m["baseline"]))
        )
    return _run_scores(data, events, methods)


def _run_scores(
    truth: dict[str, Any], events: Sequence[TruthEvent], methods: list[MethodScore]
) -> RunScores:
    """The scores of the run whose ``ground_truth.json`` is ``truth``."""
    return RunScores(
        scenario=truth["scenario"],
        world=truth["world"],
        seed=int(truth["seed"]),
        truth=sum(not e.dont_care for e in events),
        dont_care=sum(e.dont_care for e in events),
        methods=methods,
    )


def _scores_json(run: RunScores, margin: float) -> dict[str, Any]:
    return {
        "scenario": run.scenario,
        "world": run.world,
        "seed": run.seed,
        "margin": margin,
        "methods": {
            m.method: {
                "baseline": m.baseline,
                "times": m.times,
                "delays": m.delays,
                **m.score.as_dict(),
            }
            for m in run.methods
        },
    }


def rescore(
    root: Path | str,
    methods: Sequence[str] | None = None,
    *,
    command: str | None = None,
    record_seconds: float | None = None,
    margin: float | None = None,
    workers: int = 2,
) -> Summary:
    """Score every recorded run under ``root`` with every method (or ``methods``) offline.

    ``workers`` processes score runs in parallel (1: in this process).

    Writes each run's ``scores.json``, each scenario's ``report.md`` and ``summary.md``;
    returns the :class:`Summary`.
    """
    root = Path(root)
    folders = recorded_runs(root)
    if not folders:
        raise ApprenticeError(f"{root}: no recorded runs (<scenario>/seed-<k>/ground_truth.json)")
    chosen = evaluation.all_methods(methods)  # refuses unknown names before any work
    names = tuple(m.name for m in chosen)
    started = time.monotonic()
    if workers <= 1 or len(folders) == 1:
        runs = [score_run(folder, chosen, margin) for folder in folders]
    else:
        context = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(workers, mp_context=context) as pool:
            runs = list(
                pool.map(_score_in_worker, folders, [names] * len(folders), [margin] * len(folders))
            )
    score_seconds = time.monotonic() - started
    return write_reports(
        root,
        runs,
        [m.name for m in chosen],
        command=command or f"apprentice demo --rescore {root}",
        record_seconds=record_seconds,
        score_seconds=score_seconds,
    )
