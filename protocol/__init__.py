"""The wire contract every Apprentice process shares: key expressions, messages, session options."""

from protocol.errors import ApprenticeError, KeyError_, ProtocolError

__all__ = ["ApprenticeError", "KeyError_", "ProtocolError"]
