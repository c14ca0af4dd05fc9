"""Writing a run down: JSON for machines, ``report.md`` per scenario, ``summary.md`` for all."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from protocol.messages import Boundary, to_builtins
from services.demo.evaluation import baselines
from services.demo.evaluation.evaluate import MethodScore, RunReport, median, percentile
from services.demo.truth import TruthEvent


def truth_json(outcome: RunReport) -> dict[str, object]:
    """The ground truth of one run as plain data (what ``ground_truth.json`` holds)."""
    run = outcome.run
    log = Path(run.log_path).name if run.log_path else None
    return {
        "scenario": run.scenario,
        "world": outcome.scenario.world,
        "source": outcome.scenario.source,
        "seed": outcome.seed,
        "margin": outcome.margin,
        "log": log,
        "t_start": run.t_start,
        "t_end": run.t_end,
        "boundaries": [
            {"t": e.t, "before": e.before, "after": e.after, "trigger": e.trigger}
            for e in run.truth
            if not e.dont_care
        ],
        "dont_care": [
            {"t": e.t, "label": e.after, "trigger": e.trigger} for e in run.truth if e.dont_care
        ],
        "parts": [{"label": label, "t_start": a, "t_end": b} for label, a, b in run.parts],
        "live": {
            "method": outcome.live_method,
            "times": outcome.live_times,
            "online_equals_offline": outcome.online_equals_offline,
        },
    }


def write_json(outcome: RunReport, out_dir: Path) -> list[Path]:
    """``boundaries.json`` (live, offline, every method) and ``ground_truth.json``."""
    run = outcome.run
    boundaries = {
        "scenario": run.scenario,
        "demo": run.demo,
        "seed": outcome.seed,
        "live": [to_builtins(b) for b in run.boundaries],
        "offline_times": outcome.offline_times,
        "online_equals_offline": outcome.online_equals_offline,
        "methods": {
            m.method: {
                "times": m.times,
                "score": m.score.as_dict(),
                "delays": m.delays,
                "note": m.note,
            }
            for m in outcome.methods
        },
        "summary": to_builtins(run.summary) if run.summary is not None else None,
    }
    truth = truth_json(outcome)
    paths = [out_dir / "boundaries.json", out_dir / "ground_truth.json"]
    for path, data in zip(paths, (boundaries, truth), strict=True):
        path.write_text(json.dumps(data, indent=2) + "\n")
    return paths


def _table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines


def scenario_markdown(outcome: RunReport) -> str:
    """The text of one scenario's ``report.md``."""
    sc, run, m = outcome.scenario, outcome.run, outcome.margin
    live = outcome.method(outcome.live_method).score
    matched = {f: t for t, f in live.matched}
    lines = [
        f"# Scenario `{sc.name}`",
        "",
        sc.description,
        "",
        f"- world `{sc.world}`; salient features {', '.join(f'`{f}`' for f in sc.features)}",
        f"- paper's account: {sc.expected}",
        f"- command: `{outcome.command}` (seed {outcome.seed})",
        f"- demonstration `{run.demo}`: sim {run.t_start:.1f}–{run.t_end:.1f} s, "
        f"{len(outcome.frames)} frames; wall time {outcome.wall_seconds:.1f} s",
        "",
        "## Ground truth (labeled behavior changes)",
        "",
        "A boundary is a change of label; an event that keeps the label is a don't-care "
        f"(a boundary found within ±{m:g} s of it is neither a hit nor a false positive).",
        "",
        *_truth_table(run.truth),
        "",
        f"## Boundaries found live ({outcome.live_method})",
        "",
        *_live_table(run.boundaries, matched),
        "",
        f"## Scores within ±{m:g} s (don't-cares excluded)",
        "",
        *score_table(outcome.methods, outcome.live_method),
        "",
        f"Missed ground truth ({outcome.live_method}, live): {_times(live.missed)}; "
        f"false positives: {_times(live.false_positives)}.",
        "",
        "## Checks",
        "",
        f"- online == offline: **{'yes' if outcome.online_equals_offline else 'NO'}** — the "
        f"written feature log segmented again by the core with the live parameters "
        f"({outcome.live_method}) gives "
        + (
            "the same boundary times."
            if outcome.online_equals_offline
            else f"{_times(outcome.offline_times)} instead of {_times(outcome.live_times)}."
        ),
        "- deterministic for a seed: the script is queued up front and the robot runs in "
        "sim time (`--max-speed`), so the same seed gives the same log and boundaries.",
        f"- baselines rule (same for every scenario): {baselines_rule()}.",
        "",
        "## Files",
        "",
        f"`{Path(run.log_path or 'features.jsonl').name}` (feature log, re-segment it with "
        "`apprentice segment FILE`), `boundaries.json`, `ground_truth.json`, "
        "`recording.rrd` (Rerun), `path.png`, `features.png`, `logs/` (service logs).",
    ]
    if outcome.warnings:
        lines += ["", "## Warnings", "", *(f"- {w}" for w in outcome.warnings)]
    return "\n".join(lines) + "\n"


def _truth_table(truth: Sequence[TruthEvent]) -> list[str]:
    kinds = {True: "don't-care", False: "boundary"}
    return _table(
        ["#", "t (s)", "from", "to", "trigger", "kind"],
        [
            (i, f"{e.t:.2f}", e.before, e.after, e.trigger, kinds[e.dont_care])
            for i, e in enumerate(truth, 1)
        ],
    )


def _live_table(boundaries: Sequence[Boundary], matched: dict[float, float]) -> list[str]:
    return _table(
        ["#", "t (s)", "features", "quorum", "score", "matches truth at"],
        [
            (
                b.index,
                f"{b.t:.2f}",
                ", ".join(b.features),
                b.quorum,
                f"{b.score:.2f}",
                f"{matched[b.t]:.2f}" if b.t in matched else "— (false positive)",
            )
            for b in boundaries
        ],
    )


def score_table(methods: Sequence[MethodScore], live: str) -> list[str]:
    """Markdown rows: each method's found, P, R, F1 and detection delays, side by side."""
    return _table(
        [
            "method",
            "found",
            "ignored",
            "precision",
            "recall",
            "F1",
            "delay median",
            "delay p99",
            "note",
        ],
        [
            (
                x.method + (" (live)" if x.method == live else ""),
                x.score.found,
                len(x.score.ignored),
                f"{x.score.precision:.2f}",
                f"{x.score.recall:.2f}",
                f"**{x.score.f1:.2f}**",
                _seconds(median(x.delays)),
                _seconds(percentile(x.delays, 99)),
                x.note,
            )
            for x in methods
        ],
    )


def baselines_rule() -> str:
    """The baselines' stated rule, for reports."""
    return str(getattr(baselines, "RULE", "see services/demo/baselines.py"))


def summary_markdown(outcomes: Sequence[RunReport], wall_seconds: float, command: str) -> str:
    """The text of ``summary.md``: one row per scenario, mean F1 per method."""
    methods = [m.method for m in outcomes[0].methods] if outcomes else []
    live = outcomes[0].live_method if outcomes else "paper"
    header = [
        "scenario",
        "truth",
        "found live",
        *[f"F1 {name}" + (" (live)" if name == live else "") for name in methods],
        "online==offline",
    ]
    rows = []
    for o in outcomes:
        rows.append(
            (
                f"[{o.scenario.name}]({o.scenario.name}/report.md)",
                len(o.truth_times),
                len(o.live_times),
                *[f"{o.method(name).score.f1:.2f}" for name in methods],
                "yes" if o.online_equals_offline else "NO",
            )
        )
    means = [sum(o.method(name).score.f1 for o in outcomes) / len(outcomes) for name in methods]
    rows.append(("**mean**", "", "", *[f"**{v:.2f}**" for v in means], ""))
    all_delays = {name: [d for o in outcomes for d in o.method(name).delays] for name in methods}
    rows.append(
        (
            "delay median / p99 (s)",
            "",
            "",
            *[
                f"{_seconds(median(all_delays[n]))} / {_seconds(percentile(all_delays[n], 99))}"
                for n in methods
            ],
            "",
        )
    )
    margin = outcomes[0].margin if outcomes else 0.0
    lines = [
        "# Apprentice: scripted demonstrations",
        "",
        f"`{command}` — {len(outcomes)} scenario(s) in {wall_seconds:.1f} s wall time. "
        f"Precision/recall/F1 of boundaries against the scripted teacher's ground truth, "
        f"one-to-one within ±{margin:g} s, don't-cares excluded. The live segmenter ran "
        f"{live}; the other methods segmented the written feature logs offline (the same "
        "streaming code). Detection delay: the frame time at which a matched boundary was "
        "emitted minus the true change.",
        "",
        *_table(header, rows),
        "",
        f"Baselines rule: {baselines_rule()}.",
    ]
    return "\n".join(lines) + "\n"


def _seconds(value: float | None) -> str:
    return "—" if value is None else f"{value:.2f}"


def _times(times: Sequence[float]) -> str:
    return "[" + ", ".join(f"{t:.2f}" for t in times) + "]" if times else "none"
