"""Typed parameter sets of the three prototypes, loaded from TOML.

`load_params(source, cls)` maps a TOML table onto a (possibly nested) frozen
dataclass with the one converter of the bench (`models.schema.from_dict`). Every
key of the dataclass must be present (unless it has a default), no unknown key is
accepted, numbers must be finite, and every error names the key and the file, e.g.::

    ParamError: models/params/gccr.toml: ei_nm2: must be > 0, got -1.0

`source` is a path, a bare name of a bundled set ("gccr", "notched", "arm"),
or a dict (already parsed). Ranges ride on the field types:
``ei_nm2: Positive``, ``n_joints: Annotated[int, Range(1, 200)]`` (`models.schema`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, TypeVar

from common.errors import ConfigError
from models import schema

PARAMS_DIR = Path(__file__).resolve().parent

T = TypeVar("T")


class ParamError(ConfigError):
    """A parameter file is missing a key, has an unknown key or a bad value (a `ConfigError`, so
    also a ValueError)."""


def resolve_path(source: str | Path) -> Path:
    if not isinstance(source, (str, Path)) or not str(source):
        raise ParamError(f"parameter source must be a bundled name or a path to a .toml file, got {source!r}")
    p = Path(source)
    if p.suffix != ".toml" and not p.is_file():
        p = PARAMS_DIR / f"{source}.toml"
    if not p.is_file():
        bundled = ", ".join(sorted(q.stem for q in PARAMS_DIR.glob("*.toml")))
        raise ParamError(f"{source}: parameter file not found (bundled sets: {bundled})")
    return p


def read_toml(source: str | Path) -> tuple[dict, str]:
    path = resolve_path(source)
    try:
        return schema.load_toml(path, what="parameter file", error=ParamError), str(path)
    except ParamError:
        raise


def load_params(source: str | Path | dict, cls: type[T], *, table: str | None = None) -> T:
    """Load `cls` from a TOML file (or a dict); `table` selects a sub-table."""
    if isinstance(source, dict):
        data, where = source, "<dict>"
    else:
        data, where = read_toml(source)
    if table is not None:
        if table not in data:
            raise ParamError(f"{where}: missing table [{table}]")
        return from_dict(cls, data[table], where, table)
    return from_dict(cls, data, where)


def from_dict(cls: type[T], data: dict, where: str = "<dict>", table: str = "") -> T:
    """Build dataclass `cls` from `data` with the one converter (`models.schema.from_dict`);
    errors are `ParamError` naming `where` (the file), the table and the key."""
    return schema.from_dict(cls, data, where, table, error=ParamError)


def as_dict(params: Any) -> dict:
    """A dataclass parameter set as a plain dict (for logs and reports)."""
    return dataclasses.asdict(params)
