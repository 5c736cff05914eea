"""Spring rig (000 §5.1): the "spring" actuator stretches the SAM's tension spring on the
"spring_cell" load cell.

Physics: a close-coiled tension spring with initial tension (preload) F₀ and stiffness
k_s: slack (F = 0) while the hook-to-hook distance is below the free length, then
F = F₀ + k_s·extension. The actuator position x (mm, from home) sets the distance
l = free_length − slack + x/1000, so the spring engages after `slack_mm` of travel.
Truth: k_s = nominal·(1 + spread·N(0,1)) from the seed (manufacturing spread).

Optionally viscoelastic (a standard linear solid: a Maxwell arm of stiffness `relax_k_n_per_m`
and time constant `relax_tau_s` in parallel with the spring; both 0 by default, then the truth
does not list them): after a stretch the force relaxes as F∞ + ΔF·exp(−t/τ), ΔF = k_r·Δx for a
fast stretch. The arm force is integrated exactly for a constant extension rate over each step:
F_r ← F_r·e^(−dt/τ) + k_r·(Δx/dt)·τ·(1 − e^(−dt/τ)).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from drivers.sim.plant import Plant
from drivers.sim.plants._base import position, truth_from
from models.schema import Invalid, NonNegative, Positive


@dataclass(frozen=True)
class SpringTruth:
    k_nominal_n_per_m: Positive = 43.8   # 000 Table 2
    k_spread: NonNegative = 0.02               # relative 1σ manufacturing spread (seeded)
    spring_k_n_per_m: Positive | None = None    # the true k_s; None: nominal with the seeded spread
    preload_n: NonNegative = 0.3               # initial tension of the coils
    free_length_m: Positive = 0.08
    slack_mm: NonNegative = 2.0                # actuator travel before the spring engages
    relax_k_n_per_m: NonNegative = 0.0         # viscoelastic Maxwell arm stiffness (0: an elastic spring)
    relax_tau_s: NonNegative = 0.0             # its relaxation time constant τ

    def __post_init__(self) -> None:
        if self.relax_k_n_per_m > 0 and not self.relax_tau_s > 0:
            raise Invalid("relax_tau_s", "relax_k_n_per_m > 0 needs a relax_tau_s > 0")


class SpringPlant(Plant):
    fixture = "spring"
    devices = ("spring", "spring_cell")

    def __init__(self, truth: dict | None = None, seed: int = 0):
        t = truth_from(SpringTruth, self.fixture, truth)
        if t.spring_k_n_per_m is None:
            rng = np.random.default_rng([seed, 0x5A1])
            k = t.k_nominal_n_per_m * (1.0 + t.k_spread * float(rng.standard_normal()))
            t = dataclasses.replace(t, spring_k_n_per_m=k)
        assert t.spring_k_n_per_m is not None  # drawn above when not given
        self.t = t
        self._force = 0.0
        self._arm_n = 0.0          # the Maxwell arm's force
        self._ext_m: float | None = None

    def step(self, t_s, dt_s, positions_mm) -> None:
        x = position(positions_mm, "spring", self.fixture)
        ext_m = (x - self.t.slack_mm) / 1000.0
        k = self.t.spring_k_n_per_m
        assert k is not None  # set in __init__
        ext = max(ext_m, 0.0)
        if self.t.relax_k_n_per_m > 0:
            prev = ext if self._ext_m is None else self._ext_m
            tau, kr = self.t.relax_tau_s, self.t.relax_k_n_per_m
            if dt_s > 0:
                decay = np.exp(-dt_s / tau)
                self._arm_n = self._arm_n * decay + kr * (ext - prev) / dt_s * tau * (1.0 - decay)
            self._ext_m = ext
        self._force = self.t.preload_n + k * ext_m + self._arm_n if ext_m > 0 else 0.0

    def forces_n(self) -> dict[str, float]:
        return {"spring_cell": self._force}

    def actuator_loads_n(self) -> dict[str, float]:
        return {"spring": self._force}

    def truth(self) -> dict:
        d = dataclasses.asdict(self.t)
        if not self.t.relax_k_n_per_m > 0:   # an elastic spring: the viscoelastic keys do not apply
            del d["relax_k_n_per_m"], d["relax_tau_s"]
        return d
