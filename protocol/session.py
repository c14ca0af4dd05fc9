"""Zenoh session options shared by every service, the console and the tests.

Every entry point accepts the same flags (``--mode``, ``--connect``, ``--listen``,
``--no-multicast``, ``--zenoh-config``), each also readable from an environment
variable (``APPRENTICE_ZENOH_MODE`` ...) so containers can be configured without
changing their command. :func:`zenoh_config` turns them into a ``zenoh.Config``.

Also here: :func:`request`, the one way to send a command and read its reply, and
:func:`stop_event`, the SIGINT/SIGTERM flag every service loop checks.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import zenoh
import zenoh.ext as zext

from protocol import cli_flags
from protocol.bus import poll
from protocol.errors import ApprenticeError, ProtocolError
from protocol.messages import CommandReply, decode, encode
from protocol.security import ClientSecurity, client_from_env, security_hint
from protocol.zenoh_errors import config_error, open_error

ENV_PREFIX = "APPRENTICE_ZENOH_"
JSON = zenoh.Encoding.APPLICATION_JSON


@dataclass(frozen=True)
class ZenohOptions:
    """How to join the bus: peer or client, whom to connect to, where to listen."""

    mode: Literal["peer", "client"] = "peer"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    multicast: bool = True
    config_file: Path | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    #: User/password and TLS CA on a secured bus (protocol/security/); None on loopback.
    security: ClientSecurity | None = None


def add_zenoh_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the shared Zenoh flags and ``--version`` to ``parser``, and give it the
    project's help (defaults shown, ``--robot ID``: :func:`protocol.cli_flags.normalize`).

    Each flag falls back on its environment variable, and a flag replaces its variable;
    :func:`options_from_args` checks both (see :mod:`protocol.cli_flags`).
    """
    cli_flags.normalize(parser)
    env = os.environ
    group = parser.add_argument_group("zenoh", "how this process joins the Zenoh bus")
    group.add_argument(
        "-m",
        "--mode",
        choices=cli_flags.MODES,
        default=None,
        help="peer talks to other peers directly; client goes through a router "
        f"[env {ENV_PREFIX}MODE; default: the config file's mode, else peer]",
    )
    group.add_argument(
        "-e",
        "--connect",
        action="append",
        metavar="ENDPOINT",
        default=None,
        help=f"endpoint to connect to, e.g. {cli_flags.EXAMPLE}; repeatable; replaces "
        f"{ENV_PREFIX}CONNECT (comma-separated) [default: "
        f"{env.get(ENV_PREFIX + 'CONNECT') or 'none'}]",
    )
    group.add_argument(
        "-l",
        "--listen",
        action="append",
        metavar="ENDPOINT",
        default=None,
        help="endpoint to listen on, e.g. tcp/0.0.0.0:7447; repeatable; replaces "
        f"{ENV_PREFIX}LISTEN [default: {env.get(ENV_PREFIX + 'LISTEN') or 'none'}]",
    )
    group.add_argument(
        "--no-multicast",
        action="store_true",
        default=_env_flag(ENV_PREFIX + "NO_MULTICAST"),
        help="turn off multicast scouting (use with --connect/--listen on networks "
        f"without multicast) [env {ENV_PREFIX}NO_MULTICAST=1; default: multicast on]",
    )
    group.add_argument(
        "-c",
        "--config",
        "--zenoh-config",
        dest="zenoh_config",
        type=Path,
        metavar="FILE",
        default=env.get(ENV_PREFIX + "CONFIG") or None,
        help="a Zenoh JSON5 config file; the flags above are applied on top of it "
        f"[env {ENV_PREFIX}CONFIG; default: none]",
    )


def options_from_args(args: argparse.Namespace) -> ZenohOptions:
    """The :class:`ZenohOptions` that :func:`add_zenoh_arguments` parsed (and their
    variables), checked: a bad endpoint or mode raises ApprenticeError saying why."""
    return ZenohOptions(
        mode=cli_flags.mode(args.mode, ENV_PREFIX + "MODE", args.zenoh_config),
        connect=cli_flags.endpoints(args.connect, ENV_PREFIX + "CONNECT", "--connect"),
        listen=cli_flags.endpoints(args.listen, ENV_PREFIX + "LISTEN", "--listen"),
        multicast=not args.no_multicast,
        config_file=args.zenoh_config,
        security=client_from_env(),  # from the environment only: never a visible flag
    )


def zenoh_config(options: ZenohOptions) -> zenoh.Config:
    """A ``zenoh.Config`` for ``options``; a bad file or endpoint raises ApprenticeError."""
    try:
        if options.config_file is not None:
            if not options.config_file.is_file():
                raise ApprenticeError(f"Zenoh config file {options.config_file} does not exist")
            conf = zenoh.Config.from_file(str(options.config_file))
        else:
            conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(options.mode))
        if options.connect:
            conf.insert_json5("connect/endpoints", json.dumps(list(options.connect)))
        if options.listen:
            conf.insert_json5("listen/endpoints", json.dumps(list(options.listen)))
        if not options.multicast:
            conf.insert_json5("scouting/multicast/enabled", "false")
        secured = options.security.settings() if options.security is not None else {}
        for path, value in {**secured, **options.extra}.items():
            conf.insert_json5(path, json.dumps(value))
    except zenoh.ZError as exc:
        what = str(options.config_file) if options.config_file is not None else "the flags"
        raise config_error(exc, what) from None
    return conf


def open_session(options: ZenohOptions) -> zenoh.Session:
    """Open a Zenoh session; Zenoh's error becomes a cause and a remedy
    (:func:`protocol.zenoh_errors.open_error`: nothing listening is not a password problem)."""
    try:
        return zenoh.open(zenoh_config(options))
    except zenoh.ZError as exc:
        hint = security_hint(options) if options.connect else ""
        raise open_error(exc, options.connect, options.listen, hint) from None


def request(
    session: zenoh.Session, key: str, command: Any, *, timeout: float = 5.0
) -> CommandReply:
    """Send ``command`` to the queryable at ``key`` and return its :class:`CommandReply`.

    No answer within ``timeout`` comes back as a refusal saying nobody served the key,
    so a caller can show it like any other rejection.
    """
    replies = session.get(key, payload=encode(command), encoding=JSON, timeout=timeout)
    for reply in replies:
        payload = reply.ok.payload if reply.ok is not None else reply.err.payload  # type: ignore[union-attr]
        try:
            return decode(payload.to_bytes(), CommandReply)
        except ProtocolError as exc:
            return CommandReply(accepted=False, reason=f"unreadable reply from {key}: {exc}")
    return CommandReply(
        accepted=False,
        reason=f"no reply from {key} within {timeout:g} s: is that service running? "
        "(a secured bus answers commands from the console and teacher identities only)",
        retryable=True,
    )


def stop_event() -> threading.Event:
    """An event set by SIGINT or SIGTERM (installable only from the main thread)."""
    event = threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: event.set())
    return event


def wait_for_peers(session: zenoh.Session, *, settle: float = 0.3, timeout: float = 2.0) -> int:
    """Wait until the peers and routers this session is connected to stop changing.

    In peer mode, peers learnt through gossip connect just after ``open`` returns, and an
    advanced subscriber declared before their declarations are in can miss the history
    of their publishers (zenoh 1.10). Call this before declaring one in a process that
    joins late. Returns how many peers and routers are connected, after ``timeout`` at most.
    """
    last: frozenset[str] = frozenset()
    since = time.monotonic()

    def settled() -> bool:
        nonlocal last, since
        info = session.info
        current = frozenset(str(z) for z in (*info.peers_zid(), *info.routers_zid()))
        now = time.monotonic()
        if current != last:
            last, since = current, now
            return False
        return bool(current) and now - since >= settle

    poll(settled, timeout, interval=0.02)
    return len(last)


def fetch_history(
    session: zenoh.Session,
    key: str,
    take: Callable[[bytes], bool],
    *,
    timeout: float = 2.0,
    quiet: float = 0.3,
) -> None:
    """Feed ``take`` each payload the advanced publishers on ``key`` still cache.

    Stops when ``take`` returns True, when the history burst pauses for ``quiet``
    seconds, or after ``timeout``. For what a long-lived advanced subscriber missed: in
    zenoh 1.10 it drops history that a live sample overtook while it was joining. A
    short-lived advanced subscriber asks (the caches' own query keys are zenoh-ext
    internals). Blocks the calling thread: never call it from a Zenoh callback.
    """
    raw: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    subscriber = zext.declare_advanced_subscriber(
        session,
        key,
        lambda sample: raw.put(sample.payload.to_bytes()),
        history=zext.HistoryConfig(detect_late_publishers=True),
    )
    deadline = time.monotonic() + timeout
    got_any = False
    try:
        while (left := deadline - time.monotonic()) > 0:
            try:
                payload = raw.get(timeout=min(left, quiet) if got_any else left)
            except queue.Empty:
                break
            got_any = True
            if take(payload):
                break
    finally:
        subscriber.undeclare()


def _env_flag(name: str) -> bool:
    return os.environ.get(name, "").strip().lower() in {"1", "true", "yes", "on"}
