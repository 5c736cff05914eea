"""Cylinder rig (004 eq 13): the "cylinder" actuator pushes the "cylinder_cell" load cell through
the series compliance of the electric cylinder, with backlash and a contact stiffness.

Physics: the drive position x (nut, mm) moves the rod end u through the nut play
(a backlash / play operator of width b: u follows x with a dead band of b, i.e. the
rod stays put while the nut crosses the play on a reversal — the rod is held by its
preloaded guide). Beyond the contact position x_c the chain is compressed:

    F = k_eq(x) · max(0, u − x_c),   1/k_eq = 1/K_R + 1/K_N + 1/K_B + 1/K_S(x) + 1/K_c

with the screw term posture dependent, K_S = E π d_r² / (4 L_free), L_free =
L_free,0 + x (004 eq 13 with docs/errata.md#004-eq-13), and K_c the contact stiffness of the load-cell
fixture (a compliant pad by default, so that the bench's 20 µm steps stay below the
load cell's range; set it to a large value for a stiff fixture).
Truth defaults: the small-arm cylinder of 004 (models/params/arm.toml) — the same equation and values as
the scoring model, so a model comparison on this plant holds by construction unless a test changes
the truth (e.g. a 30 % softer cylinder).

Fixture calibration (operator action ``mount``, specimen "reference" / "test"): a reference cylinder of
certified stiffness `reference_stiffness_n_per_um` (true value; its certificate is an experiment
parameter) can take the place of the cylinder under test in the same fixture, so the fixture's
compliance — 1/K_c, far larger than the cylinder's — is measured and calibrated out.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from drivers.sim.plant import Plant
from drivers.sim.plants._base import position, truth_from
from models.schema import NonNegative, Positive


@dataclass(frozen=True)
class CylinderTruth:
    k_rod_n_per_um: Positive = 1416.0       # K_R (004, small arm)
    k_nut_n_per_um: Positive = 2210.0       # K_N
    k_bearing_n_per_um: Positive = 2650.0   # K_B
    screw_modulus_pa: Positive = 2.06e11
    screw_root_diameter_m: Positive = 0.0392
    screw_free_length_at_home_m: Positive = 0.10
    contact_stiffness_n_per_um: Positive = 2.0   # K_c: load-cell fixture pad
    contact_mm: float = 3.0              # rod-end position where it touches the load cell
    backlash_um: NonNegative = 15.0            # nut play (dead band)
    reference_stiffness_n_per_um: Positive = 500.0   # the reference cylinder of the fixture calibration


class CylinderPlant(Plant):
    fixture = "cylinder"
    devices = ("cylinder", "cylinder_cell")

    def __init__(self, truth: dict | None = None, seed: int = 0):
        t = truth_from(CylinderTruth, self.fixture, truth)
        self.t = t
        self.seed = seed
        self._u_mm: float | None = None   # rod end position
        self._x_mm = 0.0
        self._force = 0.0
        self.specimen = "test"            # "reference" while the reference cylinder is mounted

    def screw_stiffness_n_per_um(self, x_mm: float) -> float:
        t = self.t
        free = t.screw_free_length_at_home_m + max(x_mm, 0.0) / 1000.0
        return t.screw_modulus_pa * math.pi * t.screw_root_diameter_m**2 / (4.0 * free) / 1e6

    def cylinder_stiffness_n_per_um(self, x_mm: float) -> float:
        """The mounted cylinder alone: 004 eq 13 (the test unit) or the reference's true stiffness."""
        t = self.t
        if self.specimen == "reference":
            return t.reference_stiffness_n_per_um
        ks = (t.k_rod_n_per_um, t.k_nut_n_per_um, t.k_bearing_n_per_um, self.screw_stiffness_n_per_um(x_mm))
        return 1.0 / sum(1.0 / k for k in ks)

    def stiffness_n_per_um(self, x_mm: float) -> float:
        """The chain the load cell sees: the mounted cylinder in series with the fixture pad."""
        return 1.0 / (1.0 / self.cylinder_stiffness_n_per_um(x_mm) + 1.0 / self.t.contact_stiffness_n_per_um)

    def operator(self, action: str, **kw) -> None:
        if action == "mount_specimen":
            spec = kw.get("specimen")
            if set(kw) != {"specimen"} or spec not in ("reference", "test"):
                raise ValueError(f"plant 'cylinder': action 'mount_specimen' takes specimen = 'reference' or "
                                 f"'test', got {kw!r}")
            self.specimen = spec
            self._u_mm = None          # a remounted cylinder starts on its pushing flank
        else:
            super().operator(action, **kw)

    def step(self, t_s, dt_s, positions_mm) -> None:
        x = position(positions_mm, "cylinder", self.fixture)
        half = 0.5 * self.t.backlash_um / 1000.0
        if self._u_mm is None:
            self._u_mm = x - half          # start on the pushing flank
        # play operator: the rod end moves only when the nut reaches a flank
        if x - self._u_mm > half:
            self._u_mm = x - half
        elif self._u_mm - x > half:
            self._u_mm = x + half
        self._x_mm = x
        pen_um = (self._u_mm - self.t.contact_mm) * 1000.0
        self._force = self.stiffness_n_per_um(x) * pen_um if pen_um > 0 else 0.0

    def forces_n(self) -> dict[str, float]:
        return {"cylinder_cell": self._force}

    def actuator_loads_n(self) -> dict[str, float]:
        return {"cylinder": self._force}

    def truth(self) -> dict:
        d = dataclasses.asdict(self.t)
        x = self.t.contact_mm
        d["k_screw_n_per_um"] = self.screw_stiffness_n_per_um(x)
        spec, self.specimen = self.specimen, "test"   # the truth of the unit under test
        d["stiffness_n_per_um"] = self.stiffness_n_per_um(x)
        d["cylinder_stiffness_n_per_um"] = self.cylinder_stiffness_n_per_um(x)
        self.specimen = spec
        return d
