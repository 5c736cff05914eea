"""Named sim presets: alternative plant truths for the simulated bench.

The default simulated prototypes are the papers' prototypes (the plants' dataclass defaults:
000 Table 2 with docs/errata.md#000-table-2, EI = 0.4565 N m²; 002 Table 2). A preset is a ``[sim]``
table merged
over the config's own (``[sim.plants.<fixture>]`` keys win over the config's), selected with
``bench run NAME --sim-preset NAME``; `bench demo` runs its calibrate-then-score part on
``miscalibrated``.

* ``nominal`` — nothing changed (the papers' prototypes).
* ``miscalibrated`` — the GCCR plant with EI 0.30 (the earlier default) (on the same rig, guided-end
  mass included): true EI 0.30 N m² against the nominal 0.4565, the disks spreading along the
  rods during growth (so the SAM holds back none of the sag), one Jenkins contact share with
  kinetic = static friction. The static models scored with the nominal EI fail on it; a fit of
  EI repairs it (bench demo, part 2). A load carried through the growth (000 Fig 12's stiffness
  protocol) gets no SAM gain on it: the sliding disks hold no friction moment (docs/paper-consistency.md
  §2.2). The notched plant of the same preset is a print softer than
  the datasheet (E 1.4 GPa against the nominal 1.8) with rougher cable holes (μ 0.25 against the
  model's 0.15): what the closed loop of shape-tracking must absorb. The demo's part 2 runs only
  GCCR experiments, so its scores do not depend on the notched entry.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

from common.errors import ConfigError


@dataclass(frozen=True)
class Preset:
    name: str
    doc: str
    sim: dict = field(default_factory=dict)   # merged over the config's [sim] table


PRESETS: dict[str, Preset] = {p.name: p for p in (
    Preset("nominal", "the papers' prototypes (the plant defaults)"),
    Preset("miscalibrated",
           "GCCR true EI 0.30 N m² vs nominal 0.4565, disks sliding along the rods while growing "
           "(the pre-issue-14 plant): the demo's calibrate-then-score target; notched E 1.4 GPa vs "
           "1.8, μ 0.25 vs 0.15",
           {"plants": {"gccr": {"ei_nm2": 0.30, "growth_slides": True,
                                "friction_efficiency": 0.5, "presliding_strain": 0.015, "share_2": 0.0,
                                "residual_friction_n": 0.13, "static_friction_ratio": 1.0},
                       "notched": {"youngs_modulus_pa": 1.4e9, "mu": 0.25}}}),
)}


def names() -> list[str]:
    return list(PRESETS)


def preset(name: str) -> Preset:
    if name not in PRESETS:
        raise ConfigError(f"unknown sim preset {name!r}; known: {', '.join(PRESETS)} "
                          f"(see drivers/sim/presets.py)")
    return PRESETS[name]


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        both = isinstance(v, dict) and isinstance(out.get(k), dict)
        out[k] = _merge(out[k], v) if both else copy.deepcopy(v)
    return out


def merged_sim_table(sim: dict | None, name: str) -> dict:
    """The config's [sim] table with preset `name` merged over it."""
    return _merge(dict(sim or {}), preset(name).sim)


def apply_preset(cfg, name: str | None):
    """A BenchConfig with preset `name` merged into its [sim] table (`cfg` itself for None)."""
    if name is None:
        return cfg
    preset(name)

    def edit(raw: dict) -> None:
        raw["sim"] = merged_sim_table(raw.get("sim"), name)

    return cfg.variant(f"+ sim preset {name}", edit)
