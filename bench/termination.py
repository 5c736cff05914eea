"""SIGTERM ends the process once.

The first SIGTERM starts the clean-up — during a run the engine stops the motion, confirms the stop
and the log closes (bench/running/engine.py); outside a run the CLI unwinds (bench/cli.py) — and
every later SIGTERM is ignored while that goes on, up to the process's exit with 143 (= 128 +
SIGTERM). A second SIGTERM never kills the process by the signal, which would leave its status −15
and could cut the log's closing short.

`signals_deferred()` holds SIGINT and SIGTERM back while a log opens or closes: a Ctrl-C that
arrives then is delivered when the block ends, after the log is whole.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

#: the signals `signals_deferred` holds back
DEFERRED = (signal.SIGINT, signal.SIGTERM)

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


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """SIGINT and SIGTERM noted, not acted on, while the block runs (the log's opening and closing,
    which a KeyboardInterrupt must not cut short); at its end the previous handlers are back and each
    noted signal is raised again, once, for them. Outside the main thread (where Python runs no
    signal handler) a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []
    old = {s: signal.getsignal(s) for s in DEFERRED}

    def note(signum, frame) -> None:
        if signum not in pending:
            pending.append(signum)

    for s in DEFERRED:
        signal.signal(s, note)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        for signum in pending:
            signal.raise_signal(signum)
