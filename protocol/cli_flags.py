"""The shared Zenoh flags read strictly: endpoints, the mode, and flag-over-variable.

:func:`protocol.session.add_zenoh_arguments` declares the flags; this module checks what
they and their environment variables say, so a mistake is an error naming what was
expected instead of a raw ``Json5Err`` or a session that waits for ever:

- an endpoint is ``PROTOCOL/ADDRESS:PORT`` (``tcp/127.0.0.1:7447``): a missing ``tcp/``
  or a missing port is refused;
- the mode is ``peer`` or ``client``, from the flag or ``APPRENTICE_ZENOH_MODE`` alike; a
  ``--zenoh-config`` file's own ``mode`` holds when neither sets one;
- a flag replaces its variable (``APPRENTICE_ZENOH_CONNECT=A --connect B`` is ``[B]``).
"""

from __future__ import annotations

import argparse
import json
import os
import re
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import Literal

from protocol.errors import ApprenticeError

Mode = Literal["peer", "client"]
MODES: tuple[Mode, ...] = ("peer", "client")
#: Protocols whose address is HOST:PORT, and those with another address (a socket path).
PORTED = ("tcp", "udp", "tls", "quic", "ws")
UNPORTED = ("unixsock-stream", "unixpipe", "vsock", "serial")
_ENDPOINT = re.compile(r"^(?P<proto>[A-Za-z][A-Za-z0-9-]*)/(?P<address>[^?#]+)(?P<rest>[?#].*)?$")
EXAMPLE = "tcp/127.0.0.1:7447"


#: The one default output folder: feature logs, recordings, demo reports, the repertoire.
DEFAULT_OUT = "out"


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Every command's help the same way: each option's default shown, except where it
    says nothing (None, False, an empty list) or the option is required, and a
    description written in lines kept as written (one long line is wrapped)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.required or action.default in (None, False, [], ()) or "default" in text:
            return text
        return super()._get_help_string(action) or ""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if "\n" in text.strip():
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


def normalize(parser: argparse.ArgumentParser) -> None:
    """Give ``parser`` and each of its subcommands the project's conventions: the one
    :class:`HelpFormatter`, ``--version``, and ``--robot ID`` spelled one way (its help
    says when ``*`` is allowed too). Call it once a parser has all its arguments."""
    parser.formatter_class = HelpFormatter
    options = parser._option_string_actions  # argparse keeps no public table
    robot = options.get("--robot")
    if robot is not None:
        robot.metavar = "ID"
    if "--version" not in options:
        parser.add_argument("--version", action="version", version=f"apprentice {version()}")
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                normalize(sub)


def version() -> str:
    """The installed version of Apprentice (``0.1.0``), or ``unknown`` from a bare tree."""
    try:
        return metadata.version("apprentice-teach")
    except metadata.PackageNotFoundError:
        return "unknown"


def check_endpoint(text: str, source: str) -> str:
    """``text`` if it is a Zenoh endpoint; else ApprenticeError naming ``source`` (the
    flag or variable it came from) and the expected form."""
    endpoint = text.strip()
    match = _ENDPOINT.match(endpoint)
    if match is None:
        hint = f" (add the protocol: tcp/{endpoint})" if ":" in endpoint else ""
        raise ApprenticeError(
            f"{source} {text!r} is not a Zenoh endpoint: expected PROTOCOL/ADDRESS:PORT, "
            f"e.g. {EXAMPLE}{hint}"
        )
    proto, address = match["proto"].lower(), match["address"]
    if proto in UNPORTED:
        return endpoint
    if proto not in PORTED:
        raise ApprenticeError(
            f"{source} {text!r}: unknown protocol {proto!r}; expected one of "
            f"{', '.join(PORTED + UNPORTED)}"
        )
    host, colon, port = address.rpartition(":")
    if not colon or not host or (host.endswith(":") and not host.startswith("[")):
        raise ApprenticeError(
            f"{source} {text!r} has no port: expected {proto}/ADDRESS:PORT, "
            f"e.g. {proto}/{address.rstrip(':')}:7447"
        )
    if not port.isdigit() or int(port) > 65535:
        raise ApprenticeError(f"{source} {text!r}: the port must be a number 0-65535, got {port!r}")
    return endpoint


def endpoints(flag_values: Sequence[str] | None, variable: str, flag: str) -> tuple[str, ...]:
    """The endpoints given by ``flag`` (repeatable), or else by the comma-separated
    environment ``variable``: the flag replaces the variable, it does not add to it."""
    if flag_values:
        return tuple(check_endpoint(v, flag) for v in flag_values)
    raw = os.environ.get(variable, "")
    return tuple(check_endpoint(v, variable) for v in raw.split(",") if v.strip())


def mode(flag_value: str | None, variable: str, config_file: Path | None) -> Mode:
    """``peer`` or ``client``: the flag, else the variable, else the config file's own
    ``mode``, else ``peer``; anything else (``router``) is refused with the choices."""
    if flag_value is not None:
        return _check_mode(flag_value, "--mode")
    env = os.environ.get(variable, "").strip()
    if env:
        return _check_mode(env, variable)
    if config_file is not None:
        found = file_mode(config_file)
        if found is not None:
            return _check_mode(found, f"'mode' in {config_file}")
    return "peer"


def file_mode(config_file: Path) -> str | None:
    """The ``mode`` a Zenoh config file sets, if any (read by Zenoh's own JSON5 parser)."""
    import zenoh

    if not config_file.is_file():
        raise ApprenticeError(f"Zenoh config file {config_file} does not exist")
    try:
        text = zenoh.Config.from_file(str(config_file)).get_json("mode")
    except zenoh.ZError as exc:
        raise ApprenticeError(f"invalid Zenoh config file {config_file}: {exc}") from None
    value = json.loads(text) if text else None
    return value if isinstance(value, str) else None


def _check_mode(value: str, source: str) -> Mode:
    for known in MODES:
        if value == known:
            return known
    raise ApprenticeError(
        f"{source} {value!r}: expected one of {', '.join(MODES)} (the router is "
        "'apprentice up' or zenohd; join it with --mode client --connect ENDPOINT)"
    )
