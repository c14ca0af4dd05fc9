"""Segmenter shards as real processes: robots move when a shard joins or dies, nothing lost.

Three ``apprentice segmenter --robot '*' --shard NAME`` processes share nine robots of an
in-process bus. Shard ``c`` joins in the middle of every demonstration (its robots move
from a live owner), then shard ``b`` is killed with SIGKILL in the middle (its robots move
from a dead one). Judged against the offline result of each robot's log: every boundary
and every summary equal it, none missing, and a boundary sent again (by the new owner,
recovering from history) is the same message.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

import msgspec
import pytest
import zenoh
from test_segmenter_service_support import (
    WAIT,
    Collector,
    FeaturePublisher,
    as_dicts,
    frame_completing,
    offline_summary,
    wait_until,
    write_demo_log,
)

from protocol import keys
from protocol.bus import Presence
from protocol.errors import ApprenticeError
from protocol.messages import Boundary, DemoSummary, FeatureFrame
from services.launch.up import UpConfig
from services.segmenter.shards import describe, member_of, owner, score, served_by, shard_argv
from services.segmenter.synthetic import SyntheticDemo, make_demo

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = [f"s{n:02d}" for n in range(9)]
DEMO = "demo-1"


def test_rendezvous_moves_only_the_share_of_the_shard_that_joins_or_goes() -> None:
    robots = [f"r{n:03d}" for n in range(300)]
    two = {r: owner(r, ["a/1", "b/2"]) for r in robots}
    three = {r: owner(r, ["a/1", "b/2", "c/3"]) for r in robots}
    moved = [r for r in robots if two[r] != three[r]]
    assert all(three[r] == "c/3" for r in moved)  # only to the one that joined
    assert 60 <= len(moved) <= 140  # about a third, not a reshuffle
    assert {r: owner(r, ["b/2", "a/1"]) for r in robots} == two  # order does not matter
    assert owner("r1", []) is None
    assert score("a", "r1") == score("a", "r1") != score("b", "r1")
    # Two shards alive under one name: one owner, told apart by the session id.
    assert owner("r1", ["a/1", "a/2"]) == "a/2"


def test_a_shard_token_names_the_shard_and_its_session() -> None:
    assert member_of(keys.shard_key("segmenter", "east-1", "ab12")) == "east-1/ab12"
    assert describe({"r1": "east-1"}) == "robot r1 served by shard east-1"
    assert describe({"r1": "a", "r2": "b", "r3": "a", "r4": ""}) == (
        "4 robots served: (unsharded) 1, a 2, b 1"
    )


@contextmanager
def shard(endpoint: str, name: str, logs: Path) -> Iterator[subprocess.Popen[bytes]]:
    """``apprentice segmenter --robot '*' --shard name`` in a subprocess; stopped after."""
    with (logs / f"shard-{name}.log").open("wb") as log:
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "services.segmenter.cli",
                "--robot",
                "*",
                "--shard",
                name,
                "--connect",
                endpoint,
                "--no-multicast",
                "--log-level",
                "INFO",
            ],
            cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            stderr=log,
        )
        try:
            yield proc
        finally:
            if proc.poll() is None:
                proc.terminate()
                proc.wait(15)


class Writers:
    """Who writes each robot's segmentation (writer tokens), and each shard's session."""

    def __init__(self, session: zenoh.Session) -> None:
        def writer(key: str) -> str:
            robot, _, zid = keys.parse_writer_key(key)
            return f"{robot}/{zid}"

        self.tokens = Presence(session, keys.writer_key("*", "segmenter"), parse=writer)
        self.shards = Presence(session, keys.shard_key("segmenter"), parse=member_of)

    def of(self, robot: str) -> set[str]:
        """Names of the shards writing ``robot`` now."""
        zids = {w.split("/")[1] for w in self.tokens.alive() if w.split("/")[0] == robot}
        return {m.split("/")[0] for m in self.shards.alive() if m.split("/")[1] in zids}

    def close(self) -> None:
        self.tokens.close()
        self.shards.close()


def offline_results(demos: dict[str, SyntheticDemo], folder: Path) -> dict[str, DemoSummary]:
    """What the real ``apprentice segment`` finds in each robot's log (in subprocesses)."""
    for r, demo in demos.items():
        write_demo_log(folder / f"{r}.jsonl", demo, robot=r, name=DEMO)
    with ThreadPoolExecutor(4) as pool:
        found = pool.map(lambda r: offline_summary(folder / f"{r}.jsonl"), demos)
        return dict(zip(demos, found, strict=True))


def test_a_shard_joining_and_one_killed_mid_demonstration_lose_nothing(
    peers: Callable[[], zenoh.Session], zenoh_endpoint: str, tmp_path: Path
) -> None:
    demos = {r: make_demo(40 + n, duration=120.0) for n, r in enumerate(ROBOTS)}
    frames = {r: list(demos[r].frames(robot=r, demo=DEMO)) for r in ROBOTS}
    cuts = {r: [frame_completing(demos[r], frames[r], k) + 1 for k in (1, 2)] for r in ROBOTS}
    offline = offline_results(demos, tmp_path)

    feature, watcher = peers(), peers()
    writers = Writers(watcher)
    collectors = {r: Collector(watcher, r) for r in ROBOTS}
    publishers = {r: FeaturePublisher(feature, r) for r in ROBOTS}

    def play(part: Callable[[list[FeatureFrame]], list[FeatureFrame]]) -> None:
        for r in ROBOTS:
            for frame in part(frames[r]):
                publishers[r].frame(frame)

    def served(robots: list[str], shards: set[str]) -> Callable[[], bool]:
        return lambda: all(len(writers.of(r)) == 1 and writers.of(r) <= shards for r in robots)

    try:
        with shard(zenoh_endpoint, "a", tmp_path), shard(zenoh_endpoint, "b", tmp_path) as b:
            assert wait_until(served(ROBOTS, {"a", "b"}), WAIT), {r: writers.of(r) for r in ROBOTS}
            for r in ROBOTS:
                publishers[r].specs(demos[r].specs, demos[r].rate, DEMO)
                publishers[r].start(DEMO, demos[r].specs, demos[r].rate, frames[r][0].t, 0)
            play(lambda f: f[: cuts[f[0].robot][0]])
            assert wait_until(lambda: all(c.boundaries for c in collectors.values()), WAIT)
            with shard(zenoh_endpoint, "c", tmp_path):
                names = ["a/1", "b/2", "c/3"]
                to_c = [r for r in ROBOTS if owner(r, names) == "c/3"]
                assert to_c, "the seeded ids give shard c some robots"
                assert wait_until(served(to_c, {"c"}), WAIT)  # moved from a live owner
                expected = {r: owner(r, names).split("/")[0] for r in ROBOTS}  # type: ignore[union-attr]
                assert wait_until(lambda: served_by(watcher) == expected, WAIT)  # as health says
                play(lambda f: f[cuts[f[0].robot][0] : cuts[f[0].robot][1]])
                assert wait_until(
                    lambda: all(
                        len({x.index for x in c.boundaries}) >= 2 for c in collectors.values()
                    ),
                    WAIT,
                )
                of_b = [r for r in ROBOTS if owner(r, names) == "b/2"]
                assert of_b, "the seeded ids leave shard b some robots"
                os.kill(b.pid, signal.SIGKILL)
                killed = time.monotonic()
                play(lambda f: f[cuts[f[0].robot][1] : len(f) // 2 + cuts[f[0].robot][1] // 2])
                assert wait_until(served(of_b, {"a", "c"}), WAIT)  # moved from a dead owner
                handover = time.monotonic() - killed
                play(lambda f: f[len(f) // 2 + cuts[f[0].robot][1] // 2 :])
                for r in ROBOTS:
                    publishers[r].end(DEMO, frames[r][-1].t, len(frames[r]))
                summaries = {r: collectors[r].wait_summary(DEMO, 2 * WAIT) for r in ROBOTS}
                # Before any shard stops (a shard that stops hands its robots over again).
                got = {
                    r: (collectors[r].boundary_list(DEMO), collectors[r].summaries(DEMO))
                    for r in ROBOTS
                }
        print(f"shard b killed: its {len(of_b)} robots served again after {handover:.2f} s")
        for r in ROBOTS:
            assert msgspec.to_builtins(summaries[r]) == msgspec.to_builtins(offline[r]), r
            first: dict[int, Boundary] = {}
            boundaries, all_summaries = got[r]
            for boundary in boundaries:
                kept = first.setdefault(boundary.index, boundary)
                assert as_dicts([kept]) == as_dicts([boundary]), r
            assert as_dicts(first[i] for i in sorted(first)) == as_dicts(offline[r].boundaries), r
            assert len(all_summaries) == 1, r  # one summary, by one writer
    finally:
        for c in collectors.values():
            c.close()
        for p in publishers.values():
            p.close()
        writers.close()


def test_up_starts_shards_in_place_of_the_robot_s_segmenter() -> None:
    argv = ["segmenter", "--method", "robust", "--robot", "r1", "--mode", "client"]
    assert shard_argv(argv, "r1-2") == [
        "segmenter", "--method", "robust", "--robot", "*", "--shard", "r1-2", "--mode", "client"
    ]  # fmt: skip
    with pytest.raises(ApprenticeError, match="--segmenters must be 1 or more"):
        UpConfig(segmenters=0)
