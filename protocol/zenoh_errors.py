"""Zenoh's errors said as a cause and a remedy, without its Rust source paths.

Zenoh reports a failed ``zenoh.open`` as ``Unable to connect to any of [...]! at
.../orchestrator.rs:447.`` whatever the cause: nobody listening, a host that does not
resolve, or a router that refused this client's password or TLS. :func:`open_error` finds
which by asking each endpoint itself (a plain TCP connect: refused means nothing listens),
and :func:`config_error` turns a configuration error into its message alone.
"""

from __future__ import annotations

import re
import socket
from collections.abc import Sequence

from protocol.errors import ApprenticeError

#: `` at /root/.cargo/.../orchestrator.rs:447.``: where in Zenoh's source, not what went wrong.
_SOURCE = re.compile(r"\s+at \S+\.rs:\d+\.?")
_JSON5 = re.compile(r'Json5Err\(Message \{ msg: "(?P<msg>.*?)", location: (?P<loc>.*?) \}\)', re.S)
_STR = re.compile(r'^Str\("(?P<msg>.*)"\)$', re.S)
_LINE = re.compile(r"line: (?P<line>\d+), column: (?P<column>\d+)")
#: Protocols whose address is ``HOST:PORT`` over TCP (a refused TCP connect means nobody).
_TCP = ("tcp", "tls", "ws")


def clean(text: str) -> str:
    """Zenoh's error text without source locations and Rust wrappers (``Json5Err(...)``)."""
    text = _SOURCE.sub("", text).strip()
    match = _JSON5.search(text)
    if match is not None:
        where = _LINE.search(match["loc"])
        at = f" (line {where['line']}, column {where['column']})" if where else ""
        text = match["msg"].replace("`", "") + at
    match = _STR.match(text)
    if match is not None:
        text = match["msg"]
    return text.rstrip(".!").strip()


def config_error(exc: Exception, what: str) -> ApprenticeError:
    """The error to raise for a configuration ``what`` that Zenoh refused."""
    return ApprenticeError(f"invalid Zenoh configuration ({what}): {clean(str(exc))}")


def _host_port(endpoint: str) -> tuple[str, str, int] | None:
    """``(protocol, host, port)`` of a ``PROTO/HOST:PORT`` endpoint, or None for another form."""
    proto, _, address = endpoint.partition("/")
    address = re.split(r"[?#]", address, maxsplit=1)[0]
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        return None
    return proto, host.strip("[]"), int(port)


def probe(endpoint: str, timeout: float = 1.0) -> str:
    """What a plain connect to ``endpoint`` finds: ``listening``, ``refused``,
    ``unresolved`` or ``unknown`` (not a TCP endpoint, or no answer in time)."""
    parts = _host_port(endpoint)
    if parts is None or parts[0] not in _TCP:
        return "unknown"
    _, host, port = parts
    try:
        socket.getaddrinfo(host, port)
    except OSError:
        return "unresolved"
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return "listening"
    except ConnectionRefusedError:
        return "refused"
    except OSError:
        return "unknown"


def _connect_causes(endpoints: Sequence[str], secured_hint: str) -> str:
    causes = []
    for endpoint in endpoints:
        found = probe(endpoint)
        if found == "refused":
            causes.append(
                f"nothing listens at {endpoint}: start the router (or apprentice up) there "
                "first, or check the address and port"
            )
        elif found == "unresolved":
            host = (_host_port(endpoint) or ("", endpoint, 0))[1]
            causes.append(f"{endpoint}: the host {host!r} does not resolve: check its name")
        elif found == "listening":
            causes.append(f"{endpoint} answered but refused this session{secured_hint}")
        else:
            causes.append(
                f"{endpoint} did not answer: check the address, the port and that a "
                "firewall lets it through"
            )
    return "; ".join(causes)


def _listen_cause(text: str, endpoints: Sequence[str]) -> str | None:
    where = ", ".join(endpoints)
    if "Address already in use" in text:
        return (
            f"cannot listen on {where}: another process holds that port (another "
            "apprentice up?): stop it or pick another port with --listen"
        )
    if "Cannot assign requested address" in text:
        return (
            f"cannot listen on {where}: that host is not an address of this machine: "
            "listen on 127.0.0.1, 0.0.0.0 or one of its own addresses"
        )
    return None


def open_error(
    exc: Exception,
    connect: Sequence[str],
    listen: Sequence[str],
    secured_hint: str = "",
) -> ApprenticeError:
    """The error to raise when ``zenoh.open`` failed with ``exc``: a cause and a remedy.

    ``secured_hint`` says what to check when an endpoint answered yet refused the
    session (the identity and TLS, see :func:`protocol.security.security_hint`).
    """
    text = str(exc)
    cause = _listen_cause(text, listen) if listen else None
    if cause is None and connect and "Unable to connect" in text:
        cause = _connect_causes(connect, secured_hint)
    if cause is None:
        where = ", ".join([*listen, *connect]) or "default endpoints"
        cause = f"could not open a Zenoh session ({where}): {clean(text)}"
    return ApprenticeError(cause)
