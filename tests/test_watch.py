"""``apprentice watch`` over real in-process Zenoh peers: late join with history, no
duplicates, JSON lines, miss warnings, --count/--timeout and a clean Ctrl-C."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import msgspec
import zenoh
import zenoh.ext as zext
from test_segmenter_service_support import (
    WAIT,
    Collector,
    FeaturePublisher,
    as_dicts,
    batch_boundaries,
    frame_completing,
    segmenter_running,
    wait_until,
)

from protocol import keys
from protocol.bus import wait_for_publishers
from protocol.messages import (
    Boundary,
    CandidateRef,
    DemoEnded,
    DemoStarted,
    DemoSummary,
    FeatureSpec,
    Segment,
    decode,
    encode,
)
from protocol.session import JSON
from services.segmenter.service import SegmenterConfig
from services.segmenter.synthetic import make_demo
from services.watch import WatchConfig, _Printer, event_id, format_event, run

ROOT = Path(__file__).resolve().parents[1]


def boundary(index: int, t: float, demo: str = "demo-1") -> Boundary:
    return Boundary(
        robot="r1",
        demo=demo,
        index=index,
        t=t,
        features=["wall.left", "wall.right"],
        candidates=[CandidateRef(feature="wall.left", t=t, kind="peak")],
        score=0.83,
        quorum=2,
    )


def test_each_event_reads_as_one_line_and_a_summary_lists_its_segments() -> None:
    spec = FeatureSpec(name="wall.left", unit="m", low=0.0, high=4.0)
    started = DemoStarted(robot="r1", demo="demo-1", t=0.0, rate=10.0, features=[spec])
    ended = DemoEnded(robot="r1", demo="demo-1", t=60.0, frames=601, log="out/demo-1.jsonl")
    summary = DemoSummary(
        robot="r1",
        demo="demo-1",
        t_start=0.0,
        t_end=60.0,
        boundaries=[boundary(1, 42.3)],
        segments=[
            Segment(index=1, t_start=0.0, t_end=42.3),
            Segment(index=2, t_start=42.3, t_end=60.0, features=["wall.left", "wall.right"]),
        ],
    )
    assert format_event(boundary(3, 42.3)) == [
        "r1 demo-1  boundary 3 at t=42.30 s  wall.left+wall.right  score 0.83"
    ]
    assert format_event(started) == ["r1 demo-1  started at t=0.00 s  wall.left at 10 Hz"]
    assert format_event(ended) == [
        "r1 demo-1  ended at t=60.00 s after 601 frames  log out/demo-1.jsonl"
    ]
    assert format_event(summary) == [
        "r1 demo-1  summary  1 boundaries, 2 segments, t=0.00-60.00 s  "
        "(method robust: window 10, tolerance 4 s, min-agree 2, significance 5 sd, "
        "min-change 0.05, alone 0.25)",
        "    segment 1  t=0.00-42.30 s  -",
        "    segment 2  t=42.30-60.00 s  wall.left+wall.right",
    ]
    assert event_id(boundary(3, 1.0)) == ("r1", "demo-1", "boundary 3")
    assert event_id(summary) == ("r1", "demo-1", "summary")


def test_duplicates_print_once_and_conflicts_are_reported_not_merged() -> None:
    # Two segmenters with different parameters on one key: watch once kept one silently.
    out, err = io.StringIO(), io.StringIO()
    printer = _Printer(WatchConfig(), out, None, err)
    summary = DemoSummary(
        robot="r1",
        demo="demo-1",
        t_start=0.0,
        t_end=9.0,
        boundaries=[boundary(1, 2.0), boundary(2, 5.0)],
        segments=[Segment(index=i, t_start=0.0, t_end=9.0) for i in (1, 2, 3)],
    )
    for event in (boundary(1, 2.0), boundary(2, 5.0), summary):
        printer.event(event)
    printer.event(boundary(1, 2.0))  # the same again (a restarted segmenter): silent
    assert err.getvalue() == ""
    printer.event(boundary(2, 5.5))  # another boundary 2: a conflict
    kinds = [line.split()[2] for line in out.getvalue().splitlines() if line[0] != " "]
    assert kinds == ["boundary", "boundary", "summary"]
    assert "CONFLICT: boundary 2 of r1 demo-1" in err.getvalue()
    assert printer.conflicts == [("r1", "demo-1", "boundary 2")] and printer.boundaries == 2


def test_a_boundary_ahead_of_its_predecessors_fetches_them_from_the_cache() -> None:
    out = io.StringIO()
    asked: list[str] = []
    cache = [boundary(i, float(i)) for i in (1, 2, 3)] + [boundary(1, 1.0, "demo-0")]

    def refetch(robot: str) -> list[Boundary]:
        asked.append(robot)
        return cache

    printer = _Printer(WatchConfig(), out, refetch)
    printer.event(boundary(4, 4.0), 0.0)  # history of 1..3 lost on the way in
    printer.event(boundary(2, 2.0), 0.1)  # and a late duplicate
    printer.event(boundary(6, 6.0), 0.2)  # 5 is lost for good: asked once per demo only
    numbers = [line.split()[3] for line in out.getvalue().splitlines()]
    assert numbers == ["1", "2", "3", "4", "6"]
    assert asked == ["r1"]


def summary_of(*bounds: Boundary) -> DemoSummary:
    return DemoSummary(
        robot="r1", demo="demo-1", t_start=0.0, t_end=9.0, boundaries=list(bounds), segments=[]
    )


def test_a_summary_prints_its_boundaries_that_never_came_once_before_itself() -> None:
    out = io.StringIO()
    printer = _Printer(WatchConfig(), out)
    printer.event(boundary(1, 1.0))
    printer.event(summary_of(boundary(1, 1.0), boundary(2, 2.0)))  # boundary 2 was lost
    printer.event(boundary(2, 2.0))  # and comes late after all: a duplicate
    lines = [line for line in out.getvalue().splitlines() if not line.startswith("    ")]
    assert [line.split()[2] + line.split()[3] for line in lines] == [
        "boundary1",
        "boundary2",
        "summary2",
    ]
    assert printer.boundaries == 2 and printer.conflicts == []
    # An interrupted summary says it is provisional; the final one after it prints too.
    interrupted = msgspec.structs.replace(summary_of(), reason="interrupted: features gone")
    assert "PROVISIONAL (interrupted: features gone;" in format_event(interrupted)[0]
    assert "PROVISIONAL" not in format_event(summary_of())[0]


@contextmanager
def watching(
    session: zenoh.Session, config: WatchConfig
) -> Iterator[tuple[io.StringIO, io.StringIO, list[int]]]:
    """``watch.run`` in a thread writing to two buffers; stopped on exit."""
    out, err, result = io.StringIO(), io.StringIO(), []
    stop = threading.Event()
    thread = threading.Thread(
        target=lambda: result.append(run(session, config, stop, out=out, err=err)), daemon=True
    )
    thread.start()
    try:
        yield out, err, result
    finally:
        stop.set()
        thread.join(10.0)
        assert not thread.is_alive()


def test_a_late_watcher_prints_the_history_then_the_live_events_once(
    peers: Callable[[], zenoh.Session],
) -> None:
    synthetic = make_demo(11, duration=120.0)
    frames = list(synthetic.frames(demo="demo-1"))
    expected = batch_boundaries(synthetic, frames)
    service, feature, probe_session, watch_session = peers(), peers(), peers(), peers()
    probe = Collector(probe_session)
    publisher = FeaturePublisher(feature)
    try:
        with segmenter_running(service, SegmenterConfig(robot="r1")):
            # Three boundaries are out before the watcher exists.
            cut = frame_completing(synthetic, frames, 3)
            publisher.play(synthetic, "demo-1", frames=frames[: cut + 1], end=False)
            assert wait_until(lambda: len(probe.boundaries) == 3)
            with watching(watch_session, WatchConfig(robot="r1")) as (out, err, _):
                assert wait_until(lambda: out.getvalue().count(" boundary ") >= 3)
                for frame in frames[cut + 1 :]:
                    publisher.frame(frame)
                publisher.end("demo-1", frames[-1].t, len(frames))
                assert wait_until(lambda: " summary " in out.getvalue())
                assert wait_until(lambda: out.getvalue().count(" boundary ") >= len(expected))
        lines = out.getvalue().splitlines()
        boundary_lines = [line for line in lines if " boundary " in line]
        assert boundary_lines == [format_event(b)[0] for b in expected]  # in order, each once
        assert sum(" started " in line for line in lines) == 1
        assert sum(" ended " in line for line in lines) == 1
        assert sum(" summary " in line for line in lines) == 1
        assert sum(line.startswith("    segment ") for line in lines) == len(expected) + 1
        assert err.getvalue() == ""
    finally:
        publisher.close()
        probe.close()


def cached_publisher(session: zenoh.Session, key: str, samples: int) -> Any:
    """An advanced publisher on ``key`` caching ``samples``, as the services declare them."""
    return zext.declare_advanced_publisher(
        session,
        key,
        encoding=JSON,
        cache=zext.CacheConfig(max_samples=samples),
        publisher_detection=True,
        sample_miss_detection=zext.MissDetectionConfig(heartbeat=0.2, sporadic_heartbeat=None),
    )


def test_json_lines_and_count_stop_after_n_distinct_boundaries(
    peers: Callable[[], zenoh.Session],
) -> None:
    source, watch_session = peers(), peers()
    publisher = cached_publisher(source, keys.boundaries_key("r1"), 100)
    try:
        # A restarted segmenter publishes a demonstration's boundaries again: 1, 2, 1, 2, 3.
        for b in (boundary(1, 1.0), boundary(2, 2.0), boundary(1, 1.0), boundary(2, 2.0)):
            publisher.put(encode(b))
        assert wait_for_publishers(watch_session, keys.boundaries_key("r1"), timeout=WAIT)
        config = WatchConfig(robot="r1", json=True, count=3, timeout=10.0)
        with watching(watch_session, config) as (out, _, result):
            assert wait_until(lambda: out.getvalue().count("\n") == 2)
            publisher.put(encode(boundary(3, 3.0)))
            assert wait_until(lambda: bool(result))  # returns by itself at the third
        assert result == [3]
        got = [decode(line, Boundary) for line in out.getvalue().splitlines()]
        assert as_dicts(got) == as_dicts([boundary(1, 1.0), boundary(2, 2.0), boundary(3, 3.0)])
        assert json.loads(out.getvalue().splitlines()[0])["type"] == "boundary"
    finally:
        publisher.undeclare()


def test_missed_samples_are_reported_on_stderr(peers: Callable[[], zenoh.Session]) -> None:
    source, watch_session = peers(), peers()
    # Samples numbered as an advanced publisher numbers them, with 3, 4 and 5 lost on the
    # way: the gap miss detection looks for, without having to overload a link.
    publisher = source.declare_publisher(keys.boundaries_key("r1"), encoding=JSON)
    try:
        with watching(watch_session, WatchConfig(robot="r1")) as (out, err, _):
            deadline = time.monotonic() + 10.0
            while " boundary 1 " not in out.getvalue():  # until the watcher is subscribed
                assert time.monotonic() < deadline, "the watcher never got boundary 1"
                publisher.put(
                    encode(boundary(1, 1.0)), source_info=zenoh.SourceInfo(publisher.id, 1)
                )
                time.sleep(0.05)
            for sn in (2, 6, 7):
                publisher.put(
                    encode(boundary(sn, float(sn))), source_info=zenoh.SourceInfo(publisher.id, sn)
                )
            assert wait_until(
                lambda: " boundary 7 " in out.getvalue() and "missed" in err.getvalue()
            )
        assert (
            f"apprentice watch: warning: missed 3 sample(s) on apprentice/@v2/r1/boundaries "
            f"from publisher {publisher.id.zid}"
        ) in err.getvalue()
        assert [line.split()[3] for line in out.getvalue().splitlines()] == ["1", "2", "6", "7"]
    finally:
        publisher.undeclare()


def test_the_command_exits_1_short_of_its_count_and_0_on_ctrl_c(zenoh_endpoint: str) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    bus = ["--listen", zenoh_endpoint, "--no-multicast"]
    short = subprocess.run(
        [sys.executable, "-m", "services.watch", "--count", "1", "--timeout", "0.5", *bus],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
        check=False,
    )
    assert short.returncode == 1, short.stderr
    assert "0 of 1 boundaries within 0.5 s" in short.stderr
    watcher = subprocess.Popen(
        [sys.executable, "-m", "services.watch", "--log-level", "INFO", *bus],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert watcher.stderr is not None
        # Interrupt once it is subscribed (it says so at INFO), as a person would.
        first = watcher.stderr.readline()
        if "no Apprentice service" in first:  # nothing else on this bus: it says so first
            first = watcher.stderr.readline()
        assert "watching boundaries, demonstration events and labels of r1" in first, first
        watcher.send_signal(signal.SIGINT)
        _, stderr = watcher.communicate(timeout=30)
    finally:
        if watcher.poll() is None:
            watcher.kill()
    assert watcher.returncode == 0, stderr
    assert "Traceback" not in stderr


def test_a_watcher_whose_history_lost_the_boundary_prints_it_from_the_summary(
    peers: Callable[[], zenoh.Session],
) -> None:
    """The flake of test_security: joining while the last boundary and the summary were
    published, zenoh 1.10 kept the live summary and dropped the boundary's history sample.
    Here the cache holds only the summary (the boundary is out of it), the same loss."""
    source, watch_session = peers(), peers()
    publisher = cached_publisher(source, keys.boundaries_key("r1"), 1)
    demo = cached_publisher(source, keys.demo_key("r1"), 10)
    try:
        demo.put(encode(DemoEnded(robot="r1", demo="demo-1", t=9.0, frames=90)))
        publisher.put(encode(boundary(1, 1.0)))
        publisher.put(encode(summary_of(boundary(1, 1.0))))
        assert wait_for_publishers(watch_session, keys.boundaries_key("r1"), timeout=WAIT)
        assert wait_for_publishers(watch_session, keys.demo_key("r1"), timeout=WAIT)
        config = WatchConfig(robot="r1", json=True)
        with watching(watch_session, config) as (out, _, result):
            assert wait_until(lambda: out.getvalue().count("\n") >= 3)
        assert result == [1]  # the boundary is counted: --count 1 is reached
        kinds = [json.loads(line)["type"] for line in out.getvalue().splitlines()]
        assert kinds == ["boundary", "demo-ended", "demo-summary"]  # in time order
    finally:
        demo.undeclare()
        publisher.undeclare()
