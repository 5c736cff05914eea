"""The `bench` command line.

Subcommands live in `bench/commands/*.py`, one module each, discovered here.
Expected errors (`BenchError`) print a clear message and exit with their code
(bench/exit_codes.py, the one table of every command's codes); they never show a traceback. A bug
prints its traceback and exits 70. Signals: Ctrl-C (SIGINT) outside a run exits 130; SIGTERM
exits 143 after the commands' own clean-up (a run stops its actuators, confirms the stop and closes
its log: bench/running/engine.py); during a run the engine handles both (see README, "Pause and
abort"). A second SIGTERM during that clean-up is ignored (bench/termination.py): the exit is 143,
never death by the signal.
"""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import signal
import sys
import threading

from bench import __version__, termination
from common.errors import BenchError

#: One BLAS/OpenMP thread per process: the bench's arrays are small, and its parallel work (demo,
#: replay, fit, sweep: a process per core) would otherwise oversubscribe the cores (1 → 2 workers
#: scaled ×0.98 instead of ×1.76, benchmarks/campaign.py). Set before numpy loads; a user's value stays.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bench",
        description="continuum-bench: drive, measure, record and score continuum-robot experiments.",
    )
    parser.add_argument("--version", action="version", version=f"continuum-bench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    import bench.commands as pkg

    for info in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"bench.commands.{info.name}")
        module.register(sub)
    from bench.exit_codes import COMMANDS, epilog

    for name, p in sub.choices.items():   # every command's exit codes, from the one table
        if name in COMMANDS:
            p.epilog = epilog(name)
    return parser


class Terminated(BaseException):
    """SIGTERM outside a run: unwinds like KeyboardInterrupt (finally blocks close devices and logs)."""


def _on_sigterm(signum, frame) -> None:
    if termination.request():   # the first one: unwind; later ones: the clean-up goes on
        raise Terminated()


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0 if args.command is None else 2
    old = None
    termination.reset()
    if threading.current_thread() is threading.main_thread():
        old = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        if hasattr(args, "catalog"):   # --catalog, $BENCH_CATALOG, the station's, the user's
            from bench.campaigns.catalog import resolve_catalog_arg

            resolve_catalog_arg(args)
        return int(args.func(args) or 0)
    except BenchError as exc:
        msg = str(exc)
        for prefix in (f"bench {args.command}: ", f"{args.command}: "):  # said once, not twice
            msg = msg.removeprefix(prefix)
        print(f"bench {args.command}: error: {msg}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"bench {args.command}: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print(f"bench {args.command}: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except BrokenPipeError:  # e.g. `bench devices | head`: the reader went away
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except Exception:  # a bug: its traceback for the report, and a code of its own (not 1)
        import traceback

        from bench.exit_codes import INTERNAL

        traceback.print_exc()
        print(f"bench {args.command}: internal error (a bug): please report it with the traceback above",
              file=sys.stderr)
        return INTERNAL
    finally:
        if old is not None:
            # terminating: the interpreter's exit must not die by a late SIGTERM (status -15, not 143)
            signal.signal(signal.SIGTERM, signal.SIG_IGN if termination.requested() else old)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
