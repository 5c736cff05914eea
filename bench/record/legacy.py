"""Old spellings in recorded logs, read in this one place (docs/logs.md "Logs of older versions").

A log keeps what it recorded; the code reads one spelling per quantity. Where a log recorded
before a rename holds the old one, the analysis (`bench.experiments._common.RunLog`) reads it
through `upgrade`, so old logs replay to the same scores. Nothing else accepts these spellings:
a config or a parameter file that uses one is an unknown key naming today's.

Renames, oldest first:

* device names are unique per bench: the shipped simulated configs named two load cells like the
  actuators next to them (``spring``, ``cylinder``); they are ``spring_cell`` and ``cylinder_cell``.
  A log whose recorded config has a load cell named like an actuator reads it as ``<name>_cell``
  (its capture signals ``loadcell.<name>`` and its truth's ``force_sensors``).
* one spelling per quantity, the spelling of the simulated plants' truth (which the logs' truth
  and the scores always had): the GCCR model parameter set's ``spring_k_n_m``,
  ``linear_density_kg_m``, ``rod_offset_m`` are ``spring_k_n_per_m``, ``xi_kg_per_m``,
  ``rod_radius_m`` (`MODEL_PARAM_RENAMES`); the spring rig's truth ``k_n_per_m`` is
  ``spring_k_n_per_m``, and its copy ``k_s_n_m`` is gone (`PLANT_TRUTH_RENAMES`).
* plan parameters added later whose default changes what the plan does: a log that did not record
  one ran the plan without it (`PLAN_PARAMS_BEFORE`). cylinder-stiffness measured no reference
  cylinder before `fixture_calibration` existed: its old logs are scored with the fixture's given
  stiffness (``fixture_calibration = "given"``).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

#: the suffix a load cell named like an actuator got (the shipped configs' spring, cylinder)
CELL_SUFFIX = "_cell"
#: recorded model parameter set → {old key: key}
MODEL_PARAM_RENAMES = {"gccr": {"spring_k_n_m": "spring_k_n_per_m", "linear_density_kg_m": "xi_kg_per_m",
                                "rod_offset_m": "rod_radius_m"}}
#: recorded plant truth (by fixture) → {old key: key, or None: a copy of another key, dropped}
PLANT_TRUTH_RENAMES = {"spring": {"k_n_per_m": "spring_k_n_per_m", "k_s_n_m": None}}
#: experiment → {plan parameter: the value a log that did not record it ran with}
PLAN_PARAMS_BEFORE = {"cylinder-stiffness": {"fixture_calibration": "given"}}


def _renamed(values: dict[str, Any], renames: Mapping[str, str | None]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in values.items():
        if k in renames:
            new = renames[k]
            if new is not None and new not in values:
                out[new] = v
        else:
            out[k] = v
    return out


def upgrade_model_params(model_params: dict[str, Any]) -> dict[str, Any]:
    """The recorded model parameter sets with today's keys."""
    return {name: _renamed(values, MODEL_PARAM_RENAMES[name])
            if name in MODEL_PARAM_RENAMES and isinstance(values, dict) else values
            for name, values in model_params.items()}


def upgrade_params(experiment: str, recorded: dict[str, Any]) -> dict[str, Any]:
    """The recorded plan parameters of an `experiment`'s log, with what an older version ran without
    a parameter it did not record (`PLAN_PARAMS_BEFORE`)."""
    before = PLAN_PARAMS_BEFORE.get(experiment, {})
    return {**{k: v for k, v in before.items() if k not in recorded}, **recorded}


def load_cell_renames(metadata: dict[str, Any]) -> dict[str, str]:
    """{old name: new name} of the load cells the log's recorded config named like an actuator."""
    cfg = metadata.get("bench_config") or {}
    actuators = cfg.get("actuators") or {}
    cells = cfg.get("loadcells") or {}
    if not isinstance(actuators, dict) or not isinstance(cells, dict):
        return {}
    return {n: f"{n}{CELL_SUFFIX}" for n in cells if n in actuators}


def signal_renames(metadata: dict[str, Any]) -> dict[str, str]:
    """{old signal: new signal} of a log (``loadcell.spring`` → ``loadcell.spring_cell``)."""
    return {f"loadcell.{old}": f"loadcell.{new}" for old, new in load_cell_renames(metadata).items()}


def upgrade_truth(truth: dict[str, Any], metadata: dict[str, Any]) -> dict[str, Any]:
    """The simulated bench's recorded truth with today's names."""
    out = copy.deepcopy(truth)
    cells = load_cell_renames(metadata)
    if cells and isinstance(out.get("force_sensors"), dict):
        out["force_sensors"] = {cells.get(n, n): v for n, v in out["force_sensors"].items()}
    renames = PLANT_TRUTH_RENAMES.get(out.get("fixture"))  # type: ignore[arg-type]
    if renames and isinstance(out.get("plant"), dict):
        out["plant"] = _renamed(out["plant"], renames)
    return out
