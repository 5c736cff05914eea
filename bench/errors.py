"""Typed errors shared by the whole bench.

Every error a user can cause or a device can raise derives from `BenchError` (defined in
`models.errors`, the lowest layer); the device errors live in `drivers.errors`. The CLI prints the
message (what was wrong, where, how to fix it) and exits non-zero instead of showing a traceback.
"""

from __future__ import annotations

from drivers.errors import BenchError, ConfigError, LimitError, NoAnswer, ProtocolError, SafetyFault

__all__ = ["BenchError", "ConfigError", "LimitError", "NoAnswer", "ProtocolError", "RecordingError",
           "SafetyFault"]


class RecordingError(BenchError):
    """A log could not be written or read (not an MCAP file, truncated, full disk...)."""
