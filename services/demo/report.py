"""Writing a run down: JSON for machines, ``report.md`` per scenario, ``summary.md`` for all."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from protocol.messages import to_builtins
from services.demo import baselines
from services.demo.evaluate import PAPER, Outcome


def write_json(outcome: Outcome, out_dir: Path) -> list[Path]:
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
            m.method: {"times": m.times, "score": m.score.as_dict(), "note": m.note}
            for m in outcome.methods
        },
        "summary": to_builtins(run.summary) if run.summary is not None else None,
    }
    truth = {
        "scenario": run.scenario,
        "t_start": run.t_start,
        "t_end": run.t_end,
        "boundaries": [
            {"t": e.t, "before": e.before, "after": e.after, "trigger": e.trigger}
            for e in run.truth
        ],
        "parts": [{"label": label, "t_start": a, "t_end": b} for label, a, b in run.parts],
    }
    paths = [out_dir / "boundaries.json", out_dir / "ground_truth.json"]
    for path, data in zip(paths, (boundaries, truth), strict=True):
        path.write_text(json.dumps(data, indent=2) + "\n")
    return paths


def _table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines


def scenario_markdown(outcome: Outcome) -> str:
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
        *_table(
            ["#", "t (s)", "from", "to", "trigger"],
            [(i, f"{e.t:.2f}", e.before, e.after, e.trigger) for i, e in enumerate(run.truth, 1)],
        ),
        "",
        f"## Boundaries found live ({outcome.live_method})",
        "",
        *_table(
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
                for b in run.boundaries
            ],
        ),
        "",
        f"## Scores within ±{m:g} s",
        "",
        *_table(
            ["method", "found", "precision", "recall", "F1", "note"],
            [
                (
                    x.method,
                    x.score.found,
                    f"{x.score.precision:.2f}",
                    f"{x.score.recall:.2f}",
                    f"**{x.score.f1:.2f}**",
                    x.note,
                )
                for x in outcome.methods
            ],
        ),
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
        f"- baselines rule (same for every scenario): {baselines.RULE}.",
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


def summary_markdown(outcomes: Sequence[Outcome], wall_seconds: float, command: str) -> str:
    """The text of ``summary.md``: one row per scenario, mean F1 per method."""
    methods = [m.method for m in outcomes[0].methods] if outcomes else []
    live = outcomes[0].live_method if outcomes else PAPER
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
    margin = outcomes[0].margin if outcomes else 0.0
    lines = [
        "# Apprentice: the paper's four demonstrations",
        "",
        f"`{command}` — {len(outcomes)} scenario(s) in {wall_seconds:.1f} s wall time. "
        f"Precision/recall/F1 of boundaries against the scripted teacher's ground truth, "
        f"one-to-one within ±{margin:g} s. The live segmenter ran {live}; the other "
        "methods segmented the written feature logs offline.",
        "",
        *_table(header, rows),
        "",
        f"Baselines rule: {baselines.RULE}.",
    ]
    return "\n".join(lines) + "\n"


def _times(times: Sequence[float]) -> str:
    return "[" + ", ".join(f"{t:.2f}" for t in times) + "]" if times else "none"
