"""Notched rig (002): the notched robot pulled by "notched_drive" through the "tension" sensor.

Physics (not the BCM scoring model): the drive tension F₀ = k_d·max(0, x − x₀) (cable and
drive compliance lumped in k_d). Along the robot the cable loses tension at each hole
edge by the node balance of docs/errata.md#002-eq-17 with the true μ: a turn β gives
k = (1 − μ tan(β/2))/(1 + μ tan(β/2)) when the cable slides distally (loading) and 1/k
when it slides back (unloading); each joint's cable turns by β = θ_i/2 at two edges:
F₁ = k(θ₁/2) F₀, F_i = k(θ_{i−1}/2) k(θ_i/2) F_{i−1}. Each joint's two flexure strips are
exact elastica cantilevers (`models.elastica`, tabulated over the tension) under the
moment F_i r_c and the axial compression F_i, shared equally. Stick: between the
loading and the unloading equilibria the cable sticks and every joint keeps its angle
(θ_i = clip(θ_i,old, θ_i,fwd, θ_i,rev)), so loading and unloading differ.
Robot frame: x along the base axis, y toward the pulled cable (bending up), origin at
the proximal face of the base disk; markers at the disk centres (z = outer radius).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Annotated

import numpy as np

from drivers.sim.plant import Plant
from drivers.sim.plants._base import position, truth_from
from models.elastica import solve_cantilever_batch
from models.schema import NonNegative, Positive, Range


@dataclass(frozen=True)
class NotchedTruth:
    youngs_modulus_pa: Positive = 1.8e9
    beam_length_m: Positive = 0.006
    beam_thickness_m: Positive = 0.0015
    beam_depth_m: Positive = 0.002
    n_joints: Annotated[int, Range(1, 200)] = 7
    disk_height_m: NonNegative = 0.003
    cable_offset_m: Positive = 0.0045
    outer_diameter_m: float = 0.011
    mu: NonNegative = 0.17                      # true cable/hole friction
    drive_stiffness_n_per_mm: Positive = 1.0
    drive_slack_mm: float = 2.0           # x₀
    max_tension_n: Positive = 20.0           # range of the tabulated flexure solutions


class NotchedPlant(Plant):
    fixture = "notched"
    devices = ("notched_drive", "tension")
    #: the truth readings 002 does not give: field → (symbol, what it is set to) (see GccrPlant.READINGS)
    READINGS = {"mu": ("μ", "not tuned: the true cable–hole friction, a reading (the model's is 0.15)")}

    def __init__(self, truth: dict | None = None, seed: int = 0):
        t = truth_from(NotchedTruth, self.fixture, truth)
        self.t = t
        self.seed = seed
        ei = t.youngs_modulus_pa * t.beam_depth_m * t.beam_thickness_m**3 / 12.0  # one strip
        self.ei_strip_nm2 = ei
        f = np.linspace(0.0, t.max_tension_n, 401)
        r = solve_cantilever_batch(t.beam_length_m, ei, tip_force_n=np.column_stack([-0.5 * f, 0 * f]),
                                   tip_moment_nm=0.5 * f * t.cable_offset_m, n_points=11)
        self._tab_f = f
        self._tab_theta = r.theta_rad[:, -1]
        self._tab_x = r.x_m[:, -1]
        self._tab_y = r.y_m[:, -1]
        self._theta = np.zeros(t.n_joints)
        self._tension = 0.0
        self._last_x: float | None = None
        self._chain = self._build_chain(self._theta)

    # -- physics
    def _angle_of_force(self, f):
        if np.any(np.asarray(f) > self.t.max_tension_n):
            raise ValueError(f"plant 'notched': cable tension beyond max_tension_n = "
                             f"{self.t.max_tension_n} N")
        return np.interp(f, self._tab_f, self._tab_theta)

    def _k(self, beta, direction):
        tt = self.t.mu * np.tan(np.asarray(beta) / 2.0)
        k = (1.0 - tt) / (1.0 + tt)
        return k if direction == "forward" else 1.0 / k

    def joint_forces(self, f0: float, theta, direction: str) -> np.ndarray:
        n = self.t.n_joints
        out = np.empty(n)
        k_half = self._k(np.abs(theta) / 2.0, direction)
        f = f0 * k_half[0]
        out[0] = f
        for i in range(1, n):
            f = f * k_half[i - 1] * k_half[i]
            out[i] = f
        return out

    def equilibrium(self, f0: float, direction: str) -> np.ndarray:
        """Joint angles with the cable sliding in `direction` (fixed point over the tensions)."""
        theta = self._angle_of_force(np.full(self.t.n_joints, f0))
        for _ in range(100):
            new = self._angle_of_force(self.joint_forces(f0, theta, direction))
            if np.max(np.abs(new - theta)) < 1e-12:
                return new
            theta = new
        raise ValueError("plant 'notched': the cable-friction fixed point did not converge")

    def _build_chain(self, theta):
        """Points base → tip: every disk face and the centres (x axial, y lateral)."""
        t = self.t
        p = np.zeros(2)
        ang = 0.0
        faces = [p.copy()]
        for i in range(t.n_joints + 1):
            d = np.array([math.cos(ang), math.sin(ang)])
            p = p + t.disk_height_m * d
            faces.append(p.copy())
            if i == t.n_joints:
                break
            th = float(theta[i])
            f = float(np.interp(th, self._tab_theta, self._tab_f))
            bx, by = np.interp(f, self._tab_f, self._tab_x), np.interp(f, self._tab_f, self._tab_y)
            c, s = math.cos(ang), math.sin(ang)
            p = p + np.array([c * bx - s * by, s * bx + c * by])
            faces.append(p.copy())
            ang += th
        return np.array(faces), ang

    # -- Plant
    def step(self, t_s, dt_s, positions_mm) -> None:
        x = position(positions_mm, "notched_drive", self.fixture)
        if self._last_x is not None and x == self._last_x:
            return
        self._last_x = x
        f0 = self.t.drive_stiffness_n_per_mm * max(0.0, x - self.t.drive_slack_mm)
        th_f = self.equilibrium(f0, "forward")
        th_r = self.equilibrium(f0, "reverse")
        self._theta = np.clip(self._theta, np.minimum(th_f, th_r), np.maximum(th_f, th_r))
        self._tension = f0
        self._chain = self._build_chain(self._theta)

    def forces_n(self) -> dict[str, float]:
        return {"tension": self._tension}

    def actuator_loads_n(self) -> dict[str, float]:
        return {"notched_drive": self._tension}

    def joint_angles_rad(self) -> np.ndarray:
        return self._theta.copy()

    def centerline_robot_m(self) -> np.ndarray:
        return self._chain[0].copy()

    def markers_robot_m(self) -> np.ndarray:
        faces = self._chain[0]
        centres = 0.5 * (faces[0::2] + faces[1::2])
        return np.column_stack([centres, np.full(len(centres), 0.5 * self.t.outer_diameter_m)])

    def tip_rpy_rad(self) -> tuple[float, float, float]:
        return (0.0, float(self._chain[1]), 0.0)

    def truth(self) -> dict:
        d = dataclasses.asdict(self.t)
        d.update(ei_strip_nm2=self.ei_strip_nm2, tension_now_n=self._tension,
                 joint_angles_now_rad=self._theta.tolist(), friction_model="node", flexure_model="elastica")
        return d
