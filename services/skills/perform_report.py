"""The performance report: taught and performed side by side, as paths and label sequences."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from services.skills.perform import Trial
from services.skills.repertoire import Repertoire
from services.skills.task import Task
from services.skills.track import read_track
from services.skills.verdict import LANDMARK_RADIUS, REST_TOLERANCE, SPACING_TOLERANCE


def write_report(task: Task, store: Path, trials: Sequence[Trial], out: Path, command: str) -> Path:
    """Write ``out/report.md`` and ``out/paths.png``; return the report's path."""
    out.mkdir(parents=True, exist_ok=True)
    repertoire = Repertoire.load(store / "repertoire.json")
    by_id = {d.id: d for d in repertoire.data.demos}
    taught_paths = []
    for demo_id in task.demonstrations:
        record = by_id.get(demo_id)
        if record is not None and (store / record.track).exists():
            track = read_track(store / record.track)
            taught_paths.append((demo_id, [(s.x, s.y) for s in track.samples]))
    _figure(out / "paths.png", taught_paths, trials, task.name)
    follows = sum(1 for t in trials if t.follows)
    passed = sum(1 for t in trials if t.passed)
    lines = [
        f"# Performing task `{task.name}` ({task.world})",
        "",
        f"`{command}`",
        "",
        f"Taught from {', '.join(task.demonstrations)}: "
        + " → ".join(f"`{s.name}`" for s in task.steps),
        "",
        f"- done, by the world's ground truth: **{passed} of {len(trials)}** ({_rule(task)})",
        f"- follows the taught behavior sequence (segmented, labeled; weaker): "
        f"{follows} of {len(trials)}; contains it in order (extra behaviors allowed): "
        f"{sum(1 for t in trials if t.contains)} of {len(trials)}",
        "",
        "![taught and performed paths](paths.png)",
        "",
        "| trial | world verdict | measured | steps | performed sequence (segmented, labeled) "
        "| follows | what the performer noticed |",
        "|---|---|---|---|---|---|---|",
    ]
    for t in trials:
        p = t.performance
        measured = ", ".join(f"{k} {v}" for k, v in t.verdict.measured.items())
        noticed = "; ".join([*([p.failure] if p.failure else []), *_noteworthy(p.notes)])
        lines.append(
            f"| {t.seed} | {'pass' if t.passed else 'FAIL: ' + t.verdict.text()} | {measured} | "
            f"{p.steps_done}/{len(task.steps)} | {' → '.join(t.performed) or '-'} | "
            f"{'yes' if t.follows else 'no'} | {noticed} |"
        )
    lines += ["", f"Taught sequence: {' → '.join(trials[0].taught) if trials else ''}"]
    lines += ["", "Steps of the task model:", ""]
    lines += [f"{n}. `{s.name}`: {s.text}" for n, s in enumerate(task.steps, start=1)]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _rule(task: Task) -> str:
    """The verdict's rule with its stated tolerances."""
    layout = task.layout
    if layout is not None and layout.spacing:
        spacing = ", ".join(f"{c} {d:.2f} m" for c, d in sorted(layout.spacing.items()))
        return (
            f"every box on the floor (within {REST_TOLERANCE:g} m of its resting height, not "
            f"held), the gripper open, each pair at the taught spacing ({spacing}) "
            f"± {SPACING_TOLERANCE:g} m"
        )
    return (
        f"the landmarks of a taught demonstration (its behaviors' ends and turns) passed in "
        f"order, each within {LANDMARK_RADIUS:g} m"
    )


def _noteworthy(notes: Sequence[str]) -> list[str]:
    """The notes a reader needs: boxes not where taught, searches (not every step end)."""
    return [n for n in notes if "ended:" not in n]


def _figure(
    path: Path,
    taught: Sequence[tuple[str, list[tuple[float, float]]]],
    trials: Sequence[Trial],
    title: str,
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 5), sharex=True, sharey=True)
    for name, points in taught:
        if points:
            xs, ys = zip(*points, strict=True)
            left.plot(xs, ys, lw=1.2, label=name)
    left.set_title(f"taught: {title}")
    for t in trials:
        points = [(x, y) for _, x, y in t.performance.path]
        if points:
            xs, ys = zip(*points, strict=True)
            right.plot(xs, ys, lw=1.0, label=f"trial {t.seed}{'' if t.passed else ' (failed)'}")
    right.set_title("performed")
    for ax in (left, right):
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
