"""A credentials folder: the router's dictionary and one password file per identity."""

from __future__ import annotations

import secrets
from dataclasses import dataclass
from pathlib import Path

from protocol.errors import ApprenticeError
from protocol.security.client import ClientSecurity
from protocol.security.router import IDENTITIES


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
