"""``apprentice security``: make a bus's credentials, print its access list or router config.

``python -m protocol.security`` runs the same command (deploy/compose-up.sh calls it that
way, on a machine where only the source tree is).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from protocol import cli_flags
from protocol.security.credentials import Credentials
from protocol.security.router import IDENTITIES, access_control, router_config


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``apprentice security``."""
    p = argparse.ArgumentParser(
        prog="apprentice security",
        description="Credentials and access control of a secured Apprentice bus.",
    )
    sub = p.add_subparsers(dest="command", required=True)
    cred = sub.add_parser(
        "credentials",
        help="write DIR/users.txt (the router's dictionary) and DIR/<user>.password",
    )
    cred.add_argument("folder", type=Path, metavar="DIR")
    cred.add_argument("--force", action="store_true", help="replace existing credentials")
    sub.add_parser("acl", help="print the router's access_control section (JSON)")
    rc = sub.add_parser("router-config", help="print compose's router config (deploy/zenohd.json5)")
    rc.add_argument("--tls", action="store_true", help="the TLS variant (deploy/zenohd-tls.json5)")
    cli_flags.normalize(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``apprentice security credentials DIR`` (make them), ``acl`` or ``router-config``."""
    p = build_parser()
    args = p.parse_args(list(sys.argv[1:] if argv is None else argv))
    if args.command == "credentials":
        store = Credentials(args.folder)
        existed = store.exists()
        store.create(overwrite=args.force)
        verb = "kept the existing" if existed and not args.force else "wrote"
        print(f"{verb} credentials for {', '.join(IDENTITIES)} in {args.folder}")
    elif args.command == "router-config":
        sys.stdout.write(router_config(tls=args.tls))
    else:
        print(json.dumps(access_control(), indent=2))
    return 0
