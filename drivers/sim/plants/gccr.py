"""GCCR rig (paper 000): three rod actuators → robot length and bending; the shape is an
elastica under its own weight and the tip load, with the SAM's internal friction.

Kinematics (000 eq 1–2, ERRATA convention): rod positions p_i (mm, from L0) give
L = L0 + mean(p_i) and ΔL_i = p_i − mean = −r θ0 cos(ψ_i − φ), ψ_i = π(2i−1)/3; the
in-plane component θ_up = −(2/(3r)) Σ ΔL_i cos ψ_i is an imposed (rest) curvature
κ_a = θ_up/L in the camera plane (positive: bends up). The out-of-plane part is ignored.

SAM disengaged: the exact elastica `models.elastica.solve_cantilever` with EI_e,
w = Ξg, the tip load and rest curvature κ_a (as a tip moment −EI_e κ_a cannot do it
with gravity; the rest curvature is folded in exactly: EI_e(θ' − κ_a) = m).

SAM engaged — friction between rods and disks (why not a constant moment: ERRATA §000
§5.4). While the spring-tensioned cables clamp the rods to the disks they cannot slide
along each other, so the bundle bends as a composite section with the extra
parallel-axis stiffness k_c = E_rod·A_rod·Σd_i² (= 1.5 n… for 3 rods at radius r), up to
the friction limit M_f = η·3μF_c·r (000 eq 3–5 force chain; F_c = k_s·(ρ(L − L0) + e0),
ρ the cable-length rate of §5.5, η the fraction of the clamping that acts as rod–disk
friction). Each of n_seg sections is a Jenkins (Prandtl) element:

    M_j = EI_e (κ_j − κ_a) + clip(k_c (κ_j − κ_slip,j), ±M_f),

κ_slip,j updated where the clip saturates (the rods slip). The discrete rod
(n_seg rigid segments, weight at the segment midpoints, rotational joints) is solved
per load increment by semi-smooth Newton with the exact Jacobian
∂m_j/∂Δ_i = −G_max(i,j), G_k = Σ_{p beyond node k} (p − r_k)·f_p. Large load
changes are split into increments so the friction state follows the path: real
stick–slip hysteresis in load/unload loops and stiffening that grow with the spring
tension (→ 0 as μ → 0).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from drivers.sim.plant import Plant
from drivers.sim.plants._base import non_negative, position, positive, truth_from
from models.elastica import solve_cantilever

G = 9.81
RODS = ("rod_1", "rod_2", "rod_3")


@dataclass(frozen=True)
class GccrTruth:
    ei_nm2: float = 0.30            # E_e I_e (ERRATA: plausible 0.19–0.46)
    xi_kg_per_m: float = 0.17       # Ξ
    l0_m: float = 0.20
    rod_radius_m: float = 0.05      # r
    mu: float = 0.128
    spring_k_n_per_m: float = 43.8  # k_s
    cable_rate: float = 0.871       # Δl_cable / ΔL (000 §5.5: 87.1 %)
    spring_pre_extension_m: float = 0.0
    friction_efficiency: float = 0.04   # η: calibrated to the §5.4 hysteresis magnitude
    stick_stiffness_nm2: float = 40.0    # k_c (the parallel-axis term, limited by disk compliance)
    base_angle_rad: float = 0.0
    n_seg: int = 40
    marker_spacing_m: float = 0.05
    sam_engaged: bool = True
    max_load_step_n: float = 0.02   # load increments for the friction path


class GccrPlant(Plant):
    fixture = "gccr"
    devices = ("rod_1", "rod_2", "rod_3", "tip")

    def __init__(self, truth: dict | None = None, seed: int = 0):
        t = truth_from(GccrTruth, self.fixture, truth)
        positive(self.fixture, ei_nm2=t.ei_nm2, l0_m=t.l0_m, rod_radius_m=t.rod_radius_m,
                 stick_stiffness_nm2=t.stick_stiffness_nm2, marker_spacing_m=t.marker_spacing_m,
                 max_load_step_n=t.max_load_step_n)
        non_negative(self.fixture, xi_kg_per_m=t.xi_kg_per_m, mu=t.mu, spring_k_n_per_m=t.spring_k_n_per_m,
                     friction_efficiency=t.friction_efficiency)
        if t.n_seg < 4:
            raise ValueError(f"plant 'gccr': n_seg must be >= 4, got {t.n_seg}")
        self.t = t
        self.seed = seed
        self.sam = t.sam_engaged
        self.load_n = 0.0
        self.length_m = t.l0_m
        self.kappa_rest = 0.0
        n = t.n_seg
        self._delta = np.zeros(n)          # joint rotations Δ_j (rad), j = 0..n−1 (node j)
        self._kslip = np.zeros(n)          # Jenkins slip curvature per joint (normalised s)
        self._solved: tuple | None = None  # inputs of the last solve
        self._pending: tuple | None = None
        self._xy = np.zeros((n + 1, 2))
        self._theta = np.zeros(n + 1)
        self._solve_now()

    # ------------------------------------------------------------------ physics
    def friction_moment_nm(self, length_m: float | None = None) -> float:
        """M_f = η·3μF_c r, F_c = k_s (ρ(L − L0) + e0) (000 eq 3–5 chain)."""
        L = self.length_m if length_m is None else length_m
        ext = self.t.cable_rate * (L - self.t.l0_m) + self.t.spring_pre_extension_m
        fc = self.t.spring_k_n_per_m * max(ext, 0.0)
        return self.t.friction_efficiency * 3.0 * self.t.mu * fc * self.t.rod_radius_m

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
        ftip = np.array([0.0, -load_n])
        # suffix sums of the midpoints beyond node j: segments j+1..n (0-based mids[j:])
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

    def _energy(self, delta, L, load_n, kappa_rest, mf, kslip):
        """Total potential of the increment (Jenkins element with frozen slip state: convex,
        C¹ — quadratic while sticking, linear in the slip beyond ±M_f)."""
        c = self._cells(L)
        ei, kc = self.t.ei_nm2, self.t.stick_stiffness_nm2
        kap = delta / c
        e = kap - kslip
        lim = mf / kc
        psi = np.where(np.abs(e) <= lim, 0.5 * kc * e * e, mf * np.abs(e) - 0.5 * mf * lim)
        u = np.sum(c * (0.5 * ei * (kap - kappa_rest) ** 2 + psi))
        _, nodes = self._geometry(delta, L)
        mids = 0.5 * (nodes[:-1] + nodes[1:])
        h = L / self.t.n_seg
        v = self.t.xi_kg_per_m * G * h * np.sum(mids[:, 1]) + load_n * nodes[-1, 1]
        return u + v

    def _solve_increment(self, L, load_n, kappa_rest, mf):
        """Equilibrium for one increment with the friction state frozen (Jenkins return map):
        Newton on the moment balance, backtracking on the total potential."""
        n = self.t.n_seg
        c = self._cells(L)
        ei, kc = self.t.ei_nm2, self.t.stick_stiffness_nm2
        delta = self._delta.copy()
        kslip = self._kslip
        idx = np.arange(n)
        energy = self._energy(delta, L, load_n, kappa_rest, mf, kslip)
        for _ in range(80):
            kap = delta / c
            m, g, _, _ = self._moments(delta, L, load_n)
            trial = kc * (kap - kslip)
            q = np.clip(trial, -mf, mf)
            stick = np.abs(trial) < mf
            res = ei * (kap - kappa_rest) + q - m
            rmax = float(np.max(np.abs(res)))
            if rmax < 1e-10:
                break
            jac = g[np.maximum(idx[:, None], idx[None, :])]   # −∂m_j/∂Δ_i = G_max(i,j)
            jac[idx, idx] += (ei + kc * stick) / c
            try:
                step = np.linalg.solve(jac, -res)
            except np.linalg.LinAlgError:
                step = -res * c / ei
            if float(step @ res) >= 0:      # not a descent direction: gradient step
                step = -res * c / (ei + kc)
            lam = 1.0
            for _ls in range(40):
                e_new = self._energy(delta + lam * step, L, load_n, kappa_rest, mf, kslip)
                if e_new <= energy + 1e-4 * lam * float(step @ res):
                    break
                lam *= 0.5
            delta = delta + lam * step
            energy = e_new
        else:
            if rmax > 1e-7:  # stuck on a stick/slip kink below this is 1e-7 N·m: accept
                raise ValueError("plant 'gccr': the friction equilibrium did not converge "
                                 f"(moment residual {rmax:.3g} N·m)")
        kap = delta / c
        q = np.clip(kc * (kap - kslip), -mf, mf)
        self._delta = delta
        self._kslip = kap - q / kc
        return delta

    def _solve_now(self):
        L, load, ka = self.length_m, self.load_n, self.kappa_rest
        n = self.t.n_seg
        if not self.sam:
            r = solve_cantilever(L, self.t.ei_nm2, weight_n_per_m=self.t.xi_kg_per_m * G,
                                 tip_force_n=(0.0, -load), base_angle_rad=self.t.base_angle_rad,
                                 n_points=n + 1, **_rest_curvature(ka, L, self.t.ei_nm2))
            self._xy = np.column_stack([r.x_m, r.y_m])
            self._theta = r.theta_rad
            # keep the discrete state consistent (for a later engage)
            self._delta = np.diff(np.r_[self.t.base_angle_rad, 0.5 * (r.theta_rad[:-1] + r.theta_rad[1:])])
            self._kslip = self._delta / self._cells(L)
        else:
            prev = self._solved
            L0_, load0, ka0 = (prev[0], prev[1], prev[2]) if prev is not None else (L, 0.0, ka)
            k = max(1, int(math.ceil(abs(load - load0) / self.t.max_load_step_n)),
                    int(math.ceil(abs(L - L0_) / 0.005)))
            for i in range(1, k + 1):
                f = i / k
                Li = L0_ + f * (L - L0_)
                self._solve_increment(Li, load0 + f * (load - load0), ka0 + f * (ka - ka0),
                                      self.friction_moment_nm(Li))
            phi, nodes = self._geometry(self._delta, L)
            self._xy = nodes
            th_nodes = np.r_[self.t.base_angle_rad, 0.5 * (phi[:-1] + phi[1:]), phi[-1]]
            self._theta = th_nodes
        self._solved = (L, load, ka, self.sam)

    # ------------------------------------------------------------------ Plant
    def step(self, t_s, dt_s, positions_mm) -> None:
        p = np.array([position(positions_mm, r, self.fixture) for r in RODS]) / 1000.0
        L = self.t.l0_m + float(p.mean())
        if L <= 0.05:
            raise ValueError(f"plant 'gccr': robot length {L:.3f} m from the rod positions is not physical")
        dl = p - p.mean()
        psi = np.pi * (2 * np.arange(1, 4) - 1) / 3.0
        theta_up = -(2.0 / (3.0 * self.t.rod_radius_m)) * float(np.sum(dl * np.cos(psi)))
        inputs = (round(L, 9), self.load_n, round(theta_up / L, 9), self.sam)
        self.length_m, self.kappa_rest = inputs[0], inputs[2]
        if self._solved is not None and inputs == self._solved:
            return
        moving = self._pending is not None and inputs != self._pending
        self._pending = inputs
        # while the rods move, re-solve every 2 mm only; always once they stop
        if moving and self._solved is not None and abs(L - self._solved[0]) < 0.002 \
                and inputs[1:] == self._solved[1:]:
            return
        self._solve_now()

    def operator(self, action: str, **kw) -> None:
        if action == "hang_load":
            v = float(kw.get("load_n", float("nan")))
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"plant 'gccr': hang_load needs load_n >= 0, got {kw!r}")
            self.load_n = v
            self._solve_now()
        elif action == "sam":
            if "engaged" not in kw:
                raise ValueError("plant 'gccr': action 'sam' needs engaged=True/False")
            engage = bool(kw["engaged"]) and not self.sam
            self.sam = bool(kw["engaged"])
            if engage:  # the cables clamp the rods in the present shape: friction neutral
                self._kslip = self._delta / self._cells(self.length_m)
            self._solve_now()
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

    def truth(self) -> dict:
        d = dataclasses.asdict(self.t)
        d.update(sam_now=self.sam, load_now_n=self.load_n, length_now_m=self.length_m,
                 friction_moment_now_nm=self.friction_moment_nm(), w_n_per_m=self.t.xi_kg_per_m * G,
                 model="discrete elastica + Jenkins rod–disk friction")
        return d


def _rest_curvature(kappa_rest: float, L: float, ei: float) -> dict:
    """Rest curvature κ_a: EI(θ' − κ_a) = m ⇔ the elastica with θ'(L) = κ_a — a tip moment
    EI κ_a gives θ'(L) = κ_a but also adds EI κ_a to m everywhere, which is exactly the
    rest-curvature offset (m_total = m + EIκ_a ⇒ θ' = κ_a + m/EI)."""
    return {"tip_moment_nm": ei * kappa_rest} if kappa_rest else {}
