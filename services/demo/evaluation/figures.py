"""The report's PNG figures, drawn headless with matplotlib.

``path.png`` follows the paper's Figure 1: walls in black, the path dashed, each
boundary a numbered hollow black square on the path, S and E at the start and end
(plus obstacles, boxes, and ground-truth boundaries as small grey crosses).
``features.png`` shows each salient feature over time with its candidates, the fused
boundaries and the ground truth with its scoring margin.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: no display on this machine or in CI

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from protocol.messages import FeatureFrame, FeatureSpec, WorldMap

PathSample = tuple[float, float, float, float]  # (t, x, y, theta)
CandidateMark = tuple[str, float, str]  # (feature, t, kind)


def pose_at(path: Sequence[PathSample], t: float) -> tuple[float, float]:
    """The robot's (x, y) at sim time ``t``, interpolated along the recorded path."""
    if not path:
        return (0.0, 0.0)
    times = np.array([p[0] for p in path])
    xs = np.array([p[1] for p in path])
    ys = np.array([p[2] for p in path])
    return float(np.interp(t, times, xs)), float(np.interp(t, times, ys))


def _draw_map(ax: Axes, world_map: WorldMap) -> None:
    """The walls, obstacles and boxes of ``world_map`` on ``ax``."""
    for wall in world_map.walls:
        ax.plot(
            [wall.x1, wall.x2],
            [wall.y1, wall.y2],
            color="black",
            linewidth=2.5,
            solid_capstyle="butt",
        )
    for obstacle in world_map.obstacles:
        ax.add_patch(plt.Circle((obstacle.x, obstacle.y), obstacle.radius, color="0.35"))
    for obj in world_map.objects:
        half = obj.size / 2
        ax.add_patch(
            plt.Rectangle((obj.x - half, obj.y - half), obj.size, obj.size, color=_color(obj.color))
        )
        ax.annotate(
            obj.object_id,
            (obj.x, obj.y),
            textcoords="offset points",
            xytext=(6, 6),
            fontsize=8,
            color=_color(obj.color),
        )


def path_figure(
    out: Path,
    world_map: WorldMap,
    path: Sequence[PathSample],
    boundaries: Sequence[float],
    truth: Sequence[float],
    title: str,
) -> Path:
    """Draw the map, the path and the numbered boundaries; write ``out`` and return it."""
    fig, ax = plt.subplots(figsize=(7, 7))
    _draw_map(ax, world_map)
    if path:
        ax.plot(
            [p[1] for p in path],
            [p[2] for p in path],
            linestyle="--",
            color="0.2",
            linewidth=1.2,
            label="path",
        )
        for tag, sample in (("S", path[0]), ("E", path[-1])):
            ax.annotate(
                tag,
                (sample[1], sample[2]),
                textcoords="offset points",
                xytext=(-14, -14),
                fontsize=13,
                fontweight="bold",
            )
    for t in truth:
        x, y = pose_at(path, t)
        ax.plot(x, y, marker="x", color="tab:green", markersize=9, markeredgewidth=2)
    for number, t in enumerate(boundaries, start=1):
        x, y = pose_at(path, t)
        ax.plot(
            x,
            y,
            marker="s",
            markersize=13,
            markerfacecolor="none",
            markeredgecolor="black",
            markeredgewidth=2,
        )
        ax.annotate(
            str(number),
            (x, y),
            textcoords="offset points",
            xytext=(8, 4),
            fontsize=11,
            fontweight="bold",
        )
    b = world_map.bounds
    ax.set_xlim(b.xmin - 0.3, b.xmax + 0.3)
    ax.set_ylim(b.ymin - 0.3, b.ymax + 0.3)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{title}\nsquares: boundaries found (numbered); green x: ground truth")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def features_figure(
    out: Path,
    specs: Sequence[FeatureSpec],
    frames: Sequence[FeatureFrame],
    candidates: Sequence[CandidateMark],
    boundaries: Sequence[float],
    truth: Sequence[float],
    margin: float,
    title: str,
) -> Path:
    """One panel per feature: series, candidates, boundaries, ground truth; write ``out``."""
    rows = max(len(specs), 1)
    fig, axes = plt.subplots(rows, 1, figsize=(11, 1.9 * rows + 1.0), sharex=True, squeeze=False)
    times = np.array([f.t for f in frames])
    for ax, spec in zip(axes[:, 0], specs, strict=False):
        values = np.array(
            [np.nan if f.values.get(spec.name) is None else f.values[spec.name] for f in frames],
            dtype=float,
        )
        ax.plot(times, values, color="tab:blue", linewidth=1.0)
        for t in truth:
            ax.axvspan(t - margin, t + margin, color="tab:green", alpha=0.12, linewidth=0)
            ax.axvline(t, color="tab:green", linestyle="--", linewidth=1.0)
        for t in boundaries:
            ax.axvline(t, color="black", linewidth=1.6)
        marks = [(t, kind) for feature, t, kind in candidates if feature == spec.name]
        for kind, marker, color in (
            ("peak", "v", "tab:red"),
            ("appear", "^", "tab:orange"),
            ("disappear", "x", "tab:purple"),
        ):
            ts = [t for t, k in marks if k == kind]
            if ts:
                ax.plot(
                    ts,
                    [spec.high] * len(ts),
                    linestyle="none",
                    marker=marker,
                    color=color,
                    label=kind,
                    clip_on=False,
                )
        ax.set_ylim(spec.low, spec.high * 1.08)
        ax.set_ylabel(f"{spec.name}\n({spec.unit})", fontsize=8)
        ax.grid(alpha=0.3)
        if marks:
            ax.legend(loc="upper right", fontsize=7, ncol=3)
    axes[-1, 0].set_xlabel("simulation time (s)")
    axes[0, 0].set_title(
        f"{title}\nblack: boundaries; green dashed: ground truth (band ±{margin:g} s); "
        "markers: candidates"
    )
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def _color(name: str) -> str:
    return {"red": "tab:red", "blue": "tab:blue", "green": "tab:green"}.get(name, "0.5")
