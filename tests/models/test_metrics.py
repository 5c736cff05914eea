"""Scoring metrics against closed-form geometry and synthetic loops with known answers."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models import metrics as M


def _line(L, angle, n):
    s = np.linspace(0.0, L, n)
    return np.column_stack([s * math.cos(angle), s * math.sin(angle)])


def test_identical_and_resampled_curves_have_zero_error():
    fine = _line(0.6, 0.3, 1000)
    coarse = _line(0.6, 0.3, 3)
    e = M.shape_errors(fine, coarse, 0.6)
    assert e["EE_d"] == pytest.approx(0.0, abs=1e-12) and e["AE_d"] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("alpha", [0.05, 0.3, 1.0])
def test_rotated_line_closed_form(alpha):
    # paired points at equal arc length s are 2 s sin(α/2) apart: tip 2L sin(α/2), mean L sin(α/2)
    L = 0.75
    e = M.shape_errors(_line(L, 0.0, 7), _line(L, alpha, 13), L, n=101)
    assert e["EE_d"] == pytest.approx(2 * L * math.sin(alpha / 2), rel=1e-12)
    assert e["AE_d"] == pytest.approx(L * math.sin(alpha / 2), rel=1e-12)
    assert e["EE_L"] == pytest.approx(e["EE_d"] / L)
    assert e["max_d"] == pytest.approx(e["EE_d"])


def test_normalisation_by_the_maximum_length():
    # docs/errata.md#000-tables-3-and-4: Table 3/4 "%" use 0.75 m for every length
    e = M.shape_errors(_line(0.35, 0.0, 5), _line(0.35, 0.2, 5), 0.35, norm_length_m=0.75)
    assert e["EE_L"] == pytest.approx(e["EE_d"] / 0.75) and e["AE_L"] == pytest.approx(e["AE_d"] / 0.75)
    assert e["norm_length_m"] == 0.75


def test_arc_vs_chord_pairing_is_by_arc_length():
    # a quarter circle of radius R vs the same circle sampled unevenly: still zero after resampling
    t = np.linspace(0, math.pi / 2, 400)
    arc = np.column_stack([1 - np.cos(t), np.sin(t)])
    t2 = (np.linspace(0, 1, 300) ** 2) * math.pi / 2
    arc2 = np.column_stack([1 - np.cos(t2), np.sin(t2)])
    e = M.shape_errors(arc, arc2, math.pi / 2)
    assert e["AE_d"] < 2e-5


@settings(max_examples=40, deadline=None)
@given(dx=st.floats(-0.1, 0.1), dy=st.floats(-0.1, 0.1), alpha=st.floats(0.0, 1.0))
def test_translation_gives_constant_offset_and_symmetry(dx, dy, alpha):
    a = _line(0.5, alpha, 11)
    b = a + np.array([dx, dy])
    e = M.shape_errors(a, b, 0.5)
    assert e["EE_d"] == pytest.approx(math.hypot(dx, dy), abs=1e-12)
    assert e["AE_d"] == pytest.approx(math.hypot(dx, dy), abs=1e-12)
    c = _line(0.5, alpha + 0.2, 5)
    e1, e2 = M.shape_errors(a, c, 0.5), M.shape_errors(c, a, 0.5)
    assert e1["AE_d"] == pytest.approx(e2["AE_d"]) and e1["EE_d"] == pytest.approx(e2["EE_d"])


def test_resample_drops_repeated_points():
    pts = np.array([[0, 0], [0, 0], [1, 0], [1, 0], [1, 1]], float)
    r = M.resample_by_arc_length(pts, 5)
    assert np.allclose(r, [[0, 0], [0.5, 0], [1, 0], [1, 0.5], [1, 1]])


def test_feature_point_rmse():
    p = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    q = p + np.array([[0.0, 3.0], [4.0, 0.0], [0.0, 0.0]])
    assert M.feature_point_rmse(p, q) == pytest.approx(math.sqrt((9 + 16) / 3))
    assert M.feature_point_rmse(p, p) == 0.0


def _loop(c=0.08, k=3.0, fmax=0.5, n=501):
    F = np.linspace(0.0, fmax, n)
    up = F / k
    down = F / k + c * F * (fmax - F)
    return F, up, down


def test_hysteresis_closed_form():
    F, up, down = _loop()
    h = M.hysteresis(F, up, F[::-1], down[::-1])  # unloading recorded from the top down
    assert h["max_gap"] == pytest.approx(0.08 * 0.25**2, rel=1e-6)
    assert h["load_at_max_gap"] == pytest.approx(0.25, abs=1e-3)
    assert h["loop_area"] == pytest.approx(0.08 * 0.5**3 / 6, rel=1e-5)  # ∫ c F (Fmax − F) dF
    assert h["signed_area"] == pytest.approx(h["loop_area"])
    assert h["load_range"] == (0.0, 0.5)


def test_hysteresis_crossing_branches_and_different_samplings():
    Fu = np.linspace(0, 1, 11)
    Fd = np.linspace(0, 1, 7)
    up = Fu.copy()
    down = Fd + 0.1 * np.sin(2 * math.pi * Fd)  # crosses the loading branch at 0.5
    h = M.hysteresis(Fu, up, Fd, down)
    assert h["signed_area"] == pytest.approx(0.0, abs=1e-12)
    # exact |area| of the piecewise-linear gap (independent: dense sampling of the interpolants)
    x = np.linspace(0, 1, 200001)
    g = np.interp(x, Fd, down) - np.interp(x, Fu, up)
    assert h["loop_area"] == pytest.approx(np.trapezoid(np.abs(g), x), rel=1e-6)


def test_hysteresis_no_loop():
    F = np.linspace(0, 0.5, 6)
    h = M.hysteresis(F, 2 * F, F, 2 * F)
    assert h["max_gap"] == 0.0 and h["loop_area"] == 0.0


def test_linear_stiffness_exact_line():
    F = np.linspace(0.0, 0.5, 11)
    k, b, r2 = M.linear_stiffness(F, F / 3.18 + 0.012)
    assert (k, b, r2) == pytest.approx((3.18, 0.012, 1.0))


def test_linear_stiffness_min_load_excludes_the_knee(rng):
    F = np.linspace(0.0, 0.5, 26)
    d = np.where(F < 0.1, F / 1.0, 0.1 + (F - 0.1) / 4.0)  # soft start, then 4 N/m
    assert M.linear_stiffness(F, d, min_load=0.1)[0] == pytest.approx(4.0)
    noisy = d + rng.normal(0, 1e-3, d.size)
    k, _, r2 = M.linear_stiffness(F, noisy, min_load=0.1)
    assert k == pytest.approx(4.0, rel=0.05) and 0.95 < r2 < 1.0


@settings(max_examples=40, deadline=None)
@given(k=st.floats(0.5, 50.0), scale=st.floats(0.1, 10.0))
def test_linear_stiffness_scaling(k, scale):
    F = np.linspace(0.0, 1.0, 9)
    k1, _, _ = M.linear_stiffness(F, F / k)
    k2, _, _ = M.linear_stiffness(F * scale, F / k)  # loads × s → stiffness × s
    assert k2 == pytest.approx(k1 * scale, rel=1e-9)


@pytest.mark.parametrize("call,match", [
    (lambda: M.shape_errors([[0, 0], [1, 0]], [[0, 0], [np.nan, 0]], 1.0), "measured must be finite"),
    (lambda: M.shape_errors([[0, 0]], [[0, 0], [1, 0]], 1.0), "at least 2"),
    (lambda: M.shape_errors([[0, 0], [1, 0]], [[0, 0, 0], [1, 0, 0]], 1.0), "dimension"),
    (lambda: M.shape_errors([[0, 0], [1, 0]], [[0, 0], [1, 0]], -1.0), "length_m"),
    (lambda: M.shape_errors([[0, 0], [0, 0]], [[0, 0], [1, 0]], 1.0), "zero length"),
    (lambda: M.shape_errors([0, 1, 2], [[0, 0], [1, 0]], 1.0), "array of points"),
    (lambda: M.feature_point_rmse([[0, 0]], [[0, 0], [1, 1]]), "differ in shape"),
    (lambda: M.feature_point_rmse([[0, np.nan]], [[0, 0]]), "finite"),
    (lambda: M.hysteresis([0, 1], [0, 1, 2], [0, 1], [0, 1]), "different lengths"),
    (lambda: M.hysteresis([0, 1], [0, np.nan], [0, 1], [0, 1]), "finite"),
    (lambda: M.hysteresis([0], [0], [0, 1], [0, 1]), "at least 2"),
    (lambda: M.hysteresis([0, 1], [0, 1], [2, 3], [0, 1]), "do not overlap"),
    (lambda: M.hysteresis([1, 1], [0, 1], [0, 1], [0, 1]), "distinct"),
    (lambda: M.linear_stiffness([0, 1], [0, 1]), "at least 3"),
    (lambda: M.linear_stiffness([0, 0.05, 0.2, 0.3], [0, 1, 2, 3], min_load=0.1), "at least 3"),
    (lambda: M.linear_stiffness([1, 1, 1], [0, 1, 2]), "distinct"),
    (lambda: M.linear_stiffness([0, 1, 2], [1, 1, 1]), "infinite stiffness"),
    (lambda: M.linear_stiffness([0, 1, 2], [0, 1, np.inf]), "finite"),
])
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()
