"""The deployment's settings in ``.env``, where every later ``docker compose`` call reads them.

``deploy/compose-up.sh`` calls this before ``docker compose up``:

    python3 deploy/dotenv.py .env compose.yaml [-f EXTRA.yaml ...] [--no-tls] [--dry-run]

It prints the resulting ``COMPOSE_FILE`` and (without ``--dry-run``) writes ``.env``:

- ``COMPOSE_FILE``: compose.yaml, then every extra file named before (in the old .env)
  and now, once each. An extra file stays until said otherwise, so ``deploy/tls.yaml``,
  once given, keeps TLS on for every plain ``docker compose ps|run|up|down``;
  ``--no-tls`` is the way to switch it off (removes ``deploy/tls.yaml``).
- every ``APPRENTICE_*`` setting and ``COMPOSE_PROJECT_NAME`` in this environment (ports,
  the robot, the base image...), so a later call without them resolves the same
  configuration and recreates nothing. Names listed in :data:`TRANSIENT` only steer
  compose-up.sh itself and are not kept.

Other lines of an existing .env are kept as they are.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

TLS_FILE = "deploy/tls.yaml"
HEADER = "# deploy/compose-up.sh keeps this file: the deployment's files and settings"
#: compose-up.sh's own switches: how to install and build, not what the stack is.
TRANSIENT = frozenset(
    {
        "APPRENTICE_DOTENV",
        "APPRENTICE_PULL_TIMEOUT",
        "APPRENTICE_PIP_PORT",
        "APPRENTICE_DEBIAN_MIRROR",
    }
)
_LINE = re.compile(r"^\s*(?:export\s+)?([A-Za-z_][A-Za-z0-9_]*)\s*=(.*)$")


def parse(text: str) -> dict[str, str]:
    """``KEY=VALUE`` lines of a .env file (quotes removed); comments and blanks skipped."""
    found = {}
    for line in text.splitlines():
        match = _LINE.match(line)
        if match and not line.lstrip().startswith("#"):
            value = match.group(2).strip()
            if len(value) >= 2 and value[0] == value[-1] and value[0] in "'\"":
                value = value[1:-1]
            found[match.group(1)] = value
    return found


def compose_files(old: str, base: str, extra: Sequence[str], no_tls: bool) -> list[str]:
    """The files of the deployment: ``base``, the old extras, the new ones; once each."""
    files = [base]
    for name in old.split(":"):  # a file kept from before that is gone now is dropped
        if name and name not in files and not (no_tls and name == TLS_FILE):
            if Path(name).is_file():
                files.append(name)
            else:
                print(
                    f"deploy/dotenv.py: {name} is gone: no longer in COMPOSE_FILE", file=sys.stderr
                )
    for name in extra:
        if name not in files and not (no_tls and name == TLS_FILE):
            files.append(name)
    return files


def settings(env: Mapping[str, str]) -> dict[str, str]:
    """What of ``env`` the deployment keeps: APPRENTICE_* (not TRANSIENT), the project name."""
    kept = {k: v for k, v in env.items() if k.startswith("APPRENTICE_") and k not in TRANSIENT}
    if env.get("COMPOSE_PROJECT_NAME"):
        kept["COMPOSE_PROJECT_NAME"] = env["COMPOSE_PROJECT_NAME"]
    return kept


def quote(key: str, value: str) -> str:
    """``KEY='VALUE'``; a value compose's .env parser cannot read back is an error."""
    if "'" in value or "\n" in value:
        raise ValueError(f"{key}: a .env value cannot hold a quote or a newline: {value!r}")
    return f"{key}='{value}'"


def render(text: str, updates: Mapping[str, str]) -> str:
    """``text`` (an old .env) with ``updates`` replacing or adding their lines."""
    lines: list[str] = []
    done: set[str] = set()
    for line in text.splitlines():
        match = _LINE.match(line)
        key = match.group(1) if match and not line.lstrip().startswith("#") else None
        if line == HEADER:
            continue
        if key is not None and key in updates:
            if key not in done:
                lines.append(quote(key, updates[key]))
                done.add(key)
            continue
        lines.append(line)
    lines += [quote(k, v) for k, v in updates.items() if k not in done]
    return "\n".join([HEADER, *lines]) + "\n"


def main(argv: Sequence[str] | None = None, env: Mapping[str, str] | None = None) -> int:
    """Merge the deployment's files and settings into the .env file; print COMPOSE_FILE."""
    p = argparse.ArgumentParser(prog="deploy/dotenv.py", description=__doc__.split("\n")[0])
    p.add_argument("dotenv", type=Path, help="the .env file (beside compose.yaml)")
    p.add_argument("base", help="the main compose file (compose.yaml)")
    p.add_argument("-f", dest="extra", action="append", default=[], help="an extra file")
    p.add_argument("--no-tls", action="store_true", help=f"drop {TLS_FILE}: TLS off")
    p.add_argument("--dry-run", action="store_true", help="print COMPOSE_FILE, write nothing")
    args = p.parse_args(argv)
    env = os.environ if env is None else env
    text = args.dotenv.read_text() if args.dotenv.exists() else ""
    old = parse(text).get("COMPOSE_FILE", "")
    files = compose_files(old, args.base, args.extra, args.no_tls)
    for name in files:
        if not Path(name).is_file():
            print(f"deploy/dotenv.py: no compose file {name}", file=sys.stderr)
            return 1
    updates = {"COMPOSE_FILE": ":".join(files), **settings(env)}
    try:
        new = render(text, updates)
    except ValueError as exc:
        print(f"deploy/dotenv.py: {exc}", file=sys.stderr)
        return 1
    if not args.dry_run:
        args.dotenv.write_text(new)
    print(updates["COMPOSE_FILE"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
