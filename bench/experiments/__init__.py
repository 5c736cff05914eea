"""The registry of experiments and their parameters.

Each experiment is a module here with a TOML of the same name:

* ``NAME`` (the command-line name), ``FIXTURE``, ``TITLE``, ``PAPER``;
* ``plan(params, info) -> generator of bench.running.plan steps``;
* ``analyse(log, params_override=None) -> bench.analysis.score.Scores``, reading only
  the closed log (`bench.record.open_log`);
* optionally ``validate(params)`` raising `ConfigError` for values out of range.

The TOML's ``[params]`` table holds the paper's values (the defaults);
``[demo]`` the shortened overrides `bench demo` uses (reported in the demo's
report). ``--param key=value`` overrides are parsed as TOML values and
type-checked against the default.
"""

from __future__ import annotations

import importlib
import tomllib
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

from bench.running.param_ranges import check_range
from common.errors import ConfigError

HERE = Path(__file__).resolve().parent

#: command-line name → module, in the order of the README's experiments table
MODULES = {
    "friction": "friction",
    "shape-vs-length": "shape_vs_length",
    "sam-effect": "sam_effect",
    "stiffness": "stiffness",
    "hysteresis": "hysteresis",
    "notched-shape": "notched_shape",
    "cylinder-stiffness": "cylinder_stiffness",
    "spring-calibration": "spring_calibration",
}


@dataclass(frozen=True)
class Experiment:
    name: str
    module: ModuleType
    defaults: dict[str, Any]
    demo: dict[str, Any]
    toml_path: Path

    @property
    def fixture(self) -> str:
        return self.module.FIXTURE

    @property
    def title(self) -> str:
        return self.module.TITLE

    @property
    def paper(self) -> str:
        return getattr(self.module, "PAPER", "")

    def plan(self, params: dict, info):
        return self.module.plan(params, info)

    def analyse(self, log, params_override: dict | None = None):
        self.check_recorded(log)
        scores = self.module.analyse(log, params_override=params_override)
        scores.series.setdefault("params", dict(log.metadata.get("experiment", {}).get("params", {})))
        return scores

    def check_recorded(self, log) -> None:
        """The parameters a log records are checked as `bench run` checks them (types, physical
        ranges, the experiment's own rules): a log that says ``mass_kg = -0.2`` is an error naming the
        parameter, not NaN scores. Names this bench does not know (an older log) are left alone."""
        recorded = (log.metadata.get("experiment") or {}).get("params")
        if not isinstance(recorded, dict):
            return
        try:
            self.resolve({k: v for k, v in recorded.items() if k in self.defaults})
        except ConfigError as exc:
            raise ConfigError(f"{getattr(log, 'path', 'log')}: the run's recorded parameters are not valid: "
                              f"{exc}") from None

    def resolve(self, overrides: list[str] | dict | None = None, *, demo: bool = False) -> dict:
        """Defaults (+ the demo table) + overrides, type-checked and validated."""
        params = dict(self.defaults)
        if demo:
            params.update(self.demo)
        if isinstance(overrides, dict):
            items = list(overrides.items())
        else:
            items = [parse_override(o) for o in (overrides or [])]
        for key, value in items:
            if key not in self.defaults:
                raise ConfigError(
                    f"experiment {self.name!r}: unknown parameter {key!r} "
                    f"(known: {', '.join(sorted(self.defaults))}; see {self.toml_path})")
            params[key] = check_type(self.name, key, value, self.defaults[key])
        validate = getattr(self.module, "validate", None)
        if validate is not None:
            validate(params)
        return params


def names() -> list[str]:
    return list(MODULES)


def get(name: str) -> Experiment:
    if name not in MODULES:
        raise ConfigError(f"unknown experiment {name!r} (known: {', '.join(MODULES)})")
    mod = importlib.import_module(f"bench.experiments.{MODULES[name]}")
    path = HERE / f"{MODULES[name]}.toml"
    with open(path, "rb") as f:
        data = tomllib.load(f)
    defaults = data.get("params", {})
    demo = data.get("demo", {})
    for k in demo:
        if k not in defaults:  # pragma: no cover - a packaging mistake
            raise ConfigError(f"{path}: [demo] key {k!r} has no default in [params]")
    return Experiment(name, mod, defaults, demo, path)


def parse_override(text: str) -> tuple[str, Any]:
    """``key=value`` → (key, value); the value is read as TOML (a bare word is a string)."""
    if "=" not in text:
        raise ConfigError(f"--param {text!r}: expected key=value")
    key, raw = (s.strip() for s in text.split("=", 1))
    if not key:
        raise ConfigError(f"--param {text!r}: empty key")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        if "," in raw and not raw.startswith("["):
            try:
                value = tomllib.loads(f"v = [{raw}]")["v"]
            except tomllib.TOMLDecodeError:
                value = raw
        else:
            value = raw
    return key, value


def check_type(exp: str, key: str, value: Any, default: Any) -> Any:
    """Coerce `value` to the type of `default` (int → float allowed; a scalar → a 1-list)."""
    where = f"experiment {exp!r}: parameter {key!r}"
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        check_range(where, key, value)
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        check_range(where, key, float(value))
        return float(value)
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if isinstance(default, list):
        if not isinstance(value, list):
            value = [value]
        if not value:
            raise ConfigError(f"{where}: expected a non-empty list")
        proto = default[0] if default else value[0]
        return [check_type(exp, f"{key}[{i}]", v, proto) for i, v in enumerate(value)]
    return value
