"""A client's side of a secured bus: its identity and TLS files, from the environment."""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from protocol.errors import ApprenticeError

ENV_USER = "APPRENTICE_ZENOH_USER"
ENV_PASSWORD = "APPRENTICE_ZENOH_PASSWORD"
ENV_PASSWORD_FILE = "APPRENTICE_ZENOH_PASSWORD_FILE"
ENV_TLS_CA = "APPRENTICE_ZENOH_TLS_CA"

#: Every ACL message kind of zenoh 1.10.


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
