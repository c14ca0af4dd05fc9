"""Where a segmenter's per-sample cost goes: receiving feature frames in Python, five ways.

Run: ``python benchmarks/fleet_receive.py [--robots 300] [--seconds 15]``. A generator
process publishes ``robots`` feature streams at 10 Hz (advanced publishers configured like
the feature service's, frames spread over each tick as independent robots are); one
receiver process at a time subscribes and is measured (CPU of that process, psutil):

- ``callback``: today's segmenter: one ``*`` advanced subscriber, a Python callback per
  sample (Zenoh runs it on its own Python thread), an :class:`~protocol.bus.Inbox`
  hand-off to a worker thread that decodes;
- ``callback-nodecode``: the same without decoding (what decoding costs);
- ``channel``: the same subscriber with a FIFO channel handler (no Python per sample on
  Zenoh's side), drained by the worker every 10 ms, decoded;
- ``channel-nodecode``: the same, without decoding;
- ``per-robot``: one advanced subscriber per robot (as a shard declares for its own
  robots), each with a channel, all drained every 10 ms, decoded.

Every variant must receive every frame (counted), so a cheap one cannot cheat by losing
samples.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import psutil
import zenoh
import zenoh.ext as zext

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.segmenter_bus import FEATURES, feature_publisher, free_endpoint  # noqa: E402
from protocol import keys  # noqa: E402
from protocol.bus import Inbox  # noqa: E402
from protocol.messages import FeatureFrame, FeatureStream, decode, encode  # noqa: E402
from protocol.session import ZenohOptions, open_session  # noqa: E402

VARIANTS = ("callback", "callback-nodecode", "channel", "channel-nodecode", "per-robot")
DRAIN = 0.01


def generator_main(endpoint: str, robots: int) -> None:
    """Subprocess role: ``robots`` x 10 Hz frames until stdin closes."""
    session = open_session(ZenohOptions(listen=(endpoint,), multicast=False))
    names = [f"g{n:04d}" for n in range(robots)]
    pubs = [feature_publisher(session, keys.features_key(r), 100) for r in names]
    stop = threading.Event()

    def wait_stdin() -> None:
        sys.stdin.read()
        stop.set()

    threading.Thread(target=wait_stdin, daemon=True).start()
    print("ready", flush=True)
    start = time.perf_counter()
    k = 0
    while not stop.is_set():
        for i, (r, pub) in enumerate(zip(names, pubs, strict=True)):
            delay = start + k * 0.1 + i * 0.1 / robots - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            values: dict[str, float | None] = {f: 0.5 + 0.001 * k for f in FEATURES}
            pub.put(encode(FeatureFrame(robot=r, t=k * 0.1, seq=k, values=values, demo="d")))
        k += 1
    session.close()


def _advanced(session: zenoh.Session, key: str, handler: Any) -> Any:
    return zext.declare_advanced_subscriber(
        session,
        key,
        handler,
        history=zext.HistoryConfig(detect_late_publishers=True),
        recovery=zext.RecoveryConfig(heartbeat=True, periodic_queries=None),
    )


def receiver_main(endpoint: str, variant: str, robots: int, seconds: float) -> None:
    """Subprocess role: receive with ``variant`` for ``seconds``; print frames and CPU."""
    session = open_session(ZenohOptions(connect=(endpoint,), multicast=False))
    decoding = not variant.endswith("nodecode")
    count = [0]
    stop = threading.Event()
    if variant.startswith("callback"):
        inbox: Inbox[tuple[str, bytes]] = Inbox("bench", max_items=1 << 20, max_bytes=1 << 30)

        def on_sample(sample: zenoh.Sample) -> None:
            payload = sample.payload.to_bytes()
            inbox.offer((str(sample.key_expr), payload), len(payload))

        subs = [_advanced(session, keys.features_key("*"), on_sample)]

        def work() -> None:
            while not stop.is_set():
                try:
                    _, payload = inbox.get(timeout=0.1)
                except Exception:
                    continue
                if decoding:
                    decode(payload, FeatureStream)
                count[0] += 1

    else:
        if variant == "per-robot":
            names = [keys.features_key(f"g{n:04d}") for n in range(robots)]
        else:
            names = [keys.features_key("*")]
        subs = [_advanced(session, k, zenoh.handlers.FifoChannel(1 << 16)) for k in names]
        channels = [s.handler for s in subs]

        def work() -> None:
            while not stop.wait(DRAIN):
                for channel in channels:
                    while (sample := channel.try_recv()) is not None:
                        str(sample.key_expr)
                        payload = sample.payload.to_bytes()
                        if decoding:
                            decode(payload, FeatureStream)
                        count[0] += 1

    worker = threading.Thread(target=work, daemon=True)
    worker.start()
    time.sleep(3.0)  # discovery, warm-up
    me = psutil.Process()
    before, n0, t0 = me.cpu_times(), count[0], time.perf_counter()
    time.sleep(seconds)
    after, n1, t1 = me.cpu_times(), count[0], time.perf_counter()
    stop.set()
    worker.join(2)
    cpu = (after.user + after.system - before.user - before.system) / (t1 - t0)
    frames = (n1 - n0) / (t1 - t0)
    print(f"{variant} {frames:.0f} {cpu * 100:.2f}", flush=True)
    for sub in subs:
        sub.undeclare()
    session.close()


def spawn(*args: str) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(
        [sys.executable, __file__, *args],
        env=env,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )


def main() -> None:
    """Run every variant against one generator; print frames/s and CPU per 1,000 frames/s."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--role", choices=("bench", "generator", "receiver"), default="bench")
    parser.add_argument("--endpoint", default="")
    parser.add_argument("--variant", choices=VARIANTS, default="callback")
    parser.add_argument("--robots", type=int, default=300)
    parser.add_argument("--seconds", type=float, default=15.0)
    args = parser.parse_args()
    if args.role == "generator":
        generator_main(args.endpoint, args.robots)
        return
    if args.role == "receiver":
        receiver_main(args.endpoint, args.variant, args.robots, args.seconds)
        return
    endpoint = free_endpoint()
    gen = spawn("--role", "generator", "--endpoint", endpoint, "--robots", str(args.robots))
    assert gen.stdout is not None and gen.stdin is not None
    gen.stdout.readline()
    print(f"cpu count {os.cpu_count()}, load average {os.getloadavg()[0]:.2f}; "
          f"{args.robots} robots x 10 Hz = {args.robots * 10} frames/s offered")  # fmt: skip
    try:
        for variant in VARIANTS:
            proc = spawn(
                "--role", "receiver", "--endpoint", endpoint, "--variant", variant,
                "--robots", str(args.robots), "--seconds", str(args.seconds),
            )  # fmt: skip
            out, _ = proc.communicate(timeout=args.seconds + 60)
            name, frames, cpu = out.split()
            per = float(cpu) / max(float(frames), 1.0) * 1000
            print(
                f"  {name:18s} {float(frames):7.0f} frames/s received, CPU {float(cpu):5.1f} % "
                f"of a core = {per:5.2f} % per 1,000 frames/s "
                f"(load {os.getloadavg()[0]:.2f})"
            )
    finally:
        gen.stdin.close()
        gen.wait(10)


if __name__ == "__main__":
    main()
