"""The notched fast kernels against the references they name (issue: one reference per concept)."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

from models import bcm
from models import notched as nm
from models.notched.reference import algorithm1


@pytest.mark.parametrize("fx", [-9.5, -1.0, 0.0, 0.7, 1.9])
def test_bcm_coefficients_are_the_beam_equations(fx):
    """`bcm.coefficients` = (A − f_x B)⁻¹, `bcm.axial_end` = 1 − f_x t²/12 + q(C − f_x D)q (002 eq 3–4)."""
    c11, c12, c22 = bcm.coefficients(fx)
    inv = np.linalg.inv(bcm.stiffness_matrix(fx))
    assert np.allclose([[c11, c12], [c12, c22]], inv, rtol=1e-14, atol=0)
    q = np.array([0.07, -0.04])
    x = 1.0 - fx * 0.003 + q @ (bcm.C - fx * bcm.D) @ q
    assert bcm.axial_end(fx, q[0], q[1], 0.003) == pytest.approx(x, rel=1e-15)
    arr = bcm.coefficients(np.array([fx, fx]))
    assert all(np.all(a == v) for a, v in zip(arr, (c11, c12, c22), strict=True))


@pytest.mark.parametrize(
    "force,kw",
    [(2.0, {}), (7.0, {}), (9.0, {"direction": "reverse"}), (6.0, {"mu": 0.0}),
     (5.0, {"mu": 0.3, "friction_model": "printed"}), (8.0, {"mu": 0.25, "direction": "reverse",
                                                             "friction_model": "printed"})],
)
def test_scalar_kernel_equals_reference_algorithm1(force, kw):
    th_ref, tips_ref = algorithm1(force, **kw)
    r = nm.solve_static(force, tol_rad=1e-12, **kw)
    assert np.max(np.abs(r.joint_angles_rad - th_ref)) < 1e-10
    assert np.max(np.abs(r.beam_tips_m - tips_ref)) < 1e-12
    # the kernel's inlined planar chain and cable equal the kinematics module's
    assert np.max(np.abs(r.tip_m - nm.forward_kinematics(th_ref, tips_ref)[:3, 3])) < 1e-11
    assert r.cable_length_m == pytest.approx(nm.cable_length_m(th_ref, tips_ref), abs=1e-11)


def test_no_second_copy_of_the_beam_equations():
    """The BCM's constants appear in models/bcm.py only; every notched module calls it."""
    pkg = pathlib.Path(nm.__file__).parent
    for path in pkg.glob("*.py"):
        text = path.read_text(encoding="utf-8")
        for literal in ("5.2", "700.0", "6300", "2.0 / 15.0"):
            assert literal not in text, f"{path.name} holds a copy of the BCM ({literal})"
    for name in ("kernel.py", "kernel_batch.py"):
        text = (pkg / name).read_text(encoding="utf-8")
        assert "from models.bcm import _coefficients" in text and "Reference it must equal" in text
