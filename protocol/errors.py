"""The project's one exception hierarchy.

Every error a user or a peer can cause derives from :class:`ApprenticeError`, so a
command-line entry point can catch it once and print a message instead of a traceback.
"""


class ApprenticeError(Exception):
    """Base class of every error Apprentice raises on purpose."""


class ProtocolError(ApprenticeError):
    """A payload on the bus, or a line in a log, does not match its message type.

    ``field`` names the part that failed (``$.points[2].x``) when msgspec could tell.
    """

    def __init__(self, message: str, *, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


class KeyFormatError(ApprenticeError):
    """A key expression, robot id or service name does not have the expected form."""
