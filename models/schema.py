"""The one converter from TOML tables to annotated, frozen dataclasses.

Every table the bench reads — the bench config (`drivers.config`), the ``[sim]`` options and the
plant truths (`drivers.sim`), the experiment parameters (`bench.experiments`), the model
parameter sets (`models.params`) — is a dataclass built by `from_dict`::

    cfg = from_dict(ActuatorConfig, table, "bench.toml", "actuators.rod_1", given={"name": "rod_1"})

Types it reads: ``bool``, ``int``, ``float``, ``str``, ``Literal[...]``, ``tuple[T, ...]`` and
``tuple[T1, T2]``, ``list[T]``, ``dict[str, T]``, nested dataclasses, ``X | None``, unions (the
first member the value's type fits), ``Path`` (from a string) and ``Any`` (as is). Constraints
ride on the type with ``typing.Annotated``: `Range` (numbers), `Text` (strings; every string has
one, by default a single printable line), `Length` (lists) and `Check` (any test). A dataclass
checks across its fields in ``__post_init__`` and raises `Invalid(key, message)`.

Every problem is one error naming the source, the table and the key — and, for an unknown key,
the keys the table does take::

    bench.toml: [actuators.rod_1] max_speed_mm_s: must be in (0, 300] mm/s, got 500 (...)
    bench.toml: [buses.can0] unknown key 'bitrat' (did you mean 'bitrate'?); valid keys: ...

Numbers are finite unless their `Range` says ``finite=False`` (then ``inf`` is allowed, NaN never);
booleans are never numbers. `load_toml` / `loads_toml` read TOML with the same kind of errors
(also for input nested too deep for the parser).
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import tomllib
import types
import typing
import unicodedata
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, TypeVar

from common.errors import ConfigError

__all__ = ["Check", "Invalid", "Length", "NAME", "OneOf", "NON_NEGATIVE", "POSITIVE", "Name", "NonNegative",
           "Positive", "Range", "Text", "check", "describe", "did_you_mean", "field_names",
           "from_dict", "load_toml", "loads_toml", "replace", "unknown_keys_message"]

T = TypeVar("T")


# --------------------------------------------------------------------------- constraints
@dataclass(frozen=True)
class Range:
    """The allowed interval of a number: ``[lo, hi]`` (``lo_open`` / ``hi_open`` exclude the ends;
    None: unbounded), `unit` and `why` (where the bound comes from) for the message. ``finite``:
    whether ±inf is refused (NaN always is); ``magnitude``: the interval bounds |v|."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""
    why: str = ""
    finite: bool = True
    #: the bounds hold for the magnitude |v| (a gain of either sign)
    magnitude: bool = False

    def text(self) -> str:
        u = f" {self.unit}" if self.unit else ""
        if self.lo is not None and self.hi is not None:
            return (f"{'of magnitude in ' if self.magnitude else 'in '}{'(' if self.lo_open else '['}"
                    f"{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}{u}")
        if self.lo is not None:
            return f"{'>' if self.lo_open else '>='} {self.lo:g}{u}"
        if self.hi is not None:
            return f"{'<' if self.hi_open else '<='} {self.hi:g}{u}"
        return "a number"

    def contains(self, v: float) -> bool:
        if math.isnan(v) or (self.finite and math.isinf(v)):
            return False
        if self.magnitude:
            v = abs(v)
        if self.lo is not None and (v <= self.lo if self.lo_open else v < self.lo):
            return False
        return not (self.hi is not None and (v >= self.hi if self.hi_open else v > self.hi))

    def problem(self, v: float) -> str | None:
        """None when `v` is allowed, else the message ("must be ..., got v (why)")."""
        try:
            if self.contains(float(v)):
                return None
        except OverflowError:
            pass
        why = f" ({self.why})" if self.why else ""
        return f"must be {self.text()}, got {v!r}{why}"

    def narrowed(self, *, lo: float | None = None, hi: float | None = None, lo_open: bool | None = None,
                 hi_open: bool | None = None, why: str | None = None) -> Range:
        """This range with some bounds replaced (e.g. a protocol's narrower limit)."""
        return dataclasses.replace(
            self, lo=self.lo if lo is None else lo, hi=self.hi if hi is None else hi,
            lo_open=self.lo_open if lo_open is None else lo_open,
            hi_open=self.hi_open if hi_open is None else hi_open, why=self.why if why is None else why)


@dataclass(frozen=True)
class Text:
    """What a string may hold. Default: one printable line (no control, format or bidi-override
    characters: NUL, newline, U+202E ...) of at most `max_len` characters. ``multiline`` allows
    newlines and tabs; `pattern` (a regular expression the whole string must match) with `hint`
    (what it means) narrows it further; ``empty`` allows ""."""

    max_len: int = 200
    multiline: bool = False
    pattern: str | None = None
    hint: str = ""
    empty: bool = True

    def problem(self, s: str) -> str | None:
        if len(s) > self.max_len:
            return f"is {len(s)} characters long; at most {self.max_len}"
        if not s and not self.empty:
            return "must not be empty"
        for i, ch in enumerate(s):
            if self.multiline and ch in "\n\t":
                continue
            if unicodedata.category(ch) in ("Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp"):
                return (f"contains the control character U+{ord(ch):04X} at position {i}: "
                        f"{'text' if self.multiline else 'one printable line'} only")
        if self.pattern is not None and s:
            import re

            if not re.fullmatch(self.pattern, s):
                return f"{s!r} is not {self.hint or 'allowed'}"
        return None


@dataclass(frozen=True)
class Length:
    """The number of items of a list: `lo` … `hi`."""

    lo: int = 0
    hi: int = 100_000

    def problem(self, n: int) -> str | None:
        if self.lo <= n <= self.hi:
            return None
        if self.hi == self.lo:
            return f"needs exactly {self.lo} item(s), got {n}"
        return f"needs {self.lo} to {self.hi:,} items, got {n}"


@dataclass(frozen=True)
class OneOf:
    """The value is one of `values` (choices that are data, not a `Literal` type)."""

    values: tuple[Any, ...]

    def problem(self, v: Any) -> str | None:
        bool_ok = not isinstance(v, bool) or any(isinstance(c, bool) for c in self.values)
        if v in self.values and bool_ok:
            return None
        return f"must be one of {', '.join(map(repr, self.values))}, got {v!r}"


@dataclass(frozen=True)
class Check:
    """Any test of a converted value: `fn(value)` returns None (fine) or the problem."""

    fn: Callable[[Any], str | None]


#: the usual physical ranges of model parameters
POSITIVE = Range(0.0, lo_open=True)
NON_NEGATIVE = Range(0.0)
Positive = Annotated[float, POSITIVE]
NonNegative = Annotated[float, NON_NEGATIVE]

#: a name of a device, bus or fixture: a key of topics and logs
NAME = Text(max_len=64, pattern=r"[A-Za-z0-9][A-Za-z0-9_.-]*", empty=False,
            hint="a name (letters, digits, '_', '-', '.'; starting with a letter or digit)")
Name = Annotated[str, NAME]
_DEFAULT_TEXT = Text()


class Invalid(ValueError):
    """Raised by a dataclass's ``__post_init__`` (a check across fields): `key` is the key to fix."""

    def __init__(self, key: str, message: str):
        super().__init__(f"{key}: {message}")
        self.key, self.message = key, message


# --------------------------------------------------------------------------- errors
def _prefix(source: str, table: str) -> str:
    where = f"{source}: " if source else ""
    return where + (f"[{table}] " if table else "")


def did_you_mean(word: Any, valid: list[str]) -> str:
    """" (did you mean 'y'?)" for the closest of `valid` to `word`, or ""."""
    close = difflib.get_close_matches(str(word), valid, n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def unknown_keys_message(unknown: list[str], valid: list[str]) -> str:
    """"unknown key 'x' (did you mean 'y'?); valid keys: ..." for `unknown` keys of a table."""
    valid = sorted(valid)
    parts = [f"{k!r}{did_you_mean(k, valid)}" for k in unknown]
    word = "key" if len(unknown) == 1 else "keys"
    return f"unknown {word} {', '.join(parts)}; valid keys: {', '.join(valid) or '(none)'}"


class _Error(Exception):
    """A problem found inside a value (`key` relative to its table)."""

    def __init__(self, table: str, key: str, message: str):
        super().__init__(message)
        self.table, self.key, self.message = table, key, message


# --------------------------------------------------------------------------- reading types
_TYPE_WORDS = {bool: "true or false", int: "an integer", float: "a number", str: "a string",
               Path: "a file name"}


def describe(tp: Any) -> str:
    """What a value of type `tp` looks like, in words (for messages and docs)."""
    tp, _ = _unwrap(tp)
    origin = typing.get_origin(tp)
    if tp in _TYPE_WORDS:
        return _TYPE_WORDS[tp]
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if dataclasses.is_dataclass(tp) or origin in (dict, Mapping):
        return "a table"
    if origin in (list, tuple):
        args = typing.get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            return f"[{', '.join(describe(a) for a in args)}]"
        return "a list"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(describe(a) for a in typing.get_args(tp) if a is not type(None))
    return "a value"


def _unwrap(tp: Any) -> tuple[Any, tuple]:
    """(the bare type, its Annotated constraints)."""
    extras: tuple = ()
    while typing.get_origin(tp) is Annotated:
        args = typing.get_args(tp)
        tp, extras = args[0], extras + tuple(args[1:])
    return tp, extras


def _fits(tp: Any, value: Any) -> bool:
    """Whether `value` is of the kind `tp` reads (for unions)."""
    tp, _ = _unwrap(tp)
    origin = typing.get_origin(tp)
    if tp is Any:
        return True
    if tp is bool:
        return isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if tp is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if tp in (str, Path):
        return isinstance(value, str)
    if origin is Literal:
        return value in typing.get_args(tp)
    if dataclasses.is_dataclass(tp) or origin in (dict, Mapping):
        return isinstance(value, dict)
    if origin in (list, tuple):
        return isinstance(value, list | tuple)
    if tp is type(None):
        return value is None
    return False


def _constrain(value: Any, extras: tuple, table: str, key: str) -> Any:
    for c in extras:
        problem = None
        if isinstance(c, Range) and isinstance(value, int | float) and not isinstance(value, bool):
            problem = c.problem(value)
        elif isinstance(c, Text) and isinstance(value, str):
            problem = c.problem(value)
        elif isinstance(c, Length) and isinstance(value, list | tuple):
            problem = c.problem(len(value))
        elif isinstance(c, OneOf):
            problem = c.problem(value)
        elif isinstance(c, Check):
            problem = c.fn(value)
        if problem:
            raise _Error(table, key, problem)
    return value


def _convert(tp: Any, value: Any, table: str, key: str, source: str) -> Any:
    tp, extras = _unwrap(tp)
    origin = typing.get_origin(tp)
    if tp is Any:
        out = value
    elif tp is bool:
        if not isinstance(value, bool):
            raise _Error(table, key, f"expected true or false, got {value!r}")
        out = value
    elif tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _Error(table, key, f"expected an integer, got {value!r}")
        out = value
    elif tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise _Error(table, key, f"expected a number, got {value!r}")
        try:
            out = float(value)
        except OverflowError:
            raise _Error(table, key, f"{value} is beyond the floating-point range") from None
        rng = next((c for c in extras if isinstance(c, Range)), None)
        if math.isnan(out) or (math.isinf(out) and (rng is None or rng.finite)):
            raise _Error(table, key, f"must be a finite number, got {value!r}")
        _constrain(value, extras, table, key)  # the value as written (2000, not 2000.0)
        return out
    elif tp is str or tp is Path:
        if not isinstance(value, str):
            raise _Error(table, key, f"expected {_TYPE_WORDS[tp]}, got {value!r}")
        if not any(isinstance(c, Text) for c in extras):
            extras = (*extras, _DEFAULT_TEXT)
        _constrain(value, extras, table, key)
        return Path(value) if tp is Path else value
    elif origin is Literal:
        choices = typing.get_args(tp)
        if value not in choices or isinstance(value, bool) != any(isinstance(c, bool) for c in choices):
            raise _Error(table, key, f"must be one of {', '.join(map(repr, choices))}, got {value!r}")
        out = value
    elif dataclasses.is_dataclass(tp):
        out = _from_dict(tp, value, source, f"{table}.{key}" if table else key, {}, {})
    elif origin in (dict, Mapping):
        if not isinstance(value, dict):
            raise _Error(table, key, f"must be a table, got {value!r}")
        kt, vt = typing.get_args(tp) or (str, Any)
        sub = f"{table}.{key}" if table else key
        out = {}
        for k, v in value.items():
            _convert(kt, k, sub, str(k), source)
            out[k] = _convert(vt, v, sub, str(k), source)
    elif origin in (list, tuple):
        if not isinstance(value, list | tuple):
            raise _Error(table, key, f"expected {describe(tp)}, got {value!r}")
        args = typing.get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise _Error(table, key, f"expected {describe(tp)} ({len(args)} items), got {value!r}")
            items = [_convert(a, v, table, f"{key}[{i}]", source)
                     for i, (a, v) in enumerate(zip(args, value))]
        else:
            item = args[0] if args else Any
            items = [_convert(item, v, table, f"{key}[{i}]", source) for i, v in enumerate(value)]
        out = tuple(items) if origin is tuple else items
    elif origin in (typing.Union, types.UnionType):
        members = typing.get_args(tp)
        if value is None and type(None) in members:
            return None
        for m in members:
            if m is not type(None) and _fits(m, value):
                out = _convert(m, value, table, key, source)
                break
        else:
            raise _Error(table, key, f"expected {describe(tp)}, got {value!r}")
    else:  # pragma: no cover - a type this converter does not read: a programming error
        raise TypeError(f"models.schema: cannot read type {tp!r} ({table}.{key})")
    return _constrain(out, extras, table, key)


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls, include_extras=True)


def field_names(cls: type) -> list[str]:
    """The keys a table of dataclass `cls` may hold (its init fields)."""
    return [f.name for f in dataclasses.fields(cls) if f.init]


def from_dict(cls: type[T], data: Any, source: str = "", table: str = "", *,
              given: Mapping[str, Any] | None = None,
              defaults: Mapping[str, Any] | None = None,
              error: type[Exception] = ConfigError) -> T:
    """Build dataclass `cls` from the table `data` (read from `source`, at `table`).

    `given`: values of fields that are not keys of the table (e.g. a device's name, its table's
    key): set as they are, and a key of that name in `data` is unknown. `defaults`: defaults that
    depend on the context (e.g. the [safety] heartbeat timeout), a value or a callable of the
    converted fields so far (in field order). Raises `error` (a `ConfigError` by default) naming
    `source`, `table` and the key.
    """
    try:
        return _from_dict(cls, data, source, table, given or {}, defaults or {})
    except _Error as exc:
        raise error(f"{_prefix(source, exc.table)}{exc.key}: {exc.message}" if exc.key
                    else f"{_prefix(source, exc.table)}{exc.message}") from None


def _from_dict(cls, data, source, table, given, defaults):
    if not isinstance(data, Mapping):
        raise _Error(table, "", f"must be a table, got {data!r}")
    fields = [f for f in dataclasses.fields(cls) if f.init]
    keys = [f.name for f in fields if f.name not in given]
    unknown = [k for k in data if k not in keys]
    if unknown:
        raise _Error(table, "", unknown_keys_message(unknown, keys))
    hints = _hints(cls)
    kwargs: dict[str, Any] = dict(given)
    for f in fields:
        if f.name in given:
            continue
        if f.name in data:
            kwargs[f.name] = _convert(hints[f.name], data[f.name], table, f.name, source)
        elif f.name in defaults:
            d = defaults[f.name]
            kwargs[f.name] = d(kwargs) if callable(d) else d
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise _Error(table, f.name, f"missing (required: {describe(hints[f.name])})")
    try:
        return cls(**kwargs)
    except Invalid as exc:
        raise _Error(table, exc.key, exc.message) from None
    except (TypeError, ValueError) as exc:
        raise _Error(table, "", str(exc)) from None


def check(obj: Any) -> None:
    """Raise `Invalid` naming the first field of dataclass instance `obj` whose value is outside its
    annotated type and constraints: the converter's checks for an instance built directly (e.g. by
    ``dataclasses.replace``), called from ``__post_init__``."""
    cls: type = type(obj)
    hints = _hints(cls)
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            continue   # a nested set checks itself (its own __post_init__)
        try:
            _convert(hints[f.name], v, "", f.name, "")
        except _Error as exc:
            raise Invalid(exc.key or f.name, exc.message) from None


def replace(obj: T, source: str = "", table: str = "", **changes: Any) -> T:
    """`dataclasses.replace` with the converter's checks of the changed values."""
    cls: type = type(obj)
    hints = _hints(cls)
    try:
        for k, v in changes.items():
            if k not in hints:
                raise _Error(table, "", unknown_keys_message([k], field_names(type(obj))))
            _convert(hints[k], v, table, k, source)
        return dataclasses.replace(obj, **changes)  # type: ignore[type-var]  # T: a dataclass
    except Invalid as exc:
        raise ConfigError(f"{_prefix(source, table)}{exc.key}: {exc.message}") from None
    except _Error as exc:
        raise ConfigError(f"{_prefix(source, exc.table)}{exc.key}: {exc.message}" if exc.key
                          else f"{_prefix(source, exc.table)}{exc.message}") from None


# --------------------------------------------------------------------------- TOML
def loads_toml(text: str, source: str = "<toml>", *, error: type[Exception] = ConfigError) -> dict:
    """Parse TOML text; a syntax error or input nested too deep is `error` naming `source`."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{source}: not valid TOML: {exc}") from None
    except RecursionError:
        raise error(f"{source}: not valid TOML: arrays or tables nested too deep for the parser") from None


def load_toml(path: str | Path, *, what: str = "file", error: type[Exception] = ConfigError) -> dict:
    """Read and parse a UTF-8 TOML file; every failure is `error` naming the file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error(f"{what} {str(p)!r} not found") from None
    except UnicodeDecodeError as exc:
        raise error(f"{what} {str(p)!r} is not UTF-8 text (byte {exc.start}: {exc.reason}); "
                    "save it as UTF-8") from None
    except OSError as exc:
        raise error(f"{what} {str(p)!r} cannot be read: {exc}") from None
    return loads_toml(text, str(p), error=error)
