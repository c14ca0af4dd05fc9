"""Exports as their ecosystems load them: LeRobot's stats layout, MCAP on the wall clock.

``meta/stats.json`` is read the way LeRobot's ``load_stats`` reads it (JSON, flattened
with ``/``, every leaf to a numpy array, unflattened) and used the way its normalizer
uses it; the MCAP file is read with the ``mcap`` reader.
"""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import pyarrow.parquet as pq
import pytest
from mcap.reader import make_reader
from test_skills_export import store  # noqa: F401 - the fixture: two demonstrations

from services.skills.export import export_lerobot
from services.skills.export_mcap import export_mcap
from services.skills.export_stats import QUANTILE_KEYS
from services.skills.repertoire import Repertoire
from services.skills.track import read_track, write_track

RECORDED = datetime(2026, 3, 14, 9, 26, 53, tzinfo=UTC)


def _flatten(d: dict[str, Any], parent: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{parent}/{k}" if parent else k
        out.update(_flatten(v, key) if isinstance(v, dict) else {key: v})
    return out


def _unflatten(d: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in d.items():
        *head, last = key.split("/")
        node = out
        for part in head:
            node = node.setdefault(part, {})
        node[last] = value
    return out


def load_stats(root: Path) -> dict[str, dict[str, np.ndarray]]:
    """lerobot.datasets.utils.load_stats, step for step."""
    stats = json.loads((root / "meta/stats.json").read_text())
    return _unflatten({k: np.array(v) for k, v in _flatten(stats).items()})


def test_stats_json_has_lerobots_layout_and_normalizes_the_data(store: Path) -> None:  # noqa: F811
    rep = Repertoire.load(store / "repertoire.json")
    out = store / "dataset"
    export_lerobot(rep, ["a", "b"], out, task="fetch", store=store)
    info = json.loads((out / "meta/info.json").read_text())
    stats = load_stats(out)
    data = pq.read_table(out / info["data_path"].format(chunk_index=0, file_index=0))
    assert set(stats) == set(info["features"])
    for key, feature in info["features"].items():
        assert set(stats[key]) == {"min", "max", "mean", "std", "count", *QUANTILE_KEYS}, key
        assert stats[key]["count"].shape == (1,) and stats[key]["count"][0] == data.num_rows
        for name, value in stats[key].items():
            if name != "count":
                assert value.shape == tuple(feature["shape"]), (key, name)
    # The numbers are the data's, column by column (NaN: no value, left out).
    state = np.array(data.column("observation.state").to_pylist())
    assert stats["observation.state"]["mean"] == pytest.approx(state.mean(axis=0), abs=1e-5)
    assert stats["observation.state"]["max"] == pytest.approx(state.max(axis=0), abs=1e-5)
    values = np.array(data.column("observation.features").to_pylist(), dtype=float)
    left = info["features"]["observation.features"]["names"].index("wall.left")
    assert np.isnan(values[:, left]).any()
    expected = np.nanmean(values[:, left])
    assert stats["observation.features"]["mean"][left] == pytest.approx(expected, abs=1e-5)
    q50 = stats["observation.state"]["q50"]
    assert np.all(stats["observation.state"]["min"] <= q50 + 1e-9)
    # What LeRobot's MEAN_STD normalizer does with them: per element, broadcast over frames.
    s = stats["observation.state"]
    normalized = (state - s["mean"]) / (s["std"] + 1e-8)
    assert normalized.shape == state.shape and np.isfinite(normalized).all()
    assert np.abs(normalized.mean(axis=0)).max() < 1e-3


def _stamp_track(root: Path, record_id: str, when: datetime) -> None:
    path = root / f"tracks/{record_id}.track.jsonl"
    track = read_track(path)
    header = msgspec.structs.replace(track.header, wall_start=when.timestamp(), sim_start=0.0)
    write_track(path, header, track.samples)


def test_mcap_logs_on_the_wall_clock_with_foxglove_schemas_and_a_gripper(store: Path) -> None:  # noqa: F811
    _stamp_track(store, "a", RECORDED)
    rep = Repertoire.load(store / "repertoire.json")
    path = store / "a.mcap"
    count = export_mcap(rep, "a", path, store=store)
    with open(path, "rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        assert summary is not None
        schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        messages = [(ch.topic, m, json.loads(m.data)) for _, ch, m in reader.iter_messages()]
    assert schemas["/robot/pose"] == "foxglove.PoseInFrame"
    assert schemas["/tf"] == "foxglove.FrameTransform"
    assert schemas["/log"] == "foxglove.Log"
    assert schemas["/gripper"] == "apprentice.Gripper"
    assert len(messages) == count
    day = 86_400e9
    assert all(abs(m.log_time - RECORDED.timestamp() * 1e9) < day for _, m, _ in messages)
    pose = [(m, body) for topic, m, body in messages if topic == "/robot/pose"]
    first, body = pose[0]
    assert first.log_time == body["timestamp"]["sec"] * 10**9 + body["timestamp"]["nsec"]
    assert first.log_time == pytest.approx(RECORDED.timestamp() * 1e9, abs=1e3)
    q = body["pose"]["orientation"]
    assert q["x"] ** 2 + q["y"] ** 2 + q["z"] ** 2 + q["w"] ** 2 == pytest.approx(1.0)
    # Sim time stays in the payload: the last gripper sample holds the box at sim time t.
    grips = [body for topic, _, body in messages if topic == "/gripper"]
    assert grips[0]["t"] == 0.0 and grips[-1]["holding"] == "red-1"
    assert grips[-1]["t"] == pytest.approx(read_track(store / "tracks/a.track.jsonl").samples[-1].t)
    logs = [body for topic, _, body in messages if topic == "/log"]
    assert [line["level"] for line in logs] == [2] * 4 and "approach-red" in logs[2]["message"]


def test_mcap_of_an_older_track_dates_from_its_file(store: Path) -> None:  # noqa: F811
    rep = Repertoire.load(store / "repertoire.json")
    path = store / "b.mcap"
    export_mcap(rep, "b", path, store=store)
    written = (store / "tracks/b.track.jsonl").stat().st_mtime * 1e9
    with open(path, "rb") as handle:
        times = [m.log_time for _, _, m in make_reader(handle).iter_messages()]
    assert times and all(abs(t - written) < 86_400e9 for t in times)
    assert not math.isclose(min(times), 0.0)
