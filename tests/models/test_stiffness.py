"""Series stiffness of a lead-screw cylinder (004 eq 13, docs/errata.md#004-eq-13)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models.arm import load_arm_params
from models.stiffness import (
    N_PER_UM,
    CylinderParams,
    cylinder_stiffness_n_per_m,
    screw_free_length_m,
    screw_stiffness_n_per_m,
    series_stiffness,
)

SMALL = load_arm_params().small_cylinder
BIG = load_arm_params().big_cylinder


def test_series_textbook_values():
    assert series_stiffness(2.0, 2.0) == pytest.approx(1.0)
    assert series_stiffness(3.0) == 3.0
    assert series_stiffness(1.0, 2.0, 3.0) == pytest.approx(6.0 / 11.0)
    assert series_stiffness(5.0, math.inf) == 5.0  # a rigid element adds no compliance
    assert series_stiffness(math.inf, math.inf) == math.inf
    a = series_stiffness(np.array([1.0, 2.0]), 2.0)
    assert a == pytest.approx([2.0 / 3.0, 1.0])


def test_series_of_paper_values_without_screw():
    """004: small-arm K_R, K_N, K_B = 1416, 2210, 2650 N/µm (rigid screw → upper bound)."""
    k = series_stiffness(1416.0, 2210.0, 2650.0)
    assert k == pytest.approx(1.0 / (1 / 1416 + 1 / 2210 + 1 / 2650), rel=1e-14)
    assert k == pytest.approx(651.0, abs=0.1)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(1e-3, 1e9), min_size=1, max_size=6), st.floats(1e-3, 1e3))
def test_series_properties(ks, lam):
    k = series_stiffness(*ks)
    assert k <= min(ks) * (1 + 1e-12)  # softer than the softest element
    assert series_stiffness(*[lam * v for v in ks]) == pytest.approx(lam * k, rel=1e-9)  # scaling
    assert series_stiffness(*reversed(ks)) == pytest.approx(k, rel=1e-12)  # order-free
    assert series_stiffness(*ks, 1e3 * max(ks)) < k  # adding a spring always softens


@pytest.mark.parametrize("bad", [(), (0.0,), (-1.0, 2.0), (float("nan"),), (1.0, np.array([1.0, -2.0]))])
def test_series_bad_input(bad):
    with pytest.raises(ValueError):
        series_stiffness(*bad)


def test_screw_term_is_posture_dependent():
    ks_short = screw_stiffness_n_per_m(0.1, 2.06e11, 0.0392)
    assert ks_short == pytest.approx(2.06e11 * math.pi * 0.0392**2 / 4 / 0.1, rel=1e-14)
    assert screw_stiffness_n_per_m(0.2, 2.06e11, 0.0392) == pytest.approx(ks_short / 2, rel=1e-14)
    k_min = cylinder_stiffness_n_per_m(SMALL.min_length_m, SMALL)
    k_max = cylinder_stiffness_n_per_m(SMALL.max_length_m, SMALL)
    assert k_max < k_min  # extended: longer free screw, softer cylinder
    # SI conversion of the N/µm parameters and eq 13 term by term
    ks = screw_stiffness_n_per_m(screw_free_length_m(1.2, SMALL), SMALL.screw_modulus_pa,
                                 SMALL.screw_root_diameter_m)
    manual = 1.0 / (1 / 1416e6 + 1 / 2210e6 + 1 / ks + 1 / 2650e6)
    assert cylinder_stiffness_n_per_m(1.2, SMALL) == pytest.approx(manual, rel=1e-13)
    # bounded by the rigid-screw series value of the paper's three terms
    assert cylinder_stiffness_n_per_m(1.2, SMALL) < 651.1 * N_PER_UM
    big = cylinder_stiffness_n_per_m(np.linspace(BIG.min_length_m, BIG.max_length_m, 5), BIG)
    assert big.shape == (5,) and np.all(np.diff(big) < 0)


def test_cylinder_bad_input():
    with pytest.raises(ValueError, match="outside its stroke"):
        cylinder_stiffness_n_per_m(SMALL.max_length_m + 0.01, SMALL)
    with pytest.raises(ValueError, match="length_m must be finite"):
        cylinder_stiffness_n_per_m(float("nan"), SMALL)
    with pytest.raises(ValueError, match="free length"):
        screw_stiffness_n_per_m(0.0, 2e11, 0.04)
    with pytest.raises(ValueError, match="max_length_m"):
        dataclasses.replace(SMALL, max_length_m=0.5)
    assert isinstance(SMALL, CylinderParams)
