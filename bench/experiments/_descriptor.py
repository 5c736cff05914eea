"""The experiment descriptor: one object that says everything about an experiment.

An experiment is a module (a built-in of ``bench/experiments/``, a module of an installed
package registered under the entry-point group ``continuum_bench.experiments``, or a file
given on the command line) that defines ``EXPERIMENT = Experiment(...)``:

* ``name``, ``title``, ``paper`` (None: not a paper's experiment), ``fixture`` (the rig it
  needs; None: any bench with the devices the plan uses), ``sim_camera`` (the simulated
  camera's view of that rig);
* ``params``: a `Params` subclass, the typed parameter schema (types, units, ranges, docs);
  the values — the defaults and the shortened ``bench demo`` overrides — are the TOML beside
  the module (``NAME.toml``, tables ``[params]`` and ``[demo]``) or the module's ``TOML``
  string; a field's own default is used when the TOML leaves it out;
* ``plan(params, info)``: a generator of `bench.running.plan` steps (it never sees the backend);
* ``analyse(run)``: `RunLog` (the closed log) → `bench.analysis.score.Scores`;
* ``published``: the numbers the paper published that measurements are compared with, keyed by
  measurement name (`Published`: value, where, print rounding, the reading of the comparison,
  why it is "by construction" on the simulated bench, a misprint note, a genuine contradiction);
  the scorer attaches them with the plant's uncertainty (``sensitivity``, the plant-sensitivity
  table ``NAME.sensitivity.json`` beside the module, `bench.campaigns.sensitivity`);
* ``headline`` (fnmatch patterns of the measurements a summary shows), ``park`` (where the
  actuators go after an abort), ``plots`` (``fn(series, out_dir, stem) -> [png paths]``),
  ``tables`` (``fn(scores) -> Markdown lines``, e.g. a paper's table rebuilt), ``fits``
  (`FitModel`s: what ``bench fit`` can fit to a log of it), ``demo_fit`` (the fit
  ``bench demo`` makes), ``validate`` (cross-parameter checks);
* ``fixture_for`` / ``sim_camera_for`` (an experiment serving several rigs: the fixture and
  simulated camera of a run from its parameters, e.g. shape-tracking's ``robot``),
  ``model_shapes`` (``fn(run) -> {frame t_s: robot-frame mm}``: the model's shape at each measured
  frame, for annotated videos) and ``in_demo`` (False: `bench demo` leaves it out).

docs/api.md is the reference; the eight built-ins are examples of every field.
"""

from __future__ import annotations

import dataclasses
import functools
import sys
import tomllib
import typing
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, TypeVar, cast, dataclass_transform

from bench.analysis.lsq import Problem
from common.errors import ConfigError
from models.schema import loads_toml

if TYPE_CHECKING:
    from bench.analysis.score import Scores
    from bench.experiments._common import RunLog
    from bench.running.plan import Plan
    from bench.running.rig_info import RigInfo

__all__ = ["Experiment", "FitModel", "FitParameter", "ParamSpec", "Params", "Problem", "Published", "Source",
           "param"]

P = TypeVar("P", bound="Params")

#: how a parameter's unit is read from its name when `param(unit=...)` does not give it
_UNIT_SUFFIXES = (("_n_per_um", "N/µm"), ("_mm_per_n", "mm/N"), ("_mm_s", "mm/s"), ("_n_m", "N/m"),
                  ("_pct", "%"), ("_hz", "Hz"), ("_mm", "mm"), ("_um", "µm"), ("_kg", "kg"),
                  ("_deg", "deg"), ("_rad", "rad"), ("_s", "s"), ("_n", "N"), ("_m", "m"))


def param(default: Any = dataclasses.MISSING, *, unit: str | None = None, doc: str = "",
          min: float | None = None, max: float | None = None, min_exclusive: bool = False,
          choices: Sequence[Any] | None = None,
          robot: str | Callable[[Mapping[str, Any]], Any] | None = None) -> Any:
    """A parameter of a `Params` schema: its unit, range, allowed values and one-line doc.

    Without `default` the value must come from the experiment's TOML ``[params]`` table, or from
    the robot description (`robot`: ``"gccr.length_min_m"``, a key of a set of the bench config's
    [robot] tables, `models.robot`; or a function of those tables), used when neither the TOML nor
    the command line gives the value: the run follows the bench's own robot.
    `unit` None: read from the name's suffix (``settle_s`` → s, ``speed_mm_s`` → mm/s).
    """
    meta = {"unit": unit, "doc": doc, "min": min, "max": max, "min_exclusive": min_exclusive,
            "choices": tuple(choices) if choices is not None else None, "robot": robot}
    if isinstance(default, list):
        value = list(default)
        return field(default_factory=lambda: list(value), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class ParamSpec:
    """One parameter of a schema, as `Params.schema()` lists it."""

    name: str
    type: str                   # "float", "int", "bool", "str", "list[float]", ...
    unit: str
    doc: str
    default: Any                # the field's own default (dataclasses.MISSING: from the TOML)
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    choices: tuple[Any, ...] | None = None
    #: where the value comes from when the TOML leaves it out: a key of the robot description
    #: ("gccr.length_min_m"), "robot" (a function of it) or "" (none)
    robot: str = ""

    def range_text(self) -> str:
        if self.choices:
            return " | ".join(repr(c) for c in self.choices)
        lo = None if self.min is None else (f"> {self.min:g}" if self.min_exclusive else f">= {self.min:g}")
        hi = None if self.max is None else f"<= {self.max:g}"
        return ", ".join(x for x in (lo, hi) if x) or ""


@dataclass_transform(kw_only_default=True, frozen_default=True, field_specifiers=(param, dataclasses.field))
class Params:
    """Base class of an experiment's parameter schema: a subclass is made a frozen, keyword-only
    dataclass automatically. Fields are typed (float, int, bool, str, list[float], list[int],
    list[str]) and declared with `param`; values are read as ``p.name`` (or ``p["name"]``)."""

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        dataclasses.dataclass(frozen=True, kw_only=True)(cls)

    # a Mapping-like read access, so analyses can treat recorded and resolved parameters alike
    def __getitem__(self, key: str) -> Any:
        if key not in self.field_names():
            raise KeyError(key)
        return getattr(self, key)

    def __contains__(self, key: object) -> bool:
        return key in self.field_names()

    def __iter__(self) -> Iterator[str]:
        return iter(self.field_names())

    def get(self, key: str, default: Any = None) -> Any:
        return getattr(self, key) if key in self.field_names() else default

    def keys(self) -> list[str]:
        return list(self.field_names())

    def items(self) -> list[tuple[str, Any]]:
        return [(k, getattr(self, k)) for k in self.field_names()]

    def as_dict(self) -> dict[str, Any]:
        """The values as plain JSON types (lists, not tuples), in declaration order."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in self.items()}

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))  # type: ignore[arg-type]

    @classmethod
    def schema(cls) -> list[ParamSpec]:
        """Every parameter with its type, unit, range, doc and own default."""
        hints = typing.get_type_hints(cls)
        out = []
        for f in dataclasses.fields(cls):  # type: ignore[arg-type]
            m = f.metadata
            default = f.default
            if f.default_factory is not dataclasses.MISSING:
                default = f.default_factory()
            out.append(ParamSpec(f.name, _type_name(hints[f.name]), m.get("unit") or unit_of(f.name),
                                 m.get("doc", ""), default, m.get("min"), m.get("max"),
                                 bool(m.get("min_exclusive")), m.get("choices"),
                                 _robot_text(m.get("robot"))))
        return out

    @classmethod
    def from_robot(cls, values: Mapping[str, Any], robot: Mapping[str, Any] | None) -> dict[str, Any]:
        """`values` with every parameter bound to the robot description (`param(robot=...)`) that
        `values` leaves out, read from `robot` (the bench config's robot tables; None: the papers'
        prototypes, `models.robot.robot_tables()`)."""
        out = dict(values)
        bound = [f for f in dataclasses.fields(cls) if f.metadata.get("robot") and f.name not in out]  # type: ignore[arg-type]
        if bound:
            if robot is None:
                from models.robot import robot_tables

                robot = robot_tables()
            for f in bound:
                out[f.name] = robot_value(f.metadata["robot"], robot)
        return out


def _robot_text(binding: Any) -> str:
    return "" if not binding else binding if isinstance(binding, str) else "robot"


def robot_value(binding: str | Callable[[Mapping[str, Any]], Any], robot: Mapping[str, Any]) -> Any:
    """The value of a `param(robot=...)` binding in the robot description `robot`."""
    if callable(binding):
        return binding(robot)
    table, _, key = binding.partition(".")
    try:
        return robot[table][key]
    except KeyError:
        raise ConfigError(f"param(robot={binding!r}): the robot description has no [robot.{table}] "
                          f"{key or '(key)'}") from None


def unit_of(name: str) -> str:
    """The unit a parameter name carries in its suffix ("" when none)."""
    for suffix, unit in _UNIT_SUFFIXES:
        if name.endswith(suffix):
            return unit
    return ""


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin in (list, tuple):
        args = [a for a in typing.get_args(tp) if a is not Ellipsis]
        return f"list[{_type_name(args[0]) if args else 'float'}]"
    return getattr(tp, "__name__", str(tp))


class FitParameter(NamedTuple):
    """A fitted parameter: the model parameter set and key it estimates, and its bounds."""

    table: str     # the recorded parameter set ("gccr", "notched", "arm"; else a fitted-only quantity)
    key: str
    lower: float
    upper: float


@dataclass(frozen=True)
class FitModel:
    """What `bench fit --model NAME --params a,b` fits to a log of an experiment.

    `params`: command-line name → `FitParameter`; `problem(run, keys, shape_model=...)` builds
    the least-squares `bench.analysis.lsq.Problem` of the chosen parameters (`keys`, the
    `FitParameter`s in the order asked for) from the log's data."""

    name: str
    params: Mapping[str, FitParameter]
    problem: Callable[..., Problem]
    doc: str = ""


@dataclass(frozen=True)
class Published:
    """A number a paper published, as a measurement of an experiment is compared with it.

    `value` in the measurement's unit; `where` ("000 Table 3"); `half_width`: its own half-width in
    that unit (the print rounding: half the last printed digit, or a stated uncertainty);
    `reading`: the reading, metric or protocol under which the measurement compares with it (the
    paper's text is ambiguous where this matters: say which definition is used);
    `by_construction`: on the simulated bench, why the number is no evidence there (a calibration
    target of the plant, or an input of it) — "" when it is evidence; `note`: a misprint the
    comparison works around (e.g. a "%" column compared through its absolute value);
    `inconsistent`: a genuine internal contradiction of the paper (docs/paper-consistency.md) —
    the row is then not compared; `condition`: parameter values the run must have for the
    comparison to apply (e.g. ``{"length_m": 0.75}``); `check`: also add the verdict
    ``NAME_vs_paper`` (basis "paper"; "calibration" for a by-construction number in simulation)
    when the experiment's ``paper_checks`` parameter is on."""

    value: float
    where: str
    half_width: float = 0.0
    reading: str = ""
    by_construction: str = ""
    note: str = ""
    inconsistent: str = ""
    condition: Mapping[str, Any] = field(default_factory=dict)
    check: bool = False

    def applies(self, params: Any) -> bool:
        """True when the run's parameters meet `condition` (numbers within 1e-9)."""
        for k, want in self.condition.items():
            have = params.get(k) if hasattr(params, "get") else None
            if isinstance(want, (int, float)) and not isinstance(want, bool):
                if not (isinstance(have, (int, float)) and abs(float(have) - float(want)) < 1e-9):
                    return False
            elif have != want:
                return False
        return True


@dataclass(frozen=True)
class Source:
    """Where a descriptor came from: "builtin" (module), "entry_point" (group entry), "file" (path)."""

    kind: str
    ref: str
    sha256: str | None = None

    def to_json(self) -> dict[str, Any]:
        d: dict[str, Any] = {"kind": self.kind, "ref": self.ref}
        if self.sha256:
            d["sha256"] = self.sha256
        return d


@dataclass(frozen=True)
class Experiment:
    """An experiment: everything the bench needs to run, score, fit, sweep and report it."""

    name: str
    title: str
    params: type[Params]
    plan: Callable[[Any, RigInfo], Plan]
    analyse: Callable[[RunLog], Scores]
    fixture: str | None = None
    paper: str | None = None
    headline: tuple[str, ...] = ()
    park: Mapping[str, float] = field(default_factory=dict)
    plots: tuple[Callable[[dict, Path, str], list[str]], ...] = ()
    tables: tuple[Callable[[dict], list[str]], ...] = ()
    fits: tuple[FitModel, ...] = ()
    demo_fit: tuple[str, tuple[str, ...]] | None = None
    validate: Callable[[Any], None] | None = None
    sim_camera: Mapping[str, Any] | None = None
    published: Mapping[str, Published] = field(default_factory=dict)
    #: an experiment that serves several rigs (e.g. ``robot = "gccr" | "notched"``): the fixture and
    #: the simulated camera of a run, from its parameters (None: `fixture` and `sim_camera`)
    fixture_for: Callable[[Any], str | None] | None = None
    sim_camera_for: Callable[[Any], Mapping[str, Any] | None] | None = None
    #: ``fn(run) -> {frame t_s: (M, 2) robot-frame mm}``: the model's predicted shape at each measured
    #: frame, as the analysis scores it (drawn by `bench vision measure --video`)
    model_shapes: Callable[[RunLog], Mapping[float, Any]] | None = None
    #: run by `bench demo` (and by a campaign given no names)
    in_demo: bool = True
    # filled in when the descriptor is loaded (`bench.experiments.load`): the TOML's values
    defaults: Mapping[str, Any] = field(default_factory=dict)
    demo: Mapping[str, Any] = field(default_factory=dict)
    calibration_demo: Mapping[str, Any] | None = None
    toml_path: Path | None = None
    source: Source | None = None
    #: the plant-sensitivity table (``NAME.sensitivity.json`` beside the module), None: none
    sensitivity: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name and self.name == self.name.strip()
                and not any(c in self.name for c in "/\\ \t\n")):
            raise ConfigError(f"experiment name {self.name!r}: must be one word (letters, digits, - and _)")
        if not (isinstance(self.params, type) and issubclass(self.params, Params)):
            raise ConfigError(f"experiment {self.name!r}: params must be a subclass of "
                              f"bench.api.Params, got {self.params!r}")
        for what in ("plan", "analyse"):
            if not callable(getattr(self, what)):
                raise ConfigError(f"experiment {self.name!r}: {what} must be a function")
        object.__setattr__(self, "headline", tuple(self.headline))
        object.__setattr__(self, "plots", tuple(self.plots))
        object.__setattr__(self, "tables", tuple(self.tables))
        object.__setattr__(self, "fits", tuple(self.fits))
        object.__setattr__(self, "park", dict(self.park))
        object.__setattr__(self, "published", dict(self.published))
        for key, pub in self.published.items():
            if not isinstance(pub, Published):
                raise ConfigError(f"experiment {self.name!r}: published[{key!r}] must be a "
                                  "bench.api.Published, "
                                  f"got {type(pub).__name__}")
        if self.demo_fit is not None:
            model, names = self.demo_fit
            fit = self.fit_model(model)
            if fit is None or not set(names) <= set(fit.params):
                raise ConfigError(f"experiment {self.name!r}: demo_fit {self.demo_fit!r} is not one of "
                                  "its fits")

    # -- parameters
    def resolve(self, overrides: list[str] | Mapping[str, Any] | None = None, *,
                demo: bool = False, robot: Mapping[str, Any] | None = None) -> Params:
        """The TOML's defaults (+ its ``[demo]`` table) + `overrides` (``key=value`` texts, read as
        TOML values, or a dict), type-checked against the schema, range-checked and validated.
        Parameters bound to the robot description and given by none of those come from `robot`
        (the bench config's `robot_tables()`; None: the papers' prototypes)."""
        values = dict(self.defaults)
        if demo:
            values.update(self.demo)
        if isinstance(overrides, Mapping):
            items = list(overrides.items())
        else:
            items = [parse_override(o) for o in (overrides or [])]
        names = self.params.field_names()
        for key, value in items:
            if key not in names:
                from models.schema import did_you_mean

                raise ConfigError(f"experiment {self.name!r}: unknown parameter {key!r}"
                                  f"{did_you_mean(key, list(names))} (known: {', '.join(sorted(names))}; "
                                  f"see {self._where()})")
            values[key] = value
        params = self.build_params(self.params.from_robot(values, robot))
        if self.validate is not None:
            self.validate(params)
        return params

    def build_params(self, values: Mapping[str, Any], where: str | None = None) -> Params:
        """The schema instance of `values` (every field type-checked; a missing value is an error)."""
        return build_params(self.params, values, f"experiment {self.name!r}", where or self._where())

    def _where(self) -> str:
        return str(self.toml_path) if self.toml_path is not None else f"the {self.name!r} experiment's TOML"

    def fixture_of(self, params: Any) -> str | None:
        """The fixture a run with these parameters mounts."""
        return self.fixture if self.fixture_for is None else self.fixture_for(params)

    def sim_camera_of(self, params: Any) -> Mapping[str, Any] | None:
        """The simulated camera's options of a run with these parameters."""
        return self.sim_camera if self.sim_camera_for is None else self.sim_camera_for(params)

    # -- analysis
    def score(self, log: Any, params_override: dict | None = None) -> Scores:
        """Score a closed log: `analyse` on its `RunLog` (the same code live and on replay)."""
        from bench.analysis.paper_compare import attach_published
        from bench.experiments._common import RunLog

        run = RunLog(log, params_override, experiment=self)
        scores = self.analyse(run)
        attach_published(self, run, scores)
        scores.series.setdefault("params", dict(log.metadata.get("experiment", {}).get("params", {})))
        if run.corrections:  # scored on the operator-corrected markers (bench vision correct): say so
            scores.series["corrections"] = {k: run.corrections.get(k) for k in
                                            ("topic", "file", "sha256", "source_log", "corrected_frames",
                                             "changes")}
        if self.source is not None:   # the report finds a file's plots again from here
            scores.series.setdefault("experiment_source", self.source.to_json())
        return scores

    def fit_model(self, model: str) -> FitModel | None:
        return next((f for f in self.fits if f.name == model), None)


def build_params(cls: type[P], values: Mapping[str, Any], who: str, where: str) -> P:
    """`cls` from `values` through the one converter (`models.schema.from_dict`): unknown keys,
    missing keys, wrong types and out-of-range numbers are a `ConfigError` naming the parameter,
    `who` and `where` the values are. A scalar given for a list parameter is a 1-list."""
    from models.schema import from_dict

    twin = _schema_twin(cast(Any, cls))
    lists = {f.name for f in dataclasses.fields(twin) if f.metadata.get("is_list")}
    data = {k: ([v] if k in lists and not isinstance(v, (list, tuple)) else v) for k, v in values.items()}
    done: Any = from_dict(twin, data, f"{who} ({where})")
    try:   # the keys given (the others keep the schema's own defaults)
        return cls(**{k: getattr(done, k) for k in data})
    except (TypeError, ValueError) as exc:   # the schema's own __post_init__ checks
        raise ConfigError(f"{who} ({where}): {exc}") from None


@functools.cache
def _schema_twin(cls: type[Params]) -> type:
    """The dataclass `models.schema.from_dict` reads for a `Params` schema: each field's type
    annotated with its constraints — `param(min, max, choices)`, else the range of its unit suffix
    (`drivers.limits.by_suffix`, the one range table; counts 1…100 000) — and lists non-empty."""
    from typing import Annotated, Literal

    from drivers.limits import by_suffix
    from models.schema import Length, Range

    hints = typing.get_type_hints(cls)
    specs = []
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        tp, meta = hints[f.name], f.metadata
        origin = typing.get_origin(tp)
        is_list = origin in (list, tuple)
        item = (typing.get_args(tp) or (float,))[0] if is_list else tp
        if meta.get("choices"):
            item = Literal[tuple(meta["choices"])]
        elif item in (int, float):
            lo, hi = meta.get("min"), meta.get("max")
            ranges = [r for r in (by_suffix(f.name, 1 if item is int else 1.0),   # the physical range
                                  Range(lo, hi, lo_open=bool(meta.get("min_exclusive")),
                                        unit=meta.get("unit") or unit_of(f.name))
                                  if lo is not None or hi is not None else None) if r is not None]
            if ranges:
                item = Annotated[(item, *ranges)]
        full = Annotated[list[item], Length(1, 100_000)] if is_list else item  # type: ignore[valid-type]
        has_default = f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING
        default: Any = dataclasses.field(default=None, metadata={"is_list": is_list}) if has_default \
            else dataclasses.field(metadata={"is_list": is_list})
        if has_default:   # the converter only needs to know the key may be left out
            full = full | None
        specs.append((f.name, full, default))
    return dataclasses.make_dataclass(f"{cls.__name__}Schema", specs, frozen=True, kw_only=True)


def parse_override(text: str) -> tuple[str, Any]:
    """``key=value`` → (key, value); the value is read as TOML (a bare word is a string)."""
    if "=" not in text:
        raise ConfigError(f"--param {text!r}: expected key=value")
    key, raw = (s.strip() for s in text.split("=", 1))
    if not key:
        raise ConfigError(f"--param {text!r}: empty key")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except RecursionError:
        raise ConfigError(f"--param {key}: the value is nested too deep for the TOML parser") from None
    except tomllib.TOMLDecodeError:
        if "," in raw and not raw.startswith("["):
            try:
                value = tomllib.loads(f"v = [{raw}]")["v"]
            except tomllib.TOMLDecodeError:
                value = raw
        else:
            value = raw
    return key, value


# --------------------------------------------------------------------------- values (TOML)
#: the tables of an experiment's TOML
TOML_TABLES = ("params", "demo", "calibration_demo")


def read_values(exp: Experiment, module: Any | None = None, path: Path | None = None) -> Experiment:
    """`exp` with the values of its TOML: ``NAME.toml`` beside the module's file (``path``: the
    file), else the module's ``TOML`` string, else only the schema's own defaults. Every table
    and key is checked against the schema (unknown keys are errors)."""
    if module is None:
        module = sys.modules.get(getattr(exp.plan, "__module__", "") or "")
    if path is None and module is not None and getattr(module, "__file__", None):
        path = Path(str(module.__file__))
    text, where = None, f"experiment {exp.name!r}"
    toml_path = None
    if path is not None:
        for cand in (path.with_suffix(".toml"), path.with_name(exp.name + ".toml")):
            if cand.is_file():
                toml_path = cand
                break
    inline = getattr(module, "TOML", None) if module is not None else None
    if toml_path is not None:
        if inline is not None:
            raise ConfigError(f"experiment {exp.name!r}: both {toml_path} and a TOML string in "
                              f"{path}: keep one")
        text, where = toml_path.read_text(encoding="utf-8"), str(toml_path)
    elif inline is not None:
        if not isinstance(inline, str):
            raise ConfigError(f"experiment {exp.name!r}: TOML in {path} must be a string")
        text, where = inline, f"{path} (TOML string)"
    data: dict[str, Any] = {}
    if text is not None:
        data = loads_toml(text, where)
    unknown = sorted(set(data) - set(TOML_TABLES))
    if unknown:
        raise ConfigError(f"{where}: unknown table(s) {', '.join(unknown)} (an experiment's TOML has "
                          f"{', '.join(f'[{t}]' for t in TOML_TABLES)})")
    for t in TOML_TABLES:
        if t in data and not isinstance(data[t], dict):
            raise ConfigError(f"{where}: [{t}] must be a table")
    defaults = dict(data.get("params", {}))
    demo = dict(data.get("demo", {}))
    cal = data.get("calibration_demo")
    sens = None
    if path is not None:
        sp = path.with_name(path.stem + ".sensitivity.json")
        if sp.is_file():
            import json

            try:
                sens = json.loads(sp.read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise ConfigError(f"{sp}: not readable JSON ({exc}); recompute it with "
                                  f"`bench plant-sensitivity {exp.name} --write`") from None
    out = dataclasses.replace(exp, defaults=defaults, demo=demo,
                              calibration_demo=None if cal is None else dict(cal),
                              toml_path=toml_path, sensitivity=sens)
    who = f"experiment {exp.name!r}"
    # every default typed and in range (those of the robot: the prototypes'), no unknown key
    out.build_params(exp.params.from_robot(defaults, None), where)
    for table, over in (("demo", demo), ("calibration_demo", cal or {})):
        bad = sorted(set(over) - set(exp.params.field_names()))
        if bad:
            raise ConfigError(f"{who}: [{table}] key(s) {', '.join(map(repr, bad))} of {where} are no "
                              f"parameter (known: {', '.join(exp.params.field_names())})")
    return out
