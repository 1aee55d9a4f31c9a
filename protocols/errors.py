"""The protocol layer's one small error hierarchy.

Parsers never raise (bad bytes are counted and reported as events). Encoders and explicit decode functions
raise these, always naming the offending argument.
"""

from __future__ import annotations


class ProtocolError(Exception):
    """Base of every error raised by :mod:`protocols`."""


class EncodeError(ProtocolError, ValueError):
    """A value cannot be encoded: ``argument`` names the bad argument, ``reason`` says why."""

    def __init__(self, argument: str, value: object, reason: str) -> None:
        self.argument = argument
        self.value = value
        self.reason = reason
        super().__init__(f"{argument}={value!r}: {reason}")


class DecodeError(ProtocolError, ValueError):
    """Bytes handed to an explicit (non-stream) decode function are not a valid frame."""
