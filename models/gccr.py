"""GCCR with the stiffness adjustment mechanism (SAM): paper 000 (Wang et al. 2023) with
the corrections of ``seeds/ERRATA.md``.

Contents
--------
* :class:`GccrParams` — the prototype (``models/params/gccr.toml``).
* SAM force chain (eq 3–5): spring extension Δl_s, spring force F_c, normal force F_n,
  friction F_f, compensating moment :func:`sam_moment_nm` M_s = n F_f r.
* Built-in cable lengths (eq 23–25) and the paper's rates 87.1 % and 10.4 %.
* The paper's static model (eq 8–21, corrected; all moment-sense cases):
  :func:`tip_load_solution` (non-dimensional), :func:`paper_shape` (the prototype,
  with the eq-21 circle), and :func:`exact_shape` (distributed-weight elastica,
  :mod:`models.elastica`, the physical reference).
* Stiffness k_r = F_cp/ΔX (eq 22), the enhancement ratio (79.6 %), the model's
  load/deflection stiffness and the compensation distance (Table 4 CD_p).

Frame of the shapes: a = deflection of the tip along gravity (down positive),
b = position along the horizontal base axis; ``points_m`` are (a, b) rows from
base to tip. θ is the tangent angle from the base axis, positive in the sag sense.

Readings (ERRATA 000; alternatives as options): Δl_s = (L² − L0²)/3 as printed, F_f = μF_c,
M_s = n F_f r resisting the sag (EI·K = P(b − y) − M_s), P = ΞgL/2 + F_cp (half the weight
lumped at the tip), the eq-21 circle through base and tip tangent to the base axis. Eq 12,
15, 18, 19, 20 corrected and derived in :func:`tip_load_solution`. Eq 24 is kept as printed
only for reference (it cannot depend on L, ERRATA).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from models.params import ParamError, load_params, resolve_path

__all__ = [
    "GccrParams",
    "load_gccr_params",
    "spring_extension_m",
    "spring_force_n",
    "normal_force_n",
    "friction_force_n",
    "sam_moment_nm",
    "cable_length_stretch_m",
    "cable_length_bend_vertical_m",
    "cable_length_bend_horizontal_m",
    "cable_stretch_rate",
    "cable_bend_rate",
    "TipSolution",
    "tip_load_solution",
    "circle_points",
    "GccrShape",
    "paper_shape",
    "exact_shape",
    "stiffness_kr",
    "stiffness_enhancement",
    "model_stiffness",
    "compensation_distance_m",
]

_POS = {"min": 0.0, "min_exclusive": True}
_NONNEG = {"min": 0.0}


@dataclass(frozen=True)
class GccrParams:
    """GCCR prototype (000 Table 2 with ERRATA). SI units; units in the names."""

    n_rods: int = field(metadata={"min": 1})
    rod_offset_m: float = field(metadata=_POS)
    outer_diameter_m: float = field(metadata=_POS)
    length_min_m: float = field(metadata=_POS)
    length_max_m: float = field(metadata=_POS)
    linear_density_kg_m: float = field(metadata=_NONNEG)
    gravity_m_s2: float = field(metadata=_NONNEG)
    rod_e_pa: float = field(metadata=_POS)
    rod_i_m4: float = field(metadata=_POS)
    ei_nm2: float = field(metadata=_POS)
    spring_k_n_m: float = field(metadata=_NONNEG)
    mu: float = field(metadata=_NONNEG)
    cable_d_m: float = field(metadata=_POS)
    cable_d1_m: float = field(metadata=_NONNEG)
    cable_d2_m: float = field(metadata=_NONNEG)
    tip_load_max_n: float = field(metadata=_NONNEG)
    sam_dls: str = field(default="printed", metadata={"choices": ("printed", "linear", "cable")})
    sam_friction: str = field(default="mu_fc", metadata={"choices": ("mu_fc", "mu_fn")})
    sam_sense: str = field(default="resisting", metadata={"choices": ("resisting", "aiding")})

    def __post_init__(self):  # also guards sets built with dataclasses.replace
        for name in ("rod_offset_m", "outer_diameter_m", "length_min_m", "length_max_m", "rod_e_pa",
                     "rod_i_m4", "ei_nm2", "cable_d_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"gccr params: {name} must be finite and > 0, got {v!r}")
        for name in ("linear_density_kg_m", "gravity_m_s2", "spring_k_n_m", "mu", "cable_d1_m",
                     "cable_d2_m", "tip_load_max_n"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"gccr params: {name} must be finite and >= 0, got {v!r}")
        if self.length_max_m < self.length_min_m:
            raise _ConsistencyError("length_max_m", f"must be >= length_min_m = {self.length_min_m} m, got "
                                    f"{self.length_max_m} m (are the two lengths swapped?)")

    @property
    def weight_n_per_m(self) -> float:
        """w = Ξ g."""
        return self.linear_density_kg_m * self.gravity_m_s2

    @property
    def ei_rods_nm2(self) -> float:
        """E_e I_e = n E_i I_i (eq 7) from the rod data (0.4565 N·m² for the prototype)."""
        return self.n_rods * self.rod_e_pa * self.rod_i_m4


class _ConsistencyError(ValueError):
    """A check across keys of :class:`GccrParams` failed (``key`` is the key to fix)."""

    def __init__(self, key: str, detail: str):
        super().__init__(f"gccr params: key '{key}': {detail}")
        self.key, self.detail = key, detail


def load_gccr_params(source="gccr") -> GccrParams:
    """Load a GCCR parameter set (bundled name, path or dict) and check its consistency.

    Every error is a :class:`models.params.ParamError` naming the file and the key, also for
    the checks across keys (e.g. ``length_max_m`` below ``length_min_m``)."""
    where = "<dict>" if isinstance(source, dict) else str(resolve_path(source))
    try:
        return load_params(source, GccrParams)
    except _ConsistencyError as exc:
        raise ParamError(f"{where}: key '{exc.key}': {exc.detail}") from None


@lru_cache(maxsize=1)
def _bundled() -> GccrParams:
    return load_gccr_params("gccr")


def _p(params) -> GccrParams:
    if params is None:
        return _bundled()
    if not isinstance(params, GccrParams):
        raise ValueError(f"gccr: params must be a GccrParams or None, got {type(params).__name__}")
    return params


def _lengths(length_m, name="length_m") -> np.ndarray:
    L = np.asarray(length_m, dtype=float)
    if not np.all(np.isfinite(L)):
        raise ValueError(f"gccr: {name} must be finite, got {length_m!r}")
    if np.any(L <= 0):
        raise ValueError(f"gccr: {name} must be > 0 m, got {length_m!r}")
    return L


def _robot_lengths(length_m, p: GccrParams, check_range: bool) -> np.ndarray:
    """Lengths of the robot (finite, > 0); with ``check_range`` inside the prototype's
    [length_min_m, length_max_m] (1 µm slack for rounding), else a ValueError naming the range."""
    L = _lengths(length_m)
    if check_range:
        lo, hi = p.length_min_m, p.length_max_m
        bad = (L < lo - 1e-6) | (L > hi + 1e-6)
        if np.any(bad):
            worst = L[bad].flat[0] if np.ndim(L) else float(L)
            raise ValueError(
                f"gccr: length_m {float(worst):g} m is outside the robot's range [{lo:g}, {hi:g}] m "
                "(length_min_m/length_max_m of the parameter set); the SAM model is not valid there "
                "(pass check_range=False to extrapolate on purpose)")
    return L


def _choice(value, allowed, name):
    if value not in allowed:
        raise ValueError(f"gccr: {name} must be one of {allowed}, got {value!r}")
    return value


def _ret(x):
    return float(x) if np.ndim(x) == 0 else x


# ============================================================================ SAM force chain

def spring_extension_m(length_m, params=None, *, dls: str | None = None, check_range: bool = True):
    """Δl_s of one tension spring (000 eq 4), ≥ 0 (a slack spring carries nothing).

    ``dls`` (default ``params.sam_dls``):
      * ``"printed"`` (ERRATA reading): (L² − L0²)/3 with lengths in metres, as printed —
        dimensionally inconsistent, but it is what the published numbers use;
      * ``"linear"``: (L − L0)/3;
      * ``"cable"``: l_dc(L) − l_dc(L0), the built-in cable length change of eq 23.
    L0 = ``params.length_min_m`` (eq 4's L1). ``check_range``: see :func:`sam_moment_nm`.
    """
    p = _p(params)
    L = _robot_lengths(length_m, p, check_range)
    mode = _choice(p.sam_dls if dls is None else dls, ("printed", "linear", "cable"), "dls")
    L0 = p.length_min_m
    if mode == "printed":
        d = (L**2 - L0**2) / 3.0
    elif mode == "linear":
        d = (L - L0) / 3.0
    else:
        d = cable_length_stretch_m(L, p.cable_d_m) - cable_length_stretch_m(L0, p.cable_d_m)
    return _ret(np.maximum(d, 0.0))


def spring_force_n(length_m, params=None, *, dls: str | None = None, check_range: bool = True):
    """F_c = k_s Δl_s (000 eq 4). ``check_range``: see :func:`sam_moment_nm`."""
    p = _p(params)
    return _ret(p.spring_k_n_m * np.asarray(spring_extension_m(length_m, p, dls=dls,
                                                               check_range=check_range)))


def normal_force_n(length_m, params=None, *, dls: str | None = None, check_range: bool = True):
    """F_n = (d2 − d1) F_c / (3 √((L/4)² + (d2 − d1)²)) (000 eq 3 with ERRATA: (Δl_s/4)² → (L/4)²).
    ``check_range``: see :func:`sam_moment_nm`."""
    p = _p(params)
    L = _robot_lengths(length_m, p, check_range)
    dd = abs(p.cable_d2_m - p.cable_d1_m)
    fc = np.asarray(spring_force_n(L, p, dls=dls, check_range=False))
    return _ret(dd * fc / (3.0 * np.sqrt((L / 4.0) ** 2 + dd**2)))


def friction_force_n(length_m, params=None, *, dls: str | None = None, friction: str | None = None,
                     check_range: bool = True):
    """F_f (000 eq 5): ``"mu_fc"`` μF_c as printed (ERRATA default), or ``"mu_fn"`` μF_n (Coulomb).
    ``check_range``: see :func:`sam_moment_nm`."""
    p = _p(params)
    mode = _choice(p.sam_friction if friction is None else friction, ("mu_fc", "mu_fn"), "friction")
    L = _robot_lengths(length_m, p, check_range)
    f = (spring_force_n if mode == "mu_fc" else normal_force_n)(L, p, dls=dls, check_range=False)
    return _ret(p.mu * np.asarray(f))


def sam_moment_nm(length_m, params=None, *, dls: str | None = None, friction: str | None = None,
                  check_range: bool = True):
    """SAM compensating moment M_s = n F_f r (000 §3.2; n = 3 rods), ≥ 0, numpy-broadcasting.

    Default reading (ERRATA): Δl_s = (L² − L0²)/3, F_c = k_s Δl_s, F_f = μ F_c. For the
    prototype at L = 0.75 m: Δl_s = 0.1742, F_c = 7.63 N, F_f = 0.977 N, M_s = 0.1465 N·m.

    ``check_range`` (default True): a length outside the robot's [length_min_m, length_max_m]
    (the springs of the prototype are only defined over its travel; eq 4 grows as L² without
    bound) raises a ValueError; ``check_range=False`` evaluates the formula anyway (below L0
    the spring is slack: 0). Negative, zero and non-finite lengths always raise.
    """
    p = _p(params)
    ff = friction_force_n(length_m, p, dls=dls, friction=friction, check_range=check_range)
    return _ret(p.n_rods * p.rod_offset_m * np.asarray(ff))


# ============================================================================ cable lengths

def cable_length_stretch_m(robot_length_m, d_m):
    """Built-in cable length for a straight robot of length L' (000 eq 23, L' = L + ΔL):
    l_dc = 2√((L'/4)² + (2d)²) + 2√((L'/4)² + d²)."""
    Lr = np.asarray(robot_length_m, dtype=float)
    if not np.all(np.isfinite(Lr)) or np.any(Lr < 0):
        raise ValueError(f"gccr: robot_length_m must be finite and >= 0, got {robot_length_m!r}")
    if not (math.isfinite(d_m) and d_m > 0):
        raise ValueError(f"gccr: d_m must be > 0, got {d_m!r}")
    q = (Lr / 4.0) ** 2
    return _ret(2.0 * np.sqrt(q + 4.0 * d_m**2) + 2.0 * np.sqrt(q + d_m**2))


def cable_stretch_rate(d_m: float = 0.0399, length_m: float = 0.3) -> float:
    """Average rate of cable length change during stretching, ΔL = 0 … L (000 §5.5, Fig 14e):
    (l_dc(2L) − l_dc(L)) / L. With d = 0.0399 m and L = 0.3 m: 0.871 (the quoted 87.1 %)."""
    L = float(_lengths(length_m))
    return float((cable_length_stretch_m(2.0 * L, d_m) - cable_length_stretch_m(L, d_m)) / L)


def _bend_angle(theta0_rad):
    th = np.asarray(theta0_rad, dtype=float)
    if not np.all(np.isfinite(th)) or np.any(th < 0) or np.any(th > np.pi):
        raise ValueError(f"gccr: theta0_rad must be in [0, π], got {theta0_rad!r}")
    return th


def cable_length_bend_horizontal_m(length_m, theta0_rad):
    """Cable length for bending in the horizontal plane, φ = π/2 (000 eq 25):
    l_dc = 4L sin(θ0/4)/sin θ0 (→ L as θ0 → 0)."""
    L = _lengths(length_m)
    th = _bend_angle(theta0_rad)
    with np.errstate(invalid="ignore", divide="ignore"):
        val = np.where(th > 1e-8, 4.0 * L * np.sin(th / 4.0) / np.sin(np.where(th > 1e-8, th, 1.0)), L)
    return _ret(val)


def cable_length_bend_vertical_m(length_m, theta0_rad, r_m: float = 0.05):
    """Eq 24 AS PRINTED (φ = 0): l_dc = 6√(((b − a)/2)² + 4r²), a/b = 2(L/(2 sin(θ0/4)) ∓ r) sin θ0.

    ERRATA: wrong as printed — (b − a)/2 = 2r sin θ0, so the result does not depend on L,
    and it gives 22.5 %/7.1 % instead of the quoted 18.9 %/7.7 %. Kept for reference only.
    """
    _lengths(length_m)
    th = _bend_angle(theta0_rad)
    return _ret(6.0 * np.sqrt((2.0 * r_m * np.sin(th)) ** 2 + 4.0 * r_m**2))


def cable_bend_rate(theta0_rad: float, length_m: float = 0.3, *, plane: str = "horizontal") -> float:
    """Relative cable length change l_dc(θ0)/l_dc(0) − 1 for pure bending (000 §5.5, Fig 14f–g).

    ``"horizontal"`` (eq 25): 0.104 at π/4 (the quoted 10.4 %) and 0.0245 at π/8 (the paper
    says 2.1 %, ERRATA). ``"vertical"`` uses the printed eq 24 (not reproducible, see there).
    """
    _choice(plane, ("horizontal", "vertical"), "plane")
    f = cable_length_bend_horizontal_m if plane == "horizontal" else cable_length_bend_vertical_m
    return float(f(length_m, theta0_rad) / f(length_m, 0.0) - 1.0)


# ============================================================================ paper static model

_NGL = 16
_GL_X, _GL_W = np.polynomial.legendre.leggauss(_NGL)
_GL_X = 0.5 * (_GL_X + 1.0)  # nodes on (0, 1)
_GL_W = 0.5 * _GL_W
_HALF_PI = 0.5 * math.pi


@dataclass(frozen=True)
class TipSolution:
    """Non-dimensional solution of the paper's static model (see :func:`tip_load_solution`).

    ``theta0_rad`` tip angle, ``a_over_l``/``b_over_l`` tip coordinates, ``theta_max_rad`` the
    turning angle θ_m where the curvature vanishes (None if it is not on the beam),
    ``base_curvature`` = θ'(0)·L, ``case`` one of "circle", "monotone", "turning", "reversed".
    """

    theta0_rad: float
    a_over_l: float
    b_over_l: float
    theta_max_rad: float | None
    base_curvature: float
    case: str


def _gl_rows(rows):
    """Gauss–Legendre sums for rows (v_lo, v_span, 2√(2ε), ε, θ*) → arrays (J0, Js, Jc)."""
    A = np.array(rows)
    span = A[:, 1:2]
    v = A[:, 0:1] + span * _GL_X
    sh = np.sinh(v)
    eps = A[:, 3:4]
    h = eps * sh * sh  # = t²/2
    wgt = (span * A[:, 2:3]) * _GL_W * np.cosh(v) / np.sqrt(np.sin(eps + h) * (np.sin(h) / h))
    th = A[:, 4:5] - 2.0 * h
    return wgt.sum(axis=1), (wgt * np.sin(th)).sum(axis=1), (wgt * np.cos(th)).sum(axis=1)


#: a branch reaching only this far below θ* contributes ∝ √d ≈ 1e-100 of the length: dropped
#: (and its t²/2 would underflow to 0 in the quadrature)
_D_NEGLIGIBLE = 1e-200


def _star_row(eps, dlo, dhi, ts=None):
    """Row of :func:`_gl_rows` for the θ-branch θ* − dhi … θ* − dlo (0 ≤ dlo < dhi), θ* = π/2 − ε
    (pass θ* itself as ``ts`` when it is small: π/2 − ε would lose its relative accuracy)."""
    s2e = math.sqrt(2.0 * eps)
    vlo = math.asinh(math.sqrt(max(dlo, 0.0)) / s2e)
    vhi = math.asinh(math.sqrt(max(dhi, 0.0)) / s2e)
    return (vlo, vhi - vlo, 2.0 * s2e, eps, _HALF_PI - eps if ts is None else ts)


def _gl_star(eps, dbounds, ts=None):
    """Σ over branches θ ∈ [θ* − d_hi, θ* − d_lo] of ∫ (1, sin θ, cos θ) dθ / √(sin θ* − sin θ),
    θ* = π/2 − ε, given by their distances (d_lo, d_hi) below θ* (exact near θ*).

    Substitutions: θ = θ* − t² removes the square-root zero at θ*, then
    t = √(2ε) sinh v removes the second one as θ* → π/2:
    sin θ* − sin θ = 2 sin(ε + t²/2) sin(t²/2), |dθ| = 2t √(2ε) cosh v dv, and
    2t/√(2 sin(ε + h) sin h) = 2/√(sin(ε + h) sin(h)/h) with h = t²/2 = ε sinh² v.
    The integrand is smooth in v → fixed Gauss–Legendre (16 nodes: ≤ 1e-9 relative down
    to ε ≈ 1e-5, tested against QUADPACK).
    """
    rows = [_star_row(eps, lo, hi, ts) for lo, hi in dbounds if hi > lo and hi > _D_NEGLIGIBLE]
    if not rows:
        return 0.0, 0.0, 0.0
    j0, js, jc = _gl_rows(rows)
    return float(j0.sum()), float(js.sum()), float(jc.sum())


def _gl_plain(c, lo, hi):
    """∫_lo^hi (1, sin θ, cos θ) dθ / √(c − sin θ) by plain Gauss–Legendre (c − sin θ ≥ 1 there)."""
    th = lo + (hi - lo) * _GL_X
    wgt = (hi - lo) * _GL_W / np.sqrt(c - np.sin(th))
    return float(wgt.sum()), float((wgt * np.sin(th)).sum()), float((wgt * np.cos(th)).sum())


def _gl_over(delta, theta0):
    """∫₀^θ0 (1, sin θ, cos θ) dθ / √(c − sin θ) for c = 1 + δ > 1 (no zero on the path).

    θ = π/2 ∓ τ, c − sin θ = δ + 2 sin²(τ/2), τ = √(2δ) sinh v (removes the near-zero at π/2)."""
    if not delta > 0.0:
        return math.inf, 0.0, 0.0
    s2d = math.sqrt(2.0 * delta)
    pieces = [(_HALF_PI - min(theta0, _HALF_PI), _HALF_PI, -1.0)]  # τ-range, θ = π/2 − τ
    if theta0 > _HALF_PI:
        pieces.append((0.0, theta0 - _HALF_PI, +1.0))
    j0 = js = jc = 0.0
    for tlo, thi, sgn in pieces:
        vlo, vhi = math.asinh(tlo / s2d), math.asinh(thi / s2d)
        v = vlo + (vhi - vlo) * _GL_X
        tau = s2d * np.sinh(v)
        wgt = (vhi - vlo) * _GL_W * s2d * np.cosh(v) / np.sqrt(delta + 2.0 * np.sin(0.5 * tau) ** 2)
        th = _HALF_PI + sgn * tau
        j0 += float(wgt.sum())
        js += float((wgt * np.sin(th)).sum())
        jc += float((wgt * np.cos(th)).sum())
    return j0, js, jc


def _check_load_factors(load_factor, moment_factor, sense):
    try:
        lam = float(load_factor)
        m = float(moment_factor)
    except (TypeError, ValueError):
        raise ValueError("gccr: load and moment factors must be numbers, "
                         f"got {load_factor!r}, {moment_factor!r}") from None
    if not (math.isfinite(lam) and math.isfinite(m)):
        raise ValueError("gccr: load and moment factors must be finite, "
                         f"got {load_factor!r}, {moment_factor!r}")
    if lam < 0 or m < 0:
        raise ValueError(f"gccr: load factor PL²/EI and moment factor ML/EI must be >= 0, got {lam}, {m}"
                         " (give the moment's direction with sense=)")
    _choice(sense, ("resisting", "aiding"), "sense")
    if lam > MAX_LOAD_FACTOR:
        raise ValueError(f"gccr: load factor PL²/EI = {lam:.4g} is beyond the model's range "
                         f"(<= {MAX_LOAD_FACTOR:g})")
    return lam, m


#: largest PL²/EI accepted by :func:`tip_load_solution` (there the tip hangs within 2e-6 rad of
#: vertical; beyond, the −½ log(1 − c) divergence needs 1 − c below double precision)
MAX_LOAD_FACTOR = 200.0


def tip_load_solution(load_factor, moment_factor=0.0, *, sense: str = "resisting") -> TipSolution:
    """Large-deflection cantilever under a tip load P along the sag and a constant moment M
    (the paper's static model, 000 eq 8–20 corrected), non-dimensional.

    ``load_factor`` λ = P L²/EI ≥ 0, ``moment_factor`` m = M L/EI ≥ 0, ``sense`` = the sense
    of M: ``"resisting"`` (ERRATA eq 8, the SAM) or ``"aiding"`` (the printed eq 8).

    Derivation (u = s/L, θ(u) the tangent angle from the base axis, sag positive; the tip
    load's lever arm about a point of the beam is (b − y), whatever the shape):

        θ_u = λ (b − y)/L ∓ m                                   (eq 8/10; −: resisting)
        θ_uu = −λ cos θ                                          (eq 11–12, ERRATA sign)
        θ_u² = m² + 2λ (sin θ0 − sin θ) = 2λ (c − sin θ),  c = sin θ0 + σ,  σ = m²/(2λ)
                                                                 (eq 13–16, θ_u(1) = ∓m, eq 15)
    so |θ_u| depends on θ only, and along every monotone piece du = dθ/|θ_u|:

        1 = (2λ)^(-1/2) Σ ∫ dθ/√(c − sin θ),  a/L = (2λ)^(-1/2) Σ ∫ sin θ dθ/√(·),
        b/L = (2λ)^(-1/2) Σ ∫ cos θ dθ/√(·)                        (eq 18–20 corrected)

    Cases:
      * aiding (or m = 0): θ rises monotonically 0 → θ0 (θ_u > 0 everywhere) — one integral
        over [0, θ0]; for m = 0 this is Bisshopp–Drucker (c = sin θ0), and for c > 1 the
        tip may pass 90° (θ0 ≤ π accepted).
      * resisting, θ_u(0) > 0 ("turning"): the curvature vanishes at θ_m = asin(sin θ0 + σ)
        (θ_u² = 0 there) and changes sign: θ rises 0 → θ_m then falls θ_m → θ0, and the
        integrals split in two branches [0, θ_m] + [θ0, θ_m]. M_s enters eq 16 only squared,
        which is why the printed single positive root covers only the aiding case.
      * resisting, θ_u(0) ≤ 0 ("reversed"): the moment beats the load everywhere, the beam
        curls upward, θ falls 0 → θ0 < 0 — one integral over [θ0, 0].
      * λ = 0: the pure-moment circle θ = ±m u ("circle").
    (The printed eq 18 has "+" for "×", the prefactor inverted and a stray cos θ; eq 19 lacks
    1/√2; eq 20 has "+" for "×"; eq 12 lacks the minus sign — ERRATA, confirmed by the
    derivation above and by the tests against the elastica.)

    Solution: for the resisting sense the unknown is the base curvature κ0 = θ_u(0)
    (c = κ0²/(2λ), θ* = asin c, θ0 from sin θ* − sin θ0 = σ), which orders all cases along
    one increasing length: κ0 = −m is the zero-length beam, κ0 → √(2λ) the infinitely long
    one (c → 1, the length diverges like −½ log(1 − c)); the root variable is κ0 itself for
    κ0 ≤ 0 and √(2λ)·atanh(κ0/√(2λ)) above, which keeps 1 − c exact and the residual nearly
    linear. For the aiding sense the unknown is θ0. A safeguarded Newton iteration
    (finite-difference slope, bisection fallback; :func:`_solve_root`) solves the length
    condition to 1e-10; the integrals use fixed 16-node Gauss–Legendre quadrature after
    substitutions that remove the endpoint singularities (:func:`_gl_star`), and the drop
    θ* − θ0 is computed to full relative accuracy (:func:`_turn_drop`).

    Range: λ ≤ MAX_LOAD_FACTOR; a resisting moment that would curl the tip past vertical
    (θ0 < −π/2) or an aiding one past θ0 = π raises ValueError (use the exact elastica). For
    σ > 1 the turning branch's length is not monotone near θ0 = −π/2 (several equilibria);
    those loads are refused too. The SAM of the prototype has σ ≤ 0.04.
    """
    lam, m = _check_load_factors(load_factor, moment_factor, sense)
    if lam == 0.0:
        k = m if sense == "aiding" else -m
        if abs(k) > math.pi:
            raise ValueError(f"gccr: pure moment ML/EI = {m:.4g} turns the tip past π; outside the model")
        a = math.sin(0.5 * k) ** 2 / (0.5 * k) if k != 0.0 else 0.0  # (1 − cos k)/k
        b = math.sin(k) / k if k != 0.0 else 1.0
        return TipSolution(k, a, b, None, k, "circle")
    r2l = math.sqrt(2.0 * lam)
    sigma = m * m / (2.0 * lam)

    if sense == "aiding" and m > 0.0:
        # c = sin θ0 + σ < 1 (the curvature would vanish beyond the tip): the root variable x of
        # _resisting_j, κ0 from m (zero length) to √(2λ) (c → 1, θ0 → asin(1 − σ), finite length)
        if sigma < 1.0:
            def rvec_c(xs):
                return [(o[0] / r2l - 1.0, o) for o in _resisting_j(xs, lam, sigma, aiding=True)]

            lo, hi = r2l * math.atanh(m / r2l), 20.0 * r2l
            if rvec_c([hi])[0][0] > 0.0:
                th_lin = 0.5 * lam + m  # linear theory
                k_lin = math.sqrt(m * m + 2.0 * lam * math.sin(min(th_lin, _HALF_PI)))
                guess = r2l * math.atanh(min(k_lin / r2l, 0.995))
                if not lo < guess < hi:
                    guess = lo + 0.5 * (min(hi, lo + 10.0 * r2l) - lo)
                x, r, (j0, js, jc, th0, _, k0) = _solve_root(rvec_c, lo, hi, guess, _scale(guess, lo))
                if not abs(r) <= 1e-9:
                    raise ValueError(f"gccr: PL²/EI = {lam:.4g}, ML/EI = {m:.4g} (aiding) is beyond the paper"
                                     " model's numerical range")
                return TipSolution(th0, js / j0, jc / j0, None, k0, "monotone")

        # c > 1: no turning point; the unknown is θ0 (may pass 90°), the length diverging slowly
        # as c → 1⁺ with the path through the vertical
        def integrals(th0):
            return _gl_over(sigma - 2.0 * math.sin(0.25 * math.pi - 0.5 * th0) ** 2, th0)  # δ = c − 1

        def rvec(xs):
            out = []
            for x in xs:
                j = integrals(x)
                out.append((j[0] / r2l - 1.0, j))
            return out

        if sigma < 1.0:
            lo = _HALF_PI - 2.0 * math.asin(math.sqrt(0.5 * sigma))  # c = 1
            hi = (math.pi - math.asin(1.0 - sigma)) * (1.0 - 1e-15)
        else:
            lo, hi = 0.0, math.pi
        if not rvec([hi])[0][0] > 0:
            if hi == math.pi:
                raise ValueError(f"gccr: aiding moment ML/EI = {m:.4g} with PL²/EI = {lam:.4g} turns the tip"
                                 " past π; outside the paper model's range (use models.elastica)")
            raise ValueError(f"gccr: PL²/EI = {lam:.4g}, ML/EI = {m:.4g} (aiding) is beyond the paper"
                             " model's numerical range (the tip hangs past vertical)")
        guess = min(max(0.5 * lam + m, lo + 0.05 * (hi - lo)), lo + 0.5 * (hi - lo))  # linear: λ/2 + m
        th0, r, (j0, js, jc) = _solve_root(rvec, lo, hi, guess, _scale(guess, lo), kinks=(_HALF_PI,))
        if not abs(r) <= 1e-9:
            raise ValueError(f"gccr: PL²/EI = {lam:.4g}, ML/EI = {m:.4g} is beyond the paper model's range")
        return TipSolution(th0, js / j0, jc / j0, None, math.sqrt(m * m + 2 * lam * math.sin(th0)),
                           "monotone")

    # resisting sense (and m = 0): the unknown is the base curvature κ0 ∈ (−m, √(2λ)), through
    # the root variable y = x + m of _resisting_j (x = κ0 for κ0 ≤ 0, a tanh map for κ0 > 0)
    def rvec(ys):
        return [(o[0] / r2l - 1.0, o) for o in _resisting_j(ys, lam, sigma, shift=m)]

    lo = 0.0  # κ0 = −m: zero length
    hi = m + 20.0 * r2l  # 1 − c = sech²(20) ≈ 2e-17
    if sigma > 1.0:
        # θ0 = asin(c − σ) ≥ −π/2 needs c ≥ σ − 1: valid are the reversed branch up to
        # κ0 = −√(2λ(σ − 1)) and (σ < 2) the turning branch from κ0 = +√(2λ(σ − 1)); in between
        # the tip curls past vertical (θ0 < −π/2), outside the model.
        b_end = 2.0 * lam / (m + math.sqrt(m * m - 2.0 * lam))  # m − √(m² − 2λ), exact
        if rvec([b_end])[0][0] >= 0.0:
            hi = b_end
        else:
            a_start = m + r2l * math.atanh(math.sqrt(sigma - 1.0)) if sigma < 2.0 else math.inf
            if not (a_start < hi and rvec([a_start])[0][0] <= 0.0):
                # the length reaches L inside the loop region; the turning branch may hold further
                # equilibria (its length is not monotone near θ0 = −π/2 for σ > 1)
                raise ValueError(f"gccr: resisting moment ML/EI = {m:.4g} with PL²/EI = {lam:.4g} curls"
                                 " the tip past vertical (θ0 < −90°) on the load path, or has several"
                                 " equilibria; outside the paper model's range (use models.elastica)")
            lo = a_start
    # linear theory: κ0 = λ − m, i.e. y = λ on the reversed branch
    guess = lam if lam <= m else m + r2l * math.atanh(min((lam - m) / r2l, 0.995))
    if not lo < guess < hi:
        guess = lo + 0.5 * (min(hi, lo + 10.0 * r2l + 10.0 * m) - lo)
    # kinks: κ0 = 0 (turning ↔ reversed) and κ0 = −√(2λ) (reversed: c = 1, plain quadrature)
    kinks = (m, m - r2l) if m > r2l else (m,)
    _, r, (j0, js, jc, th0, ts, k0) = _solve_root(rvec, lo, hi, guess, _scale(guess, lo), kinks)
    if not abs(r) <= 1e-9:
        raise ValueError(f"gccr: PL²/EI = {lam:.4g}, ML/EI = {m:.4g} is beyond the paper model's"
                         " numerical range")
    if k0 > 0.0:
        case = "turning" if m > 0.0 else "monotone"
        tmax = ts if m > 0.0 else None
    else:
        case, tmax = "reversed", None
    return TipSolution(th0, js / j0, jc / j0, tmax, k0, case)


def _resisting_j(ys, lam, sigma, aiding=False, shift=0.0):
    """Integrals (J0, Js, Jc) of the resisting case for a few values of the root variable
    y = x + ``shift`` (the solver passes shift = m, so that y = κ0 + m ≥ 0 keeps full precision
    on the reversed branch of a nearly pure moment, where κ0 ≈ −m).

    x ≤ 0: κ0 = x; x > 0: κ0 = √(2λ) tanh(x/√(2λ)), so 1 − c = sech²(x/√(2λ)) stays exact
    where the beam hangs nearly vertical (c → 1, the length diverges like −½ log(1 − c)).
    κ0 > 0 ("turning"): branches [0, θ*] + [θ0, θ*]; κ0 ≤ 0 ("reversed"): [θ0, 0];
    c = κ0²/(2λ), θ* = asin c, θ0 = asin(c − σ). Substitutions of :func:`_gl_star`
    (θ = θ* − t², t = √(2ε) sinh v, so t²/2 = ε sinh² v); all branches of all x are
    evaluated in one vectorised pass. A reversed branch with c ≥ 1 has no zero near the
    path and uses plain Gauss–Legendre. ``aiding``: the aiding sense with c < 1, one branch
    [0, θ0] below θ* (x > 0). Returns a list of [J0, Js, Jc, θ0, θ*, κ0].
    """
    two_lam = 2.0 * lam
    r2l = math.sqrt(two_lam)
    rows, owner, out = [], [], []
    for i, y in enumerate(ys):
        x = y - shift
        if x <= 0.0:
            k = x
            kpm = y if shift > 0.0 else k + math.sqrt(two_lam * sigma)  # κ0 + m
            c = k * k / two_lam
            one_m_c = 1.0 - c
        else:
            z = x / r2l
            k = r2l * math.tanh(z)
            c = math.tanh(z) ** 2
            one_m_c = 1.0 / math.cosh(z) ** 2 if z < 350.0 else 0.0
        if k <= 0.0 and c >= 1.0:
            # sin θ0 = c − σ = (κ0 − m)(κ0 + m)/(2λ), without cancellation
            th0 = math.asin(min(1.0, max(-1.0, (k - math.sqrt(two_lam * sigma)) * kpm / two_lam)))
            out.append([*_gl_plain(c, th0, 0.0), th0, _HALF_PI, k])
            continue
        if c < 0.5:  # θ* = asin c exact for small c; ε = π/2 − θ* exact near c = 1
            ts = math.asin(c)
            eps = _HALF_PI - ts
        else:
            eps = 2.0 * math.asin(math.sqrt(max(0.0, 0.5 * one_m_c)))
            ts = _HALF_PI - eps
        d = _turn_drop(eps, sigma)
        th0 = ts - d
        if eps <= 0.0:
            out.append([math.inf, 0.0, 0.0, th0, ts, k])
            continue
        out.append([0.0, 0.0, 0.0, th0, ts, k])
        if aiding:
            bounds = ((d, ts),)
        else:
            bounds = ((0.0, ts), (0.0, d)) if k > 0.0 else ((ts, d),)
        for dlo, dhi in bounds:  # θ* − θ at the two ends of the branch
            if dhi > dlo and dhi > _D_NEGLIGIBLE:
                rows.append(_star_row(eps, dlo, dhi, ts))
                owner.append(i)
    if rows:
        j0, js, jc = _gl_rows(rows)
        for r, i in enumerate(owner):
            o = out[i]
            o[0] += float(j0[r])
            o[1] += float(js[r])
            o[2] += float(jc[r])
    return out


def _turn_drop(eps, sigma):
    """d = θ* − θ0 ≥ 0 from sin θ* − sin θ0 = σ, i.e. f(d) = 2 sin(d/2) sin(ε + d/2) = σ
    (ε = π/2 − θ*), to full *relative* accuracy: the branch [θ0, θ*] contributes ∝ √d, so the
    cancellation of asin(sin θ* − σ) would show as noise ~1e-8 in the length (d = 0 for σ = 0).
    f is increasing and convex (f' = sin(ε + d), f'' = cos(ε + d)), so Newton converges."""
    if sigma == 0.0:
        return 0.0
    y = math.cos(eps) - sigma
    d = (_HALF_PI - eps) - math.asin(max(-1.0, y))
    if d > 0.1 and y < 0.9:
        return d  # a large drop: asin is accurate enough relative to d (and f' → 0 near θ0 = −π/2)
    if not d > 1e-3:  # small drop: start from σ/sin ε (ε ≫ √σ) or √(2σ) (ε ≪ √σ)
        d = sigma / (math.sin(eps) + math.sqrt(0.5 * sigma))
    for _ in range(12):
        fp = math.sin(eps + d)
        if not fp > 0.0:
            break
        step = (2.0 * math.sin(0.5 * d) * math.sin(eps + 0.5 * d) - sigma) / fp
        d -= step
        if abs(step) <= 1e-15 * d:
            break
    return max(d, 0.0)


def _scale(guess, lo):
    """Length scale of the root variable: the guess's distance from the zero-length end."""
    return max(abs(guess - lo), 1e-12 * (1.0 + abs(guess)))


def _solve_root(rvec, lo, hi, x, scale, kinks=(), tol=1e-10, maxiter=80):
    """Root of an increasing residual r on [lo, hi] (r(lo) < 0 < r(hi)) and the outputs there.

    Each step evaluates r and the outputs at a stencil x − h, x, x + h in one vectorised call
    (h = 1e-4·scale, kept inside the bracket and off the ``kinks``, where the branch structure
    of the integrals changes), takes the root of the local quadratic model (a Halley-type step,
    cubic convergence) and falls back to bisection when it leaves the bracket. Once the step
    lies within the stencil the result is the quadratic interpolation of the three samples
    (residual and outputs) at the root, accepted when its estimated error is below 1e-11.
    Returns (x, r(x), outputs(x)); the caller checks |r|.
    """
    h0 = 1e-4 * scale
    lo0, hi0 = lo, hi
    for _ in range(maxiter):
        if hi - lo <= 4.0 * math.ulp(max(abs(lo), abs(hi), 1e-300)):
            (r0, e0), = rvec([x])
            return x, r0, e0
        h = min(h0, 0.25 * (hi - lo))
        x = min(max(x, lo + h), hi - h)
        for k in kinks:  # keep the stencil on one side of a kink
            if lo < k < hi and abs(x - k) < h:
                side = 1.0 if x >= k else -1.0
                h = min(h, 0.25 * ((hi - k) if side > 0 else (k - lo)))
                x = k + 2.0 * side * h
        xs = (x - h, x, x + h)
        (rm, em), (r0, e0), (rp, ep) = rvec(list(xs))
        if any(math.isnan(v) for v in (rm, r0, rp)):
            raise ValueError("gccr: the static model's integrals failed numerically (NaN)")
        if not all(math.isfinite(v) for v in (rm, r0, rp)):  # beyond the divergence: shrink
            hi = min(xi for xi, r in zip(xs, (rm, r0, rp), strict=True) if not math.isfinite(r))
            x = 0.5 * (lo + hi)
            continue
        for xi, r in zip(xs, (rm, r0, rp), strict=True):
            if r < 0.0:
                lo = max(lo, xi)
            elif r > 0.0:
                hi = min(hi, xi)
        if abs(r0) <= tol:
            return x, r0, e0
        d1 = (rp - rm) / (2.0 * h)
        d2 = (rp - 2.0 * r0 + rm) / (h * h)
        if not d1 > 0.0:
            x = 0.5 * (lo + hi)
            continue
        step = -r0 / d1  # Newton, then the root of the quadratic model next to it
        disc = d1 * d1 - 2.0 * d2 * r0
        if d2 != 0.0 and disc > 0.0 and abs(d2 * step) < d1:
            step = -2.0 * r0 / (d1 + math.sqrt(disc))
        xn = x + step
        if abs(step) <= h and abs(d2) * h <= 0.1 * d1:
            # interpolate residual and outputs at xn (Lagrange through the stencil) if the
            # interpolation error f‴·h³·|u(u² − 1)|/6 is below 1e-11 (relative) for every
            # output, with f‴ estimated as f″/ρ, ρ the distance to the nearest place where the
            # functions may be singular (the bracket's ends, the kinks) or the problem's scale;
            # else iterate from xn
            u = step / h
            w = (0.5 * u * (u - 1.0), 1.0 - u * u, 0.5 * u * (u + 1.0))
            rho = max(min(x - lo0, hi0 - x, scale, *(abs(x - k) for k in kinks)), h)
            fac = (h / rho) * abs(u * (u * u - 1.0)) / 6.0
            ok = True
            out = []
            for a, b, c in zip((rm, *em), (r0, *e0), (rp, *ep), strict=True):
                if a is None:
                    out.append(None)
                    continue
                if abs(a - 2.0 * b + c) * fac > 1e-11 * max(1.0, abs(b)):
                    ok = False
                    break
                out.append(w[0] * a + w[1] * b + w[2] * c)
            if ok:
                return xn, out[0], out[1:]
        if not lo < xn < hi:
            xn = 0.5 * (lo + hi)
        x = xn
    raise ValueError("gccr: the static model's root find did not converge")


def circle_points(a_m: float, b_m: float, n_points: int = 101) -> np.ndarray:
    """The predicted shape (000 eq 21, ERRATA): the arc of the circle (x − R)² + y² = R²,
    R = (a² + b²)/(2a), through the base, tangent to the base axis and through the tip
    (a, b); n points equally spaced along the arc from base to tip, rows (a, b).

    The arc subtends φ_t = 2 atan2(a, b) (the chord makes φ_t/2 with the tangent), so a point
    at u·φ_t is (c sin²(uφ_t/2), c sin(uφ_t)/2) / sin(φ_t/2) with c the chord length
    (exact also for a → 0, the straight line, and a < 0, an upward arc).
    """
    if isinstance(n_points, bool) or int(n_points) != n_points or n_points < 2:
        raise ValueError(f"gccr: n_points must be an integer >= 2, got {n_points!r}")
    a, b = float(a_m), float(b_m)
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"gccr: tip (a, b) must be finite, got {(a_m, b_m)!r}")
    u = _unit_grid(int(n_points))
    chord = math.hypot(a, b)
    phi_t = 2.0 * math.atan2(a, b)
    out = np.empty((u.size, 2))
    if chord == 0.0 or abs(phi_t) < 1e-12:
        out[:, 0] = u * a
        out[:, 1] = u * b
        return out
    half = math.sin(0.5 * phi_t)
    sh = np.sin(u * (0.5 * phi_t))
    out[:, 0] = sh * sh * (chord / half)
    out[:, 1] = np.sin(u * phi_t) * (chord / (2.0 * half))
    return out


@lru_cache(maxsize=16)
def _unit_grid(n: int) -> np.ndarray:
    u = np.linspace(0.0, 1.0, n)
    u.flags.writeable = False
    return u


@dataclass(frozen=True, eq=False)  # array field: compare the fields, not the objects
class GccrShape:
    """Predicted GCCR shape. ``points_m`` (n, 2) rows (a, b) from base to tip.

    ``load_n`` is the tip force of the model (paper: P = ΞgL/2 + F_cp; exact: F_cp),
    ``moment_nm`` the SAM moment used (0 without SAM); ``case`` the moment-sense case of
    the paper model ("exact" for the elastica).
    """

    length_m: float
    theta0_rad: float
    a_m: float
    b_m: float
    points_m: np.ndarray
    load_n: float
    moment_nm: float
    theta_max_rad: float | None
    case: str

    @property
    def tip_m(self) -> tuple[float, float]:
        return self.a_m, self.b_m


def _sam_moment_scalar(L: float, p: GccrParams, dls: str, friction: str) -> float:
    """Scalar fast path of :func:`sam_moment_nm` (same equations; tested equal)."""
    L0 = p.length_min_m
    if dls == "printed":
        d = (L * L - L0 * L0) / 3.0
    elif dls == "linear":
        d = (L - L0) / 3.0
    else:
        d = float(cable_length_stretch_m(L, p.cable_d_m) - cable_length_stretch_m(L0, p.cable_d_m))
    fc = p.spring_k_n_m * max(d, 0.0)
    if friction == "mu_fn":
        dd = abs(p.cable_d2_m - p.cable_d1_m)
        fc = dd * fc / (3.0 * math.sqrt((L / 4.0) ** 2 + dd * dd))
    return p.n_rods * p.rod_offset_m * p.mu * fc


def _shape_inputs(length_m, params, tip_load_n, sam, dls, friction, sense):
    p = _p(params)
    try:
        L = float(length_m)
        F = float(tip_load_n)
    except (TypeError, ValueError):
        raise ValueError("gccr: length_m and tip_load_n must be numbers, "
                         f"got {length_m!r}, {tip_load_n!r}") from None
    if not (math.isfinite(L) and L > 0):
        raise ValueError(f"gccr: length_m must be finite and > 0 m, got {length_m!r}")
    if not math.isfinite(F) or F < 0:
        raise ValueError("gccr: tip_load_n must be finite and >= 0 (hanging along gravity), "
                         f"got {tip_load_n!r}")
    sense = _choice(p.sam_sense if sense is None else sense, ("resisting", "aiding"), "sense")
    if sam:
        dls = _choice(p.sam_dls if dls is None else dls, ("printed", "linear", "cable"), "dls")
        friction = _choice(p.sam_friction if friction is None else friction, ("mu_fc", "mu_fn"), "friction")
        ms = _sam_moment_scalar(L, p, dls, friction)
    else:
        ms = 0.0
    return p, L, F, ms, sense


def paper_shape(length_m, params=None, *, tip_load_n=0.0, sam=True, n_points=101, dls=None,
                friction=None, sense=None) -> GccrShape:
    """The paper's predicted shape (000 eq 8–21, ERRATA): the robot as a cantilever of
    stiffness E_eI_e with the tip force P = ΞgL/2 + F_cp (half the weight lumped at the
    tip — over-predicts the sag, 4/3 in linear theory: the paper's model error) and the SAM
    moment M_s (resisting by default), solved by :func:`tip_load_solution`; the shape is the
    eq-21 circle through base and tip (:func:`circle_points`). ``theta0_rad`` is the tip
    angle of the static model. ``dls``/``friction``/``sense`` override the readings of params.
    """
    p, L, F, ms, sense = _shape_inputs(length_m, params, tip_load_n, sam, dls, friction, sense)
    P = 0.5 * p.weight_n_per_m * L + F
    sol = tip_load_solution(P * L * L / p.ei_nm2, ms * L / p.ei_nm2, sense=sense)
    a, b = sol.a_over_l * L, sol.b_over_l * L
    return GccrShape(L, sol.theta0_rad, a, b, circle_points(a, b, n_points), P, ms, sol.theta_max_rad,
                     sol.case)


def exact_shape(length_m, params=None, *, tip_load_n=0.0, sam=True, n_points=101, dls=None,
                friction=None, sense=None) -> GccrShape:
    """The physical reference: the exact elastica (:func:`models.elastica.solve_cantilever`)
    under the distributed weight w = Ξg, the end load F_cp along gravity and the SAM moment
    (resisting: CCW in the elastica frame, against the clockwise sag), base horizontal.
    Same fields as :func:`paper_shape`; ``points_m`` are the elastica points (a = −y, b = x).
    """
    from models.elastica import solve_cantilever

    p, L, F, ms, sense = _shape_inputs(length_m, params, tip_load_n, sam, dls, friction, sense)
    res = solve_cantilever(L, p.ei_nm2, weight_n_per_m=p.weight_n_per_m, tip_force_n=(0.0, -F),
                           tip_moment_nm=ms if sense == "resisting" else -ms, base_angle_rad=0.0,
                           gravity_dir=(0.0, -1.0), n_points=n_points)
    pts = np.column_stack([-np.asarray(res.y_m), np.asarray(res.x_m)])
    return GccrShape(L, float(-res.theta_rad[-1]), float(pts[-1, 0]), float(pts[-1, 1]), pts, F, ms,
                     None, "exact")


# ============================================================================ stiffness

def stiffness_kr(tip_load_n, deflection_m):
    """k_r = F_cp / ΔX (000 eq 22), N/m, > 0.

    ΔX is the tip deflection along the load (the same sign convention for both): a
    stiffness needs a non-zero load and a deflection in its direction. A zero load (no
    measurement), a zero deflection (infinite stiffness) or a deflection against the load
    (k < 0: not a stiffness — a sign convention mix-up or a bad zero) raise a ValueError.
    """
    F = np.asarray(tip_load_n, dtype=float)
    dx = np.asarray(deflection_m, dtype=float)
    if not (np.all(np.isfinite(F)) and np.all(np.isfinite(dx))):
        raise ValueError("gccr: stiffness_kr needs finite load and deflection")
    if np.any(dx == 0):
        raise ValueError("gccr: stiffness_kr: zero deflection (infinite stiffness)")
    if np.any(F == 0):
        raise ValueError("gccr: stiffness_kr: zero load (eq 22 needs a load F_cp != 0)")
    if np.any(np.sign(F) != np.sign(dx)):
        raise ValueError(f"gccr: stiffness_kr: deflection {deflection_m!r} m against the load "
                         f"{tip_load_n!r} N is not a stiffness (eq 22 k_r = F/ΔX > 0); "
                         "measure ΔX along the load from the unloaded shape")
    return _ret(F / dx)


def stiffness_enhancement(k_with, k_without) -> float:
    """Relative stiffness increase k_with/k_without − 1 (000 §5.4: 3.18 vs 1.77 N/m → 0.796,
    "nearly 79.6 %" — the exact quotient is 0.7966)."""
    kw, ko = float(k_with), float(k_without)
    if not (math.isfinite(kw) and math.isfinite(ko)) or ko <= 0 or kw <= 0:
        raise ValueError(f"gccr: stiffnesses must be finite and > 0, got {k_with!r}, {k_without!r}")
    return kw / ko - 1.0


def model_stiffness(length_m, params=None, *, loads_n=None, sam=True, model="paper", min_load_n=0.1,
                    **kw) -> float:
    """Load/deflection stiffness of a model (000 §5.4, Fig 13): the tip deflection along
    gravity ΔX(F) = a(F) − a(0) for the end loads ``loads_n`` (default 0 … tip_load_max_n in
    11 steps), fitted linearly above ``min_load_n`` (:func:`models.metrics.linear_stiffness`)."""
    from models.metrics import linear_stiffness

    p = _p(params)
    _choice(model, ("paper", "exact"), "model")
    loads = np.linspace(0.0, p.tip_load_max_n, 11) if loads_n is None else np.asarray(loads_n, float)
    f = paper_shape if model == "paper" else exact_shape
    a0 = f(length_m, p, tip_load_n=0.0, sam=sam, n_points=2, **kw).a_m
    dx = np.array([f(length_m, p, tip_load_n=float(F), sam=sam, n_points=2, **kw).a_m - a0 for F in loads])
    k, _, _ = linear_stiffness(loads, dx, min_load=min_load_n)
    return k


def compensation_distance_m(length_m, params=None, *, tip_load_n=0.0, model="paper", **kw) -> float:
    """Tip compensation distance of the SAM (000 Table 4, CD_p): a(no SAM) − a(SAM).

    Table 4 quotes 97 mm at 0.75 m. The corrected paper model gives 81 mm with the nominal
    EI = 0.4565 N·m² and 97 mm with EI ≈ 0.363 N·m² (inside the plausible 0.19–0.46); the
    readings Δl_s = (L − L0)/3 give 86 mm, the eq-23 cable difference 236 mm, and F_f = μF_n
    5 mm (why the ERRATA keeps μF_c).
    """
    _choice(model, ("paper", "exact"), "model")
    f = paper_shape if model == "paper" else exact_shape
    return (f(length_m, params, tip_load_n=tip_load_n, sam=False, n_points=2, **kw).a_m
            - f(length_m, params, tip_load_n=tip_load_n, sam=True, n_points=2, **kw).a_m)
