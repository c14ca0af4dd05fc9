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

In modules by side: ``client`` (an identity from the environment), ``router`` (the
access list and the router's settings and config), ``credentials`` (the folder of
passwords), ``cli`` (``python -m protocol.security``); import from here.
"""

from protocol.security.client import (
    ENV_PASSWORD,
    ENV_PASSWORD_FILE,
    ENV_TLS_CA,
    ENV_USER,
    ClientSecurity,
    TlsFiles,
    client_env,
    client_from_env,
    security_hint,
)
from protocol.security.credentials import (
    Credentials,
)
from protocol.security.router import (
    COMPOSE_SECRETS,
    FEATURE_COMMANDS,
    IDENTITIES,
    SERVICE_IDENTITIES,
    Identity,
    access_control,
    router_config,
    router_settings,
    tls_listen_settings,
)

__all__ = [
    "COMPOSE_SECRETS",
    "ENV_PASSWORD",
    "ENV_PASSWORD_FILE",
    "ENV_TLS_CA",
    "ENV_USER",
    "FEATURE_COMMANDS",
    "IDENTITIES",
    "SERVICE_IDENTITIES",
    "ClientSecurity",
    "Credentials",
    "Identity",
    "TlsFiles",
    "access_control",
    "client_env",
    "client_from_env",
    "router_config",
    "router_settings",
    "security_hint",
    "tls_listen_settings",
]
