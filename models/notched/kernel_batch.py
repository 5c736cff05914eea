"""Fast numpy kernel of the notched static model: many drive forces at once.

Reference it must equal: the scalar kernel `models.notched.kernel.solve_joints` (through
`models.notched.solve_static`) — same map, relaxation, stopping rule and range checks per
element; batches below TABLE_MIN reproduce it to rounding, iteration counts included;
larger ones warm-start from a one-joint table and agree to ~1e-11 rad. Equivalence tests:
tests/models/test_notched.py::test_batch_equals_scalar and
::test_large_batch_table_path_equals_scalar. The beam equations are
`models.bcm.coefficients` and `models.bcm.axial_end`.
"""

from __future__ import annotations

import numpy as np

from models.bcm import _axial_end as _bcm_x  # the unchecked arithmetic (the kernel checks)
from models.bcm import _coefficients as _bcm
from models.notched._checks import ConvergenceError, _check_batch
from models.notched.kernel import _SPREAD

__all__: list[str] = []  # internal: the arithmetic of models.notched.statics, which checks the input

#: elements per cache-sized chunk
CHUNK = 16384
#: batches at least this large warm-start every joint from a table of the one-joint solution
TABLE_MIN = 4096
_TABLE_NODES = 4097
#: every _COARSE-th table node is solved first, to warm-start the others ((_TABLE_NODES - 1) % _COARSE == 0)
_COARSE = 16


def _k_from_u(au, mu, sgn, printed):
    """Tension ratio of a turn β = |θ|/2 from au = |tan(θ/4)| = tan(β/2) (arrays)."""
    if printed:
        s = (2.0 * au) / (1.0 - au * au)  # tan β
        kf = (np.sqrt(1.0 + s * s * (1.0 + mu * mu)) - mu * s) ** 2 / (1.0 + s * s)
        return kf if sgn > 0 else 1.0 / kf
    q = au * (sgn * mu)
    return (1.0 - q) / (1.0 + q)


def _sincos_quarter(th):
    """(sin θ, cos θ, |tan(θ/4)|) from one tan (numpy's tan is SIMD-fast, sin/cos are not)."""
    u = np.tan(0.25 * th)
    u2 = u * u
    den = 1.0 + u2
    den *= den
    np.divide(1.0, den, out=den)
    s = (1.0 - u2) * u
    s *= 4.0 * den
    c = (u2 - 6.0) * u2
    c += 1.0
    c *= den
    np.abs(u, out=u)
    return s, c, u


def _joint_batch(fin, th, X, Z, om, kern, tol, max_iter, joint, f0):
    """Iterate one joint's fixed point for arrays of input tensions (the scalar loop, masked).

    Returns (θ, X, Z, k, P, evaluations, ω) per element. Elements leave the
    iteration as soon as their own |G(θ) − θ| ≤ tol.
    """
    rb, t2_12, mu, sgn, printed = kern
    M = fin.shape[0]
    th_o, x_o, z_o = np.empty(M), np.empty(M), np.empty(M)
    k_o, p_o, om_o = np.empty(M), np.empty(M), np.empty(M)
    its = np.empty(M, dtype=np.int64)
    idx: np.ndarray | None = None  # None: every element still active
    th_p: np.ndarray | None = None
    r_p: np.ndarray | None = None
    for it in range(1, max_iter + 1):
        s, c, au = _sincos_quarter(th)
        ux0 = 1.0 - c
        ux0 *= rb
        uz = rb * s
        uz -= Z
        ux = ux0 - X
        nn = ux * ux
        nn += uz * uz
        np.sqrt(nn, out=nn)
        k = _k_from_u(au, mu, sgn, printed)
        g = fin * k
        g /= nn
        P = g * uz
        np.negative(P, out=P)
        c11, a12, c22 = _bcm(P)
        a1 = c11 - (rb * s) * a12
        ga1 = g * a1
        cP = c * P
        yn = ga1 * ux0
        yn += (rb * a12) * cP
        ga1 += 1.0
        yn /= ga1
        fy = ux0 - yn
        fy *= g
        m = cP - s * fy
        m *= rb
        tn = a12 * fy
        tn += c22 * m
        xn = _bcm_x(P, yn, tn, t2_12)
        r = tn - th
        done = np.abs(r) <= tol
        if done.all():
            if idx is None:  # every element at once (the table path's usual case): no copies
                return tn, yn, xn, k, P, np.full(M, it, dtype=np.int64), om
            sel = idx
            th_o[sel], x_o[sel], z_o[sel] = tn, yn, xn
            k_o[sel], p_o[sel], om_o[sel] = k, P, om
            its[sel] = it
            return th_o, x_o, z_o, k_o, p_o, its, om_o
        if done.any():
            di = np.flatnonzero(done) if idx is None else idx[done]
            th_o[di], x_o[di], z_o[di] = tn[done], yn[done], xn[done]
            k_o[di], p_o[di], om_o[di] = k[done], P[done], om[done]
            its[di] = it
            keep = ~done
            idx = np.flatnonzero(keep) if idx is None else idx[keep]
            th, om, fin, r, yn, xn = th[keep], om[keep], fin[keep], r[keep], yn[keep], xn[keep]
            if th_p is not None and r_p is not None:
                th_p, r_p = th_p[keep], r_p[keep]
        if not np.all(np.isfinite(r)):
            bad = np.flatnonzero(~np.isfinite(r))[0]
            i = int(bad if idx is None else idx[bad])
            raise ConvergenceError(
                f"notched static model diverged at joint {joint} for drive force {f0[i]:g} N"
            )
        if th_p is not None and r_p is not None:
            dth = th - th_p
            sl = (r - r_p) / dth
            upd = (np.abs(dth) > 1e-13) & (sl < -0.2)
            om = np.where(upd, -1.0 / sl, om)
        th_p, r_p = th, r
        th = th + om * r
        X = yn
        Z = xn
    i = int(idx[0]) if idx is not None else 0
    raise ConvergenceError(
        f"notched static model: joint {joint} not converged to {tol:g} rad in {max_iter} "
        f"iterations for drive force {f0[i]:g} N"
    )


def joint_table(f_hi, kern, max_iter, fs):
    """One-joint solution (θ, X, 1 − Z) on a uniform grid of input tensions 0 … f_hi (warm starts).

    f_hi (non-dimensional) comes from solving the batch's largest drive force with the scalar
    kernel first (which also raises the proper error if that force is out of range).
    """
    from scipy.interpolate import CubicSpline  # only large batches pay for the import

    nodes = np.linspace(0.0, f_hi, _TABLE_NODES)
    its = max(max_iter, 200)
    # every _COARSE-th node from the proportional guess (~5 evaluations), the others from a
    # cubic spline through those (then ~1 evaluation each)
    coarse = nodes[::_COARSE]
    th0 = kern[0] * coarse
    one = np.ones_like(coarse)
    th, X, Z, *_ = _joint_batch(coarse, th0, 0.5 * th0, one, one, kern, 1e-14, its, 0, coarse / fs)
    g_th, g_x, g_z = CubicSpline(coarse, np.stack((th, X, Z), axis=1))(nodes).T
    th, X, Z, *_ = _joint_batch(nodes, g_th, g_x, g_z, np.ones_like(nodes), kern, 1e-14, its, 0, nodes / fs)
    W = 1.0 - Z
    inv_h = (_TABLE_NODES - 1) / f_hi
    return inv_h, (th, np.diff(th)), (X, np.diff(X)), (W, np.diff(W))


def _table_guess(f, table):
    inv_h, *cols = table
    u = f * inv_h
    i = u.astype(np.int64)
    np.minimum(i, _TABLE_NODES - 2, out=i)
    u -= i
    return [v.take(i) + u * d.take(i) for v, d in cols]


def solve_chunk(f0, fs, n, kern, opts, table, th_out, x_out, z_out, ten_out, its, tip, phi, cable):
    """One cache-sized chunk of `solve_static_batch`; arrays are (n, M) joint-major."""
    rb, t2_12, mu, sgn, printed = kern
    tol, max_iter, max_defl, l, hg = opts
    f_in = f0 * fs
    M = f_in.shape[0]
    om = np.ones(M)
    fin_hist = np.empty((n, M))
    sin_t, cos_t = np.empty((n, M)), np.empty((n, M))
    for j in range(n):
        if table is None:
            th, X, W = _guess_batch(f_in, rb, j, fin_hist, th_out, x_out, z_out)
        else:
            th, X, W = _table_guess(f_in, table)
        thj, xj, zj, kk, PP, it, om = _joint_batch(f_in, th, X, 1.0 - W, om, kern, tol, max_iter, j + 1, f0)
        th_out[j], x_out[j], z_out[j] = thj, xj, zj
        its += it
        _check_batch(xj, PP, kk, max_defl, j + 1, f0)
        sin_t[j], cos_t[j], au = _sincos_quarter(thj)  # one tan: k(θ_j/2) now, the chain below
        kj = _k_from_u(au, mu, sgn, printed)
        fin_hist[j] = f_in
        ten_out[j] = f_in * kj
        f_in = ten_out[j] * kj
    # forward kinematics (eq 38–39, Φ = 0) and cable length (eq 40), as in solve_static;
    # the joints' sin/cos from the solve above, the heading's cos/sin by angle addition
    s, c = sin_t, cos_t
    u = rb * (1.0 - c) - x_out
    v = rb * s - z_out
    seg = np.sqrt(u * u + v * v)
    cab = np.full(M, (n + 1) * hg)
    cph = np.ones(M)
    sph = np.zeros(M)
    px = np.zeros(M)
    pz = np.full(M, hg)
    for j in range(n):
        bx, bz = x_out[j] * l, z_out[j] * l
        px += bz * sph + bx * cph
        pz += bz * cph - bx * sph
        cab += l * seg[j]
        cph, sph = cph * c[j] - sph * s[j], sph * c[j] + cph * s[j]
        px += hg * sph
        pz += hg * cph
    tip[0] = px
    tip[2] = pz
    np.sum(th_out, axis=0, out=phi)
    cable[:] = cab


def _lagrange_weights(f, nodes):
    """Weights of the Lagrange polynomial through (0, 0) and `nodes`, evaluated at f."""
    ws = []
    for i, fi in enumerate(nodes):
        w = f / fi
        for jj, fj in enumerate(nodes):
            if jj != i:
                w = w * ((f - fj) / (fi - fj))  # same factor order as kernel._guess_scalar
        ws.append(w)
    return ws


def _guess_batch(f, rb, j, fins, th_o, x_o, z_o):
    """`_guess_scalar` for arrays (same formulas, element by element); arrays (n, M)."""
    if j == 0:
        th = rb * f
        return th, 0.5 * th, np.zeros_like(f)
    q = min(j, 3)
    pos = f != 0.0
    last = fins[j - 1]
    if q > 1:
        nodes = [fins[i] for i in range(j - q, j)]
        spread = None
        for a in range(q):
            for b in range(a + 1, q):
                d = np.abs(nodes[a] - nodes[b])
                spread = d if spread is None else np.minimum(spread, d)
        ok = pos & (spread > _SPREAD * last)
    else:
        ok = np.zeros(f.shape, dtype=bool)
    th = X = W = None
    if ok.any():
        if not ok.all():
            nodes = [np.where(ok, nd, 1.0 + i) for i, nd in enumerate(nodes)]
        ws = _lagrange_weights(f, nodes)
        rows = range(j - q, j)
        th = X = W = 0.0
        for w, i in zip(ws, rows):
            th = th + w * th_o[i] if i > j - q else w * th_o[i]
            X = X + w * x_o[i] if i > j - q else w * x_o[i]
            W = W + w * (1.0 - z_o[i]) if i > j - q else w * (1.0 - z_o[i])
        if ok.all():
            return th, X, W
    # proportional guess f/f_last (q = 1, degenerate spread, or f = 0)
    w1 = np.where(pos, f / np.where(pos, last, 1.0), 0.0)
    th1, X1, W1 = w1 * th_o[j - 1], w1 * x_o[j - 1], w1 * w1 * (1.0 - z_o[j - 1])
    if th is None:
        return th1, X1, W1
    return np.where(ok, th, th1), np.where(ok, X, X1), np.where(ok, W, W1)



