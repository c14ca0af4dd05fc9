"""Hostile payloads for the fuzz tests: a hand-made corpus, hypothesis, mutations.

:func:`hostile_payloads` is the flood every ``test_*_fuzz`` test sends through a service's
real handlers: a fixed corpus (deep nesting, huge arrays, NaN and Infinity, wrong tags,
absurd values, times going backwards, '*' robot ids, random bytes), payloads hypothesis
generates from the message tags and from free JSON, and mutations of both (cut, spliced,
bytes flipped). :func:`rss` and :func:`report` measure and bound a flood's memory.
"""

from __future__ import annotations

import functools
import gc
import json
import random
from collections.abc import Iterator
from typing import Any

import psutil
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol.messages import FeatureFrame, encode

N = 10_000
RSS_LIMIT = 50 << 20
TAGS = [
    "state", "scan", "detections", "waypoints", "stop", "pause", "gripper", "demo",
    "features", "reply", "map", "feature-specs", "frame", "candidate", "boundary",
    "demo-started", "demo-ended", "demo-summary", "feature-log", "bogus", "",
]  # fmt: skip
ABSURD: list[Any] = [
    None, True, -1, 0, 1, 2**63, -(2**70), 1e308, -1e308, 1e-320, "", "*", "r1/../x",
    "\u0000", "\udcff"[:0] + "é" * 70, [], {}, [[[]]], "NaN",
]  # fmt: skip


def corpus(rng: random.Random) -> Iterator[bytes]:
    """The hand-made hostile payloads (about 2,500), varied by ``rng``."""
    for depth in (33, 100, 1000, 5000, 100_000):
        yield b"[" * depth + b"]" * depth
        yield b'{"a":' * depth + b"1" + b"}" * depth
        yield b'{"type":"frame","values":' + b"[" * depth + b"]" * depth + b"}"
    yield b"[" + b"1," * 300_000 + b"1]"  # huge array, under the size limit
    yield b" " * (1 << 20) + b"{}"  # over the size limit
    scan_head = b'{"type":"scan","robot":"r1","t":0,"angle_min":0,"angle_increment":0.1,'
    yield scan_head + b'"range_max":8,"ranges":[' + b"1.0," * 5000 + b"1.0]}"
    for token in (b"NaN", b"Infinity", b"-Infinity", b"1e999", b"-1e999", b"1e-999"):
        yield b'{"type":"frame","robot":"r1","t":' + token + b',"seq":1,"values":{}}'
        pose = b'{"x":' + token + b',"y":0,"theta":0}'
        yield b'{"type":"state","robot":"r1","t":1,"pose":' + pose + b',"v":0,"omega":0}'
    for _ in range(2_000):
        tag = rng.choice(TAGS)
        fields = {
            rng.choice(
                ["robot", "t", "seq", "demo", "values", "points", "action", "x"]
            ): rng.choice(ABSURD)
            for _ in range(rng.randint(0, 6))
        }
        yield json.dumps({"type": tag, **fields}).encode()
    for t in range(300, 0, -1):  # times going backwards, valid otherwise
        yield encode(FeatureFrame(robot="r1", t=t / 10, seq=t, values={"f0": 0.5}, demo="demo-1"))
    for _ in range(200):
        yield bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 300)))


def json_values() -> st.SearchStrategy[Any]:
    """Free JSON, nested a little, with NaN and huge numbers allowed."""
    leaves = st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=20)
    return st.recursive(
        leaves,
        lambda inner: (
            st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner, max_size=5)
        ),
        max_leaves=20,
    )


def tagged() -> st.SearchStrategy[bytes]:
    """Objects with a real tag and fields of the real names holding anything."""
    names = [
        "robot", "t", "seq", "demo", "values", "rate", "features", "action", "points",
        "pose", "ranges", "objects", "index", "score", "frames", "log", "paused", "queued",
    ]  # fmt: skip
    return st.builds(
        lambda tag, fields: json.dumps({"type": tag, **fields}).encode(),
        st.sampled_from(TAGS),
        st.dictionaries(st.sampled_from(names), json_values(), max_size=8),
    )


def generated(count: int) -> list[bytes]:
    """``count`` payloads hypothesis generates (schema-shaped and free JSON)."""
    out: list[bytes] = []

    @settings(
        max_examples=count,
        database=None,
        derandomize=True,
        deadline=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(st.one_of(tagged(), json_values().map(lambda v: json.dumps(v).encode())))
    def collect(payload: bytes) -> None:
        out.append(payload)

    collect()
    return out


#: Payloads hypothesis generates (generation is slow on a loaded machine); mutations of
#: them and of the corpus (cut, spliced, bytes flipped) make up the rest of :data:`N`.
GENERATED = 1_500


def mutations(seeds: list[bytes], rng: random.Random, count: int) -> Iterator[bytes]:
    """``count`` payloads cut, spliced and bit-flipped from ``seeds``."""
    small = [s for s in seeds if len(s) < 4096]
    for _ in range(count):
        a, b = rng.choice(small), rng.choice(small)
        cut = rng.randint(0, len(a))
        out = bytearray(a[:cut] + b[rng.randint(0, len(b)) :])
        for _ in range(rng.randint(0, 3)):
            if out:
                out[rng.randrange(len(out))] = rng.getrandbits(8)
        yield bytes(out)


@functools.cache
def hostile_payloads() -> list[bytes]:
    """At least :data:`N` hostile payloads: the corpus, generated ones, mutations (the same
    list every call: it takes seconds to make)."""
    rng = random.Random(12)
    payloads = list(corpus(rng)) + generated(GENERATED)
    payloads += list(mutations(payloads, rng, N - len(payloads) + 200))
    assert len(payloads) >= N
    return payloads


def rss() -> int:
    gc.collect()
    return int(psutil.Process().memory_info().rss)


def report(name: str, grew: int, capsys: pytest.CaptureFixture[str]) -> None:
    with capsys.disabled():
        print(f"\n[fuzz] {name}: RSS growth {grew / 2**20:.1f} MiB over the flood")
    assert grew < RSS_LIMIT, f"{name} grew {grew / 2**20:.1f} MiB"


class FakePayload:
    """What a handler reads of a ``zenoh.ZBytes``."""

    def __init__(self, data: bytes) -> None:
        self._data = data

    def __len__(self) -> int:
        return len(self._data)

    def to_bytes(self) -> bytes:
        return self._data


# --- valid but absurd: what decodes, with every value at the edge of what it may be -----

#: Characters a made-up name is drawn from: path separators, wildcards, escapes, unicode.
NAME_CHARS = "abcxyz019.-_/*$#@ \\\"'\u00e9\u4e2d\U0001f600\t"
#: Field names that hold a time: drawn so that time also goes backwards and jumps.
TIME_FIELDS = {"t", "t_start", "t_end"}
#: List and dictionary entries one payload holds at most, nested ones included.
ELEMENTS = 1_500


class Absurd:
    """Payloads of a message type that decode, with absurd values within its bounds.

    Built from the type's own schema (``msgspec.inspect``), so every bound the protocol
    declares is met and sat on: numbers at their limits and at ±0, strings at their
    longest and made of separators and wildcards, lists empty or at their longest,
    dictionaries of made-up keys, times that go backwards and jump. A field named
    ``robot`` mostly names ``robot`` (or the payload would only be dropped as another
    robot's); demo ids come from a small pool, so starts, frames and ends meet.
    """

    def __init__(self, rng: random.Random, robot: str = "r1") -> None:
        self.rng = rng
        self.robot = robot
        self.clock = 0.0
        self.budget = ELEMENTS

    def payload(self, message_type: Any) -> bytes:
        """One encoded message of ``message_type`` (a struct type or a union of them)."""
        import msgspec

        self.clock += 0.05
        self.budget = ELEMENTS
        return msgspec.json.encode(self.value(msgspec.inspect.type_info(message_type), ""))

    def value(self, t: Any, field: str) -> Any:
        import msgspec.inspect as mi

        rng = self.rng
        if isinstance(t, mi.UnionType):
            return self.value(rng.choice(t.types), field)
        if isinstance(t, mi.StructType):
            out: dict[str, Any] = {}
            if t.tag_field is not None:
                out[t.tag_field] = t.tag
            for f in t.fields:
                if f.required or rng.random() < 0.7:
                    out[f.encode_name] = self.value(f.type, f.name)
            return out
        if isinstance(t, mi.FloatType):
            return self.number(t, field, integer=False)
        if isinstance(t, mi.IntType):
            return self.number(t, field, integer=True)
        if isinstance(t, mi.StrType):
            return self.text(t, field)
        if isinstance(t, mi.BoolType):
            return rng.random() < 0.5
        if isinstance(t, mi.NoneType):
            return None
        if isinstance(t, mi.LiteralType):
            return rng.choice(t.values)
        if isinstance(t, mi.ListType | mi.DictType):
            n = self.length(t.min_length, t.max_length)
            if isinstance(t, mi.ListType):
                return [self.value(t.item_type, field) for _ in range(n)]
            return {
                self.value(t.key_type, "key"): self.value(t.value_type, field) for _ in range(n)
            }
        return None

    def length(self, low: int | None, high: int | None) -> int:
        low = low or 0
        high = max(low, min(high if high is not None else 64, self.budget))
        roll = self.rng.random()
        if roll < 0.3:
            n = low
        elif roll < 0.8:
            n = low + self.rng.randint(0, 5)
        elif roll < 0.95:
            n = self.rng.randint(low, high)
        else:
            n = high
        n = max(low, min(n, high))
        self.budget = max(self.budget - n, 0)
        return n

    def number(self, t: Any, field: str, *, integer: bool) -> float | int:
        low = t.ge if t.ge is not None else (t.gt if t.gt is not None else -1e9)
        high = t.le if t.le is not None else (t.lt if t.lt is not None else 2**53)
        if integer:
            low, high = int(low) + (t.gt is not None), int(high) - (t.lt is not None)
        if field in TIME_FIELDS:
            picks = [self.clock, self.clock - self.rng.uniform(0, 100), 0.0, high]
            picks += [self.rng.uniform(low, high), self.clock + 30.0]
        else:
            picks = [low, high, 0.0, -0.0, 1e-300, -1e-300, 1.0, self.rng.uniform(low, high)]
        value = self.rng.choice(picks)
        value = min(max(value, low), high)
        if integer:
            return int(value)
        if t.gt is not None and value <= t.gt:
            value = high
        return float(value)

    def text(self, t: Any, field: str) -> str:
        low, high = t.min_length or 0, t.max_length if t.max_length is not None else 100
        if field in ("robot", "holding", "object_id") and self.rng.random() < 0.8:
            name = self.robot if field == "robot" else f"red-{self.rng.randint(1, 2)}"
        elif field in ("demo", "name") and self.rng.random() < 0.8:
            name = f"demo-{self.rng.randint(1, 3)}"
        else:
            n = self.length(low, high)
            name = "".join(self.rng.choice(NAME_CHARS) for _ in range(n))
        if len(name) < low:
            name += "x" * (low - len(name))
        return name[:high]
