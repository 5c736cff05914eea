"""Large-deflection cantilever under a tip load and a constant end moment (non-dimensional).

The paper's static model of the GCCR (000 eq 8–20, corrected: docs/errata.md#000-eq-8
… #000-eq-20) is a generic result: an inextensible elastica clamped at the base, loaded at
the free end by a force P of fixed direction (perpendicular to the base axis) and a moment
M, with load factor λ = PL²/EI and moment factor m = ML/EI. :func:`tip_load_solution`
returns the tip angle and coordinates for every moment-sense case, including the
sign-changing curvature of a resisting moment (docs/errata.md#000-eq-18). It knows nothing
of the GCCR: :mod:`models.gccr` supplies λ and m from the prototype and the SAM.

Reference it must equal: the exact elastica `models.elastica.solve_cantilever` with zero
distributed weight (tests/models/test_cantilever.py and tests/models/test_gccr.py), and
QUADPACK for the quadrature (tests/models/test_gccr.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from models.inputs import checked

__all__ = ["MAX_LOAD_FACTOR", "SMALL_LOAD_FACTOR", "TipSolution", "tip_load_solution"]


def _choice(value, allowed, name):
    if value not in allowed:
        raise ValueError(f"cantilever: {name} must be one of {allowed}, got {value!r}")
    return value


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
        raise ValueError("cantilever: load and moment factors must be numbers, "
                         f"got {load_factor!r}, {moment_factor!r}") from None
    if not (math.isfinite(lam) and math.isfinite(m)):
        raise ValueError("cantilever: load and moment factors must be finite, "
                         f"got {load_factor!r}, {moment_factor!r}")
    if lam < 0 or m < 0:
        raise ValueError("cantilever: load factor PL²/EI and moment factor ML/EI must be >= 0, "
                         f"got {lam}, {m} (give the moment's direction with sense=)")
    _choice(sense, ("resisting", "aiding"), "sense")
    if lam > MAX_LOAD_FACTOR:
        raise ValueError(f"cantilever: load factor PL²/EI = {lam:.4g} is beyond the model's range "
                         f"(<= {MAX_LOAD_FACTOR:g})")
    return lam, m


#: largest PL²/EI accepted by :func:`tip_load_solution` (there the tip hangs within 2e-6 rad of
#: vertical; beyond, the −½ log(1 − c) divergence needs 1 − c below double precision)
MAX_LOAD_FACTOR = 200.0


#: below this PL²/EI the first-order expansion about the pure-moment circle is used
#: (:func:`_small_load`; its O(λ²) error is below the root finder's 1e-10, which loses
#: relative accuracy there and breaks down below λ ≈ 1e-60)
SMALL_LOAD_FACTOR = 1e-6


def _small_load(lam: float, k: float) -> TipSolution:
    """First order in λ about the circle θ = k·u (k = ±m, the signed end moment).

    θ = k u + λ φ(u) with φ'' = −cos(ku), φ(0) = 0, φ'(1) = 0 (the tip curvature is the
    end moment): φ' = (sin k − sin ku)/k, φ = u sin k/k + (cos ku − 1)/k² (→ u − u²/2 as
    k → 0). Tip coordinates by 16-node Gauss–Legendre (the integrands are entire, |k| ≤ π).
    """
    if k > math.pi or k < -_HALF_PI:  # the same range as the root finder's
        raise ValueError(f"cantilever: moment ML/EI = {abs(k):.4g} with PL²/EI = {lam:.4g} turns the tip "
                         "past π (aiding) or past vertical (resisting); outside the model's range")
    u = _GL_X
    ku = k * u
    if abs(k) < 1e-4:  # series of φ, φ'(0) = sin k/k without cancellation
        phi = u - 0.5 * u * u + k * k * (u**4 / 24.0 - u / 6.0)
        phi1 = 0.5 - k * k / 8.0
        slope0 = 1.0 - k * k / 6.0
    else:
        sk = math.sin(k)
        phi = u * (sk / k) + (np.cos(ku) - 1.0) / (k * k)
        phi1 = sk / k + (math.cos(k) - 1.0) / (k * k)
        slope0 = sk / k
    th = ku + lam * phi
    a = float(np.dot(_GL_W, np.sin(th)))
    b = float(np.dot(_GL_W, np.cos(th)))
    k0 = k + lam * slope0
    if k >= 0.0:
        return TipSolution(k + lam * phi1, a, b, None, k0, "monotone")
    if k0 <= 0.0:
        return TipSolution(k + lam * phi1, a, b, None, k0, "reversed")
    # resisting with κ0 > 0: only reached for |k| < λ ≤ 1e-12, where linear theory is exact to
    # rounding: θ_u = k + λ(1 − u) vanishes at u* = 1 + k/λ
    us = 1.0 + k / lam
    return TipSolution(k + lam * phi1, a, b, k * us + lam * (us - 0.5 * us * us), k0, "turning")


@checked
def tip_load_solution(load_factor, moment_factor=0.0, *, sense: str = "resisting") -> TipSolution:
    """Large-deflection cantilever under a tip load P along the sag and a constant moment M
    (the paper's static model, 000 eq 8–20 corrected), non-dimensional.

    ``load_factor`` λ = P L²/EI ≥ 0, ``moment_factor`` m = M L/EI ≥ 0, ``sense`` = the sense
    of M: ``"resisting"`` (docs/errata.md#000-eq-8, the SAM) or ``"aiding"`` (the printed eq 8).

    Derivation (u = s/L, θ(u) the tangent angle from the base axis, sag positive; the tip
    load's lever arm about a point of the beam is (b − y), whatever the shape):

        θ_u = λ (b − y)/L ∓ m                                   (eq 8/10; −: resisting)
        θ_uu = −λ cos θ                                          (eq 11–12, docs/errata.md#000-eq-12)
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
    1/√2; eq 20 has "+" for "×"; eq 12 lacks the minus sign — docs/errata.md#000-eq-18, confirmed by the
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
            raise ValueError(f"cantilever: pure moment ML/EI = {m:.4g} turns the tip past π; "
                             "outside the model")
        a = math.sin(0.5 * k) ** 2 / (0.5 * k) if k != 0.0 else 0.0  # (1 − cos k)/k
        b = math.sin(k) / k if k != 0.0 else 1.0
        return TipSolution(k, a, b, None, k, "circle")
    if lam <= SMALL_LOAD_FACTOR and (m == 0.0 or sense == "aiding" or lam < 1e-3 * m or lam <= 1e-12):
        return _small_load(lam, m if sense == "aiding" else -m)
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
                    raise ValueError(f"cantilever: PL²/EI = {lam:.4g}, ML/EI = {m:.4g} (aiding) is beyond"
                                     " the model's numerical range")
                return TipSolution(th0, js / j0, jc / j0, None, k0, "monotone")

        # c > 1: no turning point; the unknown is θ0 (may pass 90°), the length diverging slowly
        # as c → 1⁺ with the path through the vertical
        def integrals(th0):
            return _gl_over(sigma - 2.0 * math.sin(0.25 * math.pi - 0.5 * th0) ** 2, th0)  # δ = c − 1

        def rvec_aiding(xs):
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
        if not rvec_aiding([hi])[0][0] > 0:
            if hi == math.pi:
                raise ValueError(f"cantilever: aiding moment ML/EI = {m:.4g} with PL²/EI = {lam:.4g} turns"
                                 " the tip past π; outside the paper model's range (use models.elastica)")
            raise ValueError(f"cantilever: PL²/EI = {lam:.4g}, ML/EI = {m:.4g} (aiding) is beyond"
                             " the model's numerical range (the tip hangs past vertical)")
        guess = min(max(0.5 * lam + m, lo + 0.05 * (hi - lo)), lo + 0.5 * (hi - lo))  # linear: λ/2 + m
        th0, r, (j0, js, jc) = _solve_root(rvec_aiding, lo, hi, guess, _scale(guess, lo), kinks=(_HALF_PI,))
        if not abs(r) <= 1e-9:
            raise ValueError(f"cantilever: PL²/EI = {lam:.4g}, ML/EI = {m:.4g} is beyond the model's range")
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
                raise ValueError(f"cantilever: resisting moment ML/EI = {m:.4g} with PL²/EI = {lam:.4g} curls"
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
        raise ValueError(f"cantilever: PL²/EI = {lam:.4g}, ML/EI = {m:.4g} is beyond the paper model's"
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
        bounds: tuple[tuple[float, float], ...]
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
            raise ValueError("cantilever: the static model's integrals failed numerically (NaN)")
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
            out: list[float | None] = []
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
    raise ValueError("cantilever: the static model's root find did not converge")


