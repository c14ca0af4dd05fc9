"""The rules that keep the record whole, without a bus: the segmenter's sequence rule and
its lost source, the feature service's robot-clock gate, its log writer under failing
writes, a torn last log line, and closing a left-open log from the disk."""

from __future__ import annotations

import errno
import logging
from pathlib import Path
from typing import Any

import msgspec
import pytest
from test_segmenter_service_tracker import ENDED, EXPECTED, FRAMES, STARTED, boundaries, tracker

from protocol.featurelog import iter_log, read_log, write_log
from protocol.messages import DemoEnded, DemoStarted, FeatureFrame, FeatureLogHeader
from services.features.gates import TimeGate
from services.features.recording import Recording, ended_path
from services.features.recovery import open_logs, recover_open_logs
from services.segmenter.sequence import CONFIRM, SequenceRule
from services.segmenter.synthetic import make_demo


def shifted(frames: list[FeatureFrame], after: int, dt: float) -> list[FeatureFrame]:
    """``frames`` with every time from index ``after`` on moved ``dt`` s later."""
    return [
        msgspec.structs.replace(f, t=f.t + dt) if i >= after else f for i, f in enumerate(frames)
    ]


def test_a_stall_is_a_gap_in_wall_time_not_an_implausible_frame() -> None:
    # 20 s of sim time missing after frame 300, and 20 s of wall time passed: every frame
    # is kept (the old rule dropped each one after the stall as "implausible time").
    frames = shifted(FRAMES, 300, 20.0)
    track, sink, _ = tracker()
    track.on_started(STARTED, 0.0)
    for i, frame in enumerate(frames):
        track.on_frame(frame, 0.1 * i + (20.0 if i >= 300 else 0.0))
    track.on_ended(msgspec.structs.replace(ENDED, t=frames[-1].t), 100.0)
    summary = sink.summaries[0]
    assert (summary.frames, summary.missed, summary.reason) == (len(FRAMES), 0, "ended")


def test_a_time_jump_without_the_wall_time_waits_for_confirmation() -> None:
    frames = shifted(FRAMES, 300, 500.0)
    rule = SequenceRule(seq=frames[0].seq, t_start=0.0, period=0.1, wall=0.0)
    kept = [k for f in frames for k in rule.offer(f, 0.0).keep]
    # The jump is held until CONFIRM frames agree on it, then taken with nothing lost.
    assert [f.seq for f in kept] == [f.seq for f in frames]
    lone = SequenceRule(seq=0, t_start=0.0, period=0.1, wall=0.0)
    assert lone.offer(frames[0], 0.0).keep == [frames[0]]
    jumped = msgspec.structs.replace(frames[1], t=1e9)
    assert lone.offer(jumped, 0.0).keep == []  # held ...
    assert lone.offer(frames[1], 0.0).keep == [frames[1]]  # ... and the real one wins


def test_a_lone_forged_number_consumes_nothing_and_a_real_gap_is_confirmed() -> None:
    track, sink, _ = tracker()
    track.on_started(STARTED, 0.0)
    for i, frame in enumerate(FRAMES):
        if i == 22:
            track.on_frame(msgspec.structs.replace(frame, seq=frame.seq + 1_000_000), 0.0)
        track.on_frame(frame, 0.0)
    track.on_ended(ENDED, 0.0)
    summary = sink.summaries[0]
    assert (summary.frames, summary.missed, summary.reason) == (len(FRAMES), 0, "ended")
    assert boundaries(summary) == EXPECTED
    # Frames really lost: a gap, opened once CONFIRM frames after it agree.
    track, sink, _ = tracker()
    kept = FRAMES[:100] + FRAMES[150:]
    track.on_started(STARTED, 0.0)
    for frame in kept:
        track.on_frame(frame, 0.0)
    track.on_ended(ENDED, 0.0)
    summary = sink.summaries[0]
    assert (summary.frames, summary.missed) == (len(kept), 50)
    assert [(g.seq, g.count) for g in summary.gaps] == [(FRAMES[100].seq, 50)]
    assert CONFIRM >= 2


def test_a_run_is_confirmed_by_the_end_that_continues_it() -> None:
    track, sink, _ = tracker()
    track.on_started(STARTED, 0.0)
    for frame in FRAMES[:100] + FRAMES[-1:]:  # one frame after a gap, then the end
        track.on_frame(frame, 0.0)
    track.on_ended(ENDED, 0.0)
    summary = sink.summaries[0]
    assert summary.frames == 101 and summary.missed == len(FRAMES) - 101


def test_a_lost_source_interrupts_and_its_frames_resume_the_demonstration() -> None:
    track, sink, _ = tracker(end_grace=2.0)
    track.source_back()  # the feature service's token was seen
    track.on_started(STARTED, 0.0)
    for frame in FRAMES[:300]:
        track.on_frame(frame, 1.0)
    track.source_lost(1.0)
    track.tick(2.5)
    assert sink.summaries == [] and track.open_demos == ["demo-1"]  # within the grace
    track.tick(3.5)
    first = sink.summaries[0]
    assert first.reason.startswith("interrupted") and first.frames == 300
    assert track.open_demos == []
    # The stalled service comes back (or a restarted one replays its log): resumed.
    track.source_back()
    track.on_started(STARTED, 20.0)  # a replay starts with the start: ignored
    for frame in FRAMES:
        track.on_frame(frame, 20.0)
    track.on_ended(ENDED, 20.0)
    final = sink.summaries[-1]
    assert (final.reason, final.frames, final.missed) == ("ended", len(FRAMES), 0)
    assert boundaries(final) == EXPECTED
    assert [msgspec.to_builtins(b) for b in sink.boundaries] == EXPECTED  # each once


def test_a_source_never_seen_keeps_the_idle_timeout_alone() -> None:
    track, sink, _ = tracker(end_grace=2.0)
    track.on_started(STARTED, 0.0)
    track.source_lost(0.0)
    track.tick(30.0)
    assert track.open_demos == ["demo-1"] and not sink.summaries


def test_forged_scans_never_move_the_clock_while_the_robot_talks() -> None:
    gate = TimeGate()
    wall = 0.0
    for i in range(100):
        t = 100.0 + 0.1 * i
        wall += 0.1
        assert gate.admit("scan", t, wall)
        if i in (40, 41, 60):  # back to back at t=1e9, and once more later
            assert not gate.admit("scan", 1e9, wall)
    # A restarted robot: its old clock falls silent, the new one is taken.
    assert not gate.admit("scan", 0.0, wall + 2.0)
    assert gate.admit("scan", 0.1, wall + 2.1)
    assert gate.admit("scan", 0.2, wall + 2.2)


class FailingFile:
    """A real log file whose writes fail (disk full) while ``full`` is set, tearing the
    line as a real full disk can."""

    def __init__(self, real: Any) -> None:
        self.real = real
        self.full = False

    def write(self, data: bytes) -> int:
        if self.full:
            self.real.write(data[: len(data) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")
        return int(self.real.write(data))

    def __getattr__(self, name: str) -> Any:
        return getattr(self.real, name)


def test_a_failed_write_leaves_whole_lines_and_publishes_only_logged_frames(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    demo = make_demo(3, duration=20.0)
    frames = list(demo.frames(demo="demo-1"))
    recording = Recording(
        log_dir=tmp_path, robot="r1", demo="demo-1", rate=10.0, features=demo.specs
    )
    failing = FailingFile(recording._out)
    recording._out = failing  # type: ignore[assignment]
    published: list[FeatureFrame] = []
    with caplog.at_level(logging.WARNING, logger="apprentice.features"):
        for i, frame in enumerate(frames):
            failing.full = 50 <= i < 150  # ten seconds of a full disk
            published += recording.add(frame)
            if failing.full:  # the log is whole lines only, all of them published
                assert recording.path.read_bytes().endswith(b"\n")
                assert len(read_log(recording.path).frames) == len(published)
        recording.close()
    assert [f.seq for f in published] == [f.seq for f in frames]
    assert read_log(recording.path).frames == published
    written = [r for r in caplog.records if "cannot write the feature log" in r.getMessage()]
    assert 1 <= len(written) <= 2  # reported once, then throttled with a count
    assert any("writable again" in r.getMessage() for r in caplog.records)


def written_log(folder: Path, seed: int) -> tuple[Path, list[FeatureFrame]]:
    """A 5 s feature log of demo-1 in ``folder``, and its frames."""
    demo = make_demo(seed, duration=5.0)
    frames = list(demo.frames(demo="demo-1"))
    path = folder / "r1-demo-1.features.jsonl"
    header = FeatureLogHeader(robot="r1", rate=10.0, features=list(demo.specs), demo="demo-1")
    write_log(path, header, frames)
    return path, frames


def test_a_torn_last_line_is_skipped_with_a_warning(tmp_path: Path) -> None:
    path, frames = written_log(tmp_path, 4)
    with open(path, "ab") as out:
        out.write(b'{"type":"frame","robot":"r1","t":9')
    torn: list[str] = []
    _, read = iter_log(path, on_torn=lambda e: torn.append(str(e)))
    assert list(read) == frames and "torn last line" in torn[0]


def test_a_left_open_log_is_closed_from_the_disk(tmp_path: Path) -> None:
    path, frames = written_log(tmp_path, 5)
    assert open_logs(tmp_path, "r1") == [path]
    stream = recover_open_logs(tmp_path, "r1")
    started, ended = stream[0], stream[-1]
    assert isinstance(started, DemoStarted) and isinstance(ended, DemoEnded)
    assert stream[1:-1] == frames
    assert (started.seq, ended.seq, ended.frames) == (frames[0].seq, frames[-1].seq + 1, 50)
    ended_path(path).write_text("{}")
    assert open_logs(tmp_path, "r1") == []
