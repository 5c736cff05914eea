"""The GCCR bent by its rods (000 eq 1–2 + eq 8–20 with a constant moment) against independent
solutions: the constant-curvature arc without weight (000 eq 1), the unbent paper model, the
elastica, and the inverse's round trip."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from models.gccr import load_gccr_params, paper_shape
from models.gccr_bending import bent_tip, inverse_tip, rod_positions_mm, tip_jacobian
from models.kinematics import arc_tip, bending_from_rod_changes


@pytest.mark.parametrize("model", ["paper", "exact"])
@pytest.mark.parametrize("theta", [-0.8, 0.3, 1.1])
def test_weightless_bend_is_the_constant_curvature_arc(model, theta):
    p = dataclasses.replace(load_gccr_params(), xi_kg_per_m=0.0)
    t = bent_tip(0.5, theta, p, model=model)
    lateral, _, axial = arc_tip(0.5, abs(theta))
    assert t.x_m == pytest.approx(axial, abs=1e-7)
    assert t.y_m == pytest.approx(np.sign(theta) * lateral, abs=1e-7)
    assert t.tip_angle_rad == pytest.approx(theta, abs=1e-6)


def test_unbent_paper_model_is_paper_shape():
    p = load_gccr_params()
    for L in (0.3, 0.6):
        ref = paper_shape(L, p, tip_load_n=0.05, sam=False)
        t = bent_tip(L, 0.0, p, tip_load_n=0.05)
        assert (t.x_m, t.y_m) == pytest.approx((ref.b_m, -ref.a_m), abs=1e-12)


def test_paper_model_over_predicts_the_sag_of_the_elastica():
    """000's lumped half-weight sags more than the distributed weight (docs/errata.md#000-tip-load),
    with or without a bend; the two agree on the bend itself."""
    p = load_gccr_params()
    for th in (0.0, 0.4):
        a, b = bent_tip(0.6, th, p), bent_tip(0.6, th, p, model="exact")
        assert a.y_m < b.y_m and abs(a.y_m - b.y_m) < 0.03


@pytest.mark.parametrize("model", ["paper", "exact"])
def test_inverse_round_trip(model):
    p = load_gccr_params()
    for target in ((0.38, 0.03), (0.45, -0.02), (0.52, 0.06)):
        L, th, res = inverse_tip(target, p, model=model, end_mass_kg=0.007)
        t = bent_tip(L, th, p, model=model, end_mass_kg=0.007)
        assert res < 1e-9 and (t.x_m, t.y_m) == pytest.approx(target, abs=1e-9)
        j = tip_jacobian(L, th, p, model=model, end_mass_kg=0.007)
        assert abs(np.linalg.det(j)) > 1e-3  # (L, θ) → tip is locally invertible


def test_rod_positions_are_000_eq_2():
    p = load_gccr_params()
    pos = rod_positions_mm(0.45, 0.3, p)
    dl = (pos - pos.mean()) / 1000.0
    theta, phi = bending_from_rod_changes(dl, p.rod_radius_m)
    assert pos.mean() == pytest.approx(250.0) and theta == pytest.approx(0.3) and phi == pytest.approx(0.0)
