"""Run identity: who ran what, where, with which software.

Every run's log carries an ``identity`` metadata record::

    {"uid": uuid4, "start_utc", "operator", "specimen", "station", "tags": {k: v},
     "git_commit", "git_dirty", "versions": {package: version}, "seed", "sim",
     "source": "run" | "demo" | "sweep", "sweep": {...} (sweep runs only)}

and, written when the recorder closes, a ``run_end`` record ``{"uid", "end_utc"}``
(a truncated log has none: the run never closed). Nothing of it enters the
analysis, so the uid and the times never change a score.
"""

from __future__ import annotations

import datetime as _dt
import getpass
import importlib.metadata
import os
import platform
import subprocess
import uuid
from pathlib import Path
from typing import Any

from common.errors import ConfigError

#: the distributions whose versions can change a score (the recording, decoding, vision and numerics)
SCORE_PACKAGES = ("numpy", "scipy", "opencv-python", "opencv-python-headless", "opencv-contrib-python",
                  "cantools", "python-can", "mcap", "mcap-protobuf-support", "canopen", "pymavlink",
                  "protobuf", "foxglove-sdk", "continuum-bench")

_versions: dict[str, str] | None = None


def now_utc() -> str:
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


_software: dict | None = None


def software_info() -> dict:
    """bench version, git commit (None outside a checkout), python and library versions."""
    global _software
    if _software is None:
        import can
        import mcap

        import bench

        info = {"bench_version": bench.__version__, "git_commit": None, "git_dirty": None,
                "python": platform.python_version(), "python_can": can.__version__,
                "mcap": getattr(mcap, "__version__", None), "platform": platform.platform()}
        root = Path(bench.__file__).resolve().parent.parent
        try:
            out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                                 text=True, timeout=5)
            if out.returncode == 0:
                info["git_commit"] = out.stdout.strip()
                st = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                    capture_output=True, text=True, timeout=5)
                info["git_dirty"] = bool(st.stdout.strip()) if st.returncode == 0 else None
        except (OSError, subprocess.SubprocessError):
            pass
        _software = info
    return dict(_software)


def versions() -> dict[str, str]:
    """Installed versions of SCORE_PACKAGES (absent ones left out; cv2.__version__ when OpenCV
    came from elsewhere)."""
    global _versions
    if _versions is None:
        out: dict[str, str] = {}
        for name in SCORE_PACKAGES:
            try:
                out[name] = importlib.metadata.version(name)
            except importlib.metadata.PackageNotFoundError:
                continue
        if not any(k.startswith("opencv") for k in out):
            try:
                import cv2

                out["opencv"] = cv2.__version__
            except ImportError:
                pass
        _versions = out
    return dict(_versions)


def default_operator() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):  # no login name (e.g. a container without passwd entry)
        return os.environ.get("USER", "unknown")


def parse_tags(items) -> dict[str, str]:
    """`--tag key=value` items → {key: value}; a malformed item is a ConfigError."""
    tags: dict[str, str] = {}
    for it in items or []:
        key, sep, value = str(it).partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--tag {it!r}: expected KEY=VALUE (e.g. --tag batch=2026-12)")
        tags[key] = value.strip()
    return tags


def new_identity(base: dict | None = None, *, station: str | None, seed: int | None, sim: bool) -> dict:
    """The identity record of a run about to start: `base` (operator, specimen, tags, uid, source,
    sweep — from the CLI or a sweep) completed with a fresh uid, the start time, station, software."""
    base = dict(base or {})
    sw = software_info()
    ident: dict[str, Any] = {
        "uid": base.pop("uid", None) or str(uuid.uuid4()),
        "start_utc": now_utc(),
        "operator": base.pop("operator", None) or default_operator(),
        "specimen": base.pop("specimen", None),
        "station": station,
        "tags": dict(base.pop("tags", None) or {}),
        "git_commit": sw.get("git_commit"),
        "git_dirty": sw.get("git_dirty"),
        "versions": {"python": sw.get("python"), **versions()},
        "seed": seed if sim else None,
        "sim": bool(sim),
        "source": base.pop("source", None) or "run",
    }
    ident.update(base)   # e.g. "sweep": {name, point, key}
    return ident


def add_identity_args(parser) -> None:
    """--operator, --specimen, --tag on a run-like command."""
    g = parser.add_argument_group("run identity (recorded in the log and the catalogue)")
    g.add_argument("--operator", metavar="NAME", help="who runs it (default: the login name)")
    g.add_argument("--specimen", metavar="ID", help="specimen / prototype id")
    g.add_argument("--tag", action="append", default=[], metavar="KEY=VALUE",
                   help="free tag (repeatable), e.g. --tag batch=7")


def identity_from_args(args, source: str = "run") -> dict:
    return {"operator": getattr(args, "operator", None), "specimen": getattr(args, "specimen", None),
            "tags": parse_tags(getattr(args, "tag", None)), "source": source}


def identity_of(metadata: dict) -> dict:
    """A log's identity (+ end_utc from its run_end record); {} for logs older than identities."""
    ident = metadata.get("identity")
    if not isinstance(ident, dict):
        return {}
    end = metadata.get("run_end")
    out = dict(ident)
    closed = isinstance(end, dict) and end.get("uid") == ident.get("uid")
    out["end_utc"] = end.get("end_utc") if closed and isinstance(end, dict) else None
    return out


def identity_lines(metadata: dict) -> list[str]:
    """`bench info`'s identity block (empty for a log without one)."""
    ident = identity_of(metadata)
    if not ident:
        return []
    tags = ", ".join(f"{k}={v}" for k, v in ident.get("tags", {}).items()) or "—"
    vers = ", ".join(f"{k} {v}" for k, v in ident.get("versions", {}).items())
    commit = ident.get("git_commit") or "—"
    sim = f"simulated, seed {ident.get('seed')}" if ident.get("sim") else "hardware"
    if ident.get("git_dirty"):
        commit += " (uncommitted changes)"
    lines = ["identity:",
             f"  uid:        {ident.get('uid')}",
             f"  time:       {ident.get('start_utc')} .. {ident.get('end_utc') or 'not closed'}",
             f"  operator:   {ident.get('operator')}",
             f"  specimen:   {ident.get('specimen') or '—'}",
             f"  station:    {ident.get('station')}",
             f"  sim / seed: {sim}",
             f"  tags:       {tags}",
             f"  source:     {ident.get('source')}"
             + (f" ({ident['sweep'].get('name')}, point {ident['sweep'].get('index')})"
                if isinstance(ident.get("sweep"), dict) else ""),
             f"  git commit: {commit}",
             f"  versions:   {vers}"]
    return lines
