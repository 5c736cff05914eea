"""Fast scalar kernel of the notched static model (002 Algorithm 1, eq 19–32, 38–40).

Reference it must equal: `models.notched.reference.algorithm1` (the paper's Algorithm 1
literally, every joint updated together with `models.bcm.beam_end`); equivalence test:
tests/models/test_notched_kernels.py::test_scalar_kernel_equals_reference_algorithm1.

What makes it fast, none of which changes the fixed point: because the tension F_i across
notch i depends only on θ_1…θ_i, the fixed point is lower-triangular in the joint index and
each joint's 3-unknown fixed point (θ_i, X_i, Z_i) is solved in turn; the BCM's linear
dependence of the lateral deflection X on itself (through the cable direction) is solved
exactly; the dominant eigenvalue ρ of the remaining map is removed by a secant relaxation
ω = 1/(1 − ρ) on θ; each joint is warm-started by Lagrange extrapolation in its input
tension from the joints already solved (all joints are the same beam). The beam equations
are `models.bcm.coefficients` and `models.bcm.axial_end`, the tension ratio that of `models.notched.friction`
(docs/errata.md#002-eq-17), inlined as arithmetic.
"""

from __future__ import annotations

import math

from models.bcm import MAX_COMPRESSION
from models.bcm import _axial_end as _bcm_x  # the unchecked arithmetic (the kernel checks)
from models.bcm import _coefficients as _bcm
from models.notched._checks import ConvergenceError, _check_joint

__all__: list[str] = []  # internal: the arithmetic of models.notched.statics, which checks the input

#: smallest relative spread of the input tensions for polynomial warm starts
_SPREAD = 1e-4


def solve_joints(f_in, consts, mu, sgn, printed, tol_rad, max_iter, max_deflection, f0):
    """Solve every joint in turn for the non-dimensional drive tension f_in = F_0 l²/EI.

    consts = (rb, fs, t2_12, l, hg, n) of `models.notched.statics._constants`. Returns
    (θ, X, Z, F·l²/EI, evaluations, tip x, tip z, tip angle, cable length) — lists per joint,
    X and Z in units of l, then the planar chain (eq 38–39, Φ = 0) and the cable (eq 40).
    """
    rb, _fs, t2_12, l, hg, n = consts
    mus = sgn * mu
    cos, sin, sqrt, tan = math.cos, math.sin, math.sqrt, math.tan

    def kr(b):  # tension ratio of a turn b >= 0 (`tension_ratio`, arithmetic only)
        if printed:
            s = tan(b)
            kf = (sqrt(1.0 + s * s * (1.0 + mu * mu)) - mu * s) ** 2 / (1.0 + s * s)
            return kf if sgn > 0 else 1.0 / kf
        q = mus * tan(0.5 * b)
        return (1.0 - q) / (1.0 + q)

    om = 1.0
    fins: list[float] = []
    thetas: list[float] = []
    xs: list[float] = []
    zs: list[float] = []
    tens: list[float] = []
    total = 0
    for j in range(n):
        th, X, W = _guess_scalar(f_in, rb, fins, thetas, xs, zs)
        Z = 1.0 - W
        th_p = r_p = 0.0
        have_prev = False
        for it in range(1, max_iter + 1):  # noqa: B007 (used after the loop)
            c = cos(th)
            s = sin(th)
            ux0 = rb * (1.0 - c)
            uz = rb * s - Z
            ux = ux0 - X
            nn = sqrt(ux * ux + uz * uz)
            if printed:
                k = kr(abs(0.5 * th))
            else:
                q = mus * tan(0.25 * abs(th))
                k = (1.0 - q) / (1.0 + q)
            g = f_in * k / nn
            P = -g * uz  # axial compression (BCM f_x)
            c11, c12, c22 = _bcm(P)
            # lateral end deflection solved implicitly: X = y_BCM(f_y(X), m(X)) is linear in X
            a1 = c11 - c12 * rb * s
            yn = (a1 * g * ux0 + c12 * rb * c * P) / (1.0 + a1 * g)
            fy = g * (ux0 - yn)
            m = rb * (c * P - s * fy)  # (U_i − O_i′) × F_i (docs/errata.md#002-eq-27)
            tn = c12 * fy + c22 * m
            xn = _bcm_x(P, yn, tn, t2_12)
            r = tn - th
            if abs(r) <= tol_rad:
                break
            if not math.isfinite(r):
                raise ConvergenceError(
                    f"notched static model diverged at joint {j + 1} for drive force {f0:g} N"
                )
            if have_prev:
                dth = th - th_p
                if abs(dth) > 1e-13:
                    sl = (r - r_p) / dth
                    if sl < -0.2:
                        om = -1.0 / sl
            th_p, r_p, have_prev = th, r, True
            th += om * r
            X = yn
            Z = xn
        else:
            raise ConvergenceError(
                f"notched static model: joint {j + 1} not converged to {tol_rad:g} rad in {max_iter} "
                f"iterations for drive force {f0:g} N (last step {abs(r):.3g} rad)"
            )
        total += it
        if (max_deflection is not None and abs(yn) > max_deflection) or P > MAX_COMPRESSION or not k > 0.0:
            _check_joint(yn, P, k, max_deflection, j + 1, f0)
        if printed:
            kj = kr(abs(0.5 * tn))
        else:
            q = mus * tan(0.25 * abs(tn))
            kj = (1.0 - q) / (1.0 + q)
        fins.append(f_in)
        thetas.append(tn)
        xs.append(yn)
        zs.append(xn)
        fi = f_in * kj  # F_j = F_in·k(θ_j/2) at the converged θ_j (W_{j-1} turn)
        tens.append(fi)
        f_in = fi * kj  # the U_j turn into disk j
    # planar forward kinematics (eq 38–39 with Φ = 0) and cable length (eq 40): the chain of
    # `models.notched.kinematics.chain_frames` / `cable_length_m`, heading by angle addition
    phi = 0.0
    cph, sph = 1.0, 0.0
    px = 0.0
    pz = hg
    cable = (n + 1) * hg
    for j in range(n):
        bx, bz = xs[j] * l, zs[j] * l
        px += bz * sph + bx * cph
        pz += bz * cph - bx * sph
        c, s = cos(thetas[j]), sin(thetas[j])
        cable += l * sqrt((rb * (1.0 - c) - xs[j]) ** 2 + (rb * s - zs[j]) ** 2)
        phi += thetas[j]
        cph, sph = cph * c - sph * s, sph * c + cph * s
        px += hg * sph
        pz += hg * cph
    return thetas, xs, zs, tens, total, px, pz, phi, cable


def _guess_scalar(f, rb, fins, thetas, xs, zs):
    """Warm start of a joint: (θ, X, 1 − Z) extrapolated in the input tension f.

    All joints are the same beam, so each joint's solution is one smooth function
    of its input tension, 0 at f = 0: interpolate through the origin and the last
    (up to) three solved joints (Lagrange). Only a starting point — the iteration
    converges to the same tolerance from any nearby guess.
    """
    j = len(fins)
    if j == 0 or f == 0.0:
        th = rb * f
        return th, 0.5 * th, 0.0
    fc = fins[-1]
    if j >= 3:
        fa, fb = fins[-3], fins[-2]
        if min(abs(fa - fb), abs(fa - fc), abs(fb - fc)) > _SPREAD * fc:
            wa = (f / fa) * ((f - fb) / (fa - fb)) * ((f - fc) / (fa - fc))
            wb = (f / fb) * ((f - fa) / (fb - fa)) * ((f - fc) / (fb - fc))
            wc = (f / fc) * ((f - fa) / (fc - fa)) * ((f - fb) / (fc - fb))
            return (
                wa * thetas[-3] + wb * thetas[-2] + wc * thetas[-1],
                wa * xs[-3] + wb * xs[-2] + wc * xs[-1],
                wa * (1.0 - zs[-3]) + wb * (1.0 - zs[-2]) + wc * (1.0 - zs[-1]),
            )
    elif j == 2:
        fb = fins[-2]
        if abs(fb - fc) > _SPREAD * fc:
            wb = (f / fb) * ((f - fc) / (fb - fc))
            wc = (f / fc) * ((f - fb) / (fc - fb))
            return (
                wb * thetas[-2] + wc * thetas[-1],
                wb * xs[-2] + wc * xs[-1],
                wb * (1.0 - zs[-2]) + wc * (1.0 - zs[-1]),
            )
    w = f / fc
    return w * thetas[-1], w * xs[-1], w * w * (1.0 - zs[-1])


