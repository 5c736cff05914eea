"""Interrupting a pool of worker processes (`bench demo`): stop every worker promptly.

On Ctrl-C the parent cancels the work not yet started, forwards SIGINT to the workers
still running an experiment (their engine aborts: actuators stopped, log closed — an
aborted log, never a finished one replaced), waits a bounded time, then terminates
whatever is left. Finished logs stay where they are.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from concurrent.futures import Executor

#: how long the workers get to abort cleanly before they are terminated
GRACE_S = 20.0


def stop_workers(pool: Executor, grace_s: float = GRACE_S) -> None:
    """Cancel `pool`'s pending work and end its worker processes (SIGINT, then terminate)."""
    children = multiprocessing.active_children()
    pool.shutdown(wait=False, cancel_futures=True)
    for p in children:
        if p.pid is not None and p.is_alive():
            try:
                os.kill(p.pid, signal.SIGINT)
            except OSError:
                pass
    end = time.monotonic() + grace_s
    for p in children:
        p.join(max(0.0, end - time.monotonic()))
    for p in children:
        if p.is_alive():
            p.terminate()
            p.join(1.0)
