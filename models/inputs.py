"""The input contract of the public model functions: bad input is a ValueError, never anything else.

`checked` wraps a public function of `models/`. Before the call it checks every argument
against what the signature promises (by the parameter's default and name), so wrong types
become a ValueError naming the function and the argument instead of a TypeError,
OverflowError or MemoryError from deep inside numpy:

* a parameter without a default or with a numeric default takes a finite number or an array of
  finite numbers: NaN, ±inf, None, non-numeric strings, dicts, objects and integers beyond the
  float range are refused (numeric strings pass on, as for `float()`); a function whose results
  define ∞ (a rigid spring) names the parameters that take it (`checked(infinite=(...))`);
* a parameter whose default is None also takes None; one whose default is a string takes a
  string; one whose default is a bool takes a bool (or 0/1);
* a parameter annotated `float` takes one number (no array); `int` an integer (seeds);
* counts (`n_points`, `n`, `n_samples`, `degree`, `max_iter`) must be integers within a bound
  (`MAX_COUNT`, or the per-function bound given to `checked`) — `n_points=1e9` is refused
  before anything is allocated;
* parameter-set arguments (`params`, `cyl`, `rig`) must be an instance of the dataclass their
  annotation names (without an annotation the function checks them itself); any other argument
  annotated with a class (a result of another model function, e.g. `BentTip`) an instance of it
  whose numbers are all finite;
  `source` (of the loaders) a bundled name, a path or a dict.

After the call (unless `finite_result=False`, for kernels that guarantee it themselves) every
number of the result must be finite; a non-finite result from finite input means the input
was outside the model's numeric range, and is a ValueError too. Domain checks (negative
lengths, ranges of validity) stay in the functions, next to the equations.

`tests/models/test_public_api.py` checks the contract over every public function of models/.
"""

from __future__ import annotations

import functools
import inspect
import math
import os
import re
from typing import Any

import numpy as np

__all__ = ["MAX_COUNT", "MAX_POINTS", "checked", "count", "finite_result"]

#: largest count accepted by default (samples, iterations)
MAX_COUNT = 10_000_000
#: largest number of output points of one shape
MAX_POINTS = 1_000_000
#: bounds by parameter name
_COUNTS = {"n_points": MAX_POINTS, "n": MAX_COUNT, "n_samples": MAX_POINTS, "degree": 20,
           "max_iter": 1_000_000}
_PARAM_NAMES = ("params", "cyl", "rig")
_FLOAT_MAX_INT = 2**1023

_NUM, _OPT_NUM, _STR, _BOOL, _COUNT, _ANY, _SOURCE, _OPT_STR, _INT, _SCALAR, _OBJ = range(11)
#: an annotation naming one class (optionally `| None`): its instances are passed
_CLASS_ANNOTATION = re.compile(r"([A-Z]\w+)( \| None)?$")


def count(value: Any, name: str, where: str, lo: int = 1, hi: int = MAX_COUNT) -> int:
    """An integer-valued `value` in [lo, hi] (floats such as 10.0 accepted), else ValueError."""
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{where}: {name} must be an integer, got {value!r}")
    if isinstance(value, (int, np.integer)):
        v = int(value)
    elif isinstance(value, (float, np.floating)) and math.isfinite(value) and float(value).is_integer():
        v = int(value)
    else:
        raise ValueError(f"{where}: {name} must be an integer, got {value!r}")
    if not lo <= v <= hi:
        what = "a positive integer" if lo == 1 else f"an integer >= {lo}"
        raise ValueError(f"{where}: {name} must be {what} <= {hi:,}, got {value!r}")
    return v


def _kind(p: inspect.Parameter, counts: dict) -> tuple[int, Any]:
    d = p.default
    if p.name in counts:
        return _COUNT, counts[p.name]
    if p.annotation is p.empty:
        ann = ""
    else:
        ann = p.annotation if isinstance(p.annotation, str) else getattr(p.annotation, "__name__", "")
    if p.name in _PARAM_NAMES:
        cls = ann.split("|")[0].strip()
        return _ANY, (cls, "None" in ann or d is None)
    if p.name == "source":
        return _SOURCE, None
    if (m := _CLASS_ANNOTATION.match(ann)) and m.group(1) != "Any":
        return _OBJ, (m.group(1), bool(m.group(2)) or d is None)
    if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
        return _NUM, None
    if "int" in ann and "float" not in ann:
        return _INT, d is None or "None" in ann
    if ann in ("float", "float | None"):
        return _SCALAR, ann != "float" or d is None
    if "str" in ann or (d is None and not ann):
        return _OPT_STR, d is None or "None" in ann  # strings (or None); unannotated: checked inside
    if d is None or "None" in ann:
        return _OPT_NUM, None
    if isinstance(d, bool):
        return _BOOL, None
    if isinstance(d, str):
        return _STR, None
    return _NUM, None


def _finite(where: str, name: str, v: Any, infinite: bool = False) -> None:
    """NaN (and ±inf unless `infinite`) in a number or an array of numbers is a ValueError."""
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError, OverflowError):
        return  # not numbers: the type check names it
    bad = np.isnan(a) if infinite else ~np.isfinite(a)
    if bad.any():
        raise ValueError(f"{where}: {name} must be {'a number (not NaN)' if infinite else 'finite'}, "
                         f"got {v!r}")


def _numeric(where: str, name: str, v: Any) -> None:
    if isinstance(v, (bool, np.bool_)):
        return
    if isinstance(v, (float, np.floating)):
        return
    if isinstance(v, (int, np.integer)):
        if abs(int(v)) >= _FLOAT_MAX_INT:
            raise ValueError(f"{where}: {name} (an integer of {int(v).bit_length()} bits) is beyond the "
                             "floating-point range")
        return
    if isinstance(v, str):
        try:
            float(v)
        except ValueError:
            raise ValueError(f"{where}: {name} must be a number, got {v!r}") from None
        return
    if v is None:
        raise ValueError(f"{where}: {name} must be a number, got None")
    if isinstance(v, np.ndarray) and v.dtype.kind in "biuf":
        return
    if isinstance(v, (list, tuple, np.ndarray)):
        try:
            np.asarray(v, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"{where}: {name} must be a number or an array of numbers, got {v!r}") from None
        return
    raise ValueError(f"{where}: {name} must be a number, got {type(v).__name__} {v!r}")


def _check(where: str, name: str, kind: int, extra: Any, v: Any, infinite: bool = False) -> Any:
    """Raise ValueError for a bad argument; counts and integers come back as int, else None."""
    if kind == _NUM:
        _numeric(where, name, v)
        _finite(where, name, v, infinite)
    elif kind == _OPT_NUM:
        if v is not None:
            _numeric(where, name, v)
            _finite(where, name, v, infinite)
    elif kind == _OPT_STR:
        pass  # a choice among strings: the function names the allowed values
    elif kind == _INT:
        if not (v is None and extra):
            return count(v, name, where, 0, 2**63 - 1)
    elif kind == _SCALAR:
        if v is None and extra:
            return None
        if isinstance(v, (list, tuple, dict)) or (isinstance(v, np.ndarray) and v.ndim != 0):
            raise ValueError(f"{where}: {name} must be a single number, got {v!r}")
        _numeric(where, name, v)
        _finite(where, name, v, infinite)
    elif kind == _STR:
        if not isinstance(v, str):
            raise ValueError(f"{where}: {name} must be a string, got {v!r}")
    elif kind == _BOOL:
        if not (isinstance(v, (bool, np.bool_)) or (isinstance(v, int) and v in (0, 1))):
            raise ValueError(f"{where}: {name} must be True or False, got {v!r}")
    elif kind == _COUNT:
        return count(v, name, where, 0 if name == "degree" else 1, extra)
    elif kind == _SOURCE:
        if not isinstance(v, (str, os.PathLike, dict)):
            raise ValueError(f"{where}: {name} must be a bundled name, a path or a dict, got {v!r}")
    elif kind in (_ANY, _OBJ) and extra[0] and type(v).__name__ != extra[0] and not (v is None and extra[1]):
        raise ValueError(f"{where}: {name} must be a {extra[0]}{' or None' if extra[1] else ''}, got {v!r}")
    elif kind == _OBJ and not _all_finite(v):
        raise ValueError(f"{where}: {name} must hold finite numbers, got {v!r}")


def _all_finite(x: Any, depth: int = 0) -> bool:
    if isinstance(x, float):  # also numpy float64
        return x - x == 0.0
    t = type(x)
    if t is np.ndarray:
        return x.dtype.kind not in "fc" or bool(np.isfinite(x).all())
    if x is None or t is int or t is bool or t is str or depth > 4:
        return True
    fields = getattr(t, "__dataclass_fields__", None)
    if fields is not None:
        return all(_all_finite(getattr(x, f), depth + 1) for f in fields)
    if isinstance(x, (tuple, list)):
        return all(_all_finite(v, depth + 1) for v in x)
    if isinstance(x, dict):
        return all(_all_finite(v, depth + 1) for v in x.values())
    if isinstance(x, (np.floating, complex, np.complexfloating)):
        return bool(np.isfinite(x))
    if isinstance(x, np.polynomial.Polynomial):
        return bool(np.isfinite(x.coef).all())
    return True


def finite_result(where: str, out: Any) -> Any:
    """`out` if all its numbers are finite, else a ValueError (input beyond the numeric range)."""
    if not _all_finite(out):
        raise ValueError(f"{where}: the result is not finite — the input is outside the model's "
                         "numeric range (check the magnitudes of the arguments)")
    return out


def checked(fn=None, *, finite: bool = True, counts: dict | None = None, infinite: tuple[str, ...] = ()):
    """Decorator: the input contract above for one public model function (`infinite`: the
    parameters that take ±inf, a documented value such as a rigid spring)."""
    if fn is None:
        return functools.partial(checked, finite=finite, counts=counts, infinite=infinite)
    bounds = dict(_COUNTS, **(counts or {}))
    sig = inspect.signature(fn)
    kinds = {p.name: _kind(p, bounds) for p in sig.parameters.values()}
    positional = [p.name for p in sig.parameters.values()
                  if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    var_pos = next((p.name for p in sig.parameters.values() if p.kind == p.VAR_POSITIONAL), None)
    where = f"{fn.__module__.removeprefix('models.')}.{fn.__name__}"
    fast_kinds = (_NUM, _OPT_NUM, _SCALAR)
    ints = (_COUNT, _INT)
    pos_specs = tuple((n, *kinds[n]) for n in positional)
    n_pos = len(pos_specs)
    var_spec = kinds[var_pos] if var_pos else None
    fast = {n for n, (k, _) in kinds.items() if k in fast_kinds}
    first_fast = bool(pos_specs) and pos_specs[0][1] in fast_kinds

    def check_args(args, kw):
        for i, v in enumerate(args):
            if i < n_pos:
                name, k, extra = pos_specs[i]
            elif var_spec is not None:
                name, (k, extra) = f"{var_pos}[{i - n_pos}]", var_spec
            else:
                break  # too many arguments: the call itself raises TypeError
            if type(v) is float and k in fast_kinds and v - v == 0.0:
                continue   # a finite float: nothing to check
            r = _check(where, name, k, extra, v, name.split("[")[0] in infinite)
            if k in ints and r is not None and type(v) is not int:
                args = (*args[:i], r, *args[i + 1:])  # 10.0 → 10 for numpy
        for name, v in kw.items():
            ke = kinds.get(name)
            if ke is not None and not (type(v) is float and name in fast and v - v == 0.0):
                r = _check(where, name, ke[0], ke[1], v, name in infinite)
                if ke[0] in ints and r is not None and type(v) is not int:
                    kw[name] = r
        return args

    @functools.wraps(fn)
    def wrapper(*args, **kw):
        if kw or len(args) != 1 or type(args[0]) is not float or not first_fast or args[0] - args[0] != 0.0:
            args = check_args(args, kw)
        out = fn(*args, **kw)
        return finite_result(where, out) if finite else out

    wrapper.__checked__ = True  # type: ignore[attr-defined]  # tests/models/test_public_api.py
    wrapper.__infinite__ = tuple(infinite)  # type: ignore[attr-defined]
    return wrapper
