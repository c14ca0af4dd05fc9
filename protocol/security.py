"""Who may use the bus, and for what: Zenoh user/password, access control and TLS.

Off loopback the bus is authenticated and access-controlled. The router holds a
dictionary of ``user:password`` lines (``transport/auth/usrpwd/dictionary_file``) and an
access-control list (:func:`access_control`) keyed by those user names:

- every identity may subscribe (and read the history caches and ``map``);
- each service identity may put only its own keys, serve only its own queryables and
  declare only its own liveliness token (:data:`IDENTITIES`);
- only ``console`` and ``teacher`` (the scripted teacher, ``apprentice perform``) may
  query ``cmd/*`` and ``skills/cmd/*``;
- ``watcher`` (``apprentice watch``, ``apprentice health``, dashboards) only subscribes.

Clients take their identity from the environment, never from an image or a command line
visible in ``ps``: ``APPRENTICE_ZENOH_USER`` and ``APPRENTICE_ZENOH_PASSWORD_FILE`` (or
``APPRENTICE_ZENOH_PASSWORD``); TLS is on when ``APPRENTICE_ZENOH_TLS_CA`` names the CA
certificate that signed the router's certificate (``tls/`` endpoints).

``python -m protocol.security credentials DIR`` writes a fresh dictionary and one
password file per identity; ``deploy/make-certs.sh DIR`` makes the TLS files with
openssl. zenoh-python sessions load the same settings as ``zenohd``, so a router session
built by :func:`router_settings` enforces exactly what ``deploy/zenohd.json5`` does.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from protocol import keys
from protocol.errors import ApprenticeError

ENV_USER = "APPRENTICE_ZENOH_USER"
ENV_PASSWORD = "APPRENTICE_ZENOH_PASSWORD"
ENV_PASSWORD_FILE = "APPRENTICE_ZENOH_PASSWORD_FILE"
ENV_TLS_CA = "APPRENTICE_ZENOH_TLS_CA"

#: Every ACL message kind of zenoh 1.10.
_MESSAGES = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "reply",
    "declare_queryable",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
)
_ANY = keys.ANY_ROBOT


def _key(suffix: str) -> str:
    return f"{keys.PREFIX}/{_ANY}/{suffix}"


def _with_adv(key: str) -> list[str]:
    # Advanced publishers and subscribers (zenoh.ext) talk on `<key>/@adv/**`; `@adv` is a
    # verbatim chunk, so `<key>/**` does not cover it and it is listed on its own.
    return [key, f"{key}/@adv/**"]


@dataclass(frozen=True)
class Identity:
    """What one bus identity may do beyond subscribing."""

    #: Keys it publishes (plain publishers).
    publishes: tuple[str, ...] = ()
    #: Keys it publishes with an advanced publisher (history cache, miss detection).
    advanced: tuple[str, ...] = ()
    #: Keys it serves as a queryable.
    serves: tuple[str, ...] = ()
    #: Services whose liveliness token it declares.
    tokens: tuple[str, ...] = ()
    #: Whether it may query ``cmd/*`` (teach).
    teaches: bool = False


def _commands(*names: str) -> tuple[str, ...]:
    return tuple(_key(f"cmd/{name}") for name in names)


#: Commands the feature service serves; the robot serves every other ``cmd/*``.
FEATURE_COMMANDS = ("demo", "features")
_ROBOT_COMMANDS = tuple(c for c in keys.COMMANDS if c not in FEATURE_COMMANDS)


#: The identities of the bus, by Zenoh user name.
IDENTITIES: dict[str, Identity] = {
    "robot": Identity(
        publishes=(_key("state"), _key("scan"), _key("detections")),
        serves=(*_commands(*_ROBOT_COMMANDS), _key("map")),
        tokens=("robot",),
    ),
    "features": Identity(
        advanced=(_key("feature-specs"), _key("features"), _key("demo")),
        serves=_commands(*FEATURE_COMMANDS),
        tokens=("features",),
    ),
    "segmenter": Identity(
        publishes=(_key("candidates"),),
        advanced=(_key("boundaries"), _key("demo")),
        tokens=("segmenter",),
    ),
    "mirror": Identity(tokens=("mirror",)),
    "skills": Identity(
        advanced=(_key("labels"),),
        serves=(_key("skills/cmd/*"), _key("repertoire")),
        tokens=("skills",),
    ),
    "console": Identity(tokens=("console",), teaches=True),
    "teacher": Identity(teaches=True),
    "watcher": Identity(),
}

#: Identities that run a service of ``apprentice up`` / compose (the others are clients).
SERVICE_IDENTITIES = ("robot", "features", "segmenter", "mirror")

_EVERYTHING = [f"{keys.PREFIX}/**", f"{keys.PREFIX}/**/@adv/**"]


def access_control(identities: Mapping[str, Identity] = IDENTITIES) -> dict[str, Any]:
    """The router's ``access_control`` section: deny by default, allow what each may do.

    Ingress is what a client sends to the router, egress what the router delivers to it
    (zenoh 1.10): a subscriber receives puts as egress, a queryable receives queries as
    egress and sends its replies as ingress.
    """
    rules: list[dict[str, Any]] = [
        {
            "id": "read",
            "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": list(_EVERYTHING),
        },
        {
            # Reading history and the map are queries too, on keys no command lives on.
            "id": "read-queries",
            "messages": ["query"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": [f"{keys.PREFIX}/**/@adv/**", _key("map"), _key("repertoire")],
        },
        {
            # Declarations flow back too: a declared publisher sends only once it has heard
            # of a matching subscriber (zenoh 1.10 write-side filtering).
            "id": "deliver",
            "messages": [
                "put",
                "delete",
                "reply",
                "liveliness_token",
                "declare_subscriber",
                "declare_queryable",
            ],
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": list(_EVERYTHING),
        },
        {
            "id": "teach",
            "messages": ["query"],
            "flows": ["ingress"],
            "permission": "allow",
            "key_exprs": [_key("cmd/*"), _key("skills/cmd/*")],
        },
    ]
    policies: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    for user, identity in identities.items():
        subjects.append({"id": user, "usernames": [user]})
        own: list[str] = []
        publish = [k for key in identity.publishes for k in (key,)]
        publish += [k for key in identity.advanced for k in _with_adv(key)]
        served = list(identity.serves) + [f"{key}/@adv/**" for key in identity.advanced]
        tokens = [keys.alive_key(_ANY, service) for service in identity.tokens]
        # One writer per robot (protocol.bus.WriterGuard): a token per writing session.
        tokens += [keys.writer_key(_ANY, service) for service in identity.tokens]
        tokens += [keys.shard_key(s) for s in identity.tokens if s == "segmenter"]  # shards
        tokens += [f"{key}/@adv/**" for key in identity.advanced]
        if publish:
            rules.append(_rule(f"{user}-publish", ["put", "delete"], "ingress", publish))
            own.append(f"{user}-publish")
        if served:
            rules.append(_rule(f"{user}-serve", ["declare_queryable", "reply"], "ingress", served))
            rules.append(_rule(f"{user}-served", ["query"], "egress", served))
            own += [f"{user}-serve", f"{user}-served"]
        if tokens:
            rules.append(_rule(f"{user}-alive", ["liveliness_token"], "ingress", tokens))
            own.append(f"{user}-alive")
        common = ["read", "read-queries", "deliver"] + (["teach"] if identity.teaches else [])
        policies.append({"id": user, "rules": common + own, "subjects": [user]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def _rule(rule_id: str, messages: list[str], flow: str, key_exprs: list[str]) -> dict[str, Any]:
    unknown = set(messages) - set(_MESSAGES)
    assert not unknown, f"not zenoh ACL messages: {unknown}"
    return {
        "id": rule_id,
        "messages": messages,
        "flows": [flow],
        "permission": "allow",
        "key_exprs": key_exprs,
    }


@dataclass(frozen=True)
class TlsFiles:
    """The TLS files of a bus: the CA, and the router's certificate and key."""

    ca: Path
    certificate: Path | None = None
    private_key: Path | None = None

    @classmethod
    def in_dir(cls, folder: Path) -> TlsFiles:
        """The files ``deploy/make-certs.sh DIR`` writes; missing ones raise, naming them."""
        files = cls(folder / "ca.pem", folder / "router.pem", folder / "router-key.pem")
        missing = [
            str(p)
            for p in (files.ca, files.certificate, files.private_key)
            if p and not p.is_file()
        ]
        if missing:
            raise ApprenticeError(
                f"TLS files missing: {', '.join(missing)} "
                f"(make them with: deploy/make-certs.sh {folder})"
            )
        return files


@dataclass(frozen=True)
class ClientSecurity:
    """A client's identity on a secured bus (``repr`` hides the password)."""

    user: str | None = None
    password: str | None = field(default=None, repr=False)
    tls_ca: Path | None = None

    def settings(self) -> dict[str, Any]:
        """Zenoh config entries (path -> value) that present this identity."""
        out: dict[str, Any] = {}
        if self.user is not None:
            out["transport/auth/usrpwd/user"] = self.user
            out["transport/auth/usrpwd/password"] = self.password or ""
        if self.tls_ca is not None:
            out["transport/link/tls/root_ca_certificate"] = str(self.tls_ca)
        return out


def client_from_env(env: Mapping[str, str] | None = None) -> ClientSecurity | None:
    """The identity the environment gives this process, or None when it gives none."""
    env = os.environ if env is None else env
    user = env.get(ENV_USER, "").strip() or None
    password = env.get(ENV_PASSWORD) or None
    password_file = env.get(ENV_PASSWORD_FILE, "").strip()
    tls_ca = env.get(ENV_TLS_CA, "").strip()
    if password_file:
        path = Path(password_file)
        if not path.is_file():
            raise ApprenticeError(f"{ENV_PASSWORD_FILE}={password_file}: no such file")
        password = path.read_text().strip()
    if password is not None and user is None:
        raise ApprenticeError(f"a bus password is set but no user: set {ENV_USER} too")
    if user is not None and password is None:
        raise ApprenticeError(
            f"{ENV_USER}={user} has no password: set {ENV_PASSWORD_FILE} (a file holding it) "
            f"or {ENV_PASSWORD}"
        )
    if tls_ca and not Path(tls_ca).is_file():
        raise ApprenticeError(f"{ENV_TLS_CA}={tls_ca}: no such file (the CA certificate, PEM)")
    if user is None and not tls_ca:
        return None
    return ClientSecurity(user=user, password=password, tls_ca=Path(tls_ca) if tls_ca else None)


def security_hint(options: Any) -> str:
    """What to check when connecting failed, for a client with ``options.security`` (or none)."""
    identity = getattr(options, "security", None)
    if identity is None or identity.user is None:
        return (
            f" (a secured bus refuses clients without credentials: set {ENV_USER} and "
            f"{ENV_PASSWORD_FILE})"
        )
    return (
        f" (check the password of bus identity {identity.user!r}, and the endpoint's tls/ or tcp/)"
    )


def client_env(user: str, password_file: Path, tls_ca: Path | None = None) -> dict[str, str]:
    """The environment giving a child process ``user``'s identity (:func:`client_from_env`)."""
    env = {ENV_USER: user, ENV_PASSWORD_FILE: str(password_file), ENV_PASSWORD: ""}
    env[ENV_TLS_CA] = str(tls_ca) if tls_ca is not None else ""
    return env


def router_settings(dictionary: Path, tls: TlsFiles | None = None) -> dict[str, Any]:
    """Zenoh config entries (path -> value) of a router that enforces the bus's rules."""
    if not dictionary.is_file():
        raise ApprenticeError(
            f"no credentials dictionary at {dictionary} "
            f"(make one with: python -m protocol.security credentials {dictionary.parent})"
        )
    out: dict[str, Any] = {
        "transport/auth/usrpwd/dictionary_file": str(dictionary),
        "access_control": access_control(),
    }
    if tls is not None:
        out.update(tls_listen_settings(tls))
    return out


def tls_listen_settings(tls: TlsFiles) -> dict[str, Any]:
    """Zenoh config entries (path -> value) of a router listening on ``tls/`` endpoints."""
    if tls.certificate is None or tls.private_key is None:
        raise ApprenticeError("a TLS listener needs its certificate and private key")
    return {
        "transport/link/tls/listen_certificate": str(tls.certificate),
        "transport/link/tls/listen_private_key": str(tls.private_key),
        "transport/link/tls/root_ca_certificate": str(tls.ca),
    }


@dataclass(frozen=True)
class Credentials:
    """A credentials folder: ``users.txt`` (the router's dictionary), ``<user>.password``."""

    folder: Path

    @property
    def dictionary(self) -> Path:
        """The router's ``user:password`` dictionary file."""
        return self.folder / "users.txt"

    def password_file(self, user: str) -> Path:
        """The file holding ``user``'s password."""
        return self.folder / f"{user}.password"

    def exists(self) -> bool:
        """Whether the dictionary and every identity's password file are there."""
        return self.dictionary.is_file() and all(
            self.password_file(user).is_file() for user in IDENTITIES
        )

    def create(self, *, overwrite: bool = False) -> None:
        """Write a fresh random password for every identity (the folder is made private)."""
        if self.exists() and not overwrite:
            return
        self.folder.mkdir(parents=True, exist_ok=True)
        self.folder.chmod(0o700)  # the files inside are readable by containers' users
        lines = []
        for user in IDENTITIES:
            password = secrets.token_urlsafe(24)
            _write(self.password_file(user), password + "\n")
            lines.append(f"{user}:{password}\n")
        _write(self.dictionary, "".join(lines))

    def client(self, user: str, tls_ca: Path | None = None) -> ClientSecurity:
        """``user``'s identity read from this folder."""
        if user not in IDENTITIES:
            raise ApprenticeError(
                f"unknown bus identity {user!r}: expected one of {', '.join(IDENTITIES)}"
            )
        password = self.password_file(user).read_text().strip()
        return ClientSecurity(user=user, password=password, tls_ca=tls_ca)


def _write(path: Path, text: str) -> None:
    # 0644 inside a 0700 folder: other users of this machine cannot reach it, and a
    # container's own (non-root) user can read the one file bind-mounted into it.
    path.write_text(text)
    path.chmod(0o644)


#: Where compose mounts the router's files (secrets, never part of an image).
COMPOSE_SECRETS = Path("/run/secrets")


def router_config(*, tls: bool = False) -> str:
    """The JSON5 router config of compose (``deploy/zenohd.json5``, ``deploy/zenohd-tls.json5``).

    zenohd reads it as is; the override's Python router reads the same file. Written by
    ``python -m protocol.security router-config [--tls]``; a test keeps the files equal.
    """
    proto = "tls" if tls else "tcp"
    auth: dict[str, Any] = {
        "auth": {"usrpwd": {"dictionary_file": str(COMPOSE_SECRETS / "zenoh-users")}}
    }
    if tls:
        auth["link"] = {
            "tls": {
                "listen_certificate": str(COMPOSE_SECRETS / "router.pem"),
                "listen_private_key": str(COMPOSE_SECRETS / "router-key.pem"),
                "root_ca_certificate": str(COMPOSE_SECRETS / "ca.pem"),
            }
        }
    body = {
        "mode": "router",
        "listen": {"endpoints": [f"{proto}/[::]:7447"]},
        # Docker networks carry no multicast; clients are given the router's address.
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": True}},
        "transport": auth,
        "access_control": access_control(),
    }
    header = (
        "// The Zenoh router of compose.yaml: every Apprentice container is a client of it, and\n"
        "// machines elsewhere reach the bus through its published port (7447). Every client\n"
        "// authenticates (the dictionary is a compose secret); the access-control list is\n"
        "// protocol/security.py's. Generated: python -m protocol.security router-config"
        + (" --tls" if tls else "")
        + "\n"
    )
    return header + json.dumps(body, indent=2) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m protocol.security credentials DIR`` (make them) or ``acl`` (print it)."""
    p = argparse.ArgumentParser(
        prog="python -m protocol.security",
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


if __name__ == "__main__":
    raise SystemExit(main())
