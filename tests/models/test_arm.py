"""004 arm: kinematics and Castigliano compliance vs independent direct-stiffness FEM."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models import arm
from models.params import PARAMS_DIR, ParamError
from models.stiffness import cylinder_stiffness_n_per_m

P = arm.load_arm_params()
_DEG = [(0, -30), (20, -10), (60, -60), (-25, -5), (40, -45)]
POSTURES = [(math.radians(b), math.radians(s)) for b, s in _DEG]


# --------------------------------------------------------------------------- parameters

_TOML = (PARAMS_DIR / "arm.toml").read_text()


@pytest.mark.parametrize("old, new, msg", [
    ("big_link_length_m = 1.0", "", "big_link_length_m: missing"),
    ("poisson_ratio = 0.32", "poisson_ratio = 0.32\npoison_ratio = 0.3",
     r"unknown key 'poison_ratio' \(did you mean 'poisson_ratio'\?\)"),
    ("youngs_modulus_pa = 2.1e11", "youngs_modulus_pa = nan", "youngs_modulus_pa: must be a finite number"),
    ("poisson_ratio = 0.32", "poisson_ratio = 0.7", r"poisson_ratio: must be in \[0, 0.5\], got 0.7"),
    ("beta1_min_deg = -30.0", "beta1_min_deg = 70.0", "beta1_min_deg .* must be < beta1_max_deg"),
    ("psi_max_deg = 0.0", "psi_max_deg = -70.0", "psi_min_deg .* must be < psi_max_deg"),
    ("max_length_m = 1.30", "max_length_m = 0.5", "max_length_m .* must exceed min_length_m"),
])
def test_parameter_file_errors_name_key_and_file(tmp_path, old, new, msg):
    assert old in _TOML
    f = tmp_path / "my-arm.toml"
    f.write_text(_TOML.replace(old, new, 1))
    with pytest.raises(ParamError, match=msg) as ei:
        arm.load_arm_params(str(f))
    assert "my-arm.toml" in str(ei.value)


def test_parameter_file_edits_are_seen(tmp_path):
    f = tmp_path / "arm.toml"
    f.write_text(_TOML.replace("wrist_offset_x_m = 0.28", "wrist_offset_x_m = 0.3", 1))
    assert arm.load_arm_params(str(f)).wrist_offset_x_m == 0.3
    f.write_text(_TOML.replace("wrist_offset_x_m = 0.28", "wrist_offset_x_m = 0.31", 1))
    assert arm.load_arm_params(str(f)).wrist_offset_x_m == 0.31
    assert arm.load_arm_params(tomllib.loads(_TOML)) == P


# --------------------------------------------------------------------------- kinematics


def test_reach_and_eq1():
    assert arm.wrist_position_m(0.0, 0.0) == pytest.approx((2.28, 0.0))  # the paper's 2280 mm reach
    for b1, ps in POSTURES:
        pz = arm.pose(b1, ps)
        assert pz.wrist_m == pytest.approx(arm.wrist_position_m(b1, ps), abs=1e-15)


def test_cylinder_lengths_eq2_errata_match_geometry_and_paper_strokes():
    for b1, ps in POSTURES:
        pz = arm.pose(b1, ps)
        n = pz.nodes_m
        assert pz.big_cylinder_m == pytest.approx(np.linalg.norm(n["D"] - n["E"]), rel=1e-14)
        assert pz.small_cylinder_m == pytest.approx(np.linalg.norm(n["A"] - n["C"]), rel=1e-14)
    # 004: big cylinder 626–1293 mm over β1 ∈ [−30°, 65°], small 1101–1425 mm over ψ ∈ [−65°, 0°]
    big = arm.cylinder_lengths_m(np.radians([-30.0, 65.0]), 0.0)[0]
    small = arm.cylinder_lengths_m(0.0, np.radians([0.0, -65.0]))[1]
    assert big == pytest.approx([1.293, 0.626], abs=0.012)
    assert small == pytest.approx([1.101, 1.425], abs=0.006)


def test_parallelograms_keep_links_parallel():
    for b1, ps in POSTURES:
        n = arm.pose(b1, ps).nodes_m
        assert n["C"] - n["E"] == pytest.approx(n["D"] - n["F"], abs=1e-15)  # EC ∥ FD, same length
        assert n["B"] - n["C"] == pytest.approx(n["A"] - n["D"], abs=1e-15)


def test_inverse_kinematics_round_trip():
    for b1, ps in POSTURES:
        x, z = arm.wrist_position_m(b1, ps)
        branch = "down" if ps <= b1 else "up"
        assert arm.inverse_kinematics(x, z, branch=branch) == pytest.approx((b1, ps), abs=1e-12)
    with pytest.raises(ValueError, match="out of reach"):
        arm.inverse_kinematics(3.0, 0.0)


def test_joint_rates_eq3_and_cylinder_speeds_vs_finite_differences():
    b1, ps = math.radians(20), math.radians(-30)
    vx, vz = 0.3, -0.2
    w11, w21 = arm.joint_rates(vx, vz, b1, ps)
    x, z = arm.wrist_position_m(b1, ps)
    h = 1e-6
    b1h, psh = arm.inverse_kinematics(x + vx * h, z + vz * h)
    assert w11 == pytest.approx((b1h - b1) / h, rel=1e-5)
    assert w21 == pytest.approx(((psh - b1h) - (ps - b1)) / h, rel=1e-5)  # β̇2
    v13, v23 = arm.cylinder_speeds_m_s(vx, vz, b1, ps)
    l0 = arm.cylinder_lengths_m(b1, ps)
    l1 = arm.cylinder_lengths_m(b1h, psh)
    assert v13 == pytest.approx((l1[0] - l0[0]) / h, rel=1e-5)
    assert v23 == pytest.approx((l1[1] - l0[1]) / h, rel=1e-5)


def test_bad_postures():
    with pytest.raises(ValueError, match="beta1"):
        arm.pose(math.radians(80), 0.0)
    with pytest.raises(ValueError, match="psi"):
        arm.compliance(0.0, math.radians(10))
    with pytest.raises(ValueError, match="finite"):
        arm.compliance(float("nan"), 0.0)
    nan = float("nan")
    for call in (lambda: arm.wrist_position_m(nan, 0.0), lambda: arm.cylinder_lengths_m(0.1, [0.0, nan]),
                 lambda: arm.joint_rates(nan, 0.0, 0.3, -0.3),
                 lambda: arm.cylinder_speeds_m_s(0.1, 0.0, nan, -0.3),
                 lambda: arm.wrist_position_m(0.1, float("inf"))):
        with pytest.raises(ValueError, match="must be finite"):
            call()


# --------------------------------------------------------------------------- compliance vs FEM


def _fem_truss_in_plane(b1, ps):
    """Direct stiffness method (bar elements), supports F and E: displacement of G per unit load."""
    pz = arm.pose(b1, ps)
    nodes = pz.nodes_m
    names = ["F", "E", "D", "C", "A", "B", "G"]
    idx = {n: i for i, n in enumerate(names)}
    E = P.youngs_modulus_pa
    k_cyl = {
        "big_cyl": cylinder_stiffness_n_per_m(pz.big_cylinder_m, P.big_cylinder),
        "small_cyl": cylinder_stiffness_n_per_m(pz.small_cylinder_m, P.small_cylinder),
    }
    area = {
        "big": P.big_link_width_m * P.big_link_thickness_m,
        "small": P.small_link_width_m * P.small_link_thickness_m,
    }
    K = np.zeros((14, 14))
    for i, j, kind in arm.MEMBERS:
        d = nodes[j] - nodes[i]
        L = np.linalg.norm(d)
        u = d / L
        if kind in area:
            k = E * area[kind] / L
        elif kind in k_cyl:
            k = k_cyl[kind]
        else:
            k = 1e7 * E * area["big"]  # "rigid": 10⁷ times a typical link
        kb = k * np.outer(u, u)
        dofs = [2 * idx[i], 2 * idx[i] + 1, 2 * idx[j], 2 * idx[j] + 1]
        K[np.ix_(dofs, dofs)] += np.block([[kb, -kb], [-kb, kb]])
    free = list(range(4, 14))  # F and E pinned
    g = [2 * idx["G"] - 4, 2 * idx["G"] - 3]
    Kf = K[np.ix_(free, free)]
    C = np.zeros((2, 2))
    for a in range(2):
        f = np.zeros(10)
        f[g[a]] = 1.0
        d = np.linalg.solve(Kf, f)
        C[:, a] = d[g]
    return C


RIGID_GRILLAGE = 1e7


def _fem_grillage_out_of_plane(b1, ps):
    """Out-of-plane grillage FEM (w, θx, θz per node) of the chain F → D → A → G, clamped at F."""
    nodes = arm.pose(b1, ps).nodes_m
    E = P.youngs_modulus_pa
    Gm = E / (2 * (1 + P.poisson_ratio))
    chain = ["F", "D", "A", "G"]
    K = np.zeros((12, 12))
    for e, (i, j) in enumerate(zip(chain[:-1], chain[1:])):
        d = nodes[j] - nodes[i]
        L = np.linalg.norm(d)
        tx, tz = d / L
        if e < 2:
            w, t, s = (
                (P.big_link_width_m, P.big_link_thickness_m, P.big_short_link_m)
                if e == 0
                else (P.small_link_width_m, P.small_link_thickness_m, P.small_short_link_m)
            )
            il = t * w**3 / 12
            a, b = max(w, t), min(w, t)
            jl = a * b**3 * (1 / 3 - 0.21 * (b / a) * (1 - b**4 / (12 * a**4)))
            EI = 2 * E * il
            GJ = 6 * E * il * s * s / L**2 + 2 * Gm * jl
        else:  # rigid wrist
            EI = GJ = RIGID_GRILLAGE * E * 1e-4
        kb = EI / L**3 * np.array(
            [[12, 6 * L, -12, 6 * L], [6 * L, 4 * L * L, -6 * L, 2 * L * L],
             [-12, -6 * L, 12, -6 * L], [6 * L, 2 * L * L, -6 * L, 4 * L * L]]
        )
        kt = GJ / L * np.array([[1.0, -1.0], [-1.0, 1.0]])
        # local (w, φ about t, ψ about n) from global (w, θx, θz); n = t × ŷ = (−tz, 0, tx)
        T1 = np.array([[1.0, 0.0, 0.0], [0.0, tx, tz], [0.0, -tz, tx]])
        T = np.zeros((6, 6))
        T[:3, :3] = T1
        T[3:, 3:] = T1
        kl = np.zeros((6, 6))
        bend = [0, 2, 3, 5]  # w1, ψ1, w2, ψ2
        tors = [1, 4]
        kl[np.ix_(bend, bend)] += kb
        kl[np.ix_(tors, tors)] += kt
        dofs = list(range(3 * e, 3 * e + 6))
        K[np.ix_(dofs, dofs)] += T.T @ kl @ T
    free = list(range(3, 12))
    f = np.zeros(9)
    f[6] = 1.0  # unit y-force at G (node 3 → dof 9 → free index 6)
    d = np.linalg.solve(K[np.ix_(free, free)], f)
    return d[6]


@pytest.mark.parametrize("b1,ps", POSTURES)
def test_castigliano_equals_direct_stiffness_in_plane(b1, ps):
    c = arm.compliance(b1, ps)
    C_fem = _fem_truss_in_plane(b1, ps)
    assert c.C_m_per_n[:2, :2] == pytest.approx(C_fem, rel=1e-6, abs=1e-18)


@pytest.mark.parametrize("b1,ps", POSTURES)
def test_castigliano_equals_grillage_fem_out_of_plane(b1, ps):
    c = arm.compliance(b1, ps)
    assert c.C_m_per_n[2, 2] == pytest.approx(_fem_grillage_out_of_plane(b1, ps), rel=1e-6)


def test_out_of_plane_single_cantilever_limit():
    """Textbook cantilever: a rigid small arm carries the load to the big arm's tip.

    Straight arm along x, G at a = 2L + L_GI from F: C_yy = ∫₀ᴸ (a − s)² ds / EI
    (F l³/3EI when a = L); no torsion on a straight arm.
    """
    stiff = dataclasses.replace(P, small_link_width_m=50.0, small_link_thickness_m=50.0)
    c = arm.compliance(0.0, 0.0, stiff)
    il = P.big_link_thickness_m * P.big_link_width_m**3 / 12
    ei = 2 * P.youngs_modulus_pa * il
    L = P.big_link_length_m
    a = 2 * L + P.wrist_offset_x_m
    assert c.C_m_per_n[2, 2] == pytest.approx((a**3 - (a - L) ** 3) / 3 / ei, rel=1e-6)


def test_compliance_structure_and_directional_stiffness():
    for b1, ps in POSTURES:
        c = arm.compliance(b1, ps)
        C, K = c.C_m_per_n, c.K_n_per_m
        assert np.allclose(C, C.T, rtol=1e-12, atol=0)  # Maxwell–Betti reciprocity
        assert np.all(np.linalg.eigvalsh(C) > 0)
        assert C[0, 2] == C[1, 2] == 0.0  # in-plane and out-of-plane decouple
        assert K @ C == pytest.approx(np.eye(3), abs=1e-9)  # eq 9
        assert c.directional_n_per_m == pytest.approx(1 / np.diag(C))
        # docs/errata.md#004-table-2: Table 2's 1/C_ii never exceeds K_ii (Schur complement)
        assert np.all(c.directional_n_per_m <= c.K_diag_n_per_m * (1 + 1e-12))
        # energy check: work of a load = Σ member energies (virtual work)
        F = np.array([1000.0, -400.0])
        t = c.member_forces_per_n @ F
        k = c.member_stiffness_n_per_m
        energy = 0.5 * np.sum(np.where(np.isinf(k), 0.0, t * t / k))
        assert 0.5 * F @ C[:2, :2] @ F == pytest.approx(energy, rel=1e-12)


@settings(max_examples=25, deadline=None)
@given(b1=st.floats(-29.0, 64.0), ps=st.floats(-64.0, -1.0), lam=st.floats(0.5, 2.0))
def test_properties_scaling_with_modulus(b1, ps, lam):
    """Links and screws scaled stiffer by λ: their compliance share scales by 1/λ."""
    b1, ps = math.radians(b1), math.radians(ps)
    base = arm.compliance(b1, ps)
    stiff = dataclasses.replace(P, youngs_modulus_pa=P.youngs_modulus_pa * lam)
    c2 = arm.compliance(b1, ps, stiff)
    assert c2.C_m_per_n[2, 2] == pytest.approx(base.C_m_per_n[2, 2] / lam, rel=1e-9)
    if lam > 1:
        assert np.all(np.diag(c2.C_m_per_n) <= np.diag(base.C_m_per_n) * (1 + 1e-12))


def test_compliance_at_wrist_matches_posture():
    b1, ps = math.radians(20), math.radians(-30)
    x, z = arm.wrist_position_m(b1, ps)
    a, b = arm.compliance_at_wrist(x, z), arm.compliance(b1, ps)
    assert a.C_m_per_n == pytest.approx(b.C_m_per_n, rel=1e-9)
