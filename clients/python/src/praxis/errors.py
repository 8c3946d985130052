"""Errors of the Praxis client: one exception type carrying the server's own message."""

from __future__ import annotations

import re
from typing import Optional

import grpc

# The server names the field it refuses, after what it was checking if anything:
# `invalid run spec: ppo.clip = 5: must be a finite number in (0, 1]`.
_FIELD = re.compile(r"(?:^|: )([A-Za-z_][A-Za-z0-9_.\[\]]*) = ")


def field_of(message: str) -> Optional[str]:
    """The field a server message names (``"invalid run spec: ppo.clip = 5: ..."`` -> ``"ppo.clip"``)."""
    match = _FIELD.search(message)
    return match.group(1) if match else None


class PraxisError(Exception):
    """A call the server refused, or a setting the client could not send.

    Attributes:
        code: the gRPC status code's name (``"INVALID_ARGUMENT"``, ``"NOT_FOUND"``,
            ``"UNAUTHENTICATED"``, ...), or ``"INVALID_ARGUMENT"`` for a setting refused here.
        field: the field the message names (``"ppo.clip"``), or ``None``.
        message: the server's message as it sent it.
    """

    def __init__(self, code: str, message: str, field: Optional[str] = None):
        self.code = code
        self.message = message
        self.field = field if field is not None else field_of(message)
        super().__init__(f"{code}: {message}")

    @classmethod
    def from_rpc(cls, error: grpc.RpcError) -> "PraxisError":
        """The error of a failed gRPC call."""
        code = error.code() if hasattr(error, "code") else None
        details = error.details() if hasattr(error, "details") else str(error)
        return cls(code.name if isinstance(code, grpc.StatusCode) else "UNKNOWN", details or "")
