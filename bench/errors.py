"""Typed errors shared by the whole bench.

Every error a user can cause or a device can raise derives from `BenchError`;
the CLI prints its message (what was wrong, where, how to fix it) and exits
non-zero instead of showing a traceback.
"""

from __future__ import annotations


class BenchError(Exception):
    """Base class of every expected, user-facing error of the bench."""

    exit_code = 2


class ConfigError(BenchError, ValueError):
    """A bench config, parameter file or command-line parameter is invalid."""


class ProtocolError(BenchError):
    """A frame or message on a device link is malformed or out of range."""


class LimitError(BenchError, ValueError):
    """A command or plan step would exceed a travel, speed or load limit."""


class SafetyFault(BenchError):
    """The safety layer stopped the motion.

    `kind` is one of "overload", "heartbeat", "estop", "device", "bus",
    "limit", "recorder", "operator"; `device` names the device that tripped.
    """

    exit_code = 3

    def __init__(self, kind: str, message: str, *, device: str | None = None, t_s: float | None = None):
        super().__init__(message)
        self.kind = kind
        self.device = device
        self.t_s = t_s

    def as_dict(self) -> dict:
        return {"kind": self.kind, "device": self.device, "t_s": self.t_s, "message": str(self)}


class RecordingError(BenchError):
    """A log could not be written or read (not an MCAP file, truncated, full disk...)."""
