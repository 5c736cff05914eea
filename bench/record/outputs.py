"""Where commands write: output locations checked before the work, files replaced atomically.

* `check_output_dir(path, what)` / `check_output_file(path, what)` — before any work starts:
  the location must be (or can be made) a writable directory / a writable file path; a
  regular file where a directory is wanted, a path inside a file, a read-only mount or a
  missing permission is a one-line `OutputError` (exit 2).
* `atomic_write(path)` — a context manager yielding a temporary path beside `path`; on
  success it is renamed over `path` (`os.replace`, atomic on one filesystem), on any
  failure it is removed: a good file is never replaced by a partial or empty one.
* `run_dir(out, name, force)` — the output directory of `bench run NAME`: `--out DIR` as
  given (refused when DIR already holds that run, unless --force), or a new time-stamped
  directory under `logs/`; with --force the new run is recorded in a staging directory and
  `promote`d over the old files only when it completes.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from models.errors import BenchError


class OutputError(BenchError):
    """An output location that cannot be written, or that would overwrite a finished run."""

    exit_code = 2


def _why(exc: OSError) -> str:
    return {errno.EROFS: "read-only file system", errno.EACCES: "permission denied",
            errno.EPERM: "permission denied", errno.ENOTDIR: "a path component is a file",
            errno.ENOSPC: "no space left on the device"}.get(exc.errno or 0, exc.strerror or str(exc))


def check_output_dir(path, what: str = "output directory", *, create: bool = True) -> Path:
    """`path` as a writable directory; OutputError if it cannot be one. `create`: make it now
    (else only check that it could be made: nothing is left behind when the work then fails)."""
    p = Path(path)
    existing = next((q for q in [p, *p.parents] if q.exists()), Path("."))
    if not existing.is_dir():
        where = "is a file" if existing == p else f"is inside the file {existing}"
        raise OutputError(f"{what} {p} {where}; give a directory path")
    if existing != p:
        if not create:
            if not os.access(existing, os.W_OK | os.X_OK):
                raise OutputError(f"cannot create the {what} {p}: {existing} is not writable")
            return p
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot create the {what} {p}: {_why(exc)}") from exc
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-check-", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"cannot write into the {what} {p}: {_why(exc)}") from exc
    return p


def check_output_file(path, what: str = "output file") -> Path:
    """`path` as a file that can be written (its directory is checked/created); OutputError if not."""
    p = Path(path)
    if p.is_dir():
        raise OutputError(f"{what} {p} is a directory; give a file path")
    check_output_dir(p.parent, f"directory of the {what}", create=False)
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputError(f"cannot write the {what} {p}: permission denied")
    return p


def temp_path(path) -> Path:
    """A fresh temporary name beside `path` (same directory, so a rename is atomic), ending in the
    same suffix (writers that choose the format by suffix, e.g. python-can's, still work)."""
    p = Path(path)
    return p.with_name(f".{p.stem}.{os.getpid()}-{time.monotonic_ns() % 10**9}.tmp{p.suffix}")


@contextlib.contextmanager
def atomic_write(path) -> Iterator[Path]:
    """Yield a temporary path; rename it over `path` when the block succeeds, delete it otherwise."""
    p = Path(path)
    tmp = temp_path(p)
    try:
        yield tmp
        if not tmp.exists():
            raise OutputError(f"internal: nothing was written for {p}")
        os.replace(tmp, p)
    except OSError as exc:
        raise OutputError(f"cannot write {p}: {_why(exc)}") from exc
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def write_text_atomic(path, text: str) -> Path:
    with atomic_write(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def run_files(directory, name: str) -> list[Path]:
    """The files of run NAME in DIR (the contract names DIR/NAME.mcap, DIR/NAME.scores.json, ...)."""
    d = Path(directory)
    if not d.is_dir():
        return []
    return sorted(p for p in d.iterdir() if p.name.startswith(f"{name}.") and not p.name.endswith(".tmp"))


def run_dir(out, name: str, *, force: bool = False, root="logs") -> tuple[Path, bool]:
    """(output directory, replacing) of one `bench run NAME`, checked before anything moves and not
    created yet; `replacing`: DIR holds that run already and --force was given."""
    if out is None:
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        base = Path(root) / f"{stamp}-{name}"
        d, k = base, 1
        while d.exists():
            k += 1
            d = base.with_name(f"{base.name}-{k}")
        return check_output_dir(d, "run directory", create=False), False
    d = Path(out)
    held = [p for p in run_files(d, name) if p.suffix in (".mcap", ".json")]
    if held and not force:
        raise OutputError(f"{d} already holds run {name!r} ({', '.join(p.name for p in held[:3])}); "
                          f"use --force to replace it (the old files are replaced only when the new run "
                          f"completes), or choose another --out DIR")
    return check_output_dir(d, "--out directory", create=False), bool(held)


def promote(staging: Path, directory: Path) -> list[Path]:
    """Move every file of a finished run from `staging` into `directory` (each rename atomic), then
    remove `staging`."""
    moved = []
    for p in sorted(staging.iterdir()):
        target = directory / p.name
        os.replace(p, target)
        moved.append(target)
    staging.rmdir()
    return moved
