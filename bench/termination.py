"""SIGTERM ends the process once.

The first SIGTERM starts the clean-up — during a run the engine stops the motion, confirms the stop
and the log closes (bench/running/engine.py); outside a run the CLI unwinds (bench/cli.py) — and
every later SIGTERM is ignored while that goes on, up to the process's exit with 143 (= 128 +
SIGTERM). A second SIGTERM never kills the process by the signal, which would leave its status −15
and could cut the log's closing short.
"""

from __future__ import annotations

_requested = False


def request() -> bool:
    """Note a SIGTERM; True when it is the first one (the caller starts the clean-up)."""
    global _requested
    first = not _requested
    _requested = True
    return first


def requested() -> bool:
    """A SIGTERM arrived since `reset()`."""
    return _requested


def reset() -> None:
    """A new command starts (the CLI's `main`)."""
    global _requested
    _requested = False
