"""A scored suite written down: each scenario's ``report.md`` and the suite's ``summary.md``.

What :func:`services.demo.runner.suite.rescore` (and a live suite) produce, from the
scores of every recorded run: per scenario, per world family and overall.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from services.demo.evaluation import evaluate as evaluation
from services.demo.evaluation import report
from services.demo.evaluation.evaluate import MethodScore, median, percentile


@dataclass
class RunScores:
    """Every method's score on one recorded run (one scenario, one seed)."""

    scenario: str
    world: str
    seed: int
    truth: int
    dont_care: int
    methods: list[MethodScore]

    def method(self, name: str) -> MethodScore:
        """The score of the method ``name``."""
        return next(m for m in self.methods if m.method == name)


@dataclass
class Summary:
    """What a suite scored: every run, and the summary text."""

    runs: list[RunScores]
    markdown: str
    methods: list[str] = field(default_factory=list)
    #: Runs that could not be recorded (after retries).
    failures: list[str] = field(default_factory=list)

    def mean_f1(self, method: str, world: str | None = None) -> float:
        """Mean over scenarios (of the mean over seeds) of ``method``'s F1, one family or all."""
        return _mean_f1(self.runs, method, world)


def write_reports(
    root: Path,
    runs: Sequence[RunScores],
    names: Sequence[str],
    *,
    command: str,
    record_seconds: float | None = None,
    score_seconds: float | None = None,
    failures: Sequence[str] = (),
) -> Summary:
    """Write each scenario's ``report.md`` and ``summary.md`` of ``runs``; the summary."""
    for scenario in sorted({r.scenario for r in runs}):
        mine = [r for r in runs if r.scenario == scenario]
        (root / scenario / "report.md").write_text(scenario_report(scenario, mine, names))
    text = summary_markdown(
        runs, names, command=command, record_seconds=record_seconds, score_seconds=score_seconds
    )
    if failures:
        text += "\n## Runs that failed (not scored)\n\n" + "".join(f"- {f}\n" for f in failures)
    (root / "summary.md").write_text(text)
    return Summary(list(runs), text, list(names), list(failures))


# --- tables ------------------------------------------------------------------------------


def _by_scenario(runs: Sequence[RunScores]) -> dict[str, list[RunScores]]:
    out: dict[str, list[RunScores]] = {}
    for run in runs:
        out.setdefault(run.scenario, []).append(run)
    return out


def _scenario_mean(runs: Sequence[RunScores], method: str, what: str = "f1") -> float:
    return sum(getattr(r.method(method).score, what) for r in runs) / len(runs)


def _mean_f1(runs: Sequence[RunScores], method: str, world: str | None = None) -> float:
    groups = [g for g in _by_scenario(runs).values() if world is None or g[0].world == world]
    if not groups:
        return float("nan")
    return sum(_scenario_mean(g, method) for g in groups) / len(groups)


def _delays(runs: Sequence[RunScores], method: str) -> list[float]:
    return [d for r in runs for d in r.method(method).delays]


def _fmt(value: float | None) -> str:
    return "—" if value is None else f"{value:.2f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines


def summary_markdown(
    runs: Sequence[RunScores],
    methods: Sequence[str],
    *,
    command: str,
    record_seconds: float | None = None,
    score_seconds: float | None = None,
) -> str:
    """``summary.md``: F1 per scenario (mean over seeds) and per world family, per method."""
    groups = _by_scenario(runs)
    worlds = sorted({r.world for r in runs})
    rows: list[list[object]] = []
    for name, group in groups.items():
        rows.append(
            [
                f"[{name}]({name}/report.md)",
                group[0].world,
                len(group),
                group[0].truth,
                *[f"{_scenario_mean(group, m):.2f}" for m in methods],
            ]
        )
    family_rows: list[list[object]] = []
    for world in worlds:
        n = sum(1 for g in groups.values() if g[0].world == world)
        family_rows.append(
            [f"**{world}**", n, *[f"**{_mean_f1(runs, m, world):.2f}**" for m in methods]]
        )
    family_rows.append(["**all**", len(groups), *[f"**{_mean_f1(runs, m):.2f}**" for m in methods]])
    delay_rows = [
        [label, "", *[_fmt(stat(_delays(runs, m))) for m in methods]]
        for label, stat in (
            ("delay median (s)", median),
            ("delay p99 (s)", lambda v: percentile(v, 99)),
        )
    ]
    header = ["scenario", "world", "seeds", "truth", *[f"F1 {m}" for m in methods]]
    timing = []
    if record_seconds is not None:
        timing.append(f"recorded in {record_seconds:.0f} s")
    if score_seconds is not None:
        timing.append(f"scored in {score_seconds:.0f} s")
    default = evaluation.default_method()
    lines = [
        "# Apprentice suite",
        "",
        f"`{command}` — {len(groups)} scenarios, {len(runs)} runs"
        + (f" ({', '.join(timing)})" if timing else "")
        + ". F1 of boundaries against the scripted teacher's ground truth, one-to-one "
        f"within ±{_margin(runs)} s, don't-cares excluded, averaged over seeds; family "
        f"and overall rows average the scenarios. The default method is `{default}`. "
        "Detection delay: the frame time at which a matched boundary was emitted minus "
        "the true change, pooled over every run.",
        "",
        "## Per world family",
        "",
        *_table(["world family", "scenarios", *header[4:]], [*family_rows, *delay_rows]),
        "",
        "## Per scenario",
        "",
        *_table(header, rows),
        "",
        f"Baselines rule: {report.baselines_rule()}.",
    ]
    return "\n".join(lines) + "\n"


def _margin(runs: Sequence[RunScores]) -> str:
    return f"{runs[0].methods[0].score.margin:g}" if runs and runs[0].methods else "2"


def scenario_report(name: str, runs: Sequence[RunScores], methods: Sequence[str]) -> str:
    """``DIR/<scenario>/report.md``: each method's score on each seed, and the mean."""
    runs = sorted(runs, key=lambda r: r.seed)
    rows = []
    for m in methods:
        cells = [f"{r.method(m).score.f1:.2f} ({r.method(m).score.found})" for r in runs]
        rows.append(
            [
                m,
                *cells,
                f"**{_scenario_mean(runs, m):.2f}**",
                f"{_scenario_mean(runs, m, 'precision'):.2f}",
                f"{_scenario_mean(runs, m, 'recall'):.2f}",
                _fmt(median(_delays(runs, m))),
                _fmt(percentile(_delays(runs, m), 99)),
            ]
        )
    header = [
        "method",
        *[f"seed {r.seed}: F1 (found)" for r in runs],
        "mean F1",
        "mean P",
        "mean R",
        "delay median",
        "delay p99",
    ]
    misses = []
    default = methods[0] if methods else ""
    for r in runs:
        sc = r.method(default).score if default else None
        if sc is not None:
            misses.append(
                f"- seed {r.seed} ({default}): missed {_list(sc.missed)}; false positives "
                f"{_list(sc.false_positives)}; at don't-cares {_list(sc.ignored)} "
                f"([live run](seed-{r.seed}/report.md))"
            )
    first = runs[0]
    lines = [
        f"# Scenario `{name}` ({first.world})",
        "",
        f"{len(runs)} seeds; {first.truth} true boundaries and {first.dont_care} "
        "don't-care events per run. F1 within the margin, don't-cares excluded.",
        "",
        *_table(header, rows),
        "",
        *misses,
    ]
    return "\n".join(lines) + "\n"


def _list(times: Sequence[float]) -> str:
    return "[" + ", ".join(f"{t:.1f}" for t in times) + "]" if times else "none"
