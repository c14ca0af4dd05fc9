"""Encoding and decoding: one encoder, one decoder per type, one error naming the field."""

from __future__ import annotations

from typing import Any, TypeVar, get_args, overload

import msgspec

from protocol.errors import ProtocolError
from protocol.messages.base import MAX_PAYLOAD_BYTES

# --- codec -----------------------------------------------------------------------------------

T = TypeVar("T")

_encoder = msgspec.json.Encoder()


def encode(message: Any) -> bytes:
    """JSON bytes of a message (or any msgspec-encodable value)."""
    return _encoder.encode(message)


_decoders: dict[Any, msgspec.json.Decoder[Any]] = {}


def _decoder(kind: Any) -> msgspec.json.Decoder[Any]:
    # One decoder per type: building it compiles the schema, reusing it is ~free.
    decoder = _decoders.get(kind)
    if decoder is None:
        decoder = _decoders[kind] = msgspec.json.Decoder(kind)
    return decoder


#: Deepest nesting of arrays and objects any decoder accepts (the deepest message, a
#: summary citing its boundaries' candidates, nests 5 levels).
MAX_DEPTH = 32
_BRACKETS = b"[]{}"
_NOT_BRACKETS = bytes(c for c in range(256) if c not in _BRACKETS)


def nesting_depth_exceeds(data: bytes, limit: int = MAX_DEPTH) -> bool:
    """True if the JSON in ``data`` nests arrays/objects deeper than ``limit``.

    Checked before parsing, in C-speed passes: a payload with few brackets cannot be deep;
    otherwise strings are cut out (escaped backslashes and quotes first) and matched
    ``[]``/``{}`` pairs are removed ``limit`` times; brackets left over mean deeper than
    ``limit`` (or unbalanced, which is malformed anyway).
    """
    if data.count(b"[") + data.count(b"{") <= limit:
        return False
    plain = data.replace(b"\\\\", b"").replace(b'\\"', b"")
    outside = b"".join(plain.split(b'"')[0::2]).translate(None, _NOT_BRACKETS)
    for _ in range(limit):
        shorter = outside.replace(b"[]", b"").replace(b"{}", b"")
        if not shorter:
            return False
        if len(shorter) == len(outside):
            break  # nothing matched: unbalanced
        outside = shorter
    return True


@overload
def decode(
    data: bytes | bytearray | memoryview | str, kind: type[T], *, max_bytes: int = ...
) -> T: ...
@overload
def decode(
    data: bytes | bytearray | memoryview | str, kind: Any, *, max_bytes: int = ...
) -> Any: ...
def decode(
    data: bytes | bytearray | memoryview | str, kind: Any, *, max_bytes: int = MAX_PAYLOAD_BYTES
) -> Any:
    """Decode ``data`` as ``kind`` (a message type or a union of them).

    The one decode path of the project: it raises nothing but :class:`ProtocolError`
    (with the failing field where msgspec names one) for any input whatever: too big
    (over ``max_bytes``, checked first), nested deeper than :data:`MAX_DEPTH` (checked
    before parsing), malformed JSON, a wrong type, a value out of range (NaN, inf), an
    unknown or mismatched tag, or too long a list.
    """
    try:
        if isinstance(data, str):
            data = data.encode("utf-8", errors="surrogateescape")
        elif isinstance(data, bytearray | memoryview):
            data = bytes(data)
        elif not isinstance(data, bytes):
            raise ProtocolError(f"expected bytes for {_name(kind)}, got {type(data).__name__}")
        if len(data) > max_bytes:
            raise ProtocolError(
                f"payload of {len(data)} bytes exceeds the limit of {max_bytes} bytes "
                f"for {_name(kind)}"
            )
        if nesting_depth_exceeds(data):
            raise ProtocolError(
                f"payload for {_name(kind)} nests deeper than {MAX_DEPTH} levels "
                "(or its brackets do not balance)"
            )
        return _decoder(kind).decode(data)
    except ProtocolError:
        raise
    except msgspec.ValidationError as exc:
        text = str(exc)
        field = text.rsplit("`", 2)[-2] if text.count("`") >= 2 else None
        raise ProtocolError(f"invalid {_name(kind)}: {text}", field=field) from None
    except msgspec.DecodeError as exc:
        raise ProtocolError(f"malformed JSON for {_name(kind)}: {exc}") from None
    except (RecursionError, MemoryError, UnicodeError, ValueError, TypeError) as exc:
        # Not expected past the checks above; still a bad payload, never a crash.
        raise ProtocolError(f"undecodable {_name(kind)}: {type(exc).__name__}: {exc}") from None


def _name(kind: Any) -> str:
    members = get_args(kind)
    if members:  # a union: name its members, "RobotState | Scan"
        return " | ".join(_name(m) for m in members)
    return str(getattr(kind, "__name__", kind))


def to_builtins(message: Any) -> Any:
    """Plain dicts and lists of a message, for printing or embedding."""
    return msgspec.to_builtins(message)
