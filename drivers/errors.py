"""Errors of the device layer; `BenchError` and `ConfigError` come from `models.errors`.

Re-exported by `bench.errors` with the bench's own (`RecordingError`).
"""

from __future__ import annotations

from models.errors import BenchError, ConfigError

__all__ = ["BenchError", "ConfigError", "LimitError", "ProtocolError", "SafetyFault"]


class ProtocolError(BenchError):
    """A frame or message on a device link is malformed or out of range."""


class LimitError(BenchError, ValueError):
    """A command or plan step would exceed a travel, speed or load limit."""


class SafetyFault(BenchError):
    """The safety layer stopped the motion.

    `kind` is one of "overload", "heartbeat", "estop", "device", "bus",
    "limit", "recorder", "operator", "host" (the bench process stalled); `device` names the
    device that tripped.
    """

    exit_code = 3

    def __init__(self, kind: str, message: str, *, device: str | None = None, t_s: float | None = None):
        super().__init__(message)
        self.kind = kind
        self.device = device
        self.t_s = t_s

    def as_dict(self) -> dict:
        return {"kind": self.kind, "device": self.device, "t_s": self.t_s, "message": str(self)}
