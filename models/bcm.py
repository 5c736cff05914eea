"""Awtar's beam constraint model (BCM) of one flexure strip — 002 eq 3–10.

A straight, clamped beam of length l, bending stiffness EI and in-plane
thickness T carries at its free end an axial force P (compressive positive),
a transverse force F and a moment M. In the non-dimensional variables of
002 eq 5 (with the fix f_y = F l²/EI, docs/errata.md#002-eq-5)::

    f_x = P l²/EI,   f_y = F l²/EI,   m = M l/EI,   t = T/l

the end displacement (x along the undeformed axis, y transverse, θ the end
slope, lengths in units of l) is, to second order in the deflection
(002 eq 3–4, docs/errata.md#002-eq-4: (T/l)²/12)::

    [y, θ]ᵀ = (A − f_x B)⁻¹ [f_y, m]ᵀ
    x = 1 − f_x t²/12 + [y θ] (C − f_x D) [y θ]ᵀ

with A = [[12, −6], [−6, 4]], B = [[6/5, −1/10], [−1/10, 2/15]], C = −B/2,
D = [[1/700, −1/1400], [−1/1400, 11/6300]] (002 eq 6). The closed forms are
002 eq 7–9 (σ₁ = 240 − 104 f_x + 3 f_x², non-dimensional). Eq 10 (x̂(1) = g(…))
is the x line above. Derivation note: C − f_x D is ½ ∂K/∂p of Awtar's
stiffness K(p) = A + pB + p²(−D) with p = −f_x the tension — the kinematic
shortening ½∫w′² of the beam-column (envelope theorem); it checks against the
exact elastica in tests/models/test_bcm.py.

Range of validity (Awtar; 002 §3.1): transverse deflection |y| ≤ 0.1 and an
axial load well inside the first buckling load (f_x < π²/4 ≈ 2.47 for the
clamped–free beam; the BCM's own det(A − f_x B) vanishes at f_x ≈ 2.486).
`beam_end` raises ValueError outside |y| ≤ `max_deflection` (default 0.1),
−`MAX_TENSION` ≤ f_x ≤ `MAX_COMPRESSION`, and for non-finite input.
"""

from __future__ import annotations

import math

import numpy as np

from models.inputs import checked

__all__ = ["MAX_COMPRESSION", "MAX_DEFLECTION", "MAX_TENSION", "axial_end", "beam_end", "coefficients",
           "stiffness_matrix"]

#: largest compressive axial load f_x = P l²/EI accepted (≈ 0.8 of the buckling load)
MAX_COMPRESSION = 2.0
#: largest tensile axial load −f_x accepted (Awtar's BCM range)
MAX_TENSION = 10.0
#: largest transverse end deflection |y|/l accepted (002 §3.1: "within 10 %")
MAX_DEFLECTION = 0.1

A = np.array([[12.0, -6.0], [-6.0, 4.0]])
B = np.array([[1.2, -0.1], [-0.1, 2.0 / 15.0]])
C = np.array([[-0.6, 1.0 / 20.0], [1.0 / 20.0, -1.0 / 15.0]])
D = np.array([[1.0 / 700.0, -1.0 / 1400.0], [-1.0 / 1400.0, 11.0 / 6300.0]])


@checked
def stiffness_matrix(fx: float) -> np.ndarray:
    """The BCM's load-dependent stiffness A − f_x B (002 eq 3; f_x compressive +)."""
    f = float(fx)
    if not math.isfinite(f):
        raise ValueError(f"bcm.stiffness_matrix: fx must be finite, got {fx!r}")
    return A - f * B


def _coefficients(fx):
    """`coefficients` without the input checks: plain arithmetic, for floats and numpy arrays
    alike (the kernels `models.notched.kernel`/`kernel_batch` and `beam_end` check their range)."""
    det = 12.0 - 5.2 * fx + 0.15 * fx * fx
    return (4.0 - fx * (2.0 / 15.0)) / det, (6.0 - 0.1 * fx) / det, (12.0 - 1.2 * fx) / det


@checked
def coefficients(fx):
    """The BCM's compliance at axial load f_x: (c11, c12, c22) of (A − f_x B)⁻¹ (002 eq 7–9).

    y = c11·f_y + c12·m,  θ = c12·f_y + c22·m, with c = [[4 − 2f_x/15, 6 − f_x/10],
    [·, 12 − 6f_x/5]] / det and det = 12 − 5.2 f_x + 0.15 f_x² = σ₁/20 (002 eq 9). With
    `axial_end`, THE beam equations: `beam_end`, `models.notched.kernel` and
    `models.notched.kernel_batch` all compute these two (`_coefficients`, `_axial_end`).
    Non-finite f_x, or an f_x where det = 0 (the BCM's buckling), is a ValueError.
    """
    return _coefficients(fx)


def _axial_end(fx, y, th, t2_12):
    """`axial_end` without the input checks (plain arithmetic, floats and arrays)."""
    return (
        1.0
        - fx * t2_12
        - 0.6 * y * y
        + 0.1 * y * th
        - th * th / 15.0
        - fx * (y * y / 700.0 - y * th / 700.0 + th * th * (11.0 / 6300.0))
    )


@checked
def axial_end(fx, y, th, t2_12):
    """The BCM's axial end position x (units of l) for end deflection y, slope θ (002 eq 4, 10).

    x = 1 − f_x·t²/12 + [y θ](C − f_x D)[y θ]ᵀ, C − f_x D written out; t2_12 = (T/l)²/12.
    Non-finite input is a ValueError.
    """
    return _axial_end(fx, y, th, t2_12)


def check_max_deflection(value, where: str) -> float | None:
    """None (no range check) or a finite positive bound on |y|/l — NaN must not disable the check."""
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        v = math.nan
    if isinstance(value, (bool, str)) or not (math.isfinite(v) and v > 0):
        raise ValueError(f"{where}: max_deflection must be None (no check) or a finite bound > 0 on |y|/l, "
                         f"got {value!r}")
    return v


@checked
def beam_end(fx, fy, m, t=0.0, *, max_deflection: float | None = MAX_DEFLECTION):
    """Non-dimensional beam end (x, y, θ) of the BCM — 002 eq 3–9 (docs/errata.md#002-eq-4, #002-eq-5).

    fx: axial force P l²/EI, compressive positive; fy: transverse force F l²/EI;
    m: end moment M l/EI (same sense as θ); t: in-plane thickness T/l.
    Arguments broadcast (numpy); scalars in → floats out.
    Raises ValueError for non-finite input, t < 0, an axial load outside
    [−MAX_TENSION, MAX_COMPRESSION], or |y| > max_deflection (None: no check).
    """
    max_deflection = check_max_deflection(max_deflection, "bcm.beam_end")
    fx_a, fy_a, m_a, t_a = (np.asarray(v, dtype=float) for v in (fx, fy, m, t))
    scalar = all(v.ndim == 0 for v in (fx_a, fy_a, m_a, t_a))
    for name, v in (("fx", fx_a), ("fy", fy_a), ("m", m_a), ("t", t_a)):
        if not np.all(np.isfinite(v)):
            raise ValueError(f"bcm.beam_end: {name} must be finite, got {v!r}")
    if np.any(t_a < 0):
        raise ValueError(f"bcm.beam_end: t = T/l must be >= 0, got {t_a!r}")
    if np.any(fx_a > MAX_COMPRESSION) or np.any(fx_a < -MAX_TENSION):
        bad = fx_a[(fx_a > MAX_COMPRESSION) | (fx_a < -MAX_TENSION)].ravel()[0]
        raise ValueError(
            f"bcm.beam_end: axial load fx = {bad:g} outside the BCM's range "
            f"[-{MAX_TENSION:g}, {MAX_COMPRESSION:g}] (compressive +; buckling at ≈2.47)"
        )
    c11, c12, c22 = _coefficients(fx_a)
    y = c11 * fy_a + c12 * m_a  # 002 eq 7
    th = c12 * fy_a + c22 * m_a  # 002 eq 8
    if max_deflection is not None and np.any(np.abs(y) > max_deflection):
        worst = float(np.max(np.abs(y)))
        raise ValueError(
            f"bcm.beam_end: transverse deflection |y|/l = {worst:.4g} exceeds the BCM's range "
            f"{max_deflection:g} (reduce the load or pass max_deflection=None)"
        )
    x = _axial_end(fx_a, y, th, t_a * t_a / 12.0)  # 002 eq 4
    if scalar:
        return float(x), float(y), float(th)
    return x, y, th
