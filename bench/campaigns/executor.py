"""Run many small tasks on a local process pool or a Dask cluster.

`run_tasks(fn, tasks, on_result=...)`: `fn` is a module-level function taking one plain task (a
log path or a parameter set, as a dict of JSON types) and returning a plain dict (scores, a
catalogue record). Results are handed to `on_result(task, result)` in the order they finish
(`as_completed`), so the caller streams them into the catalogue. A task that raises (or whose
worker dies) is submitted once more; a second failure is handed over as
``{"error": "...", "attempts": 2}`` and the others go on. Nothing but paths and parameters is sent
to the workers and nothing but plain dicts comes back: no log content is ever unpickled.

Where: `dask=ADDRESS` (or $DASK_SCHEDULER_ADDRESS) → a `distributed.Client` on that scheduler
(every worker must see the same paths); else `jobs` worker processes (`jobs <= 1`: in this process).
"""

from __future__ import annotations

import logging
import os
import sys
import traceback
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from common.errors import BenchError, ConfigError, RunAborted

ENV_DASK = "DASK_SCHEDULER_ADDRESS"
ATTEMPTS = 2


def dask_address(arg: str | None) -> str | None:
    """--dask ADDRESS, else $DASK_SCHEDULER_ADDRESS, else None (the local pool)."""
    return arg or os.environ.get(ENV_DASK) or None


def add_executor_args(parser, jobs_default: int = 2) -> None:
    g = parser.add_argument_group("execution")
    if not any(a.dest == "jobs" for a in parser._actions):
        g.add_argument("--jobs", type=int, default=jobs_default,
                       help=f"local worker processes (default {jobs_default}; 1: in this process)")
    g.add_argument("--dask", metavar="ADDRESS",
                   help="run the tasks on the Dask scheduler at ADDRESS (e.g. tcp://host:8786; default "
                        f"${ENV_DASK}); workers must see the same log/output paths")


def call(fn: Callable[[dict], dict], task: dict) -> dict:
    """fn(task) with every exception turned into {"__error__": text} (so that nothing a worker
    raises has to be unpickled, and a bench error keeps its message). A worker the interrupt reached
    starts no task; a run ended by a signal in this process ends the command (its RunAborted)."""
    from bench.campaigns.interrupt import busy, interrupted

    if interrupted():
        return {"__error__": "not started: interrupted"}
    try:
        with busy():
            out = fn(task)
    except RunAborted:
        raise
    except BenchError as exc:   # its message says what, where and how to fix it
        return {"__error__": str(exc)}
    except Exception as exc:  # a bug in one task must not stop the others
        return {"__error__": internal_error(exc)}
    if not isinstance(out, dict):
        return {"__error__": f"task returned {type(out).__name__}, not a dict"}
    return out


def internal_error(exc: BaseException) -> str:
    """A bug's one-line report: what failed and where in the code (for the bug report)."""
    where = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
    at = f" at {where.filename}:{where.lineno}" if where else ""
    return f"internal error (a bug; please report it): {exc or type(exc).__name__} ({type(exc).__name__}{at})"


def run_tasks(fn: Callable[[dict], dict], tasks: list[dict], *, on_result: Callable[[dict, dict], None],
              jobs: int = 2, dask: str | None = None, progress: bool = True, desc: str = "tasks",
              client=None, inline: bool | None = None) -> dict:
    """Run every task; see the module docstring. Returns {"ok": n, "failed": n, "where": text}.
    `inline`: run in this process (default: when jobs <= 1); `client`: an existing dask Client."""
    from tqdm import tqdm

    bar = tqdm(total=len(tasks), desc=desc, unit="task", disable=not progress, file=sys.stderr)
    counts = {"ok": 0, "failed": 0}

    def done(task, res, attempt, resubmit) -> None:
        err = res.get("__error__") if isinstance(res, dict) else "no result"
        if err is not None and attempt < ATTEMPTS:
            resubmit(task, attempt + 1)
            return
        if err is not None:
            counts["failed"] += 1
            on_result(task, {"error": err, "attempts": attempt})
        else:
            counts["ok"] += 1
            on_result(task, res)
        bar.update(1)
        bar.set_postfix(failed=counts["failed"], refresh=False)

    try:
        if not tasks:
            where = "nothing to do"
        elif client is not None or dask:
            where = _run_dask(fn, tasks, done, dask, client)
        elif (jobs <= 1) if inline is None else inline:
            where = "this process"
            for t in tasks:
                attempt = 1
                while True:
                    res = call(fn, t)
                    if "__error__" not in res or attempt >= ATTEMPTS:
                        break
                    attempt += 1
                done(t, res, attempt, lambda *_: None)
        else:
            where = f"{jobs} local process{'es' if jobs > 1 else ''}"
            _run_local(fn, tasks, done, jobs)
    finally:
        bar.close()
    return {**counts, "where": where}


def noop(task: dict) -> dict:
    """An empty task (benchmarks/campaign.py: the executors' own overhead per task)."""
    return dict(task)


def _run_local(fn, tasks, done, jobs: int) -> None:
    from bench.campaigns.interrupt import stop_workers, worker_init

    pool = ProcessPoolExecutor(max_workers=jobs, initializer=worker_init)
    pending: dict = {}

    def submit(task, attempt):
        pending[pool.submit(call, fn, task)] = (task, attempt)

    try:
        for t in tasks:
            submit(t, 1)
        while pending:
            finished, _ = wait(list(pending), return_when=FIRST_COMPLETED)
            for fut in finished:
                if fut not in pending:
                    continue
                task, attempt = pending.pop(fut)
                try:
                    res = fut.result()
                except Exception as exc:  # the worker process died (BrokenProcessPool...)
                    res = {"__error__": f"worker failed: {type(exc).__name__}: {exc}"}
                    if "Broken" in type(exc).__name__:   # a dead pool takes every pending task with it
                        pool.shutdown(wait=False, cancel_futures=True)
                        pool = ProcessPoolExecutor(max_workers=jobs, initializer=worker_init)
                        lost = list(pending.values())
                        pending.clear()
                        for t2, a2 in lost:
                            submit(t2, a2)
                done(task, res, attempt, submit)
    except BaseException:   # Ctrl-C: what finished is kept by the caller; the running tasks are ended
        stop_workers(pool)   # (bounded: their runs abort and close their logs before the caller reads them)
        raise
    pool.shutdown(wait=True)


class SchedulerLost(BenchError):
    """The Dask scheduler went away in the middle of the tasks (exit 1: the campaign did not finish;
    what finished is kept, the same command resumes)."""

    exit_code = 1


class _Quiet(logging.Filter):
    """Drops distributed's records below CRITICAL while the bench's own messages say what matters."""

    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno >= logging.CRITICAL or not record.name.startswith("distributed")


def _scheduler_gone(client) -> bool:
    """The client lost its scheduler (it is reconnecting, or closed)."""
    return getattr(client, "status", "running") not in ("running", "newly-created")


def _run_dask(fn, tasks, done, address, client) -> str:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ConfigError("--dask needs the `distributed` package "
                          "(pip install 'dask[distributed]')") from None
    own = client is None
    if own:
        from bench.campaigns.dask_probe import probe

        probe(address)   # a Dask scheduler, or a clear error saying what answered there (bounded time)
        try:
            client = Client(address, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f"--dask {address}: cannot reach the Dask scheduler ({exc}); start one with "
                              "`dask scheduler` and workers with `dask worker ADDRESS`") from None
    where = f"Dask at {client.scheduler.address}"
    quiet = _Quiet()   # distributed's reconnect tracebacks: the bench says what happened in one line
    logging.getLogger().addFilter(quiet)
    for name in [n for n in logging.root.manager.loggerDict if n.startswith("distributed")] + ["distributed"]:
        logging.getLogger(name).addFilter(quiet)
    futs = {}
    ac = as_completed()

    def submit(task, attempt):
        f = client.submit(call, fn, task, pure=False, retries=0)
        futs[f.key] = (task, attempt)
        ac.add(f)

    finished = 0
    try:
        for t in tasks:
            submit(t, 1)
        for fut in ac:
            task, attempt = futs.pop(fut.key)
            try:
                res = fut.result()
            except Exception as exc:   # KilledWorker, a lost connection...
                if _scheduler_gone(client):
                    raise SchedulerLost(
                        f"the Dask scheduler at {where.removeprefix('Dask at ')} went away after "
                        f"{finished} of {len(tasks)} task(s); what finished is kept: run the same command "
                        "again to resume") from None
                res = {"__error__": f"the Dask task failed on its worker: {exc or type(exc).__name__}"}
            fut.release()
            finished += 1
            done(task, res, attempt, submit)
    except SchedulerLost:
        raise                          # nothing left to cancel: the client dropped every future
    except BaseException:
        for f in list(ac.futures):
            f.cancel()
        raise
    finally:
        if own:
            client.close(timeout=2 if _scheduler_gone(client) else None)   # no waiting on a dead scheduler
        for name in [n for n in logging.root.manager.loggerDict if n.startswith("distributed")]:
            logging.getLogger(name).removeFilter(quiet)
        logging.getLogger().removeFilter(quiet)
    return where
