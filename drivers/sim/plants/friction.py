"""Friction-coefficient rig (002 §5.1, Fig 8–10): a cable over one notched segment between a
hanging weight and the "friction" actuator pulling through the "tension" sensor.

Physics (node balance of docs/errata.md#002-eq-17, the model behind eq 45–47): the cable turns by α at
each of the two hole edges (α₁ = α₂ = α from the rig height, eq 44 via
`models.notched.rig_angles`); at a turn with t = tan(α/2) the tensions on its two sides
can differ by at most the friction of the normal force on the bisector, so the cable
slides toward the actuator only when T ≥ mg/K and back only when T ≤ mg·K, with
K = ((1 − μt)/(1 + μt))² (two turns). In between it sticks. The actuator and the
weight are joined by the (stiff) cable spring k_c, so

    T = k_c · (x − z − x₀)      (tension sensor, N; clamped at 0 when slack)

with z the cable position on the weight side; z moves only when T would leave the
stick band [mg·K, mg/K] (quasi-static: T is then held at the slip value).
True μ rises with the angle: μ(α) = μ₀ + slope·(α − α₀) (configurable).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from drivers.sim.plant import Plant
from drivers.sim.plants._base import position, truth_from
from models.schema import NonNegative, Positive

G = 9.81


@dataclass(frozen=True)
class FrictionTruth:
    mu0: NonNegative = 0.15                 # μ at α₀
    mu_slope_per_rad: float = 0.08    # dμ/dα
    alpha0_rad: float = 0.5
    cable_stiffness_n_per_m: Positive = 20000.0
    cable_offset_mm: float = 10.0     # actuator position where the cable becomes taut (x₀)
    height_m: Positive = 0.09            # initial rig height H (eq 44)


class FrictionPlant(Plant):
    fixture = "friction"
    devices = ("friction", "tension")

    def __init__(self, truth: dict | None = None, seed: int = 0):
        t = truth_from(FrictionTruth, self.fixture, truth)
        self.t = t
        self.seed = seed
        self.mass_kg = 0.0
        self.height_m = t.height_m
        self.alpha_rad = self._alpha_of_height(t.height_m)
        self._x_mm: float | None = None
        self._z_mm = 0.0      # cable displacement on the weight side (+ = weight raised)
        self._tension = 0.0

    # -- physics
    @staticmethod
    def _alpha_of_height(height_m: float) -> float:
        from models.notched import load_notched_params, rig_angles

        rig = load_notched_params().friction_rig
        assert rig is not None  # the bundled notched parameter set has a [friction_rig] table
        try:
            return float(rig_angles(dataclasses.replace(rig, heights_m=(float(height_m),))).alpha_rad[0])
        except ValueError as exc:
            raise ValueError(f"plant 'friction': height {height_m} m is outside the rig geometry "
                             f"({exc})") from None

    def mu(self, alpha_rad: float | None = None) -> float:
        a = self.alpha_rad if alpha_rad is None else alpha_rad
        mu = self.t.mu0 + self.t.mu_slope_per_rad * (a - self.t.alpha0_rad)
        if mu < 0:
            raise ValueError(f"plant 'friction': the true μ law gives μ = {mu:.4g} < 0 at α = {a:.4g} rad")
        return mu

    def ratio(self) -> float:
        """K = T_weight-side/T_actuator-side when the cable slides toward the actuator."""
        tt = math.tan(self.alpha_rad / 2.0) * self.mu()
        if tt >= 1.0:
            raise ValueError("plant 'friction': μ·tan(α/2) >= 1: the cable would lock")
        k = (1.0 - tt) / (1.0 + tt)
        return k * k

    def slip_tensions_n(self) -> tuple[float, float]:
        """(loading, unloading) slip tensions mg/K and mg·K."""
        w = self.mass_kg * G
        k = self.ratio()
        return w / k, w * k

    def _relax(self) -> None:
        x = self._x_mm if self._x_mm is not None else self.t.cable_offset_mm
        kc = self.t.cable_stiffness_n_per_m / 1000.0  # N/mm
        if self.mass_kg <= 0:
            self._z_mm = x - self.t.cable_offset_mm  # nothing holds the cable: it follows, slack
            self._tension = 0.0
            return
        hi, lo = self.slip_tensions_n()
        tension = kc * (x - self._z_mm - self.t.cable_offset_mm)
        if tension > hi:          # slides: the weight rises
            self._z_mm = x - self.t.cable_offset_mm - hi / kc
            tension = hi
        elif tension < lo:        # slides back: the weight descends
            self._z_mm = x - self.t.cable_offset_mm - lo / kc
            tension = lo
        self._tension = max(tension, 0.0)

    # -- Plant
    def step(self, t_s, dt_s, positions_mm) -> None:
        self._x_mm = position(positions_mm, "friction", self.fixture)
        self._relax()

    def forces_n(self) -> dict[str, float]:
        return {"tension": self._tension}

    def actuator_loads_n(self) -> dict[str, float]:
        return {"friction": self._tension}

    def operator(self, action: str, **kw) -> None:
        if action == "hang_weight":
            m = float(kw.get("mass_kg", float("nan")))
            if not m >= 0 or not math.isfinite(m):
                raise ValueError(f"plant 'friction': hang_weight needs mass_kg >= 0, got {kw!r}")
            fresh = self.mass_kg == 0.0
            self.mass_kg = m
            if fresh and m > 0:
                # the weight is let go: it descends until the friction holds it (T = mg·K)
                kc = self.t.cable_stiffness_n_per_m / 1000.0
                x = self._x_mm if self._x_mm is not None else self.t.cable_offset_mm
                self._z_mm = x - self.t.cable_offset_mm - self.slip_tensions_n()[1] / kc
            self._relax()
        elif action == "set_height":
            h = float(kw.get("height_m", float("nan")))
            a = self._alpha_of_height(h)
            self.mu(a)
            self.height_m, self.alpha_rad = h, a
            self._relax()
        elif action == "set_angle":
            if "index" in kw:
                from models.notched import load_notched_params

                frig = load_notched_params().friction_rig
                assert frig is not None  # the bundled notched parameter set has a [friction_rig] table
                hs = frig.heights_m
                i = int(kw["index"])
                if not 0 <= i < len(hs):
                    raise ValueError(f"plant 'friction': set_angle index {i} outside 0..{len(hs) - 1}")
                self.operator("set_height", height_m=hs[i])
                return
            a = float(kw.get("alpha_rad", float("nan")))
            if not 0 < a < math.pi:
                raise ValueError("plant 'friction': set_angle needs alpha_rad in (0, π) or index, "
                                 f"got {kw!r}")
            self.mu(a)
            self.alpha_rad = a
            self._relax()
        else:
            super().operator(action, **kw)

    def truth(self) -> dict:
        d = dataclasses.asdict(self.t)
        d.update(mu=self.mu(), alpha_rad=self.alpha_rad, height_now_m=self.height_m, mass_kg=self.mass_kg,
                 friction_law="node_balance_two_turns")
        return d
