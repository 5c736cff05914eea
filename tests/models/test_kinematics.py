"""Constant-curvature kinematics (000 eq 1–2): checked against geometry computed independently
(offset curves of the arc measured as polylines, circle properties)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models import kinematics as K

angles = st.floats(0.0, math.pi / 2)
phis = st.floats(-math.pi, math.pi)


def _rod_polyline_length(L, theta0, phi, r, psi, n=4001):
    """Length of the rod at ψ as the offset curve of the bone arc, measured as a polyline."""
    s = np.linspace(0.0, L, n)
    k = theta0 / L
    bone = K.arc_points(L, theta0, phi, n)
    # principal normal (toward the centre of curvature) and binormal of the planar arc
    nrm = np.stack([np.cos(k * s) * math.cos(phi), np.cos(k * s) * math.sin(phi), -np.sin(k * s)], axis=1)
    binorm = np.array([-math.sin(phi), math.cos(phi), 0.0])
    rod = bone + r * math.cos(psi - phi) * nrm + r * math.sin(psi - phi) * binorm
    return float(np.linalg.norm(np.diff(rod, axis=0), axis=1).sum())


@pytest.mark.parametrize("theta0,phi", [(0.6, 0.0), (1.2, 0.7), (0.3, -2.5), (1.5, math.pi)])
def test_rod_lengths_are_offset_curves_of_the_arc(theta0, phi):
    L, r = 0.5, 0.05
    dl = K.rod_length_changes(theta0, phi, r)
    for i, psi in enumerate(K.ROD_ANGLES_RAD):
        assert L + dl[i] == pytest.approx(_rod_polyline_length(L, theta0, phi, r, psi), abs=2e-7)


def test_printed_convention_differs_and_round_trips():
    d_err = K.rod_length_changes(0.8, 0.5, 0.05)
    d_pr = K.rod_length_changes(0.8, 0.5, 0.05, convention="printed")
    assert not np.allclose(d_err, d_pr)
    th, ph = K.bending_from_rod_changes(d_pr, 0.05, convention="printed")
    assert th == pytest.approx(0.8) and ph == pytest.approx(0.5)


@settings(max_examples=60, deadline=None)
@given(theta0=st.floats(1e-3, math.pi / 2), phi=phis, r=st.floats(0.005, 0.2))
def test_inverse_forward_round_trip(theta0, phi, r):
    for conv in ("errata", "printed"):
        d = K.rod_length_changes(theta0, phi, r, convention=conv)
        assert abs(d.sum()) < 1e-12
        th, ph = K.bending_from_rod_changes(d, r, convention=conv)
        assert th == pytest.approx(theta0, rel=1e-9)
        assert math.remainder(ph - phi, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(theta0=angles, phi=phis)
def test_three_fold_symmetry_and_linear_scaling(theta0, phi):
    d = K.rod_length_changes(theta0, phi, 0.05)
    # turning the bending plane by 2π/3 cycles the rods (ψ_i + 2π/3 = ψ_{i+1})
    d_rot = K.rod_length_changes(theta0, phi + 2 * math.pi / 3, 0.05)
    assert np.allclose(d_rot, np.roll(d, 1), atol=1e-14)
    assert np.allclose(K.rod_length_changes(2 * theta0, phi, 0.1), 4 * d, atol=1e-14)


def test_bone_from_rod_lengths_separates_growth():
    lr = K.rod_lengths(0.6, 0.9, 1.1, 0.05)
    L, th, ph = K.bone_from_rod_lengths(lr, 0.05)
    assert (L, th, ph) == pytest.approx((0.6, 0.9, 1.1))
    with pytest.raises(ValueError, match="sum to zero"):
        K.bending_from_rod_changes(lr, 0.05)


def test_straight_segment():
    th, ph = K.bending_from_rod_changes([0.0, 0.0, 0.0], 0.05)
    assert th == 0.0 and ph == 0.0
    assert np.allclose(K.arc_tip(0.4, 0.0, 1.0), [0.0, 0.0, 0.4])
    # continuous at θ0 → 0: lateral ≈ Lθ/2
    assert K.arc_tip(0.4, 1e-9)[0] == pytest.approx(0.4 * 1e-9 / 2, rel=1e-6)


@settings(max_examples=40, deadline=None)
@given(L=st.floats(0.05, 1.0), theta0=st.floats(0.05, math.pi), phi=phis)
def test_arc_points_lie_on_the_circle_and_have_length_L(L, theta0, phi):
    pts = K.arc_points(L, theta0, phi, 2001)
    R = L / theta0
    centre = R * np.array([math.cos(phi), math.sin(phi), 0.0])
    assert np.allclose(np.linalg.norm(pts - centre, axis=1), R, rtol=1e-12, atol=1e-12)
    assert np.linalg.norm(np.diff(pts, axis=0), axis=1).sum() == pytest.approx(L, rel=1e-6)
    assert np.allclose(pts[-1], K.arc_tip(L, theta0, phi))
    # the tip tangent makes θ0 with the base axis (eq 1 bending angle)
    t = pts[-1] - pts[-2]
    assert math.acos(t[2] / np.linalg.norm(t)) == pytest.approx(theta0, abs=2e-3)


def test_broadcasting():
    tips = K.arc_tip(np.array([0.2, 0.4, 0.6]), np.array([0.1, 0.5, 1.0]), 0.3)
    assert tips.shape == (3, 3)
    d = K.rod_length_changes(np.zeros((4, 5)), 0.0, 0.05)
    assert d.shape == (4, 5, 3)
    assert K.arc_points([0.2, 0.3], [0.5, 0.6], 0.0, 7).shape == (2, 7, 3)


def test_workspace_sampling():
    ws = K.sample_workspace(2000, length_m=0.6, seed=3)
    chord = 2 * 0.6 * np.sin(ws["theta0_rad"] / 2) / np.where(ws["theta0_rad"] > 0, ws["theta0_rad"], 1)
    assert np.allclose(np.linalg.norm(ws["tip_m"], axis=1), np.where(ws["theta0_rad"] > 0, chord, 0.6))
    ws2 = K.sample_workspace(2000, length_m=0.6, seed=3)
    assert np.array_equal(ws["tip_m"], ws2["tip_m"])
    g = K.sample_workspace(5000, length_m=(0.4, 0.6), seed=1)  # the GCCR's thick shell (Fig 3c)
    r = np.linalg.norm(g["tip_m"], axis=1)
    assert r.max() <= 0.6 + 1e-12 and r.min() >= 0.4 * 2 * math.sin(math.pi / 4) / (math.pi / 2) - 1e-12
    assert np.all(g["tip_m"][:, 2] >= 0)  # θ0 ≤ π/2: never behind the base


@pytest.mark.parametrize("call,match", [
    (lambda: K.rod_length_changes(float("nan"), 0.0, 0.05), "finite"),
    (lambda: K.rod_length_changes(0.1, 0.0, -0.05), "r_m"),
    (lambda: K.rod_length_changes(0.1, 0.0, 0.05, convention="x"), "convention"),
    (lambda: K.bending_from_rod_changes([0.1, -0.1], 0.05), r"\(\.\.\., 3\)"),
    (lambda: K.arc_tip(-1.0, 0.1), "length_m"),
    (lambda: K.arc_points(1.0, 0.1, 0.0, 1), "n_points"),
    (lambda: K.sample_workspace(0), "positive integer"),
    (lambda: K.sample_workspace(10, theta0_rad=(1.0, 0.0)), "range"),
])
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()
