"""`json_safe(obj)`: the one conversion of the bench's values to JSON types.

JSON has no NaN or infinity: `json.dumps` would write the non-standard tokens ``NaN``/``Infinity``
that strict parsers (Foxglove, browsers' ``JSON.parse``, jq) reject. Every value the bench writes as
JSON — log messages and metadata, ``NAME.scores.json``, the catalogue, config copies — goes
through this function, so every file says "not a number" the same way: **null**.

====================================  ==========================================
value                                 becomes
====================================  ==========================================
mapping                               dict (keys ``str(key)``, order kept)
list, tuple, set, frozenset           list (a set in its iteration order)
float NaN, +inf, -inf                 None (JSON null)
numpy array / numpy scalar            list / Python number (then as above)
enum member                           its value
dataclass instance                    dict of its fields (then as above)
object with ``as_dict()``             what it returns (then as above)
``pathlib.Path``                      str
bytes, bytearray                      lowercase hex str
str, int, bool, None, finite float    itself
anything else                         ``default(obj)``; without `default`: TypeError
====================================  ==========================================

It also serves as ``json.dumps(..., default=json_safe)`` (numpy and the other types above are then
converted where `json` meets them).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["json_safe"]


def json_safe(obj: Any, default: Callable[[Any], Any] | None = None) -> Any:
    """A copy of `obj` made of JSON types only (see the module docstring: NaN/inf → None)."""
    if obj is None or isinstance(obj, bool | int | str) and not isinstance(obj, Enum):
        return obj
    if isinstance(obj, float):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v, default) for k, v in obj.items()}
    if isinstance(obj, list | tuple | set | frozenset):
        return [json_safe(v, default) for v in obj]
    if isinstance(obj, np.ndarray | np.generic):
        return json_safe(obj.tolist(), default)
    if isinstance(obj, Enum):
        return json_safe(obj.value, default)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return json_safe({f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}, default)
    as_dict = getattr(obj, "as_dict", None)
    if callable(as_dict):
        return json_safe(as_dict(), default)
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, bytes | bytearray):
        return bytes(obj).hex()
    if default is not None:
        return json_safe(default(obj))
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")
