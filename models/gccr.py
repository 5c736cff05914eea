"""GCCR with the stiffness adjustment mechanism (SAM): paper 000 (Wang et al. 2023) with
the corrections of ``docs/errata.md`` (sections 000-…).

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

Readings (docs/errata.md, 000 sections; alternatives as options): Δl_s = (L² − L0²)/3 as printed, F_f = μF_c,
M_s = n F_f r resisting the sag (EI·K = P(b − y) − M_s), P = ΞgL/2 + F_cp (half the weight
lumped at the tip), the eq-21 circle through base and tip tangent to the base axis. Eq 12,
15, 18, 19, 20 corrected and derived in :func:`tip_load_solution`. Eq 24 is kept as printed
only for reference (it cannot depend on L, docs/errata.md#000-eq-24).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Annotated, Literal

import numpy as np

from models.cantilever import MAX_LOAD_FACTOR, TipSolution, tip_load_solution
from models.inputs import checked
from models.params import load_params
from models.schema import Invalid, NonNegative, Positive, Range, check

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
    "MAX_LOAD_FACTOR",
    "TipSolution",
    "tip_load_solution",
    "circle_points",
    "GccrShape",
    "paper_shape",
    "exact_shape",
    "stiffness_kr",
    "DX_READINGS",
    "kr_of_reading",
    "stiffness_enhancement",
    "model_stiffness",
    "compensation_distance_m",
]



@dataclass(frozen=True)
class GccrParams:
    """GCCR prototype (000 Table 2 corrected: docs/errata.md#000-table-2). SI units; units in the names."""

    n_rods: Annotated[int, Range(1)]
    rod_radius_m: Positive
    outer_diameter_m: Positive
    length_min_m: Positive
    length_max_m: Positive
    xi_kg_per_m: NonNegative
    gravity_m_s2: NonNegative
    rod_e_pa: Positive
    rod_i_m4: Positive
    ei_nm2: Positive
    spring_k_n_per_m: NonNegative
    mu: NonNegative
    cable_d_m: Positive
    cable_d1_m: NonNegative
    cable_d2_m: NonNegative
    tip_load_max_n: NonNegative
    #: the weighed guided end (end plate, rod and cable terminations): not in 000's model (a reading)
    guided_end_mass_kg: NonNegative = 0.0
    #: constraint-disk pitch along the robot (not given in 000; reading: the marker dots sit on the
    #: disks, every 50 mm on the prototype)
    disk_pitch_m: Positive = 0.05
    sam_dls: Literal["printed", "linear", "cable"] = "printed"
    sam_friction: Literal["mu_fc", "mu_fn"] = "mu_fc"
    sam_sense: Literal["resisting", "aiding"] = "resisting"

    def __post_init__(self):  # also guards sets built with dataclasses.replace
        check(self)
        if self.length_max_m < self.length_min_m:
            raise Invalid("length_max_m", f"must be >= length_min_m = {self.length_min_m} m, got "
                                    f"{self.length_max_m} m (are the two lengths swapped?)")

    @property
    def weight_n_per_m(self) -> float:
        """w = Ξ g."""
        return self.xi_kg_per_m * self.gravity_m_s2

    @property
    def ei_rods_nm2(self) -> float:
        """E_e I_e = n E_i I_i (eq 7) from the rod data (0.4565 N·m² for the prototype)."""
        return self.n_rods * self.rod_e_pa * self.rod_i_m4


@checked
def load_gccr_params(source="gccr") -> GccrParams:
    """Load a GCCR parameter set (bundled name, path or dict) and check its consistency.

    Every error is a :class:`models.params.ParamError` naming the file and the key, also for
    the checks across keys (e.g. ``length_max_m`` below ``length_min_m``)."""
    return load_params(source, GccrParams)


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

@checked
def spring_extension_m(length_m, params=None, *, dls: str | None = None, check_range: bool = True):
    """Δl_s of one tension spring (000 eq 4), ≥ 0 (a slack spring carries nothing).

    ``dls`` (default ``params.sam_dls``):
      * ``"printed"`` (the default reading, docs/errata.md#000-eq-4): (L² − L0²)/3 with lengths
        in metres, as printed —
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


@checked
def spring_force_n(length_m, params=None, *, dls: str | None = None, check_range: bool = True):
    """F_c = k_s Δl_s (000 eq 4). ``check_range``: see :func:`sam_moment_nm`."""
    p = _p(params)
    return _ret(p.spring_k_n_per_m * np.asarray(spring_extension_m(length_m, p, dls=dls,
                                                               check_range=check_range)))


@checked
def normal_force_n(length_m, params=None, *, dls: str | None = None, check_range: bool = True):
    """F_n = (d2 − d1) F_c / (3 √((L/4)² + (d2 − d1)²)) (000 eq 3 corrected:
    (Δl_s/4)² → (L/4)², docs/errata.md#000-eq-3).
    ``check_range``: see :func:`sam_moment_nm`."""
    p = _p(params)
    L = _robot_lengths(length_m, p, check_range)
    dd = abs(p.cable_d2_m - p.cable_d1_m)
    fc = np.asarray(spring_force_n(L, p, dls=dls, check_range=False))
    return _ret(dd * fc / (3.0 * np.sqrt((L / 4.0) ** 2 + dd**2)))


@checked
def friction_force_n(length_m, params=None, *, dls: str | None = None, friction: str | None = None,
                     check_range: bool = True):
    """F_f (000 eq 5): ``"mu_fc"`` μF_c as printed (default, docs/errata.md#000-eq-5), or ``"mu_fn"``
    μF_n (Coulomb).
    ``check_range``: see :func:`sam_moment_nm`."""
    p = _p(params)
    mode = _choice(p.sam_friction if friction is None else friction, ("mu_fc", "mu_fn"), "friction")
    L = _robot_lengths(length_m, p, check_range)
    f = (spring_force_n if mode == "mu_fc" else normal_force_n)(L, p, dls=dls, check_range=False)
    return _ret(p.mu * np.asarray(f))


@checked
def sam_moment_nm(length_m, params=None, *, dls: str | None = None, friction: str | None = None,
                  check_range: bool = True):
    """SAM compensating moment M_s = n F_f r (000 §3.2; n = 3 rods), ≥ 0, numpy-broadcasting.

    Default reading (docs/errata.md#000-eq-4, #000-eq-5): Δl_s = (L² − L0²)/3, F_c = k_s Δl_s,
    F_f = μ F_c. For the
    prototype at L = 0.75 m: Δl_s = 0.1742, F_c = 7.63 N, F_f = 0.977 N, M_s = 0.1465 N·m.

    ``check_range`` (default True): a length outside the robot's [length_min_m, length_max_m]
    (the springs of the prototype are only defined over its travel; eq 4 grows as L² without
    bound) raises a ValueError; ``check_range=False`` evaluates the formula anyway (below L0
    the spring is slack: 0). Negative, zero and non-finite lengths always raise.
    """
    p = _p(params)
    ff = friction_force_n(length_m, p, dls=dls, friction=friction, check_range=check_range)
    return _ret(p.n_rods * p.rod_radius_m * np.asarray(ff))


# ============================================================================ cable lengths

@checked
def cable_length_stretch_m(robot_length_m, d_m: float):
    """Built-in cable length for a straight robot of length L' (000 eq 23, L' = L + ΔL):
    l_dc = 2√((L'/4)² + (2d)²) + 2√((L'/4)² + d²)."""
    Lr = np.asarray(robot_length_m, dtype=float)
    if not np.all(np.isfinite(Lr)) or np.any(Lr < 0):
        raise ValueError(f"gccr: robot_length_m must be finite and >= 0, got {robot_length_m!r}")
    if not (math.isfinite(d_m) and d_m > 0):
        raise ValueError(f"gccr: d_m must be > 0, got {d_m!r}")
    if not d_m < 1e100:
        raise ValueError(f"gccr: d_m = {d_m!r} m is beyond the numeric range")
    q = (Lr / 4.0) ** 2
    return _ret(2.0 * np.sqrt(q + 4.0 * d_m**2) + 2.0 * np.sqrt(q + d_m**2))


@checked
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


@checked
def cable_length_bend_horizontal_m(length_m, theta0_rad):
    """Cable length for bending in the horizontal plane, φ = π/2 (000 eq 25):
    l_dc = 4L sin(θ0/4)/sin θ0 (→ L as θ0 → 0)."""
    L = _lengths(length_m)
    th = _bend_angle(theta0_rad)
    with np.errstate(invalid="ignore", divide="ignore"):
        val = np.where(th > 1e-8, 4.0 * L * np.sin(th / 4.0) / np.sin(np.where(th > 1e-8, th, 1.0)), L)
    return _ret(val)


@checked
def cable_length_bend_vertical_m(length_m, theta0_rad, r_m: float = 0.05):
    """Eq 24 AS PRINTED (φ = 0): l_dc = 6√(((b − a)/2)² + 4r²), a/b = 2(L/(2 sin(θ0/4)) ∓ r) sin θ0.

    docs/errata.md#000-eq-24: wrong as printed — (b − a)/2 = 2r sin θ0, so the result does not depend on L,
    and it gives 22.5 %/7.1 % instead of the quoted 18.9 %/7.7 %. Kept for reference only.
    """
    _lengths(length_m)
    th = _bend_angle(theta0_rad)
    if not (math.isfinite(r_m) and 0 < r_m < 1e100):
        raise ValueError(f"gccr: r_m must be finite, > 0 and < 1e100 m, got {r_m!r}")
    return _ret(6.0 * np.sqrt((2.0 * r_m * np.sin(th)) ** 2 + 4.0 * r_m**2))


@checked
def cable_bend_rate(theta0_rad: float, length_m: float = 0.3, *, plane: str = "horizontal") -> float:
    """Relative cable length change l_dc(θ0)/l_dc(0) − 1 for pure bending (000 §5.5, Fig 14f–g).

    ``"horizontal"`` (eq 25): 0.104 at π/4 (the quoted 10.4 %) and 0.0245 at π/8 (the paper
    says 2.1 %, docs/errata.md#000-eq-25). ``"vertical"`` uses the printed eq 24 (not
    reproducible, see there).
    """
    _choice(plane, ("horizontal", "vertical"), "plane")
    f = cable_length_bend_horizontal_m if plane == "horizontal" else cable_length_bend_vertical_m
    return float(f(length_m, theta0_rad) / f(length_m, 0.0) - 1.0)


# ============================================================================ paper shape (eq 21)

@checked
def circle_points(a_m: float, b_m: float, n_points: int = 101) -> np.ndarray:
    """The predicted shape (000 eq 21 corrected, docs/errata.md#000-eq-21): the arc of the circle
    (x − R)² + y² = R²,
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


# internal calls skip the input contract (`models.inputs.checked`): their arguments are checked
# already, and the result of the public function that calls them is
_tip_load_raw = tip_load_solution.__wrapped__
_circle_points_raw = circle_points.__wrapped__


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
    fc = p.spring_k_n_per_m * max(d, 0.0)
    if friction == "mu_fn":
        dd = abs(p.cable_d2_m - p.cable_d1_m)
        fc = dd * fc / (3.0 * math.sqrt((L / 4.0) ** 2 + dd * dd))
    return p.n_rods * p.rod_radius_m * p.mu * fc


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


@checked(finite=False)  # checked below: a, b and θ0 finite ⇒ the circle's points are
def paper_shape(length_m, params=None, *, tip_load_n=0.0, sam=True, n_points=101, dls=None,
                friction=None, sense=None) -> GccrShape:
    """The paper's predicted shape (000 eq 8–21 corrected, docs/errata.md#000-eq-8 …
    #000-eq-21, #000-tip-load): the robot as a cantilever of
    stiffness E_eI_e with the tip force P = ΞgL/2 + F_cp (half the weight lumped at the
    tip — over-predicts the sag, 4/3 in linear theory: the paper's model error) and the SAM
    moment M_s (resisting by default), solved by :func:`tip_load_solution`; the shape is the
    eq-21 circle through base and tip (:func:`circle_points`). ``theta0_rad`` is the tip
    angle of the static model. ``dls``/``friction``/``sense`` override the readings of params.
    """
    p, L, F, ms, sense = _shape_inputs(length_m, params, tip_load_n, sam, dls, friction, sense)
    P = 0.5 * p.weight_n_per_m * L + F
    sol = _tip_load_raw(P * L * L / p.ei_nm2, ms * L / p.ei_nm2, sense=sense)
    a, b = sol.a_over_l * L, sol.b_over_l * L
    if not (a - a == 0.0 and b - b == 0.0 and sol.theta0_rad - sol.theta0_rad == 0.0 and P - P == 0.0):
        raise ValueError(f"gccr.paper_shape: no finite shape for length_m={length_m!r}, "
                         f"tip_load_n={tip_load_n!r} (outside the model's numeric range)")
    return GccrShape(L, sol.theta0_rad, a, b, _circle_points_raw(a, b, n_points), P, ms, sol.theta_max_rad,
                     sol.case)


@checked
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

@checked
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


#: the two readings of ΔX in eq 22 (docs/errata.md#000-stiffness): "increment" — the extra tip
#: deflection the end load causes, from the unloaded shape; "total" — the tip deflection of the
#: loaded robot from the base axis (gravity sag included)
DX_READINGS = ("increment", "total")


@checked
def kr_of_reading(length_m, params=None, *, tip_load_n=0.5, reading="total", model="paper", sam=True,
                  extra_tip_load_n=0.0, **kw) -> float:
    """k_r = F_cp/ΔX (000 eq 22) of a model, with ΔX read as `reading` (`DX_READINGS`):

    * ``"increment"``: ΔX = a(F_cp) − a(0), the deflection due to the load;
    * ``"total"``: ΔX = a(F_cp), the loaded robot's tip deflection below the base axis.

    `model` "paper" (eq 8–21, P = ΞgL/2 + F) or "exact" (the distributed-weight elastica);
    `extra_tip_load_n` a permanent tip weight (a weighed guided end) in both states. With the
    nominal set at 0.75 m and 0.5 N: "total" gives 1.71 N/m (paper model) to 1.89 N/m (elastica)
    — the paper's 1.77 N/m without SAM; "increment" gives 4.5 / 4.0 N/m, and no EI brings a
    gravity-loaded elastica below 3.14 N/m under it (docs/errata.md#000-stiffness)."""
    _choice(reading, DX_READINGS, "reading")
    _choice(model, ("paper", "exact"), "model")
    F = float(tip_load_n)
    if not (math.isfinite(F) and F > 0):
        raise ValueError(f"gccr: kr_of_reading needs a tip load > 0 N, got {tip_load_n!r}")
    f = paper_shape if model == "paper" else exact_shape
    e = float(extra_tip_load_n)
    a1 = f(length_m, params, tip_load_n=F + e, sam=sam, n_points=2, **kw).a_m
    a0 = f(length_m, params, tip_load_n=e, sam=sam, n_points=2, **kw).a_m if reading == "increment" else 0.0
    return F / (a1 - a0)


@checked
def stiffness_enhancement(k_with: float, k_without: float) -> float:
    """Relative stiffness increase k_with/k_without − 1 (000 §5.4: 3.18 vs 1.77 N/m → 0.796,
    "nearly 79.6 %" — the exact quotient is 0.7966)."""
    kw, ko = float(k_with), float(k_without)
    if not (math.isfinite(kw) and math.isfinite(ko)) or ko <= 0 or kw <= 0:
        raise ValueError(f"gccr: stiffnesses must be finite and > 0, got {k_with!r}, {k_without!r}")
    return kw / ko - 1.0


@checked
def model_stiffness(length_m, params=None, *, loads_n: Sequence[float] | None = None, sam=True, model="paper",
                    min_load_n=0.1, **kw) -> float:
    """Load/deflection stiffness of a model (000 §5.4, Fig 13): the tip deflection along
    gravity ΔX(F) = a(F) − a(0) for the end loads ``loads_n`` (default 0 … tip_load_max_n in
    11 steps), fitted linearly above ``min_load_n`` (:func:`models.metrics.linear_stiffness`)."""
    from models.metrics import linear_stiffness

    p = _p(params)
    _choice(model, ("paper", "exact"), "model")
    loads = np.linspace(0.0, p.tip_load_max_n, 11) if loads_n is None else np.asarray(loads_n, float)
    if loads.ndim != 1 or not 3 <= loads.size <= 10_000 or not np.all(np.isfinite(loads)):
        raise ValueError(f"gccr: loads_n must list 3 … 10000 finite tip loads (N), got {loads_n!r}")
    f = paper_shape if model == "paper" else exact_shape
    a0 = f(length_m, p, tip_load_n=0.0, sam=sam, n_points=2, **kw).a_m
    dx = np.array([f(length_m, p, tip_load_n=float(F), sam=sam, n_points=2, **kw).a_m - a0 for F in loads])
    k, _, _ = linear_stiffness(loads, dx, min_load=min_load_n)
    return k


@checked
def compensation_distance_m(length_m, params=None, *, tip_load_n=0.0, model="paper", **kw) -> float:
    """Tip compensation distance of the SAM (000 Table 4, CD_p): a(no SAM) − a(SAM).

    Table 4 quotes 97 mm at 0.75 m. The corrected paper model gives 81 mm with the nominal
    EI = 0.4565 N·m² and 97 mm with EI ≈ 0.363 N·m² (inside the plausible 0.19–0.46); the
    readings Δl_s = (L − L0)/3 give 86 mm, the eq-23 cable difference 236 mm, and F_f = μF_n
    5 mm (why μF_c is the default, docs/errata.md#000-eq-5).
    """
    _choice(model, ("paper", "exact"), "model")
    f = paper_shape if model == "paper" else exact_shape
    return (f(length_m, params, tip_load_n=tip_load_n, sam=False, n_points=2, **kw).a_m
            - f(length_m, params, tip_load_n=tip_load_n, sam=True, n_points=2, **kw).a_m)
