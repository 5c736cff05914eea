"""Where commands write: output locations checked before the work, files replaced atomically.

* `check_output_dir(path, what)` / `check_output_file(path, what)` — before any work starts:
  the location must be (or can be made) a writable directory / a writable file path; a
  regular file where a directory is wanted, a path inside a file, a read-only mount or a
  missing permission is a one-line `OutputError` (exit 2).
* files are replaced atomically by `common.files.atomic_write` / `write_text_atomic`;
* `run_dir(out, name, force)` — the output directory of `bench run NAME`: `--out DIR` as
  given (refused when DIR already holds that run, unless --force), or a new time-stamped
  directory under `logs/`; with --force the new run is recorded in a staging directory and
  `promote`d over the old files only when it completes.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

from common.errors import OutputError
from common.files import os_reason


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
            raise OutputError(f"cannot create the {what} {p}: {os_reason(exc)}") from exc
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-check-", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputError(f"cannot write into the {what} {p}: {os_reason(exc)}") from exc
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
