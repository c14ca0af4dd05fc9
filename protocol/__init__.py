"""The wire contract every Apprentice process shares: key expressions, messages, session options."""

from protocol.errors import ApprenticeError, KeyFormatError, ProtocolError

__all__ = ["ApprenticeError", "KeyFormatError", "ProtocolError"]
