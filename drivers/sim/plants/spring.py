"""Spring rig (000 §5.1): the "spring" actuator stretches the SAM's tension spring on the
"spring_cell" load cell.

Physics: a close-coiled tension spring with initial tension (preload) F₀ and stiffness
k_s: slack (F = 0) while the hook-to-hook distance is below the free length, then
F = F₀ + k_s·extension. The actuator position x (mm, from home) sets the distance
l = free_length − slack + x/1000, so the spring engages after `slack_mm` of travel.
Truth: k_s = nominal·(1 + spread·N(0,1)) from the seed (manufacturing spread).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from drivers.sim.plant import Plant
from drivers.sim.plants._base import position, truth_from
from models.schema import NonNegative, Positive


@dataclass(frozen=True)
class SpringTruth:
    k_nominal_n_per_m: Positive = 43.8   # 000 Table 2
    k_spread: NonNegative = 0.02               # relative 1σ manufacturing spread (seeded)
    spring_k_n_per_m: Positive | None = None    # the true k_s; None: nominal with the seeded spread
    preload_n: NonNegative = 0.3               # initial tension of the coils
    free_length_m: Positive = 0.08
    slack_mm: NonNegative = 2.0                # actuator travel before the spring engages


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

    def step(self, t_s, dt_s, positions_mm) -> None:
        x = position(positions_mm, "spring", self.fixture)
        ext_m = (x - self.t.slack_mm) / 1000.0
        k = self.t.spring_k_n_per_m
        assert k is not None  # set in __init__
        self._force = self.t.preload_n + k * ext_m if ext_m > 0 else 0.0

    def forces_n(self) -> dict[str, float]:
        return {"spring_cell": self._force}

    def actuator_loads_n(self) -> dict[str, float]:
        return {"spring": self._force}

    def truth(self) -> dict:
        return dataclasses.asdict(self.t)
