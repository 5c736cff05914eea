"""Interrupting a pool of worker processes (`bench demo`, `bench sweep`): stop every worker promptly.

On Ctrl-C the parent cancels the work not yet started, forwards SIGINT to the workers
still running an experiment (their engine aborts: actuators stopped, log closed — an
aborted log, never a finished one replaced), waits a bounded time, then terminates
whatever is left. Finished logs stay where they are.

A worker (`worker_init`) starts no task once the interrupt reached it: the tasks already queued
to it (the pool queues one ahead) return at once (`interrupted()`), so a worker whose run aborted
(`ended_by_signal`) never starts the next one, and an idle one never starts at all; a SIGINT before
the run's engine took over its signals (the run setting up) interrupts the task (`busy`); a
SIGTERM outside a run ends the worker quietly. A terminated worker gets the time to confirm its
stop and close its log before it is killed. In the command's own process (`--jobs 1`), a run ended
by a signal ends the command (`ended_by_signal` re-raises it).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import time
from concurrent.futures import Executor

#: how long the workers get to abort cleanly before they are terminated
GRACE_S = 20.0
#: how long a terminated worker (its engine aborts on SIGTERM) gets to close its log before it is killed
TERMINATE_S = 15.0

_in_worker = False    # this process is a pool worker (worker_init ran)
_interrupted = False  # a signal reached this worker: it starts no further task
_busy = False         # a task is running in this worker (its engine, once started, has its own handlers)


def _on_sigint(signum=None, frame=None) -> None:
    global _interrupted
    _interrupted = True
    if _busy:   # a run setting up (or scoring): unwind it as Ctrl-C does in `bench run`
        raise KeyboardInterrupt


def _on_sigterm(signum=None, frame=None) -> None:
    global _interrupted
    _interrupted = True
    raise SystemExit(143)   # outside a run (whose engine has its own handler): unwind, no traceback


def worker_init() -> None:
    """ProcessPoolExecutor initializer: a signal outside a run marks the worker interrupted."""
    global _in_worker, _interrupted
    _in_worker, _interrupted = True, False
    signal.signal(signal.SIGINT, _on_sigint)
    signal.signal(signal.SIGTERM, _on_sigterm)


def ended_by_signal(exc: BaseException) -> None:
    """A run ended by a signal (RunAborted): in a pool worker, it starts no further task; in the
    command's own process, `exc` is raised again (the command ends, as `bench run` does)."""
    global _interrupted
    if not _in_worker:
        raise exc
    _interrupted = True


def interrupted() -> bool:
    """A signal reached this worker: the task is not started."""
    return _interrupted


@contextlib.contextmanager
def busy():
    """A task runs in this worker: a SIGINT outside its engine interrupts it."""
    global _busy
    _busy = True
    try:
        yield
    finally:
        _busy = False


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
    left = [p for p in children if p.is_alive()]
    for p in left:
        p.terminate()
    end = time.monotonic() + TERMINATE_S
    for p in left:
        p.join(max(0.0, end - time.monotonic()))
        if p.is_alive():
            p.kill()
            p.join(1.0)
