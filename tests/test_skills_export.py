"""Exports read back with their own ecosystems' readers: pyarrow (LeRobot v3) and mcap."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader
from test_skills_task import demonstration

from protocol.errors import ApprenticeError
from services.cli import main as apprentice
from services.skills.export import export_lerobot
from services.skills.export_mcap import export_mcap
from services.skills.repertoire import Repertoire


@pytest.fixture
def store(tmp_path: Path) -> Path:
    rep = Repertoire(path=tmp_path / "repertoire.json")
    rep.add_demo(demonstration(tmp_path, "a", 0.55))
    rep.add_demo(demonstration(tmp_path, "b", 0.65))
    rep.save()
    return tmp_path


def test_lerobot_dataset_reads_back_with_subtasks_per_frame(store: Path) -> None:
    rep = Repertoire.load(store / "repertoire.json")
    out = store / "dataset"
    export_lerobot(rep, ["a", "b"], out, task="fetch", store=store)
    info = json.loads((out / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["total_episodes"] == 2
    data = pq.read_table(out / info["data_path"].format(chunk_index=0, file_index=0))
    assert data.num_rows == info["total_frames"] == 2 * 160
    assert set(info["features"]) == set(data.column_names)
    subtasks = pq.read_table(out / "meta/subtasks.parquet").to_pylist()
    names = [row["subtask"] for row in sorted(subtasks, key=lambda r: r["subtask_index"])]
    assert set(names) == {b.name for b in rep.behaviors}
    rows = data.to_pylist()
    # Per frame, the subtask is the behavior of the segment the frame lies in.
    first = rows[0]
    assert names[first["subtask_index"]] == "corridor-follow"
    frame_at_5s = next(r for r in rows if r["episode_index"] == 0 and r["frame_index"] == 50)
    assert names[frame_at_5s["subtask_index"]] == "wall-follow-right"
    last = next(r for r in reversed(rows) if r["episode_index"] == 1)
    assert names[last["subtask_index"]] == "carry"
    feature_names = info["features"]["observation.features"]["names"]
    left = feature_names.index("wall.left")
    assert math.isnan(frame_at_5s["observation.features"][left])
    assert frame_at_5s["observation.features_valid"][left] == 0.0
    assert [r["index"] for r in rows] == list(range(len(rows)))
    episodes = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [(e["dataset_from_index"], e["dataset_to_index"]) for e in episodes] == [
        (0, 160),
        (160, 320),
    ]
    tasks = pq.read_table(out / "meta/tasks.parquet").to_pylist()
    assert tasks == [{"task_index": 0, "task": "fetch"}]


def test_mcap_has_a_channel_per_feature_segments_and_metadata(store: Path) -> None:
    rep = Repertoire.load(store / "repertoire.json")
    path = store / "a.mcap"
    count = export_mcap(rep, "a", path, store=store)
    with open(path, "rb") as handle:
        reader = make_reader(handle)
        topics = {c.topic for c in reader.get_summary().channels.values()}
        assert {"/features/wall.left", "/features/object.red.1", "/segments"} <= topics
        segments = [
            json.loads(message.data)
            for _, channel, message in reader.iter_messages(topics=["/segments"])
        ]
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    with open(path, "rb") as handle:
        total = sum(1 for _ in make_reader(handle).iter_messages())
    assert total == count
    assert [s["name"] for s in segments] == [
        "corridor-follow",
        "wall-follow-right",
        "approach-red",
        "carry",
    ]
    assert metadata["apprentice"]["id"] == "a"


def test_export_cli_and_bad_input(store: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = apprentice(
        [
            "skills",
            "export",
            "a",
            "--store",
            str(store),
            "--lerobot",
            str(store / "ds"),
            "--mcap",
            str(store / "mcap"),
        ]
    )
    assert code == 0 and (store / "mcap/a.mcap").exists()
    assert "LeRobot v3.0 dataset" in capsys.readouterr().out
    rep = Repertoire.load(store / "repertoire.json")
    with pytest.raises(ApprenticeError, match="no demonstration zz to export: valid are a, b"):
        export_lerobot(rep, ["zz"], store / "x", store=store)
    assert apprentice(["skills", "export", "--store", str(store)]) == 1
