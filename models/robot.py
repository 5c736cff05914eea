"""The robot description: the prototypes a bench has, as one set of tables.

A bench config's ``[robot]`` table describes the lab's own robots, one sub-table per
parameter set of `models.params` — ``[robot.gccr]`` (the GCCR of 000: lengths, rod offset and
count, disk pitch, EI or E and I, Ξ, spring rate, friction coefficient, guided end),
``[robot.notched]`` (the segment geometry of 002 Table 2, its ``[robot.notched.friction_rig]``)
and ``[robot.arm]`` (004: the links and the cylinders' stiffness chain,
``[robot.arm.small_cylinder]``).
Each key overrides the shipped default, the papers' prototype (``models/params/*.toml``); what a
sub-table leaves out keeps the prototype's value — but a GCCR given by its rods (``rod_e_pa``,
``rod_i_m4``, ``n_rods``) without ``ei_nm2`` gets E_e I_e = n E_i I_i (000 eq 7). The merged
tables are what the models, the experiments' predictions (through the run log's ``model_params``)
and the simulated plants read.

`robot_tables(overrides)` merges and checks them (every error names ``[robot.NAME]``, the key
and the file); `is_prototype(tables, name)` says whether a set is still the paper's.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Mapping
from typing import Any

from models.inputs import checked
from models.params import PARAMS_DIR, ParamError, read_toml

__all__ = ["ROBOT_SETS", "is_prototype", "prototype_tables", "robot_tables"]

#: the parameter sets a robot description has: name → (module, loader) of its typed set
ROBOT_SETS = ("gccr", "notched", "arm")


@functools.cache
def _prototype(name: str) -> dict[str, Any]:
    data, _ = read_toml(PARAMS_DIR / f"{name}.toml")
    return data


@checked
def prototype_tables() -> dict[str, dict[str, Any]]:
    """The shipped parameter sets (the papers' prototypes), raw TOML tables (a copy)."""
    return {name: copy.deepcopy(_prototype(name)) for name in ROBOT_SETS}


def _merge(base: dict[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _loader(name: str):
    if name == "gccr":
        from models.gccr import load_gccr_params

        return load_gccr_params
    if name == "notched":
        from models.notched.params import load_notched_params

        return load_notched_params
    from models.arm import load_arm_params

    return load_arm_params


@checked
def robot_tables(overrides: Mapping[str, Any] | None = None, source: str = "<config>") -> dict[str, dict]:
    """The robot description: the prototypes' tables with `overrides` (a ``[robot]`` table:
    ``{"gccr": {...}, ...}``) merged in, each set checked by its typed loader (ranges, unknown
    keys, consistency). Raises `ParamError` (a ConfigError) naming ``[robot.NAME]`` and the key."""
    tables = prototype_tables()
    for name, over in (overrides or {}).items():
        if name not in ROBOT_SETS:
            from models.schema import unknown_keys_message

            raise ParamError(f"{source}: [robot]: {unknown_keys_message([name], list(ROBOT_SETS))}")
        if not isinstance(over, Mapping):
            raise ParamError(f"{source}: [robot] {name}: must be a table ([robot.{name}]), got {over!r}")
        tables[name] = _merge(tables[name], over)
        if name == "gccr" and "ei_nm2" not in over and {"n_rods", "rod_e_pa", "rod_i_m4"} & set(over):
            t = tables[name]   # "EI or E and I": the rods' data give E_e I_e = n E_i I_i (000 eq 7)
            t["ei_nm2"] = float(t["n_rods"] * t["rod_e_pa"] * t["rod_i_m4"])
        try:
            _loader(name)(tables[name])
        except ParamError as exc:   # "<dict>: key: ..." → the config file and the table
            text = str(exc).removeprefix("<dict>: ").removeprefix("<dict>")
            raise ParamError(f"{source}: [robot.{name}] {text}") from None
        except ValueError as exc:   # a cross-key check of the set
            raise ParamError(f"{source}: [robot.{name}]: {exc}") from None
    return tables


@checked
def is_prototype(tables: Mapping[str, Any], name: str) -> bool:
    """Whether the description's set `name` is the paper's prototype: every value it has is the
    shipped one (a key it lacks — a log recorded before the key existed — counts as the prototype's)."""
    proto, table = _prototype(name), dict(tables.get(name, {}))
    return bool(table) and all(k in proto and proto[k] == v for k, v in table.items())
