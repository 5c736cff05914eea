"""GCCR rig (paper 000): three rod actuators → robot length and bending; the shape is an
elastica under its own weight and the tip load, with rod–disk friction (the SAM).

Kinematics (000 eq 1–2, docs/errata.md#000-eq-2 convention): rod positions p_i (mm, from L0) give
L = L0 + mean(p_i) and ΔL_i = p_i − mean = −r θ0 cos(ψ_i − φ), ψ_i = π(2i−1)/3; the
in-plane component θ_up = −(2/(3r)) Σ ΔL_i cos ψ_i is an imposed (rest) curvature
κ_a = θ_up/L in the camera plane (positive: bends up). The out-of-plane part is ignored.

Friction (why not a constant moment: docs/errata.md#000-stiffness — it lowers k_r). Rod i sits at
y_i = r cos ψ_i = (½, −1, ½) r from the neutral axis of the vertical bending plane. A
bend by Δκ makes rod i slide axially through the disks by the strain u_i = −y_i Δκ (a
bend up shortens the arcs above the neutral axis; growth is +), unless the disks hold
it: then the rod carries an axial force and the bundle bends as a (partially)
composite section — the parallel-axis term Σ y_i² of the stuck rods. Each rod at each
section is a Jenkins element (elastic presliding + Coulomb slip):

    f_i = f_max · clip((u_i − e_i)/ε_p, ±c),   M = EI_e (κ − κ_a) − Σ_i y_i f_i,

e_i the slip strain (updated where the clip saturates; c = 1 while the rods move, μ_s/μ
at rest: stick–slip, below), ε_p the presliding strain
(contact stiffness ∝ normal load: f_max/ε_p, Dahl/Iwan), f_max the axial force the
clamped disks can lock into a rod: f_max = η μ F_c with F_c = k_s (ρ (L − L0) + e0)
(000 eq 3–5 chain: the spring tension F_c through the cables, F_f = μF_c per rod;
ρ = 0.871 the cable-length rate of §5.5; η the share acting at the rod–disk
contacts). The section's full slip moment is Σ|y_i| f_max = 2 r f_max (the printed
M_s = 3 F_f r assumes a lever r for every rod). A small residual friction f_res
(rods on slack disks, SAM disengaged) acts the same way, always.

Growth (why a plant whose disks stay put gives CD_e ≈ 0). Coulomb friction resists the
*relative* sliding of a rod through a disk. If the disks stay at their arc stations while
the rods are pushed through them (`growth_slides = True`), the growth slide ΔL ≫ the
bending slide y_i Δκ, every rod slides outward and its friction is +f_max whatever the
sag does: Σ y_i f_max = 0 (Σ y_i = 0), so the friction carries no moment and the grown
shape is the friction-free elastica — no compensation. 000 §3.1 says what the SAM does
instead: the cables clamp the disks onto the rods and "limit the rod displacement relative
to the constraint disks"; the compression springs spread the disks only while their push
beats the friction (slack cables). So with the SAM engaged and its friction per rod above
the springs' push `disk_push_n`, the disks ride on the rods (`rides`): only the
differential (bending) motion slides through them, and the friction resists exactly the
sliding the sag needs — part of the sag that develops while the robot grows is held back
(000 Table 4, CD_e). With the SAM off the disks spread and the rods slide (growth-saturated
residual friction, as before).

Stick–slip (000 §6: "resistance from static internal frictional force"): the contacts
slip at the kinetic limit f_max while the rods move and hold up to the static limit
(μ_s/μ) f_max once they rest. The contacts are an Iwan pair per rod (a stiff share with
presliding strain ε_p and a compliant share 2, both Jenkins elements). After growth the
contacts sit at the kinetic limit against the sag; loading at rest then has the headroom
up to the static limit (stuck, composite section: the stiffening of 000 §5.4, Fig 12–13),
the stiff share slips near the base (the loading branch's residual), and unloading
reverses every contact (the stiff return branch: the hysteresis of Fig 13). k_r and CD_e
grow with k_s and μ (f_max ∝ μ k_s) and vanish with them.

Calibration (truth defaults; not given in 000, readings chosen so the paper's measured
effects come out): η = 0.9, ε_p = 0.0045 / 0.04 with share_2 = 0.5, μ_s/μ = 1.9,
f_res = 0.06 N, a guided-end mass 7 g (end plate with the rod and cable terminations; it
puts the no-SAM tip where Table 4 has it, EE_d ≈ 23 mm) give at 0.75 m CD_e ≈ 69 mm, gaps
≈ 23 / 5 mm and a linear-slope gain ≈ +65 % (paper 69 mm, 26.3 / 5.2 mm, +79.6 %; its
1.77 N/m without SAM is below what any EI allows, docs/paper-consistency.md). The
pre-issue-14 plant is the sim preset "miscalibrated" (drivers/sim/presets.py).

The discrete rod (n_seg rigid segments, weight at the segment midpoints, rotational
joints) is solved per increment by semi-smooth Newton with the exact Jacobian
∂m_j/∂Δ_i = −G_max(i,j), G_k = Σ_{p beyond node k} (p − r_k)·f_p, and a backtracking
line search on the (convex in the friction state) total potential. Large load or
length changes are split into increments so the friction follows the path. SAM
disengaged and f_res = 0: exactly `models.elastica.solve_cantilever`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Annotated

import numpy as np

from drivers.limits import FRACTION
from drivers.sim.plant import Plant
from drivers.sim.plants._base import position, truth_from
from models.elastica import solve_cantilever
from models.schema import NonNegative, Positive, Range

G = 9.81
RODS = ("rod_1", "rod_2", "rod_3")
PSI = np.pi * (2 * np.arange(1, 4) - 1) / 3.0     # ψ_i (000 eq 2)
Y_UNIT = np.cos(PSI)                               # y_i / r in the vertical bending plane

Fraction = Annotated[float, FRACTION]


@dataclass(frozen=True)
class GccrTruth:
    ei_nm2: Positive = 0.4565           # E_e I_e (docs/errata.md#000-table-2: plausible 0.19–0.46)
    xi_kg_per_m: NonNegative = 0.17       # Ξ
    tip_mass_kg: NonNegative = 0.007      # guided end (end plate, rod and cable terminations): a reading
    l0_m: Positive = 0.20
    rod_radius_m: Positive = 0.05      # r
    mu: NonNegative = 0.128
    spring_k_n_per_m: NonNegative = 43.8  # k_s
    cable_rate: float = 0.871       # Δl_cable / ΔL (000 §5.5: 87.1 %)
    spring_pre_extension_m: float = 0.005   # e0: cables kept taut at L0 (reading; not given)
    friction_efficiency: NonNegative = 0.9     # η: share of μF_c locked into each rod by the disks
    presliding_strain: Positive = 4.5e-3     # ε_p: axial rod strain to mobilise the friction
    presliding_strain_2: Positive = 4.0e-2   # ε_p of the second (compliant) share of the contacts
    share_2: Fraction = 0.5                  # share of η μ F_c in the compliant contacts (Iwan pair)
    residual_friction_n: NonNegative = 0.06     # f_res per rod with slack cables (SAM off), N
    stop_relaxation: Fraction = 0.0          # share of the growth-locked friction released at a stop
    growth_slides: bool = False           # SAM engaged: the disks spread along the rods as it grows
    disk_push_n: NonNegative = 0.1              # compression-spring push spreading a disk, per rod, N
    #: μ_s/μ: static over kinetic friction (stick–slip)
    static_friction_ratio: Annotated[float, Range(1.0, 100.0, why="static >= kinetic friction")] = 1.9
    base_angle_rad: float = 0.0
    n_seg: Annotated[int, Range(4, 2000)] = 40
    marker_spacing_m: Positive = 0.05
    sam_engaged: bool = True
    max_load_step_n: Positive = 0.02   # load increments for the friction path
    max_length_step_m: Positive = 0.02  # length increments while the rods move


class GccrPlant(Plant):
    fixture = "gccr"
    devices = ("rod_1", "rod_2", "rod_3", "tip")
    #: the truth readings 000 does not give, tuned so the plant gives published numbers: field →
    #: (symbol, what it is tuned to). Those numbers are this plant's calibration targets (no evidence
    #: on the simulated bench); `bench plant-sensitivity` varies each reading by ±30 %.
    READINGS = {
        "friction_efficiency": ("η", "CD_e = 69 mm (Table 4)"),
        "presliding_strain": ("ε_p", "the hysteresis gaps 26.3 / 5.2 mm (Fig 13)"),
        "presliding_strain_2": ("ε_p2", "the hysteresis gaps (Fig 13)"),
        "share_2": ("share_2", "the hysteresis gaps (Fig 13)"),
        "static_friction_ratio": ("μ_s/μ", "the hysteresis gap with SAM, 26.3 mm (Fig 13)"),
        "residual_friction_n": ("f_res", "the hysteresis gap without SAM, 5.2 mm (Fig 13)"),
        "tip_mass_kg": ("m_end", "EE_d without SAM, 23 mm (Table 4)"),
    }

    def __init__(self, truth: dict | None = None, seed: int = 0):
        t = truth_from(GccrTruth, self.fixture, truth)
        self.t = t
        self.seed = seed
        self.sam = t.sam_engaged
        self.load_n = 0.0
        self.length_m = t.l0_m
        self.kappa_rest = 0.0
        n = t.n_seg
        # elements per joint: 3 SAM (rods 1–3), 3 residual (rods 1–3); slide strain per
        # curvature −y_i (a bend up shortens the arc of the rods above the neutral axis:
        # they slide back toward the base, the growth direction is +)
        self._lever = np.tile(-Y_UNIT * t.rod_radius_m, 3)
        # elements: SAM stiff share, SAM compliant share, residual (rods 1–3 each)
        self._eps = np.r_[np.full(3, t.presliding_strain), np.full(3, t.presliding_strain_2),
                          np.full(3, t.presliding_strain)]
        self._delta = np.zeros(n)          # joint rotations Δ_j (rad), j = 0..n−1 (node j)
        self._e = np.zeros((n, 9))         # slip strain of each element
        self._rods_m = np.zeros(3)         # rod positions at the last solve (m, from L0)
        self._rods_pending = np.zeros(3)
        self._solved: tuple | None = None  # inputs of the last solve
        self._pending: tuple | None = None
        self._xy = np.zeros((n + 1, 2))
        self._theta = np.zeros(n + 1)
        self._solve_now()

    # ------------------------------------------------------------------ physics
    def clamp_force_n(self, length_m: float | None = None) -> float:
        """F_c = k_s (ρ(L − L0) + e0), the spring tension on the cables (000 eq 3–4, §5.5)."""
        L = self.length_m if length_m is None else length_m
        ext = self.t.cable_rate * (L - self.t.l0_m) + self.t.spring_pre_extension_m
        return self.t.spring_k_n_per_m * max(ext, 0.0)

    def rod_friction_n(self, length_m: float | None = None, sam: bool | None = None) -> np.ndarray:
        """Kinetic f_max of the 9 elements per section: η μ F_c (000 eq 5) split into the stiff
        and the compliant contact share for the SAM (if engaged), then f_res."""
        sam = self.sam if sam is None else sam
        f_sam = self.t.friction_efficiency * self.t.mu * self.clamp_force_n(length_m) if sam else 0.0
        w2 = self.t.share_2
        return np.r_[np.full(3, (1 - w2) * f_sam), np.full(3, w2 * f_sam),
                     np.full(3, self.t.residual_friction_n)]

    def rides(self, length_m: float | None = None) -> bool:
        """True when the clamped disks ride on the rods as the robot grows: the SAM's friction per
        rod exceeds the push of the compression springs that spread the disks (000 §3.1)."""
        f = self.rod_friction_n(length_m)
        return self.sam and not self.t.growth_slides and float(f[0] + f[3]) > self.t.disk_push_n

    def friction_moment_nm(self, length_m: float | None = None) -> float:
        """Full slip moment of a section: Σ|y_i| f_max (SAM + residual)."""
        return float(np.abs(self._lever) @ self.rod_friction_n(length_m))

    def stick_stiffness_nm2(self, length_m: float | None = None) -> float:
        """Composite-section stiffness added when every rod sticks: Σ y_i² f_max/ε_p."""
        return float(self._lever ** 2 @ (self.rod_friction_n(length_m) / self._eps))

    def _geometry(self, delta, L):
        n = self.t.n_seg
        h = L / n
        phi = self.t.base_angle_rad + np.cumsum(delta)          # segment angles 1..n
        seg = h * np.column_stack([np.cos(phi), np.sin(phi)])
        nodes = np.vstack([[0.0, 0.0], np.cumsum(seg, axis=0)])
        return phi, nodes

    def _moments(self, delta, L, load_n):
        """External moment m_j at each node j = 0..n−1 and G_j (for the Jacobian)."""
        n = self.t.n_seg
        h = L / n
        phi, nodes = self._geometry(delta, L)
        mids = 0.5 * (nodes[:-1] + nodes[1:])
        wseg = np.array([0.0, -self.t.xi_kg_per_m * G * h])
        ftip = np.array([0.0, -(load_n + self.t.tip_mass_kg * G)])
        suf = np.cumsum(mids[::-1], axis=0)[::-1]             # suf[j] = Σ_{k>=j} mids[k]
        cnt = (n - np.arange(n))[:, None]
        rj = nodes[:-1]
        dw = suf - cnt * rj                                   # Σ (m_k − r_j)
        dt = nodes[-1] - rj
        m = (dt[:, 0] * ftip[1] - dt[:, 1] * ftip[0]) + (dw[:, 0] * wseg[1] - dw[:, 1] * wseg[0])
        g = dt @ ftip + dw @ wseg
        return m, g, phi, nodes

    def _cells(self, L):
        """Cell length of each joint: h/2 at the clamp, h inside (second-order staggering)."""
        h = L / self.t.n_seg
        c = np.full(self.t.n_seg, h)
        c[0] = 0.5 * h
        return c

    def _friction(self, kap, e, fmax, slide, cap):
        """Element forces f (n, 6), stuck mask, section moment q_j and its stuck stiffness.

        `slide` (6,): +1/−1 for the elements of a rod that slides (growth: force fixed at
        ±f_max), 0 for Jenkins elements."""
        eps = self._eps
        z = (self._lever[None, :] * kap[:, None] - e) / eps[None, :]
        zc = np.clip(z, -cap[None, :], cap[None, :])
        sliding = slide != 0
        zc = np.where(sliding[None, :], slide[None, :].astype(float), zc)
        f = fmax[None, :] * zc
        stuck = (np.abs(z) < cap[None, :]) & ~sliding[None, :]
        q = f @ self._lever
        kq = (stuck * (fmax * self._lever ** 2 / eps)[None, :]).sum(axis=1)
        return f, z, q, kq

    def _energy(self, delta, L, load_n, kappa_rest, e, fmax, slide, cap):
        """Total potential with the friction state frozen: convex and C¹ in κ (quadratic while
        sticking, linear in the slip beyond ±f_max; fixed-force for sliding rods)."""
        c = self._cells(L)
        eps = self._eps
        kap = delta / c
        z = (self._lever[None, :] * kap[:, None] - e) / eps[None, :]
        c_ = cap[None, :]
        phi = np.where(np.abs(z) <= c_, 0.5 * z * z, c_ * np.abs(z) - 0.5 * c_ * c_)
        psi = (fmax * eps)[None, :] * phi
        sliding = slide != 0
        psi = np.where(sliding[None, :], (slide * fmax)[None, :] * self._lever[None, :] * kap[:, None], psi)
        u = np.sum(c * (0.5 * self.t.ei_nm2 * (kap - kappa_rest) ** 2 + psi.sum(axis=1)))
        _, nodes = self._geometry(delta, L)
        mids = 0.5 * (nodes[:-1] + nodes[1:])
        h = L / self.t.n_seg
        v = self.t.xi_kg_per_m * G * h * np.sum(mids[:, 1]) + (load_n + self.t.tip_mass_kg * G) * nodes[-1, 1]
        return u + v

    def _solve_increment(self, L, load_n, kappa_rest, fmax, slide, cap):
        """Equilibrium for one increment with the friction state frozen (Jenkins return map):
        Newton on the moment balance, backtracking on the total potential."""
        n = self.t.n_seg
        c = self._cells(L)
        ei = self.t.ei_nm2
        delta = self._delta.copy()
        e = self._e
        idx = np.arange(n)
        gmax_idx = np.maximum(idx[:, None], idx[None, :])
        energy = self._energy(delta, L, load_n, kappa_rest, e, fmax, slide, cap)
        rmax = math.inf
        for _ in range(80):
            kap = delta / c
            m, g, _, _ = self._moments(delta, L, load_n)
            _, _, q, kq = self._friction(kap, e, fmax, slide, cap)
            res = ei * (kap - kappa_rest) + q - m
            rmax = float(np.max(np.abs(res)))
            if rmax < 1e-10:
                break
            jac = g[gmax_idx]                                # −∂m_j/∂Δ_i = G_max(i,j)
            jac[idx, idx] += (ei + kq) / c
            try:
                step = np.linalg.solve(jac, -res)
            except np.linalg.LinAlgError:
                step = -res * c / ei
            if float(step @ res) >= 0:      # not a descent direction: gradient step
                step = -res * c / (ei + kq)
            lam = 1.0
            for _ls in range(40):
                e_new = self._energy(delta + lam * step, L, load_n, kappa_rest, e, fmax, slide, cap)
                if e_new <= energy + 1e-4 * lam * float(step @ res):
                    break
                lam *= 0.5
            delta = delta + lam * step
            energy = e_new
            if lam < 1e-6 and rmax < 1e-7:  # on a stick/slip kink: no descent left, accept
                break
        else:
            if rmax > 1e-7:  # stuck on a stick/slip kink below this is 1e-7 N·m: accept
                raise ValueError("plant 'gccr': the friction equilibrium did not converge "
                                 f"(moment residual {rmax:.3g} N·m)")
        kap = delta / c
        _, z, _, _ = self._friction(kap, e, fmax, slide, cap)
        zs = slide * (1.0 - self.t.stop_relaxation)
        zc = np.where((slide != 0)[None, :], zs[None, :], np.clip(z, -cap[None, :], cap[None, :]))
        self._delta = delta
        self._e = self._lever[None, :] * kap[:, None] - zc * self._eps[None, :]
        return delta

    def _exact(self) -> bool:
        return not self.sam and self.t.residual_friction_n == 0.0

    def _solve_now(self, rods_m: np.ndarray | None = None):
        L, load, ka = self.length_m, self.load_n, self.kappa_rest
        n = self.t.n_seg
        rods_m = self._rods_m if rods_m is None else rods_m
        if self._exact():
            r = solve_cantilever(L, self.t.ei_nm2, weight_n_per_m=self.t.xi_kg_per_m * G,
                                 tip_force_n=(0.0, -load - self.t.tip_mass_kg * G),
                                 base_angle_rad=self.t.base_angle_rad,
                                 n_points=n + 1, **_rest_curvature(ka, L, self.t.ei_nm2))
            self._xy = np.column_stack([r.x_m, r.y_m])
            self._theta = r.theta_rad
            # keep the discrete state consistent (for a later engage): friction neutral
            self._delta = np.diff(np.r_[self.t.base_angle_rad, 0.5 * (r.theta_rad[:-1] + r.theta_rad[1:])])
            self._e = self._lever[None, :] * (self._delta / self._cells(L))[:, None]
        else:
            prev = self._solved
            L0_, load0, ka0 = (prev[0], prev[1], prev[2]) if prev is not None else (L, 0.0, ka)
            dp = rods_m - self._rods_m
            moving = bool(np.any(np.abs(dp) > 1e-9))
            if self.rides(L):  # clamped disks ride on the rods: only the differential (bending)
                dp = dp - float(np.mean(dp))  # motion slides through them
            # kinetic friction while the rods move, static (μ_s/μ) once they rest: stick–slip
            cap = np.ones(9) if moving else np.full(9, self.t.static_friction_ratio)
            slide = np.tile(np.where(np.abs(dp) > 1e-9, np.sign(dp), 0.0), 3)
            k = max(1, int(math.ceil(abs(load - load0) / self.t.max_load_step_n)),
                    int(math.ceil(abs(L - L0_) / self.t.max_length_step_m)))
            for i in range(1, k + 1):
                f = i / k
                Li = L0_ + f * (L - L0_)
                self._solve_increment(Li, load0 + f * (load - load0), ka0 + f * (ka - ka0),
                                      self.rod_friction_n(Li), slide, cap)
            phi, nodes = self._geometry(self._delta, L)
            self._xy = nodes
            self._theta = np.r_[self.t.base_angle_rad, 0.5 * (phi[:-1] + phi[1:]), phi[-1]]
        self._rods_m = np.array(rods_m, float)
        self._solved = (L, load, ka, self.sam)

    def friction_state(self) -> dict:
        """The rod–disk contacts along the robot now (for the SAM diagnostic plot): arc position
        s of each section, per rod the SAM's axial friction force over its kinetic limit (±1 =
        slipping while growing; up to ±μ_s/μ at rest), the slid strain (the stiff share's slip
        strain e, ‰: how far the rod slid through the disks there) and whether the disks ride on
        the rods."""
        L = self.length_m
        c = self._cells(L)
        kap = self._delta / c
        fmax = self.rod_friction_n(L)
        z = (self._lever[None, :] * kap[:, None] - self._e) / self._eps[None, :]
        f = fmax[None, :] * np.clip(z, -self.t.static_friction_ratio, self.t.static_friction_ratio)
        cap = fmax[:3] + fmax[3:6]
        util = np.where(cap > 0, (f[:, :3] + f[:, 3:6]) / np.where(cap > 0, cap, 1.0), 0.0)
        return {"s_m": (np.arange(self.t.n_seg) * L / self.t.n_seg).tolist(), "length_m": L,
                "sam": self.sam, "rides": self.rides(L), "static_ratio": self.t.static_friction_ratio,
                "utilisation": util.T.tolist(), "slip_permille": (self._e[:, :3] * 1000).T.tolist(),
                "curvature_1_m": kap.tolist(), "capacity_n": float(cap[0])}

    # ------------------------------------------------------------------ Plant
    def step(self, t_s, dt_s, positions_mm) -> None:
        p = np.array([position(positions_mm, r, self.fixture) for r in RODS]) / 1000.0
        L = self.t.l0_m + float(p.mean())
        if L <= 0.05:
            raise ValueError(f"plant 'gccr': robot length {L:.3f} m from the rod positions is not physical")
        dl = p - p.mean()
        theta_up = -(2.0 / (3.0 * self.t.rod_radius_m)) * float(np.sum(dl * Y_UNIT))
        inputs = (round(L, 9), self.load_n, round(theta_up / L, 9), self.sam)
        self.length_m, self.kappa_rest = inputs[0], inputs[2]
        self._rods_pending = np.round(p, 9)
        if self._solved is not None and inputs == self._solved:
            return
        moving = self._pending is not None and inputs != self._pending
        self._pending = inputs
        # while the rods move, re-solve every 2 mm of length or 2 mm of bend at the tip (θ L) only;
        # always once they stop
        if moving and self._solved is not None and abs(L - self._solved[0]) < 0.002 \
                and abs(inputs[2] - self._solved[2]) * L < 0.002 \
                and (inputs[1], inputs[3]) == (self._solved[1], self._solved[3]):
            return
        self._solve_now(self._rods_pending)

    def operator(self, action: str, **kw) -> None:
        if action == "hang_load":
            _only(action, kw, ("load_n",))
            v = kw.get("load_n")
            if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating) \
                    or not (math.isfinite(v) and v >= 0):
                raise ValueError(f"plant 'gccr': hang_load needs load_n = a finite number of newtons >= 0, "
                                 f"got {v!r}")
            self.load_n = float(v)
            self._solve_now(self._rods_pending)
        elif action == "sam":
            _only(action, kw, ("engaged",))
            if "engaged" not in kw:
                raise ValueError("plant 'gccr': action 'sam' needs engaged=True/False")
            on = kw["engaged"]
            if not isinstance(on, bool | np.bool_):
                raise ValueError(f"plant 'gccr': action 'sam' needs engaged=True or False (a bool), "
                                 f"got {on!r}")
            engage = bool(on) and not self.sam
            self.sam = bool(on)
            if engage:  # the cables clamp the rods in the present shape: SAM friction neutral
                kap = self._delta / self._cells(self.length_m)
                self._e[:, :6] = self._lever[None, :6] * kap[:, None]
            self._solve_now(self._rods_pending)
        else:
            super().operator(action, **kw)

    def forces_n(self) -> dict[str, float]:
        return {"tip": self.load_n}

    def centerline_robot_m(self) -> np.ndarray:
        return self._xy.copy()

    def markers_robot_m(self) -> np.ndarray:
        xy = self._xy
        s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
        L = s[-1]
        sm = np.arange(0.0, L, self.t.marker_spacing_m)
        if L - sm[-1] < 0.2 * self.t.marker_spacing_m and len(sm) > 1:
            sm = sm[:-1]
        sm = np.r_[sm, L]
        x = np.interp(sm, s, xy[:, 0])
        y = np.interp(sm, s, xy[:, 1])
        return np.column_stack([x, y, np.full_like(x, self.t.rod_radius_m)])

    def tip_rpy_rad(self) -> tuple[float, float, float]:
        """IMU on the tip, x along the tip tangent: pitch = tip angle above the base axis."""
        return (0.0, float(self._theta[-1]), 0.0)

    def tip_m(self) -> tuple[float, float]:
        return float(self._xy[-1, 0]), float(self._xy[-1, 1])

    def diagnostics(self) -> dict:
        """The rod–disk friction along the robot now (`friction_state`) and the tip sag (m)."""
        return {"friction_state": self.friction_state(), "tip_sag_m": -self.tip_m()[1]}

    def truth(self) -> dict:
        d = dataclasses.asdict(self.t)
        d.update(sam_now=self.sam, load_now_n=self.load_n, length_now_m=self.length_m,
                 clamp_force_now_n=self.clamp_force_n(),
                 rod_friction_now_n=float(self.rod_friction_n()[:6].sum() / 3),
                 friction_moment_now_nm=self.friction_moment_nm(),
                 stick_stiffness_now_nm2=self.stick_stiffness_nm2(),
                 w_n_per_m=self.t.xi_kg_per_m * G,
                 model="discrete elastica + per-rod Jenkins rod–disk friction (Iwan)")
        return d


def friction_after_growth(truth: dict, l0_m: float, length_m: float, step_mm: float = 10.0) -> dict:
    """The plant's rod–disk friction state after growing from `l0_m` to `length_m`, with and without
    the SAM (set at L0): a plant built from `truth` (a `GccrTruth` dict, or the sim bench's record
    {"fixture", "plant", ...}) stepped along that path, re-solved every `step_mm`. {} for a truth
    without the GCCR plant's fields. The physics behind the sam-effect diagnostic (tests, docs)."""
    truth = dict(truth or {})
    if isinstance(truth.get("plant"), dict):  # the sim bench's record
        if truth.get("fixture", "gccr") != "gccr":
            return {}
        truth = truth["plant"]
    keys = {f.name for f in dataclasses.fields(GccrTruth)}
    t = {k: v for k, v in truth.items() if k in keys}
    if "friction_efficiency" not in t:
        return {}
    out = {}
    for engaged, key in ((True, "sam"), (False, "nosam")):
        plant = GccrPlant({**t, "sam_engaged": False, "l0_m": l0_m})
        plant.step(0.0, 0.01, dict.fromkeys(RODS, 0.0))
        plant.operator("sam", engaged=engaged)
        for x in np.arange(0.0, (length_m - l0_m) * 1000, step_mm)[1:]:
            plant.step(0.0, 0.01, dict.fromkeys(RODS, float(x)))
        plant.step(0.0, 0.01, dict.fromkeys(RODS, (length_m - l0_m) * 1000))
        d = plant.diagnostics()
        out[key] = {**d["friction_state"], "tip_sag_m": d["tip_sag_m"]}
    return out


def _only(action: str, kw: dict, allowed: tuple[str, ...]) -> None:
    unknown = sorted(set(kw) - set(allowed))
    if unknown:
        raise ValueError(f"plant 'gccr': action {action!r} takes {', '.join(allowed)}; unknown: "
                         f"{', '.join(unknown)}")


def _rest_curvature(kappa_rest: float, L: float, ei: float) -> dict:
    """Rest curvature κ_a: EI(θ' − κ_a) = m ⇔ the elastica with θ'(L) = κ_a — a tip moment
    EI κ_a gives θ'(L) = κ_a but also adds EI κ_a to m everywhere, which is exactly the
    rest-curvature offset (m_total = m + EIκ_a ⇒ θ' = κ_a + m/EI)."""
    return {"tip_moment_nm": ei * kappa_rest} if kappa_rest else {}
