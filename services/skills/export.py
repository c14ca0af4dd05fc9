"""Export stored demonstrations, with their segments and behavior labels.

**LeRobot v3.0 dataset** (:func:`export_lerobot`): each demonstration is one episode,
each track sample one frame at the feature rate. Per frame:

- ``observation.state``: x, y, theta, v, omega, holding, gripper open, lift raised;
- ``observation.features``: every registry feature (NaN where it had no valid data),
  with ``observation.features_valid`` (1/0) beside it;
- ``action``: what the robot did next: the next frame's v, omega, open and raised;
- ``timestamp`` (seconds from the episode start), ``frame_index``, ``episode_index``,
  ``index``, ``task_index`` and ``subtask_index`` (the behavior of the segment the
  frame lies in).

``meta/info.json`` holds the schema, ``meta/tasks.parquet`` and ``meta/subtasks.parquet``
map indices to the task's and the behaviors' names, ``meta/episodes/chunk-000/
file-000.parquet`` has one row per episode, ``meta/stats.json`` per-feature statistics
in LeRobot's layout (:mod:`services.skills.export_stats`).

MCAP is :mod:`services.skills.export_mcap`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from protocol.errors import ApprenticeError
from services.skills.export_stats import dataset_stats
from services.skills.repertoire import DemoRecord, Repertoire
from services.skills.track import Track, TrackSample, read_track

CODEBASE_VERSION = "v3.0"
ROBOT_TYPE = "apprentice-pioneer-sim"
STATE_NAMES = ["x", "y", "theta", "v", "omega", "holding", "open", "raised"]
ACTION_NAMES = ["v", "omega", "open", "raised"]
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"


def load_demos(
    repertoire: Repertoire, demo_ids: Sequence[str], store: Path
) -> list[tuple[DemoRecord, Track]]:
    """The stored demonstrations ``demo_ids`` with their tracks (an unknown id: an error)."""
    by_id = {d.id: d for d in repertoire.data.demos}
    missing = [d for d in demo_ids if d not in by_id]
    if missing or not demo_ids:
        raise ApprenticeError(
            f"no demonstration {', '.join(missing) or '(none given)'} to export: valid are "
            f"{', '.join(by_id) or 'none yet'}"
        )
    return [(by_id[d], read_track(store / by_id[d].track)) for d in demo_ids]


def _state(s: TrackSample) -> list[float]:
    return [s.x, s.y, s.theta, s.v, s.omega, float(bool(s.holding)), float(s.open), float(s.raised)]


def _segment_of(record: DemoRecord, t: float) -> int:
    """Index into ``record.segments`` of the segment holding time ``t`` (the last at the end)."""
    for n, seg in enumerate(record.segments):
        if t < seg.t_end - 1e-6:
            return n
    return len(record.segments) - 1


def _pandas_metadata(index: str, columns: Sequence[tuple[str, str]]) -> bytes:
    # A pandas reader (LeRobot's load_tasks) then gets the name column as the index.
    return json.dumps(
        {
            "index_columns": [index],
            "column_indexes": [],
            "columns": [
                {"name": n, "field_name": n, "pandas_type": t, "numpy_type": t, "metadata": None}
                for n, t in columns
            ],
            "creator": {"library": "pyarrow", "version": pa.__version__},
        }
    ).encode()


def _name_table(index_col: str, names: list[str], name_col: str) -> pa.Table:
    table = pa.table({index_col: pa.array(range(len(names)), pa.int64()), name_col: names})
    meta = _pandas_metadata(name_col, [(index_col, "int64"), (name_col, "unicode")])
    return table.replace_schema_metadata({b"pandas": meta})


@dataclass(frozen=True)
class _Layout:
    """What the whole dataset shares: feature, subtask and task names, the rate."""

    features: list[str]
    subtasks: list[str]
    tasks: list[str]
    behavior_names: dict[str, str]
    fps: float

    def subtask_of(self, behavior: str) -> int:
        return self.subtasks.index(self.behavior_names.get(behavior, behavior))


FRAME_COLUMNS = (
    "observation.state",
    "observation.features",
    "observation.features_valid",
    "action",
    "timestamp",
    "frame_index",
    "episode_index",
    "index",
    "task_index",
    "subtask_index",
)
EPISODE_COLUMNS = (
    "episode_index",
    "tasks",
    "length",
    "data/chunk_index",
    "data/file_index",
    "dataset_from_index",
    "dataset_to_index",
    "meta/episodes/chunk_index",
    "meta/episodes/file_index",
    "apprentice/demo",
    "apprentice/subtasks",
)
INT_COLUMNS = ("frame_index", "episode_index", "index", "task_index", "subtask_index")


def export_lerobot(
    repertoire: Repertoire, demo_ids: Sequence[str], out: Path, *, task: str = "", store: Path
) -> dict[str, object]:
    """Write the demonstrations ``demo_ids`` as a LeRobot v3.0 dataset at ``out``; return info."""
    demos = load_demos(repertoire, demo_ids, store)
    names = {b.id: b.name for b in repertoire.behaviors}
    rates = {track.header.rate for _, track in demos}
    if len(rates) != 1:
        raise ApprenticeError(f"demonstrations of one dataset share a rate, got {sorted(rates)}")
    layout = _Layout(
        features=sorted({k for _, track in demos for s in track.samples for k in s.values}),
        subtasks=sorted(
            {names.get(seg.behavior, seg.behavior) for rec, _ in demos for seg in rec.segments}
        ),
        tasks=sorted({task or rec.name or rec.id for rec, _ in demos}),
        behavior_names=names,
        fps=rates.pop(),
    )
    columns: dict[str, list[object]] = {k: [] for k in FRAME_COLUMNS}
    episodes: dict[str, list[object]] = {k: [] for k in EPISODE_COLUMNS}
    for episode, (record, track) in enumerate(demos):
        _episode(columns, episodes, layout, episode, record, track, task)
    widths = _widths(layout)
    f32 = pa.float32()
    arrays = {key: pa.array(columns[key], pa.list_(f32, widths[key])) for key in widths}
    arrays["timestamp"] = pa.array(columns["timestamp"], f32)
    for key in INT_COLUMNS:
        arrays[key] = pa.array(columns[key], pa.int64())
    data_path = out / DATA_PATH.format(chunk_index=0, file_index=0)
    data_path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(arrays), data_path)
    (out / EPISODES_PATH).parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table(episodes), out / EPISODES_PATH)
    pq.write_table(_name_table("task_index", layout.tasks, "task"), out / "meta/tasks.parquet")
    subtasks = _name_table("subtask_index", layout.subtasks, "subtask")
    pq.write_table(subtasks, out / "meta/subtasks.parquet")
    info = _info(layout, len(demos), len(columns["index"]))
    (out / "meta/info.json").write_text(json.dumps(info, indent=4) + "\n")
    stats = dataset_stats({key: np.asarray(columns[key], dtype=np.float64) for key in columns})
    (out / "meta/stats.json").write_text(json.dumps(stats, indent=1, allow_nan=False) + "\n")
    return info


def _widths(layout: _Layout) -> dict[str, int]:
    return {
        "observation.state": len(STATE_NAMES),
        "observation.features": len(layout.features),
        "observation.features_valid": len(layout.features),
        "action": len(ACTION_NAMES),
    }


def _episode(
    columns: dict[str, list[object]],
    episodes: dict[str, list[object]],
    layout: _Layout,
    episode: int,
    record: DemoRecord,
    track: Track,
    task: str,
) -> None:
    """Append one demonstration's frames to ``columns`` and its row to ``episodes``."""
    samples = track.samples
    if not samples:
        raise ApprenticeError(f"demonstration {record.id} has an empty track")
    t0 = samples[0].t
    task_index = layout.tasks.index(task or record.name or record.id)
    start = index = len(columns["index"])
    for frame, s in enumerate(samples):
        nxt = samples[min(frame + 1, len(samples) - 1)]
        values = [s.values.get(k) for k in layout.features]
        seg = record.segments[_segment_of(record, s.t)]
        columns["observation.state"].append(_state(s))
        columns["observation.features"].append([math.nan if v is None else v for v in values])
        columns["observation.features_valid"].append([0.0 if v is None else 1.0 for v in values])
        columns["action"].append([nxt.v, nxt.omega, float(nxt.open), float(nxt.raised)])
        columns["timestamp"].append(round(s.t - t0, 6))
        ints = (frame, episode, index, task_index, layout.subtask_of(seg.behavior))
        for key, value in zip(INT_COLUMNS, ints, strict=True):
            columns[key].append(value)
        index += 1
    row: dict[str, object] = {
        "episode_index": episode,
        "tasks": [layout.tasks[task_index]],
        "length": index - start,
        "data/chunk_index": 0,
        "data/file_index": 0,
        "dataset_from_index": start,
        "dataset_to_index": index,
        "meta/episodes/chunk_index": 0,
        "meta/episodes/file_index": 0,
        "apprentice/demo": record.id,
        "apprentice/subtasks": [
            layout.behavior_names.get(seg.behavior, seg.behavior) for seg in record.segments
        ],
    }
    for key, cell in row.items():
        episodes[key].append(cell)


def _info(layout: _Layout, episodes: int, frames: int) -> dict[str, object]:
    """``meta/info.json``: the schema of every column, LeRobot v3.0's way."""

    def vector(names_: list[str]) -> dict[str, object]:
        return {"dtype": "float32", "shape": [len(names_)], "names": names_}

    def scalar(dtype: str) -> dict[str, object]:
        return {"dtype": dtype, "shape": [1], "names": None}

    return {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": ROBOT_TYPE,
        "total_episodes": episodes,
        "total_frames": frames,
        "total_tasks": len(layout.tasks),
        "chunks_size": 1000,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": layout.fps,
        "splits": {"train": f"0:{episodes}"},
        "data_path": DATA_PATH,
        "video_path": None,
        "features": {
            "observation.state": vector(STATE_NAMES),
            "observation.features": vector(layout.features),
            "observation.features_valid": vector(layout.features),
            "action": vector(ACTION_NAMES),
            "timestamp": scalar("float32"),
            **{key: scalar("int64") for key in INT_COLUMNS},
        },
    }
