"""Units of the label views (issue 19): the label book, watch's printer, the map's labels."""

from __future__ import annotations

import io
import json

from protocol.labelbook import LabelBook
from protocol.messages import BehaviorRenamed, Boundary, Bounds, SegmentLabel
from services.watch import WatchConfig, _Printer
from tui.geometry import CellFrame
from tui.mapdraw import BoundaryMark, Canvas, paint_boundaries
from tui.widgets.boundaries import boundary_text


def label(index: int, behavior: str, name: str, demo: str = "demo-1") -> SegmentLabel:
    return SegmentLabel(
        robot="r1",
        demo=demo,
        index=index,
        t_start=10.0 * (index - 1),
        t_end=10.0 * index,
        behavior=behavior,
        name=name,
    )


def boundary(index: int) -> Boundary:
    return Boundary(
        robot="r1",
        demo="demo-1",
        index=index,
        t=10.0 * index,
        features=["wall.left"],
        candidates=[],
        score=0.5,
        quorum=1,
    )


def test_the_book_shows_each_label_once_and_a_rename_changes_every_segment_of_it() -> None:
    book = LabelBook()
    first = book.add(label(1, "b1", "corridor-follow"))
    assert [(s.id, s.name, s.first) for s in first] == [
        (("r1", "demo-1", 1), "corridor-follow", True)
    ]
    assert book.add(label(1, "b1", "corridor-follow")) == []  # history again: nothing new
    book.add(label(2, "b2", "open-space"))
    book.add(label(3, "b1", "corridor-follow"))
    renamed = book.add(BehaviorRenamed(robot="r1", behavior="b1", name="hallway", old="x"))
    assert sorted((s.id[2], s.name, s.first) for s in renamed) == [
        (1, "hallway", False),
        (3, "hallway", False),
    ]
    assert book.add(BehaviorRenamed(robot="r1", behavior="b1", name="hallway")) == []
    # A segment labeled again (learning moved it to another behavior): replaced in place.
    again = book.add(label(2, "b1", "hallway"))
    assert [(s.id[2], s.name, s.first) for s in again] == [(2, "hallway", False)]
    assert book.latest("r1", "demo-1") == (3, "hallway")
    assert book.name("r1", "demo-1", 2) == "hallway"
    assert book.name("r1", "demo-2", 1) is None


def test_watch_prints_a_label_after_its_boundary_once_and_a_rename_as_one_line() -> None:
    out = io.StringIO()
    printer = _Printer(WatchConfig(), out, None, io.StringIO())
    printer.label(label(1, "b1", "corridor-follow"), now=0.0)  # before its boundary
    assert out.getvalue() == ""  # held until boundary 1 is out
    printer.event(boundary(1), 0.1)
    printer.label(label(1, "b1", "corridor-follow"), now=0.2)  # a duplicate
    printer.label(BehaviorRenamed(robot="r1", behavior="b1", name="hallway"), now=0.3)
    printer.label(BehaviorRenamed(robot="r1", behavior="b1", name="hallway"), now=0.4)
    printer.label(label(2, "b2", "open-space"), now=0.5)
    printer.release(0.5 + 1.0)
    assert out.getvalue().count("label 2") == 0  # its boundary is not out, not waited enough
    printer.release(0.5 + 2.0)  # waited LABEL_WAIT: printed without its boundary
    lines = out.getvalue().splitlines()
    assert lines == [
        "r1 demo-1  boundary 1 at t=10.00 s  wall.left  score 0.50",
        "r1 demo-1  label 1 corridor-follow  t=0.00-10.00 s  [b1]",
        "r1  behavior b1 renamed hallway",
        "r1 demo-1  label 2 open-space  t=10.00-20.00 s  [b2]",
    ]


def test_watch_json_has_a_label_object_per_segment_and_the_rename() -> None:
    out = io.StringIO()
    printer = _Printer(WatchConfig(json=True), out, None, io.StringIO())
    printer.event(boundary(1), 0.0)
    printer.label(label(1, "b1", "corridor-follow"), now=0.0)
    printer.label(BehaviorRenamed(robot="r1", behavior="b1", name="hallway", old="c"), now=0.1)
    objects = [json.loads(line) for line in out.getvalue().splitlines()]
    assert [o["type"] for o in objects] == ["boundary", "segment-label", "behavior-renamed"]
    assert objects[1]["index"] == 1 and objects[1]["name"] == "corridor-follow"
    assert objects[2] == {
        "type": "behavior-renamed",
        "robot": "r1",
        "behavior": "b1",
        "name": "hallway",
        "old": "c",
    }


def test_a_boundary_line_names_the_closed_segment_and_the_next_where_it_fits() -> None:
    b = boundary(3)
    assert boundary_text(b).plain == "#3 30.0s wall.left"
    wide = boundary_text(b, "approach-red", "carry", width=60).plain
    assert wide == "#3 30.0s approach-red → carry · wall.left"
    narrow = boundary_text(b, "approach-red", "wall-follow-right", width=32).plain
    assert narrow == "#3 30.0s approach-red · wall.left"
    assert (
        boundary_text(b, "approach-red", None, width=60).plain
        == "#3 30.0s approach-red · wall.left"
    )


def test_map_labels_run_beside_their_number_and_never_over_another_mark() -> None:
    frame = CellFrame.fit(Bounds(xmin=0.0, ymin=0.0, xmax=20.0, ymax=2.0), 40, 4)
    canvas = Canvas(frame.width, frame.height, (" ", "floor"))
    marks = [BoundaryMark(1, 1.0, 1.0), BoundaryMark(2, 7.0, 1.0)]
    paint_boundaries(canvas, frame, marks, {1: "corridor-follow", 2: "open-space"})
    row = next(r for r in canvas.text() if "1" in r)
    assert "1 corridor" in row and "2 open-space" in row
    first, second = row.index("1"), row.index("2 open")
    assert row[first:second].rstrip().endswith("…")  # cut short before mark 2's gap
    unlabeled = Canvas(frame.width, frame.height, (" ", "floor"))
    paint_boundaries(unlabeled, frame, marks)
    assert "corridor" not in "".join(unlabeled.text())


def test_the_help_wraps_at_word_boundaries_beside_its_keys_and_fits_the_width() -> None:
    from tui.widgets.help import KEY_CELLS, SECTIONS, help_text

    for width in (60, 74, 116):
        text = help_text(width)
        assert all(len(line) <= width for line in text.splitlines())
        flat = " ".join(text.split())
        for _, entries in SECTIONS:
            for _key, what in entries:
                assert " ".join(what.split()) in flat  # every phrase whole, words unbroken
        # A continued description starts in the description column, never under a key.
        for line in text.splitlines():
            if line.startswith(" " * (KEY_CELLS + 2)):
                assert line[KEY_CELLS + 2] != " "


def test_a_segment_labeled_again_prints_only_when_its_name_changed() -> None:
    out, json_out = io.StringIO(), io.StringIO()
    text = _Printer(WatchConfig(), out, None, io.StringIO())
    as_json = _Printer(WatchConfig(json=True), json_out, None, io.StringIO())
    for printer in (text, as_json):
        printer.event(boundary(1), 0.0)
        printer.event(boundary(2), 0.0)
        printer.label(label(1, "b1", "corridor-follow"), now=0.0)
        printer.label(label(2, "b2", "wall-follow-right"), now=0.0)
        # Learning re-clustered: segment 1 moved to b2 under the same name, 2 to b1 renamed.
        printer.label(label(1, "b2", "corridor-follow"), now=0.1)
        printer.label(label(2, "b1", "wall-follow-right"), now=0.1)
        printer.label(label(2, "b1", "right-wall"), now=0.2)
    again = [line for line in out.getvalue().splitlines() if "labeled again" in line]
    assert again == ["r1 demo-1  labeled again 2 right-wall  t=10.00-20.00 s  [b1]"]
    labels = [json.loads(x) for x in json_out.getvalue().splitlines()]
    moved = [(o["index"], o["behavior"], o["name"]) for o in labels if o["type"] == "segment-label"]
    assert moved == [
        (1, "b1", "corridor-follow"),
        (2, "b2", "wall-follow-right"),
        (1, "b2", "corridor-follow"),
        (2, "b1", "wall-follow-right"),
        (2, "b1", "right-wall"),
    ]
