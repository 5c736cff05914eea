"""Where commands write: output locations checked before the work, files replaced atomically.

* `check_output_dir(path, what)` / `check_output_file(path, what, force=)` — before any work starts:
  the location must be (or can be made) a writable directory / a writable file path; a
  regular file where a directory is wanted, a path inside a file, /proc or /sys, a read-only mount
  or a missing permission is a one-line `OutputError` (exit 2); an existing file is refused unless
  --force (`refuse_existing`: the one overwrite rule of every writer).
* files are replaced atomically by `common.files.atomic_write` / `write_text_atomic`;
* `run_dir(out, name, force)` — the output directory of `bench run NAME`: `--out DIR` as
  given (refused when DIR already holds that run completed, unless --force; an unfinished one is
  `set_aside`), or a new time-stamped directory under `logs/`; with --force the new run is recorded
  in a staging directory and `promote`d over the old files only when it completes.
* `staging_dir(target)` / `replace_dir(staging, target)` — the same for the files of a whole
  directory (`bench demo --out DIR --force`).
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

from common.errors import OutputError
from common.files import atomic_write, os_reason, temp_path, write_bytes_atomic, write_text_atomic

__all__ = ["OutputError", "add_force_arg", "atomic_write", "check_output_dir", "check_output_file",
           "held_run", "log_outcome", "promote", "refuse_existing", "replace_dir", "run_dir", "run_files",
           "set_aside", "set_aside_run", "staging_dir", "temp_path", "write_bytes_atomic",
           "write_text_atomic"]


def check_output_dir(path, what: str = "output directory", *, create: bool = True) -> Path:
    """`path` as a writable directory; OutputError if it cannot be one. `create`: make it now
    (else only check that it could be made: nothing is left behind when the work then fails)."""
    p = Path(path)
    if _special(p):
        raise OutputError(f"{what} {p} is on a kernel file system (/proc, /sys), not a place for files; "
                          "give another directory")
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


def check_output_file(path, what: str = "output file", *, force: bool = False) -> Path:
    """`path` as a file that can be written (its directory is checked, not created); OutputError if
    not. An existing file is refused unless `force` (the one overwrite rule: `refuse_existing`)."""
    p = Path(path)
    if p.is_dir():
        raise OutputError(f"{what} {p} is a directory; give a file path")
    if _special(p):
        raise OutputError(f"{what} {p} is not a regular file (a device, a pipe, a kernel file); give a "
                          "file path")
    check_output_dir(p.parent, f"directory of the {what}", create=False)
    refuse_existing([p], what, force=force)
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputError(f"cannot write the {what} {p}: permission denied")
    return p


def refuse_existing(paths, what: str, *, force: bool) -> None:
    """The overwrite rule of every command that writes where the user says: an output that exists is
    refused (exit 2) unless --force; with --force it is replaced (atomically, once the new one is
    complete)."""
    held = [Path(p) for p in paths if Path(p).exists()]
    if held and not force:
        names = ", ".join(str(p) for p in held[:3]) + (", ..." if len(held) > 3 else "")
        raise OutputError(f"{what} {names} exists; add --force to replace it, or choose another name")


def add_force_arg(parser, help: str = "replace an existing output (once the new one is complete)") -> None:
    """--force on a command that writes files (see `refuse_existing`)."""
    parser.add_argument("--force", action="store_true", help=help)


#: file systems whose files are the kernel's, not the user's: never an output
_KERNEL_FS = (Path("/proc"), Path("/sys"))


def _special(p: Path) -> bool:
    """A path in /proc or /sys, or an existing file that is not a regular file (a device, a pipe)."""
    try:
        a = p.absolute()
        if any(a == k or k in a.parents for k in _KERNEL_FS):
            return True
        return p.exists() and not p.is_file() and not p.is_dir()
    except OSError:
        return False






def run_files(directory, name: str) -> list[Path]:
    """The files of run NAME in DIR (the contract names DIR/NAME.mcap, DIR/NAME.scores.json, ...)."""
    d = Path(directory)
    if not d.is_dir():
        return []
    return sorted(p for p in d.iterdir() if p.name.startswith(f"{name}.") and not p.name.endswith(".tmp"))


def held_run(directory, name: str) -> list[Path]:
    """The files of a finished-or-not run NAME that DIR holds: NAME.mcap, NAME.scores.json, ..."""
    return [p for p in run_files(directory, name) if p.suffix in (".mcap", ".json") and p.is_file()]


def log_outcome(path):
    """The outcome (bench.record.outcome.Outcome) of the run recorded at `path`; None when that cannot
    be told (not an MCAP file, not a run's log, its events damaged)."""
    from bench.record.outcome import UNKNOWN, run_outcome
    from bench.record.reader import open_log
    from common.errors import BenchError

    try:
        with open_log(path) as log:
            found = run_outcome(log)
    except (BenchError, OSError, ValueError):
        return None
    return None if found is None or found.word == UNKNOWN else found


def set_aside(files: list[Path], directory: Path, name: str, word: str) -> Path:
    """Move the files of an unfinished run NAME out of the way of a new one, into
    DIR/NAME-<outcome>-<UTC time>/ (kept: a log is never deleted to make room)."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    base = directory / f"{name}-{word.replace(' ', '-')}-{stamp}"
    d, k = base, 1
    while d.exists():
        k += 1
        d = base.with_name(f"{base.name}-{k}")
    d.mkdir(parents=True)
    for p in files:
        os.replace(p, d / p.name)
    return d


def set_aside_run(staging: Path, directory: Path, name: str) -> Path:
    """An unfinished run's staging directory (an interrupted --force rerun), kept in
    DIR/NAME-<outcome>-<time>/."""
    log = staging / f"{name}.mcap"
    outcome = log_outcome(log) if log.is_file() else None
    kept = set_aside(sorted(p for p in staging.iterdir()), directory, name,
                     outcome.word if outcome is not None else "unfinished")
    staging.rmdir()
    return kept


def run_dir(out, name: str, *, force: bool = False, root="logs") -> tuple[Path, bool, list]:
    """(output directory, replacing, set aside) of one `bench run NAME`, checked before anything moves
    and not created yet. `replacing`: DIR holds a completed run NAME and --force was given (refused
    without). A run in DIR that did not complete (aborted, safety stop, failed to start) never blocks:
    its files are moved into DIR/NAME-<outcome>-<time>/ (`set aside`: [(log, new directory)])."""
    if out is None:
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        base = Path(root) / f"{stamp}-{name}"
        d, k = base, 1
        while d.exists():
            k += 1
            d = base.with_name(f"{base.name}-{k}")
        return check_output_dir(d, "run directory", create=False), False, []
    d = Path(out)
    check_output_dir(d, "--out directory", create=False)
    held = held_run(d, name)
    moved: list = []
    log = d / f"{name}.mcap"
    if held and log.is_file():
        outcome = log_outcome(log)
        if outcome is not None and not outcome.complete:   # a run known to have ended early
            check_output_dir(d, "--out directory")    # writable: the old files can be moved
            moved.append((log, set_aside(held, d, name, outcome.word), outcome))
            held = []
    if held and not force:
        raise OutputError(f"{d} already holds run {name!r} ({', '.join(p.name for p in held[:3])}); "
                          f"use --force to replace it (the old files are replaced only when the new run "
                          f"completes), or choose another --out DIR")
    return d, bool(held), moved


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


def staging_dir(target: Path) -> Path:
    """A fresh sibling directory of `target` to build its replacement in (same file system: the swap
    is two renames)."""
    base = target.parent / f".{target.name}.incomplete"
    d, k = base, 1
    while d.exists():
        k += 1
        d = base.with_name(f"{base.name}-{k}")
    return d


def replace_dir(staging: Path, target: Path) -> list[Path]:
    """Move every entry of the finished `staging` into `target`, each in place of the entry of the
    same name (files and whole subdirectories; what else `target` holds stays), then remove
    `staging`. Returns the entries replaced."""
    import shutil

    trash = target / f".replaced-{os.getpid()}"
    replaced = []
    try:
        for p in sorted(staging.iterdir()):
            dest = target / p.name
            if dest.exists():
                trash.mkdir(exist_ok=True)
                os.replace(dest, trash / p.name)
                replaced.append(dest)
            os.replace(p, dest)
        staging.rmdir()
    except OSError as exc:
        raise OutputError(f"cannot put the new files into {target}: {os_reason(exc)}; what was not moved "
                          f"is in {staging}") from exc
    finally:
        shutil.rmtree(trash, ignore_errors=True)
    return replaced
