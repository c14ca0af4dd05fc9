"""Errors the simulation raises on purpose, all under its own base :class:`SimulationError`.

``sim`` knows nothing of the rest of Apprentice: the robot service turns a refused
command into a refusing reply, and entry points that build worlds catch
:class:`SimulationError` beside the project's ``ApprenticeError``.
"""

from __future__ import annotations


class SimulationError(Exception):
    """Base class of every error the simulation raises on purpose."""


class SimError(SimulationError):
    """A world, model or simulation parameter that cannot be used."""


class CommandRejected(SimulationError):
    """A teacher command the robot refuses; the message says why. The current plan runs on."""
