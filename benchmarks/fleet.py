"""A fleet of robots on K segmenter shards: lag, CPU per shard, equality, a shard killed.

Run: ``python benchmarks/fleet.py --robots 300 --shards 2 [--seconds 60] [--kill]``.
Every process is separate, on loopback TCP, multicast off: this one listens (the bus)
and collects boundaries; ``--generators`` processes publish ``--robots`` x 4 features at
10 Hz (advanced publishers like the feature service's, each robot's frames spread over
the tick), one demonstration per robot; ``--shards`` processes run ``apprentice segmenter
--robot '*' --shard sN`` (``--shards 0``: one classic ``*`` segmenter, today's path).

Reported: the generators' rate (frames/s, their worst tick's lateness), CPU and RSS of
every shard (psutil), boundary lag (the ``put`` of the frame that makes a boundary
certain, found by streaming the same frames through the core, to its arrival here; the
machine's monotonic clock, shared by its processes), whether every robot's boundaries
equal the core's (a boundary sent again by a new owner counts once and must be the same)
and every summary is complete. ``--kill``: shard 0 is SIGKILLed halfway; reported, how
long until each of its robots had a writer again, and their lag apart.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import psutil
import zenoh
import zenoh.ext as zext

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.segmenter_bus import FEATURES, feature_publisher, free_endpoint  # noqa: E402
from protocol import keys  # noqa: E402
from protocol import messages as m  # noqa: E402
from protocol.bus import Presence  # noqa: E402
from protocol.session import ZenohOptions, open_session  # noqa: E402
from services.segmenter.core import Segmenter  # noqa: E402
from services.segmenter.shards import member_of  # noqa: E402
from services.segmenter.synthetic import make_demo  # noqa: E402

DEMO = "demo-1"


# --- generator processes ---------------------------------------------------------------------


def _prepare(robots: list[str], seconds: float) -> dict[str, Any]:
    """Each robot's payloads (all cut to one length), the frame that makes each boundary
    certain (streaming core) and the boundaries the core finds in the whole stream."""
    demos = {r: make_demo(1000 + int(r[1:]), names=FEATURES, duration=seconds) for r in robots}
    frames = {r: list(demos[r].frames(robot=r, demo=DEMO)) for r in robots}
    ticks = min(len(f) for f in frames.values())
    out: dict[str, Any] = {}
    for robot in robots:
        cut = frames[robot][:ticks]
        core = Segmenter.from_params(demos[robot].specs, m.SegmenterParams())
        due: dict[int, list[int]] = {}
        for k, frame in enumerate(cut):
            made = core.push(frame).boundaries
            if made:
                due[k] = [b.index for b in made]
        batch = Segmenter.from_params(demos[robot].specs, m.SegmenterParams()).run(cut)
        specs = list(demos[robot].specs)
        start = m.DemoStarted(robot=robot, demo=DEMO, t=0.0, rate=10.0, features=specs)
        end = m.DemoEnded(robot=robot, demo=DEMO, t=cut[-1].t, frames=ticks, seq=ticks)
        out[robot] = {
            "payloads": [m.encode(f) for f in cut],
            "due": due,
            "expected": [b.index for b in batch.boundaries],
            "start": m.encode(start),
            "end": m.encode(end),
        }
    return out


def generator_main(endpoint: str, robots: list[str], seconds: float) -> None:
    """Subprocess role: publish ``robots``' demonstrations at 10 Hz from the ``go`` time."""
    prepared = _prepare(robots, seconds)
    session = open_session(ZenohOptions(connect=(endpoint,), multicast=False))
    pubs = {r: feature_publisher(session, keys.features_key(r), 36_000) for r in robots}
    print("ready", flush=True)
    go = float(sys.stdin.readline())  # a monotonic time, the same in every process
    for r in robots:
        pubs[r].put(prepared[r]["start"])
    ticks = len(next(iter(prepared.values()))["payloads"])
    sent: dict[str, dict[int, float]] = {r: {} for r in robots}
    late = 0.0
    spread = 0.1 / len(robots)
    for k in range(ticks):
        for i, r in enumerate(robots):
            target = go + k * 0.1 + i * spread
            delay = target - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                late = max(late, -delay)
            t0 = time.monotonic()
            pubs[r].put(prepared[r]["payloads"][k])
            for index in prepared[r]["due"].get(k, ()):
                sent[r][index] = t0
    elapsed = time.monotonic() - go
    for r in robots:
        pubs[r].put(prepared[r]["end"])
    result = {
        "frames_per_s": len(robots) * ticks / elapsed,
        "late": late,
        "sent": sent,
        "expected": {r: prepared[r]["expected"] for r in robots},
        "ticks": ticks,
    }
    print(json.dumps(result), flush=True)
    sys.stdin.readline()  # keep the caches up until the parent is done
    session.close()


# --- this process: the bus, shards, collection ---------------------------------------------


class Arrivals:
    """Boundaries arriving here, stamped with the monotonic clock."""

    def __init__(self, session: zenoh.Session) -> None:
        self.lock = threading.Lock()
        self.raw: list[tuple[float, bytes]] = []
        self._sub = zext.declare_advanced_subscriber(
            session,
            keys.boundaries_key("*"),
            self._on,
            history=zext.HistoryConfig(detect_late_publishers=True),
            recovery=zext.RecoveryConfig(heartbeat=True, periodic_queries=None),
        )

    def _on(self, sample: zenoh.Sample) -> None:
        now = time.monotonic()
        with self.lock:
            self.raw.append((now, sample.payload.to_bytes()))

    def summaries(self) -> int:
        with self.lock:
            return sum(b'"demo-summary"' in p[:40] for _, p in self.raw)

    def complete(self, ticks: dict[str, int]) -> int:
        """How many robots' summaries say every frame was segmented, none missed."""
        with self.lock:
            found = [
                m.decode(p, m.SegmentStream) for _, p in self.raw if b'"demo-summary"' in p[:40]
            ]
        whole = {x.robot for x in found if isinstance(x, m.DemoSummary) and x.missed == 0
                 and x.frames == ticks.get(x.robot)}  # fmt: skip
        return len(whole)

    def boundaries(self) -> list[tuple[float, m.Boundary]]:
        with self.lock:
            messages = [(t, m.decode(p, m.SegmentStream)) for t, p in self.raw]
        return [(t, x) for t, x in messages if isinstance(x, m.Boundary)]

    def close(self) -> None:
        self._sub.undeclare()


def spawn(args: list[str], **kw: Any) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, *args], env=env, cwd=ROOT, text=True, **kw)


def shard_process(endpoint: str, index: int, classic: bool) -> subprocess.Popen[str]:
    """A segmenter shard (``classic``: one ``*`` segmenter); FLEET_PROFILE=DIR profiles it."""
    role = ["--robot", "*"] if classic else ["--robot", "*", "--shard", f"s{index}"]
    profile = os.environ.get("FLEET_PROFILE")
    head = ["-m", "cProfile", "-o", f"{profile}/s{index}.prof"] if profile else []
    return spawn(
        [*head, "-m", "services.segmenter.cli", *role, "--connect", endpoint,
         "--no-multicast", "--log-level", "WARNING"],
    )  # fmt: skip


def lag_line(samples: list[float]) -> str:
    if not samples:
        return "no samples"
    a = np.array(samples) * 1e3
    return (
        f"median {np.median(a):.1f} ms, p99 {np.percentile(a, 99):.1f} ms, max {a.max():.1f} ms "
        f"(n={a.size})"
    )


def writers_of(writers: Presence, shards: Presence) -> dict[str, str]:
    """robot -> name of the shard writing it (``?`` for a writer that is not a shard)."""
    names = {s.split("/")[1]: s.split("/")[0] for s in shards.alive()}
    out: dict[str, str] = {}
    for w in writers.alive():
        robot, zid = w.split("/")
        out[robot] = names.get(zid, "?")
    return out


def _writer(key: str) -> str:
    robot, _, zid = keys.parse_writer_key(key)
    return f"{robot}/{zid}"


def _start_generators(endpoint: str, robots: list[str], count: int, seconds: float) -> list[Any]:
    size = math.ceil(len(robots) / count)
    gens = [
        spawn(
            [
                __file__,
                "--role",
                "generator",
                "--endpoint",
                endpoint,
                "--seconds",
                str(seconds),
                "--ids",
                ",".join(robots[i : i + size]),
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
        )
        for i in range(0, len(robots), size)
    ]
    for gen in gens:
        assert gen.stdout is not None and gen.stdout.readline().strip() == "ready"
    return gens


def _zids(writers: Presence) -> dict[str, str]:
    return dict(w.split("/") for w in writers.alive())  # robot -> the writing session


def _kill_one(
    shards: list[subprocess.Popen[str]], writers: Presence, tokens: Presence, args: Any
) -> dict[str, Any]:
    """SIGKILL shard s0 (``--restart``: and start it again at once); how long until each
    of its robots had a writer again (another session)."""
    zid = next((t.split("/")[1] for t in tokens.alive() if t.startswith("s0/")), None)
    before = _zids(writers)
    dead = zid or next(iter(before.values()))  # the classic segmenter: the only writer
    victims = sorted(r for r, z in before.items() if z == dead)
    cpu = psutil.Process(shards[0].pid).cpu_times()
    os.kill(shards[0].pid, signal.SIGKILL)
    killed = time.monotonic()
    if args.restart:
        shards.append(shard_process(args.endpoint, 0, args.shards == 0))
    back: dict[str, float] = {}
    while len(back) < len(victims) and time.monotonic() - killed < 60:
        now = _zids(writers)
        for r in victims:
            if r not in back and now.get(r, dead) != dead:
                back[r] = time.monotonic() - killed
        time.sleep(0.02)
    return {"victims": victims, "back": back, "cpu": cpu.user + cpu.system}


def bench(args: argparse.Namespace) -> None:
    """One run: generators, shards, collection, the numbers."""
    endpoint = args.endpoint = free_endpoint()
    session = open_session(ZenohOptions(listen=(endpoint,), multicast=False))
    robots = [f"f{n:05d}" for n in range(args.robots)]
    print(
        f"cpu count {os.cpu_count()}, load average {os.getloadavg()[0]:.2f}; {args.robots} "
        f"robots x {len(FEATURES)} features at 10 Hz, {args.shards} shard(s), {args.seconds:.0f} s"
    )
    gens = _start_generators(endpoint, robots, args.generators, args.seconds)
    arrivals = Arrivals(session)
    writers = Presence(session, keys.writer_key("*", "segmenter"), parse=_writer)
    tokens = Presence(session, keys.shard_key("segmenter"), parse=member_of)
    shards = [shard_process(endpoint, i, args.shards == 0) for i in range(max(1, args.shards))]
    kill: dict[str, Any] = {}
    try:
        if args.shards:
            assert writers.wait_for(lambda w: len(w) >= len(robots), 120), "shards did not take all"
        else:
            time.sleep(5.0)  # the classic segmenter declares its outputs at each robot's start
        procs = [psutil.Process(p.pid) for p in (*shards, *gens)]
        before = [p.cpu_times() for p in procs]
        go = time.monotonic() + 1.0
        for gen in gens:
            assert gen.stdin is not None
            gen.stdin.write(f"{go}\n")
            gen.stdin.flush()
        if args.kill:
            time.sleep(max(0.0, go + args.seconds / 2 - time.monotonic()))
            kill = _kill_one(shards, writers, tokens, args)
        results = [json.loads(gen.stdout.readline()) for gen in gens if gen.stdout is not None]
        wall = time.monotonic() - go
        cpu = []
        for n, (p, b) in enumerate(zip(procs, before, strict=True)):
            spent = kill["cpu"] if kill and n == 0 else p.cpu_times().user + p.cpu_times().system
            cpu.append((spent - b.user - b.system) / wall)
        live = [psutil.Process(p.pid) for p in shards if p.poll() is None]
        rss = [p.memory_info().rss for p in live]
        if args.restart:  # the new s0 counts as s0, from its start
            again = live[-1].cpu_times()
            cpu[0] += (again.user + again.system) / wall
        served = writers_of(writers, tokens)
        deadline = time.monotonic() + 60
        while arrivals.summaries() < len(robots) and time.monotonic() < deadline:
            time.sleep(0.1)
        report(args, results, arrivals, cpu, rss, served, kill, max(1, args.shards))
    finally:
        for gen in gens:
            if gen.stdin is not None:
                gen.stdin.close()
            gen.wait(20)
        for shard in shards:
            if shard.poll() is None:
                shard.terminate()
                shard.wait(20)
        arrivals.close()
        writers.close()
        tokens.close()
        session.close()


def report(
    args: argparse.Namespace,
    results: list[dict[str, Any]],
    arrivals: Arrivals,
    cpu: list[float],
    rss: list[int],
    served: dict[str, str],
    kill: dict[str, Any],
    k: int,
) -> None:
    """Print the run's numbers."""
    sent = {r: {int(i): t for i, t in v.items()} for res in results for r, v in res["sent"].items()}
    expected = {r: v for res in results for r, v in res["expected"].items()}
    first: dict[tuple[str, int], tuple[float, m.Boundary]] = {}
    same = True
    for t, b in arrivals.boundaries():
        kept = first.setdefault((b.robot, b.index), (t, b))
        same &= kept[1] == b
    got = {r: sorted(i for (rr, i) in first if rr == r) for r in expected}
    equal = same and all(got[r] == expected[r] for r in expected)
    moved = set(kill.get("victims", ()))
    lag = {True: [], False: []}  # type: dict[bool, list[float]]
    for (r, i), (t, _) in first.items():
        if i in sent.get(r, {}):
            lag[r in moved].append(t - sent[r][i])
    rate = sum(res["frames_per_s"] for res in results)
    late = max(res["late"] for res in results)
    load = os.getloadavg()[0]
    print(f"  generators: {rate:.0f} frames/s ({args.robots * 10} wanted), worst tick "
          f"{late * 1e3:.0f} ms late; load average {load:.2f}")  # fmt: skip
    for n in range(k):
        count = sum(1 for name in served.values() if name == f"s{n}")
        print(
            f"  shard s{n}: CPU {cpu[n] * 100:.1f} % of a core, serving {count} robots at the end"
        )
    shard = sum(cpu[:k]) * 100
    print(f"  all shards: CPU {shard:.1f} % of a core = {shard / args.robots:.3f} % per robot; "
          f"RSS {sum(rss) / 2**20:.0f} MB in {len(rss)} live shard(s); "
          f"generators {sum(cpu[k:]) * 100:.1f} %")  # fmt: skip
    total = sum(len(v) for v in expected.values())
    verdict = "ALL EQUAL to the core" if equal else "MISMATCH"
    ticks = {r: res["ticks"] for res in results for r in res["expected"]}
    print(f"  boundaries: {len(first)} distinct of {total} expected, {verdict}; summaries "
          f"{arrivals.summaries()}, {arrivals.complete(ticks)} of {args.robots} with every "
          "frame segmented and none missed")  # fmt: skip
    print(f"  boundary lag: {lag_line(lag[False])}")
    if kill:
        back = sorted(kill["back"].values())
        print(f"  killed s0: {len(kill['victims'])} robots, all served again: "
              f"{len(back) == len(kill['victims'])}, slowest after {max(back, default=0):.2f} s; "
              f"lag of the moved robots: {lag_line(lag[True])}")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--role", choices=("bench", "generator"), default="bench")
    parser.add_argument("--endpoint", default="")
    parser.add_argument("--ids", default="", help="generator: the robot ids it publishes")
    parser.add_argument("--robots", type=int, default=300)
    parser.add_argument("--shards", type=int, default=2, help="0: one classic '*' segmenter")
    parser.add_argument("--generators", type=int, default=0, help="default: one per 200 robots")
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--kill", action="store_true", help="SIGKILL shard s0 halfway")
    parser.add_argument("--restart", action="store_true", help="with --kill: start s0 again")
    args = parser.parse_args()
    if args.role == "generator":
        generator_main(args.endpoint, args.ids.split(","), args.seconds)
        return
    args.generators = args.generators or math.ceil(args.robots / 200)
    bench(args)


if __name__ == "__main__":
    main()
