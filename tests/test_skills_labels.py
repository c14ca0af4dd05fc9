"""Unit tests of the skills package's pure parts: signatures, names, clustering, the file."""

from __future__ import annotations

import json
from pathlib import Path

import msgspec
import pytest

from protocol import keys
from protocol.errors import ApprenticeError, KeyFormatError, ProtocolError
from protocol.messages import RenameBehavior, SegmentLabel, decode, encode
from services.skills.naming import propose_name
from services.skills.purity import overlaps, purity
from services.skills.repertoire import DemoRecord, Repertoire, SegmentRecord, cluster
from services.skills.signature import Signature, distance, signature
from services.skills.track import TrackHeader, TrackSample, read_track, write_track

WALLS = ("wall.left", "wall.right", "wall.front")


def samples(
    n: int = 40,
    *,
    left: float | None = None,
    right: float | None = None,
    front: float | None = None,
    boxes: dict[str, float | None] | None = None,
    box_rate: float = 0.0,
    holding: bool = False,
    v: float = 0.5,
    omega: float = 0.0,
    t0: float = 0.0,
) -> list[TrackSample]:
    """``n`` samples at 10 Hz; each box's distance changes by ``box_rate`` m/s."""
    out = []
    for i in range(n):
        t = t0 + i / 10
        values: dict[str, float | None] = {"wall.left": left, "wall.right": right}
        values["wall.front"] = front
        for name, d in (boxes or {}).items():
            values[name] = None if d is None else d + box_rate * (t - t0)
        out.append(
            TrackSample(
                t, 0.0, 0.0, 0.0, v, omega, "red-1" if holding else None, True, False, values
            )
        )
    return out


def test_signature_numbers_follow_the_samples() -> None:
    sig = signature(samples(left=None, right=0.5))
    assert sig.values["left.valid"] == 0.0 and sig.values["right.valid"] == 1.0
    assert sig.values["right.level"] == pytest.approx(0.5 / 2.5)
    assert sig.values["left.level"] == 1.0  # never valid
    assert sig.values["speed"] == pytest.approx(0.5 / 1.2, abs=1e-4)
    assert sig.duration == pytest.approx(3.9)
    approach = signature(samples(boxes={"object.red.1": 3.0}, box_rate=-0.5))
    assert approach.color == "red"
    assert approach.values["object.trend"] == pytest.approx(-0.5 / 1.2, abs=1e-3)
    assert approach.values["boxes.world"] == 1.0


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"left": 0.5, "right": 0.5}, "corridor-follow"),
        ({"left": 2.0, "right": 1.9}, "open-space"),
        ({"right": 0.6}, "wall-follow-right"),
        ({"left": 0.6}, "wall-follow-left"),
        ({}, "open-space"),
        ({"boxes": {"object.blue.1": None}}, "search"),
        ({"boxes": {"object.red.1": 3.0}, "box_rate": -0.5}, "approach-red"),
        ({"boxes": {"object.red.1": None}, "holding": True}, "carry"),
        ({"boxes": {"object.blue.2": 3.0}, "box_rate": -0.5, "holding": True}, "carry-to-blue"),
    ],
)
def test_names_proposed_from_the_signature(kwargs: dict, name: str) -> None:
    assert propose_name(signature(samples(**kwargs))) == name


def test_distance_is_a_bounded_symmetric_metric_with_a_colour_term() -> None:
    a = signature(samples(boxes={"object.red.1": 3.0}, box_rate=-0.5))
    b = signature(samples(boxes={"object.blue.1": 3.0}, box_rate=-0.5))
    c = signature(samples(right=0.5))
    assert distance(a, a) == 0.0
    assert distance(a, b) == pytest.approx(distance(b, a))
    assert 0.0 < distance(a, b) <= 1.0 and 0.0 < distance(a, c) <= 1.0
    no_colour = Signature(dict(b.values), "red", b.duration)
    assert distance(a, b) > distance(a, no_colour)  # the colour alone tells them apart


def test_cluster_is_average_linkage_with_a_threshold() -> None:
    corridor = [signature(samples(left=0.5 + 0.01 * i, right=0.5)) for i in range(3)]
    right = [signature(samples(right=0.6 + 0.01 * i)) for i in range(3)]
    mixed = [corridor[0], right[0], corridor[1], right[1], corridor[2], right[2]]
    assert cluster(mixed, 0.12) == [[0, 2, 4], [1, 3, 5]]
    assert cluster(mixed, 1.0) == [[0, 1, 2, 3, 4, 5]]
    assert cluster(mixed, 0.0) == [[i] for i in range(6)]
    assert cluster([], 0.1) == []


def record(demo_id: str, stretches: list[list[TrackSample]]) -> DemoRecord:
    segs = [SegmentRecord(i + 1, s[0].t, s[-1].t, signature(s)) for i, s in enumerate(stretches)]
    return DemoRecord(demo_id, "r1", "demo-1", "single-room", segs)


def test_repertoire_grows_keeps_ids_and_renames_and_round_trips(tmp_path: Path) -> None:
    rep = Repertoire(path=tmp_path / "repertoire.json")
    rep.add_demo(record("a", [samples(left=0.5, right=0.5), samples(right=0.6, t0=4)]))
    names = {b.id: b.name for b in rep.behaviors}
    assert sorted(names.values()) == ["corridor-follow", "wall-follow-right"]
    corridor_id = next(bid for bid, name in names.items() if name == "corridor-follow")
    rep.rename(corridor_id, "hallway")
    with pytest.raises(ApprenticeError, match="already called"):
        rep.rename("wall-follow-right", "hallway")
    with pytest.raises(ApprenticeError, match="valid are"):
        rep.rename("b99", "x")
    rep.save()
    again = Repertoire.load(tmp_path / "repertoire.json")
    # A second demonstration with the same behaviors and a new one (a left wall).
    again.add_demo(
        record(
            "b",
            [samples(left=0.52, right=0.5), samples(left=0.7, t0=4), samples(right=0.62, t0=8)],
        )
    )
    by_name = {b.name: b for b in again.behaviors}
    assert set(by_name) == {"hallway", "wall-follow-left", "wall-follow-right"}
    assert by_name["hallway"].id == corridor_id and by_name["hallway"].renamed
    assert sorted(by_name["hallway"].members) == [("a", 1), ("b", 1)]
    assert [s.behavior for s in again.data.demos[1].segments] == [
        corridor_id,
        by_name["wall-follow-left"].id,
        by_name["wall-follow-right"].id,
    ]
    with pytest.raises(ApprenticeError, match="already in the repertoire"):
        again.add_demo(record("b", [samples()]))
    assert again.unique_demo_id("b") == "b-2"


def test_assign_founds_distinct_provisional_behaviors_and_joins_known_ones() -> None:
    rep = Repertoire()
    rep.add_demo(record("a", [samples(left=0.5, right=0.5)]))
    known = rep.assign(signature(samples(left=0.51, right=0.5)))
    assert not known.new and known.name == "corridor-follow"
    first = rep.assign(signature(samples(right=0.6)))
    second = rep.assign(signature(samples(boxes={"object.red.1": 3.0}, box_rate=-0.5)))
    again = rep.assign(signature(samples(right=0.61)))
    assert first.new and second.new and first.behavior != second.behavior
    assert again.behavior == first.behavior and again.new  # joins the provisional one
    assert (first.name, second.name) == ("wall-follow-right", "approach-red")


def test_a_bad_repertoire_file_is_an_error_naming_it(tmp_path: Path) -> None:
    path = tmp_path / "repertoire.json"
    path.write_text('{"format": "something-else"}')
    with pytest.raises(ApprenticeError, match="format 'something-else'"):
        Repertoire.load(path)
    path.write_text("{not json")
    with pytest.raises(ApprenticeError, match="not a apprentice-skills-repertoire file"):
        Repertoire.load(path)
    assert Repertoire.load(tmp_path / "missing.json").behaviors == []


def test_purity_counts_time_on_each_behaviors_majority_label() -> None:
    rep = Repertoire()
    rep.add_demo(record("a", [samples(left=0.5, right=0.5), samples(right=0.6, t0=4)]))
    # Truth: corridor until 3.0 s (the first segment ends at 3.9 s), then the right wall.
    truth = {"a": [("corridor-follow", 0.0, 3.0), ("wall-follow-right", 3.0, 7.9)]}
    report = purity(rep, truth)
    # Corridor behavior: 3.0 s right, 0.9 s wrong; right-wall behavior: 3.9 s right.
    assert report.purity == pytest.approx((3.0 + 3.9) / (3.9 + 3.9))
    assert report.segment_purity == 1.0
    assert (report.behaviors, report.labels, report.segments) == (2, 2, 2)
    assert overlaps(1.0, 2.0, [("x", 0.0, 1.5), ("y", 1.5, 9.0)]) == {"x": 0.5, "y": 0.5}


def test_track_round_trip_and_bad_lines(tmp_path: Path) -> None:
    path = tmp_path / "t.track.jsonl"
    header = TrackHeader(robot="r1", demo="demo-1", world="single-room", rate=10.0, specs=[])
    data = samples(4, right=0.6)
    write_track(path, header, data)
    track = read_track(path)
    assert track.header == header and track.samples == data
    assert [s.t for s in track.between(0.1, 0.2)] == [0.1, 0.2]
    path.write_bytes(path.read_bytes() + b'{"type": "sample", "t": "soon"}\n')
    with pytest.raises(ApprenticeError, match=r"t.track.jsonl:6: expected a track sample"):
        read_track(path)


def test_keys_and_messages_of_the_skills_section() -> None:
    assert keys.labels_key("r1") == "apprentice/@v2/r1/labels"
    assert keys.parse_labels_key("apprentice/@v2/r2/labels") == "r2"
    assert keys.parse_skills_cmd_key(keys.skills_cmd_key("r1", "rename")) == ("r1", "rename")
    assert keys.parse_repertoire_key(keys.repertoire_key("r3")) == "r3"
    assert keys.alive_key("r1", "skills") == "apprentice/@v2/r1/alive/skills"
    with pytest.raises(KeyFormatError, match="expected one of rename"):
        keys.skills_cmd_key("r1", "delete")
    with pytest.raises(ProtocolError, match="name"):
        decode(
            encode({"type": "rename-behavior", "behavior": "b1", "name": "Bad Name"}),
            RenameBehavior,
        )
    label = SegmentLabel(
        robot="r1", demo="demo-1", index=2, t_start=1.0, t_end=2.0, behavior="b1", name="carry"
    )
    assert decode(encode(label), SegmentLabel) == label
    assert json.loads(encode(label))["type"] == "segment-label"
    assert msgspec.to_builtins(label)["behavior"] == "b1"
