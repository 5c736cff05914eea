"""Files replaced whole or not at all.

`atomic_write(path)` yields a temporary path beside `path` (same directory, so the rename is atomic
on one filesystem, and the same suffix, so writers that pick the format from it — matplotlib,
python-can, OpenCV's FileStorage — still work). When the block succeeds the temporary file is
renamed over `path` (`os.replace`); on any failure it is removed: a reader sees the old file or the
new one, never a partial or empty one. An `OSError` becomes an `OutputError` naming the file and why.
"""

from __future__ import annotations

import contextlib
import errno
import os
import time
from collections.abc import Iterator
from pathlib import Path

from common.errors import OutputError

__all__ = ["atomic_write", "os_reason", "temp_path", "write_bytes_atomic", "write_text_atomic"]


def os_reason(exc: OSError) -> str:
    """A short reason for an OSError ("read-only file system", "permission denied", ...)."""
    return {errno.EROFS: "read-only file system", errno.EACCES: "permission denied",
            errno.EPERM: "permission denied", errno.ENOTDIR: "a path component is a file",
            errno.ENOSPC: "no space left on the device"}.get(exc.errno or 0, exc.strerror or str(exc))


def temp_path(path: str | os.PathLike) -> Path:
    """A fresh temporary name beside `path`, ending in the same suffix (hidden, ``*.tmp<suffix>``)."""
    p = Path(path)
    return p.with_name(f".{p.stem}.{os.getpid()}-{time.monotonic_ns() % 10**9}.tmp{p.suffix}")


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path; rename it over `path` when the block succeeds, delete it otherwise."""
    p = Path(path)
    tmp = temp_path(p)
    try:
        yield tmp
        if not tmp.exists():
            raise OutputError(f"internal: nothing was written for {p}")
        os.replace(tmp, p)
    except OSError as exc:
        raise OutputError(f"cannot write {p}: {os_reason(exc)}") from exc
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Write `text` (UTF-8, newlines as given) to `path` atomically; returns the path."""
    with atomic_write(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as f:
        f.write(text)
    return Path(path)


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write `data` to `path` atomically; returns the path."""
    with atomic_write(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)
