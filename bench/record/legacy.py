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
"""

from __future__ import annotations

import copy
from typing import Any

#: the suffix a load cell named like an actuator got (the shipped configs' spring, cylinder)
CELL_SUFFIX = "_cell"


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
    cells = load_cell_renames(metadata)
    if not cells or not isinstance(truth.get("force_sensors"), dict):
        return truth
    out = copy.deepcopy(truth)
    out["force_sensors"] = {cells.get(n, n): v for n, v in truth["force_sensors"].items()}
    return out
