"""Errors the simulation raises on purpose (all are :class:`ApprenticeError`)."""

from __future__ import annotations

from protocol.errors import ApprenticeError


class SimError(ApprenticeError):
    """A world, model or simulation parameter that cannot be used."""


class CommandRejected(ApprenticeError):
    """A teacher command the robot refuses; the message says why. The current plan runs on."""
