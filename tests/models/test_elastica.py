"""models.elastica against independent references: linear theory, the pure-moment circle,
the Bisshopp–Drucker table, scipy's solve_bvp, and symmetry/scaling/monotonicity properties."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_bvp

from models.elastica import MAX_LOAD, solve_cantilever, solve_cantilever_batch

L, EI = 0.6, 0.3


# ---------------------------------------------------------------- small-deflection limits

def test_small_deflection_distributed_weight():
    w = 1e-4 * EI / L**3
    r = solve_cantilever(L, EI, weight_n_per_m=w)
    assert r.y_m[-1] == pytest.approx(-w * L**4 / (8 * EI), rel=1e-4)


def test_small_deflection_tip_force():
    p = 1e-4 * EI / L**2
    r = solve_cantilever(L, EI, tip_force_n=(0.0, -p))
    assert r.y_m[-1] == pytest.approx(-p * L**3 / (3 * EI), rel=1e-4)
    # linear theory shape: y(s) = −P s²(3L − s)/(6EI)
    s = r.s_m
    np.testing.assert_allclose(r.y_m, -p * s**2 * (3 * L - s) / (6 * EI), rtol=1e-3, atol=1e-12)


def test_small_deflection_tip_moment():
    m = 1e-4 * EI / L
    r = solve_cantilever(L, EI, tip_moment_nm=m)
    assert r.y_m[-1] == pytest.approx(m * L**2 / (2 * EI), rel=1e-4)


# ---------------------------------------------------------------- exact closed forms

@pytest.mark.parametrize("mbar", [0.5, 3.0, 2 * math.pi])
@pytest.mark.parametrize("base", [0.0, 0.7, -2.0])
def test_pure_moment_is_a_circle(mbar, base):
    m = mbar * EI / L
    r = solve_cantilever(L, EI, tip_moment_nm=m, base_angle_rad=base)
    k = m / EI
    th = base + k * r.s_m
    np.testing.assert_allclose(r.theta_rad, th, atol=1e-9)
    np.testing.assert_allclose(r.x_m, (np.sin(th) - math.sin(base)) / k, atol=1e-9)
    np.testing.assert_allclose(r.y_m, (math.cos(base) - np.cos(th)) / k, atol=1e-9)
    np.testing.assert_allclose(r.kappa_per_m, k, rtol=1e-9)


# Bisshopp & Drucker (1945), tip-loaded cantilever: vertical a/L and horizontal Δ/L tip deflections
BISSHOPP_DRUCKER = [  # PL²/EI, a/L, Δ/L
    (1.0, 0.302, 0.056), (2.0, 0.494, 0.161), (3.0, 0.603, 0.254),
    (4.0, 0.670, 0.329), (5.0, 0.714, 0.388), (10.0, 0.811, 0.555),
]


@pytest.mark.parametrize("alpha,a_over_l,dx_over_l", BISSHOPP_DRUCKER)
def test_bisshopp_drucker_table(alpha, a_over_l, dx_over_l):
    p = alpha * EI / L**2
    r = solve_cantilever(L, EI, tip_force_n=(0.0, -p))
    assert -r.y_m[-1] / L == pytest.approx(a_over_l, abs=6e-4)
    assert 1.0 - r.x_m[-1] / L == pytest.approx(dx_over_l, abs=6e-4)


def _bvp_reference(length, ei, w, f, m, base, g, s_out):
    """Independent solution: scipy solve_bvp on [θ, m, x, y] with the internal force integrated."""
    g = np.asarray(g, float) / np.hypot(*g)

    def fun(s, y):
        th, mo = y[0], y[1]
        nx = f[0] + w * g[0] * (length - s)
        ny = f[1] + w * g[1] * (length - s)
        return np.vstack([mo / ei, -(np.cos(th) * ny - np.sin(th) * nx), np.cos(th), np.sin(th)])

    def bc(ya, yb):
        return np.array([ya[0] - base, yb[1] - m, ya[2], ya[3]])

    s = np.linspace(0, length, 50)
    y0 = np.vstack([np.full_like(s, base), np.zeros_like(s), s * np.cos(base), s * np.sin(base)])
    sol = solve_bvp(fun, bc, s, y0, tol=1e-10, max_nodes=100000)
    assert sol.success
    return sol.sol(s_out)


@pytest.mark.parametrize("case", [
    dict(w=1.67, f=(0.0, -0.4), m=0.0, base=0.0, g=(0.0, -1.0)),
    dict(w=2.5, f=(0.3, 0.2), m=-0.1, base=0.6, g=(0.3, -1.0)),
    dict(w=0.8, f=(-0.5, -0.5), m=0.2, base=-1.2, g=(0.0, -1.0)),
    dict(w=0.0, f=(0.0, 0.0), m=0.0, base=1.0, g=(0.0, -1.0)),
])
def test_matches_solve_bvp(case):
    r = solve_cantilever(L, EI, weight_n_per_m=case["w"], tip_force_n=case["f"], tip_moment_nm=case["m"],
                         base_angle_rad=case["base"], gravity_dir=case["g"], n_points=61)
    ref = _bvp_reference(L, EI, case["w"], case["f"], case["m"], case["base"], case["g"], r.s_m)
    np.testing.assert_allclose(r.theta_rad, ref[0], atol=1e-7)
    np.testing.assert_allclose(r.x_m, ref[2], atol=1e-7 * L)
    np.testing.assert_allclose(r.y_m, ref[3], atol=1e-7 * L)
    np.testing.assert_allclose(r.kappa_per_m * EI, ref[1], atol=1e-7)


def test_converges_at_the_integrators_noise_floor():
    # hypothesis found this one: Newton oscillated at a ±1.3e-10 residual (LSODA's resolution)
    w, p = 4.2578125, 5.76171875 + 1.888671875
    r = solve_cantilever(1.0, 1.0, weight_n_per_m=w, tip_force_n=(0.0, -p), n_points=41)
    ref = _bvp_reference(1.0, 1.0, w, (0.0, -p), 0.0, 0.0, (0.0, -1.0), r.s_m)
    np.testing.assert_allclose(r.theta_rad, ref[0], atol=1e-7)
    np.testing.assert_allclose(r.y_m, ref[3], atol=1e-7)


def test_large_hanging_loads_all_converge():
    for w in np.linspace(0.0, 5.0, 6):
        for p in np.linspace(0.0, 10.0, 9):
            r = solve_cantilever(1.0, 1.0, weight_n_per_m=float(w), tip_force_n=(0.0, -float(p)))
            assert -1.0 < r.y_m[-1] <= 0.0 and r.theta_rad[-1] > -math.pi / 2 - 1e-9


def test_equally_spaced_and_inextensible():
    r = solve_cantilever(L, EI, weight_n_per_m=3.0, tip_force_n=(0.1, -0.3), n_points=41)
    np.testing.assert_allclose(np.diff(r.s_m), L / 40, rtol=1e-12)
    chords = np.hypot(np.diff(r.x_m), np.diff(r.y_m))
    assert np.all(chords <= L / 40 + 1e-12) and np.all(chords > 0.999 * L / 40)
    assert (r.x_m[0], r.y_m[0], r.theta_rad[0]) == (0.0, 0.0, 0.0)


# ---------------------------------------------------------------- batch

def test_batch_matches_single():
    rng = np.random.default_rng(7)
    n = 40
    lengths = rng.uniform(0.2, 0.75, n)
    ei = rng.uniform(0.19, 0.46, n)
    w = rng.uniform(0.0, 3.0, n)
    f = rng.uniform(-0.6, 0.6, (n, 2))
    m = rng.uniform(-0.1, 0.1, n)
    base = rng.uniform(-1.0, 1.0, n)
    b = solve_cantilever_batch(lengths, ei, weight_n_per_m=w, tip_force_n=f, tip_moment_nm=m,
                               base_angle_rad=base, n_points=51)
    assert b.x_m.shape == (n, 51) and len(b) == n
    for i in range(n):
        r = solve_cantilever(lengths[i], ei[i], weight_n_per_m=w[i], tip_force_n=f[i], tip_moment_nm=m[i],
                             base_angle_rad=base[i], n_points=51)
        np.testing.assert_allclose(b.x_m[i], r.x_m, atol=1e-8 * lengths[i])
        np.testing.assert_allclose(b.y_m[i], r.y_m, atol=1e-8 * lengths[i])
        np.testing.assert_allclose(b.theta_rad[i], r.theta_rad, atol=1e-7)
        np.testing.assert_allclose(b.s_m[i], r.s_m, rtol=1e-12)


def test_batch_large_loads_match_single():
    alphas = np.array([0.0, 1.0, 5.0, 10.0, 20.0, 40.0])
    b = solve_cantilever_batch(1.0, 1.0, tip_force_n=np.c_[np.zeros(6), -alphas])
    for i, a in enumerate(alphas):
        r = solve_cantilever(1.0, 1.0, tip_force_n=(0.0, -a))
        np.testing.assert_allclose(b.y_m[i], r.y_m, atol=1e-6)
        np.testing.assert_allclose(b.x_m[i], r.x_m, atol=1e-6)
    assert -b.y_m[3, -1] == pytest.approx(0.811, abs=6e-4)


def test_batch_broadcasts_scalars():
    b = solve_cantilever_batch(L, EI, weight_n_per_m=[0.0, 1.0, 2.0])
    assert b.x_m.shape == (3, 101)
    assert b.y_m[0, -1] == 0.0 and b.y_m[2, -1] < b.y_m[1, -1] < 0.0
    assert b[1].y_m[-1] == pytest.approx(solve_cantilever(L, EI, weight_n_per_m=1.0).y_m[-1], abs=1e-9)


# ---------------------------------------------------------------- properties

loads = st.floats(-3.0, 3.0)
tension = st.floats(-2.0, 3.0)  # axial compression below the Euler load π²/4


@settings(max_examples=25, deadline=None)
@given(w=st.floats(0.0, 4.0), fx=tension, fy=loads, m=st.floats(-1.0, 1.0), base=st.floats(-0.5, 0.5))
def test_mirror_symmetry(w, fx, fy, m, base):
    """Mirroring all loads about the x axis mirrors the shape (y → −y, θ → −θ)."""
    kw = dict(weight_n_per_m=w * EI / L**3, tip_force_n=(fx * EI / L**2, fy * EI / L**2),
              tip_moment_nm=m * EI / L)
    a = solve_cantilever(L, EI, base_angle_rad=base, gravity_dir=(0.2, -1.0), **kw)
    fx_, fy_ = kw["tip_force_n"]
    kw_m = dict(kw, tip_force_n=(fx_, -fy_), tip_moment_nm=-kw["tip_moment_nm"])
    b = solve_cantilever(L, EI, base_angle_rad=-base, gravity_dir=(0.2, 1.0), **kw_m)
    np.testing.assert_allclose(b.y_m, -a.y_m, atol=1e-9)
    np.testing.assert_allclose(b.x_m, a.x_m, atol=1e-9)
    np.testing.assert_allclose(b.theta_rad, -a.theta_rad, atol=1e-8)


@settings(max_examples=25, deadline=None)
@given(c=st.floats(0.2, 5.0), e=st.floats(0.1, 10.0), w=st.floats(0.0, 4.0), fy=loads, m=st.floats(-1, 1))
def test_scaling_with_length_and_stiffness(c, e, w, fy, m):
    """Same non-dimensional loads ⇒ the same shape scaled by the length."""
    def solve(length, ei):
        return solve_cantilever(length, ei, weight_n_per_m=w * ei / length**3,
                                tip_force_n=(0.0, fy * ei / length**2), tip_moment_nm=m * ei / length)
    a = solve(1.0, 1.0)
    b = solve(c, e)
    np.testing.assert_allclose(b.x_m, c * a.x_m, atol=1e-9 * c)
    np.testing.assert_allclose(b.y_m, c * a.y_m, atol=1e-9 * c)
    np.testing.assert_allclose(b.theta_rad, a.theta_rad, atol=1e-8)


@settings(max_examples=25, deadline=None)
@given(rot=st.floats(-math.pi, math.pi), w=st.floats(0.0, 3.0), fx=tension, fy=loads)
def test_rotation_covariance(rot, w, fx, fy):
    """Rotating the base, the gravity direction and the tip force together rotates the shape."""
    c, s = math.cos(rot), math.sin(rot)
    a = solve_cantilever(1.0, 1.0, weight_n_per_m=w, tip_force_n=(fx, fy))
    b = solve_cantilever(1.0, 1.0, weight_n_per_m=w, tip_force_n=(c * fx - s * fy, s * fx + c * fy),
                         base_angle_rad=rot, gravity_dir=(s, -c))
    np.testing.assert_allclose(b.x_m, c * a.x_m - s * a.y_m, atol=1e-9)
    np.testing.assert_allclose(b.y_m, s * a.x_m + c * a.y_m, atol=1e-9)


@settings(max_examples=15, deadline=None)
@given(w=st.floats(0.0, 5.0), p1=st.floats(0.0, 8.0), dp=st.floats(0.01, 2.0))
def test_deflection_monotonic_in_load(w, p1, dp):
    a = solve_cantilever(1.0, 1.0, weight_n_per_m=w, tip_force_n=(0.0, -p1))
    b = solve_cantilever(1.0, 1.0, weight_n_per_m=w, tip_force_n=(0.0, -(p1 + dp)))
    assert b.y_m[-1] < a.y_m[-1]
    assert b.theta_rad[-1] < a.theta_rad[-1]


# ---------------------------------------------------------------- bad input

@pytest.mark.parametrize("kwargs,match", [
    (dict(length_m=-0.1), "length_m"),
    (dict(length_m=0.0), "length_m"),
    (dict(ei_nm2=0.0), "ei_nm2"),
    (dict(ei_nm2=-1.0), "ei_nm2"),
    (dict(length_m=float("nan")), "length_m"),
    (dict(weight_n_per_m=float("nan")), "weight_n_per_m"),
    (dict(tip_force_n=(0.0, float("inf"))), "tip_force_n"),
    (dict(tip_force_n=(1.0, 2.0, 3.0)), "tip_force_n"),
    (dict(gravity_dir=(0.0, 0.0)), "gravity_dir"),
    (dict(n_points=1), "n_points"),
    (dict(tip_force_n=(0.0, -(MAX_LOAD + 1) * EI / L**2)), "beyond the solver's range"),
])
def test_bad_input_raises(kwargs, match):
    args = dict(length_m=L, ei_nm2=EI)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        solve_cantilever(args.pop("length_m"), args.pop("ei_nm2"), **args)


def test_buckled_column_raises():
    """A vertical column under its own weight buckles at wL³/EI ≈ 7.84: no silent straight answer."""
    ok = solve_cantilever(1.0, 1.0, weight_n_per_m=7.0, base_angle_rad=math.pi / 2)
    assert ok.y_m[-1] == pytest.approx(1.0)
    with pytest.raises(ValueError, match="elastica"):
        solve_cantilever(1.0, 1.0, weight_n_per_m=9.0, base_angle_rad=math.pi / 2)


def test_batch_bad_input_names_the_beam():
    with pytest.raises(ValueError, match=r"beam 1"):
        solve_cantilever_batch([0.5, -0.5], EI)
    with pytest.raises(ValueError, match="finite"):
        solve_cantilever_batch(L, EI, weight_n_per_m=[1.0, float("nan")])
    with pytest.raises(ValueError, match="broadcast"):
        solve_cantilever_batch([0.3, 0.4], EI, weight_n_per_m=[1.0, 2.0, 3.0])
