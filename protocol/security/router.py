"""The router's side of a secured bus: the access-control list, the settings that enforce
it, and compose's generated router config (``deploy/zenohd*.json5``)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from protocol import keys
from protocol.errors import ApprenticeError
from protocol.security.client import TlsFiles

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
        publishes=(_key("state"), _key("scan"), _key("detections"), _key("box-moved")),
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
        advanced=(_key("boundaries"),),  # not demo: it publishes nothing there
        tokens=("segmenter",),
    ),
    "mirror": Identity(tokens=("mirror",)),
    "skills": Identity(
        advanced=(_key("labels"), _key("performance")),
        serves=(_key("skills/cmd/*"), _key("repertoire")),
        tokens=("skills",),
        teaches=True,  # it drives the robot when the teacher has it perform a task
    ),
    "console": Identity(tokens=("console",), teaches=True),
    "teacher": Identity(teaches=True),
    "watcher": Identity(),
}

#: Identities that run a service of ``apprentice up`` / compose (the others are clients).
SERVICE_IDENTITIES = ("robot", "features", "segmenter", "mirror", "skills")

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
        "// protocol/security/router.py's. Generated: python -m protocol.security router-config"
        + (" --tls" if tls else "")
        + "\n"
    )
    return header + json.dumps(body, indent=2) + "\n"
