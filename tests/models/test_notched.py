"""Notched robot (002): friction, statics, kinematics, friction rig — against independent references."""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, fsolve, root

from models import notched as nm
from models.notched.kernel_batch import CHUNK
from models.params import PARAMS_DIR, ParamError, load_params

P = nm.load_notched_params()


# --------------------------------------------------------------------------- parameters


def test_bundled_parameters_match_errata():
    assert P.youngs_modulus_pa == 1.8e9
    assert P.second_moment_m4 == pytest.approx(2 * 0.002 * 0.0015**3 / 12, rel=1e-12)
    assert P.length_m == pytest.approx(0.066, abs=1e-15)
    assert P.cable_spacing_m == pytest.approx(0.009)
    assert P.friction_rig is not None and len(P.friction_rig.heights_m) == 13


def test_parameter_errors_name_key():
    with pytest.raises(ParamError, match="beam_length_m: missing"):
        data = dataclasses.asdict(P)
        del data["beam_length_m"]
        load_params(data, nm.NotchedParams)
    data = dataclasses.asdict(P)
    data["youngs_modulus_pa"] = -1.0
    with pytest.raises(ParamError, match="youngs_modulus_pa"):
        load_params(data, nm.NotchedParams)


_TOML = (PARAMS_DIR / "notched.toml").read_text()


def _edit(tmp_path, old: str, new: str):
    assert old in _TOML
    f = tmp_path / "my-notched.toml"
    f.write_text(_TOML.replace(old, new, 1))
    return f


@pytest.mark.parametrize("old, new, msg", [
    ("beam_length_m = 0.006", "", "beam_length_m: missing"),
    ("mu = 0.15", "mu = 0.15\nmu_typo = 0.1", r"unknown key 'mu_typo'"),
    ("beam_length_m = 0.006", "beam_length_m = nan", "beam_length_m: must be a finite number"),
    ("youngs_modulus_pa = 1.8e9", "youngs_modulus_pa = 0.0", "youngs_modulus_pa: must be > 0"),
    ("d_m = 0.02", "d_m = inf", r"\[friction_rig\] d_m: must be a finite number"),
    ("inner_diameter_m = 0.007", "inner_diameter_m = 0.012", "inner_diameter_m .* must be < outer_d"),
    ("cable_offset_m = 0.0045", "cable_offset_m = 0.006", "cable_offset_m .* the cable runs inside"),
    ("h_a_m = 0.35", "h_a_m = 0.2", "h_a_m .* must exceed every heights_m"),
])
def test_parameter_file_errors_name_key_and_file(tmp_path, old, new, msg):
    f = _edit(tmp_path, old, new)
    with pytest.raises(ParamError, match=msg) as ei:
        nm.load_notched_params(str(f))
    assert "my-notched.toml" in str(ei.value)


def test_parameter_file_edits_are_seen_and_dicts_load(tmp_path):
    f = _edit(tmp_path, "mu = 0.15", "mu = 0.2")
    assert nm.load_notched_params(str(f)).mu == 0.2
    f.write_text(_TOML.replace("mu = 0.15", "mu = 0.25", 1))  # edited in place: no stale cache
    assert nm.load_notched_params(str(f)).mu == 0.25
    assert nm.load_notched_params(tomllib.loads(_TOML)) == P


# --------------------------------------------------------------------------- tension ratio


def _node_balance_numeric(beta, mu, direction):
    """Solve the hole-edge balance for (T_out, N) with T_in = 1 (scipy), independently."""
    s = 1.0 if direction == "forward" else -1.0

    def eqs(v):
        t_out, n = v
        return [(1.0 - t_out) * math.cos(beta / 2) - s * mu * n, (1.0 + t_out) * math.sin(beta / 2) - n]

    sol = root(eqs, [1.0, beta], method="lm", options={"xtol": 1e-15, "ftol": 1e-15})
    assert np.max(np.abs(eqs(sol.x))) < 1e-13
    return sol.x[0]


@pytest.mark.parametrize("beta", [0.01, 0.05, 0.2, 0.7])
@pytest.mark.parametrize("mu", [0.0, 0.15, 0.4])
@pytest.mark.parametrize("direction", ["forward", "reverse"])
def test_tension_ratio_node_model_vs_numeric_balance(beta, mu, direction):
    k = nm.tension_ratio(beta, mu, direction)
    assert k == pytest.approx(_node_balance_numeric(beta, mu, direction), rel=1e-10)


def test_tension_ratio_limits_and_options():
    assert nm.tension_ratio(0.3, 0.0) == 1.0
    # small turns: the capstan law e^{−μβ} to third order
    b, mu = 0.01, 0.2
    assert nm.tension_ratio(b, mu) == pytest.approx(math.exp(-mu * b), abs=1e-7)
    # forward loses tension, reverse gains it, reverse = 1/forward, |β| symmetric
    kf, kr = nm.tension_ratio(0.2, 0.15), nm.tension_ratio(0.2, 0.15, "reverse")
    assert kf < 1 < kr and kf * kr == pytest.approx(1.0, abs=1e-15)
    assert nm.tension_ratio(-0.2, 0.15) == kf
    # printed eq 17: forward·reverse = 1 and ≈ 1 − 2μβ (twice the node/capstan loss)
    pf = nm.tension_ratio(0.01, 0.2, model="printed")
    pr = nm.tension_ratio(0.01, 0.2, "reverse", model="printed")
    assert pf * pr == pytest.approx(1.0, abs=1e-14)
    assert 1 - pf == pytest.approx(2 * 0.2 * 0.01, rel=0.02)
    arr = nm.tension_ratio(np.array([0.0, 0.1, 0.2]), 0.1)
    assert arr.shape == (3,) and np.all(np.diff(arr) < 0)


@pytest.mark.parametrize(
    "args,kw,match",
    [
        ((0.1, -0.1), {}, "mu must be finite and >= 0"),
        ((0.1, float("nan")), {}, "mu must be finite"),
        ((float("nan"), 0.1), {}, "beta_rad must be finite"),
        ((0.1, 0.1, "sideways"), {}, "direction must be"),
        ((0.1, 0.1), {"model": "capstan"}, "model must be"),
        ((3.0, 20.0), {}, "the cable locks"),
        ((4.0, 0.1), {}, "must be < pi"),
    ],
)
def test_tension_ratio_bad_input(args, kw, match):
    with pytest.raises(ValueError, match=match):
        nm.tension_ratio(*args, **kw)


# --------------------------------------------------------------------------- static model


def test_straight_robot_at_zero_force():
    r = nm.solve_static(0.0)
    assert r.converged and np.all(r.joint_angles_rad == 0)
    assert r.tip_m == pytest.approx([0.0, 0.0, 0.066], abs=1e-15)
    assert r.cable_length_m == pytest.approx(0.066, abs=1e-15)
    assert r.joint_angles_rad.shape == (7,) and r.tip_m.shape == (3,)


def test_small_force_linear_limit_pure_moment():
    """F → 0, μ = 0: each joint carries the moment F·r_c, θ = F r_c l/EI (textbook ML/EI)."""
    F = 1e-3
    r = nm.solve_static(F, mu=0.0)
    theta_lin = F * P.cable_offset_m * P.beam_length_m / P.ei_nm2
    assert r.joint_angles_rad == pytest.approx(np.full(7, theta_lin), rel=2e-4)
    # tip of the chain of 7 equal small bends, each joint's beam end at (θl/2, l)
    assert r.tip_angle_rad == pytest.approx(7 * theta_lin, rel=2e-4)


def _exact_beam(fx, fy, m):
    def rhs(s, u):
        th, k, x, y = u
        return [k, -fy * math.cos(th) - fx * math.sin(th), math.cos(th), math.sin(th)]

    def shoot(k0):
        return solve_ivp(rhs, (0, 1), [0, k0, 0, 0], rtol=1e-11, atol=1e-12, method="DOP853").y[:, -1]

    k_lin = m + fy
    k0 = brentq(lambda k: shoot(k)[1] - m, k_lin - 1 - abs(k_lin), k_lin + 1 + abs(k_lin), xtol=1e-13)
    th, _, x, y = shoot(k0)
    return th, y, x


def test_static_model_vs_exact_elastica_chain():
    """Independent physics: the same cable loading (docs/errata.md#002-eq-23 … #002-eq-29) on
    exact elastica beams.

    Solved joint by joint with scipy fsolve over (θ, X, Z); the BCM-based model must agree
    within the BCM's accuracy.
    """
    F0, mu = 5.0, 0.15
    l, rc, ei = P.beam_length_m, P.cable_offset_m, P.ei_nm2
    t2 = (P.beam_thickness_m / l) ** 2
    rb = rc / l
    f_in = F0 * l * l / ei
    thetas, tips = [], []
    for _ in range(P.n_joints):

        def resid(v, f_in=f_in):
            th, X, Z = v
            k = (1 - mu * math.tan(abs(th) / 4)) / (1 + mu * math.tan(abs(th) / 4))
            u = np.array([rb * (1 - math.cos(th)) - X, rb * math.sin(th) - Z])
            force = f_in * k * u / np.linalg.norm(u)  # (lateral, axial), toward W_{i-1}
            arm = np.array([rb * math.cos(th), -rb * math.sin(th)])
            m = arm[1] * force[0] - arm[0] * force[1]
            P_ax = -force[1]
            te, ye, xe = _exact_beam(P_ax, force[0], m)
            return [te - th, ye - X, xe - P_ax * t2 / 12 - Z]

        th, X, Z = fsolve(resid, [f_in * rb, f_in * rb / 2, 1.0], xtol=1e-12)
        thetas.append(th)
        tips.append((X * l, Z * l))
        k = (1 - mu * math.tan(abs(th) / 4)) / (1 + mu * math.tan(abs(th) / 4))
        f_in *= k * k
    r = nm.solve_static(F0, mu=mu)
    # measured: 3e-5 relative in θ, 40 nm at the tip (the BCM's error at |y| ≈ 0.03)
    assert r.joint_angles_rad == pytest.approx(np.array(thetas), rel=2e-4)
    tip_exact = nm.forward_kinematics(np.array(thetas), np.array(tips))[:3, 3]
    assert np.max(np.abs(r.tip_m - tip_exact)) < 5e-7


def _algorithm1_jacobi(F0, mu, n_iter=200):
    """The paper's Algorithm 1 literally: all joints updated together, plain fixed point."""
    l, rc, ei = P.beam_length_m, P.cable_offset_m, P.ei_nm2
    n = P.n_joints
    th = np.zeros(n)
    x = np.zeros(n)  # lateral (units of m)
    z = np.full(n, l)  # axial
    for _ in range(n_iter):
        k = (1 - mu * np.tan(np.abs(th) / 4)) / (1 + mu * np.tan(np.abs(th) / 4))
        F = np.empty(n)
        F[0] = k[0] * F0
        for i in range(1, n):
            F[i] = k[i - 1] * k[i] * F[i - 1]
        ux = rc * (1 - np.cos(th)) - x
        uz = rc * np.sin(th) - z
        nrm = np.hypot(ux, uz)
        Fx, Fz = F * ux / nrm, F * uz / nrm
        M = (-rc * np.sin(th)) * Fx - (rc * np.cos(th)) * Fz
        fx, fy, m = -Fz * l * l / ei, Fx * l * l / ei, M * l / ei
        Kb = np.array([[12.0, -6.0], [-6.0, 4.0]])[None] - fx[:, None, None] * np.array(
            [[1.2, -0.1], [-0.1, 2 / 15]]
        )[None]
        yt = np.linalg.solve(Kb, np.stack([fy, m], axis=1)[..., None])[..., 0]
        Cm = np.array([[-0.6, 1 / 20], [1 / 20, -1 / 15]])
        Dm = np.array([[1 / 700, -1 / 1400], [-1 / 1400, 11 / 6300]])
        quad = np.einsum("ni,ij,nj->n", yt, Cm, yt) - fx * np.einsum("ni,ij,nj->n", yt, Dm, yt)
        xb = 1 - fx * (P.beam_thickness_m / l) ** 2 / 12 + quad
        th_new = yt[:, 1]
        done = np.max(np.abs(th_new - th)) < 1e-13
        th, x, z = th_new, yt[:, 0] * l, xb * l
        if done:
            break
    return th, np.stack([x, z], axis=1)


@pytest.mark.parametrize("F0,mu", [(3.0, 0.15), (7.0, 0.15), (7.0, 0.0), (10.0, 0.3)])
def test_accelerated_solver_equals_plain_algorithm1(F0, mu):
    th_ref, tips_ref = _algorithm1_jacobi(F0, mu)
    r = nm.solve_static(F0, mu=mu)
    assert np.max(np.abs(r.joint_angles_rad - th_ref)) < 1e-9
    assert np.max(np.abs(r.beam_tips_m - tips_ref)) < 1e-11


def test_paper_tolerance_option():
    fine = nm.solve_static(7.0)
    coarse = nm.solve_static(7.0, tol_rad=1e-5)
    assert coarse.iterations <= fine.iterations
    assert np.max(np.abs(coarse.joint_angles_rad - fine.joint_angles_rad)) < 1e-5


def test_batch_equals_scalar():
    rng = np.random.default_rng(7)
    forces = np.concatenate([[0.0, 1e-6], rng.uniform(0, 12, 60)])
    for kw in (
        {},
        {"direction": "reverse"},
        {"mu": 0.0},
        {"mu": 0.3, "friction_model": "printed"},
        {"tol_rad": 1e-5},
    ):
        b = nm.solve_static_batch(forces, **kw)
        assert b.tip_m.shape == (len(forces), 3) and b.joint_angles_rad.shape == (len(forces), 7)
        for i, f in enumerate(forces):
            s = nm.solve_static(float(f), **kw)
            assert np.max(np.abs(b.joint_angles_rad[i] - s.joint_angles_rad)) < 1e-12
            assert np.max(np.abs(b.tip_m[i] - s.tip_m)) < 1e-14
            assert np.max(np.abs(b.beam_tips_m[i] - s.beam_tips_m)) < 1e-14
            assert b.tensions_n[i] == pytest.approx(s.tensions_n, rel=1e-12, abs=1e-15)
            assert b.cable_length_m[i] == pytest.approx(s.cable_length_m, abs=1e-14)
            assert b.iterations[i] == s.iterations
        assert b.converged.all()


@pytest.mark.parametrize(
    "kw", [{}, {"direction": "reverse"}, {"mu": 0.3, "friction_model": "printed"}, {"mu": 0.0}]
)
def test_large_batch_table_path_equals_scalar(kw):
    """Batches >= TABLE_MIN warm-start from a one-joint table: same fixed point within tol."""
    forces = np.linspace(0, 9, CHUNK + 37)  # more than one chunk
    b = nm.solve_static_batch(forces, **kw)
    assert np.all(b.iterations >= 7)  # every joint verified by at least one map evaluation
    for i in (0, 1, 777, CHUNK - 1, CHUNK, CHUNK + 36):
        s = nm.solve_static(float(forces[i]), **kw)
        assert np.max(np.abs(b.joint_angles_rad[i] - s.joint_angles_rad)) < 1e-9
        assert np.max(np.abs(b.tip_m[i] - s.tip_m)) < 1e-11
        assert b.cable_length_m[i] == pytest.approx(s.cable_length_m, abs=1e-11)


def test_tension_chain_and_joint_angle_order():
    r = nm.solve_static(7.0)
    k = [nm.tension_ratio(t / 2, 0.15) for t in r.joint_angles_rad]
    assert r.tensions_n[0] == pytest.approx(7.0 * k[0], rel=1e-13)  # docs/errata.md#002-eq-29
    for i in range(1, 7):
        assert r.tensions_n[i] == pytest.approx(k[i - 1] * k[i] * r.tensions_n[i - 1], rel=1e-13)
    assert np.all(np.diff(r.joint_angles_rad) < 0)  # loading: tension lost toward the tip
    rv = nm.solve_static(7.0, direction="reverse")
    assert np.all(np.diff(rv.joint_angles_rad) > 0)


@settings(max_examples=40, deadline=None)
@given(f=st.floats(0.1, 8.0), df=st.floats(0.05, 1.0), mu=st.floats(0.0, 0.4))
def test_properties_monotonic_in_force_and_friction(f, df, mu):
    a, b = nm.solve_static(f, mu=mu), nm.solve_static(f + df, mu=mu)
    assert b.tip_m[0] > a.tip_m[0] and b.tip_m[2] < a.tip_m[2]  # bends further
    assert b.cable_length_m < a.cable_length_m  # pulled cable shortens
    more = nm.solve_static(f, mu=mu + 0.05)
    assert more.tip_m[0] < a.tip_m[0]  # friction reduces the deflection (loading)
    rev = nm.solve_static(f, mu=mu, direction="reverse")
    assert rev.tip_m[0] >= a.tip_m[0]  # unloading branch lies above loading (hysteresis)


@settings(max_examples=15, deadline=None)
@given(f=st.floats(0.1, 10.0), lam=st.floats(0.3, 3.0))
def test_property_scaling_with_stiffness(f, lam):
    """Non-dimensional invariance: E·λ and F·λ give the same shape (any μ)."""
    stiff = dataclasses.replace(P, youngs_modulus_pa=P.youngs_modulus_pa * lam)
    a = nm.solve_static(f)
    b = nm.solve_static(f * lam, stiff)
    assert b.joint_angles_rad == pytest.approx(a.joint_angles_rad, rel=1e-8, abs=1e-12)


def test_mu_zero_forward_equals_reverse():
    a = nm.solve_static(6.0, mu=0.0)
    b = nm.solve_static(6.0, mu=0.0, direction="reverse")
    assert np.array_equal(a.joint_angles_rad, b.joint_angles_rad)
    assert np.allclose(a.joint_angles_rad, a.joint_angles_rad[0], rtol=1e-9)  # no tension loss


@pytest.mark.parametrize(
    "force,kw,exc,match",
    [
        (-1.0, {}, ValueError, "drive_force_n must be finite and >= 0"),
        (float("nan"), {}, ValueError, "drive_force_n must be finite"),
        (float("inf"), {}, ValueError, "drive_force_n must be finite"),
        ("3", {}, ValueError, None),
        (3.0, {"mu": -0.1}, ValueError, "mu must be finite and >= 0"),
        (3.0, {"direction": "up"}, ValueError, "direction must be"),
        (3.0, {"friction_model": "x"}, ValueError, "friction_model"),
        (3.0, {"tol_rad": 0.0}, ValueError, "tol_rad"),
        (40.0, {}, ValueError, "outside the BCM's range"),
        (7.0, {"max_iter": 1}, nm.ConvergenceError, "not converged"),
    ],
)
def test_static_bad_input(force, kw, exc, match):
    if match is None:  # a numeric string is accepted like float()
        assert nm.solve_static(force).drive_force_n == 3.0
        return
    with pytest.raises(exc, match=match):
        nm.solve_static(force, **kw)


def test_batch_bad_input_names_element():
    with pytest.raises(ValueError, match=r"drive_forces_n\[2\]"):
        nm.solve_static_batch([1.0, 2.0, -3.0])
    with pytest.raises(ValueError, match="outside the BCM's range"):
        nm.solve_static_batch([1.0, 40.0])
    with pytest.raises(nm.ConvergenceError):
        nm.solve_static_batch([7.0, 8.0], max_iter=1)
    with pytest.raises(ValueError, match="1-D"):
        nm.solve_static_batch(np.ones((2, 2)))


def test_convergence_error_is_a_value_error():
    assert issubclass(nm.ConvergenceError, ValueError)


# --------------------------------------------------------------------------- kinematics


def test_forward_kinematics_matches_solver_and_errata_chain():
    r = nm.solve_static(7.0)
    T = nm.forward_kinematics(r.joint_angles_rad, r.beam_tips_m)
    assert T[:3, 3] == pytest.approx(r.tip_m, abs=1e-15)
    assert math.atan2(T[0, 2], T[2, 2]) == pytest.approx(r.tip_angle_rad, abs=1e-14)
    assert r.points_m.shape == (16, 3)
    assert r.points_m[0] == pytest.approx([0, 0, 0]) and r.points_m[1] == pytest.approx([0, 0, 0.003])
    # independent 2-D construction with complex numbers (x lateral = imaginary part)
    head = 0.0
    p = complex(0.003, 0.0)  # base disk's top face; real: axial z, imag: lateral x
    for th, (bx, bz) in zip(r.joint_angles_rad, r.beam_tips_m):
        p += complex(bz, bx) * complex(math.cos(head), math.sin(head))
        head += th
        p += 0.003 * complex(math.cos(head), math.sin(head))
    assert (p.imag, p.real) == pytest.approx((r.tip_m[0], r.tip_m[2]), abs=1e-15)
    # the twist Φ is applied first: the planar shape rotated about Z₀
    phi = 0.7
    Tp = nm.forward_kinematics(r.joint_angles_rad, r.beam_tips_m, twist_rad=phi)
    assert Tp[:3, 3] == pytest.approx(
        [r.tip_m[0] * math.cos(phi), r.tip_m[0] * math.sin(phi), r.tip_m[2]], abs=1e-15
    )
    assert nm.cable_length_m(r.joint_angles_rad, r.beam_tips_m) == pytest.approx(r.cable_length_m, abs=1e-15)


def test_backbone_points_geometry():
    r = nm.solve_static(7.0)
    pts = r.points_m
    d = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert d[0::2] == pytest.approx(np.full(8, P.disk_height_m), abs=1e-15)  # rigid disks
    assert d[1::2] == pytest.approx(np.linalg.norm(r.beam_tips_m, axis=1), abs=1e-15)  # beam chords
    assert pts[-1] == pytest.approx(r.tip_m, abs=1e-15)
    assert np.all(pts[:, 1] == 0) and np.all(np.diff(pts[:, 0]) >= 0)  # planar, bending toward +x


@pytest.mark.parametrize("call, msg", [
    (lambda: nm.pcc_joint_angle(float("nan"), 0.006), "l1_m must be finite"),
    (lambda: nm.pcc_joint_angle(-0.006, 0.006), "l1_m must be finite and >= 0"),
    (lambda: nm.pcc_joint_angle(0.006, -1e-9), "l2_m must be finite and >= 0"),
    (lambda: nm.pcc_joint_angle(0.001, 0.03), r"\|l2 − l1\| must be <="),
    (lambda: nm.pcc_from_cable_lengths(0.066, float("nan")), "l2_m must be finite"),
    (lambda: nm.pcc_from_cable_lengths(0.01, 0.066), "l1_m must be finite and > the disks'"),
])
def test_pcc_bad_input(call, msg):
    with pytest.raises(ValueError, match=msg):
        call()


def test_pcc_round_trip_and_geometry():
    for th in (0.0, 1e-9, 0.05, 0.2, -0.1):
        L1, L2 = nm.pcc_cable_lengths(th)
        res = nm.pcc_from_cable_lengths(L1, L2)
        assert res.joint_angle_rad == pytest.approx(th, abs=1e-12)
        assert res.total_angle_rad == pytest.approx(7 * th, abs=1e-11)
    # straight: cable lengths = robot length; the pulled cable (1) shortens when bending
    assert nm.pcc_cable_lengths(0.0) == pytest.approx((0.066, 0.066))
    L1, L2 = nm.pcc_cable_lengths(0.1)
    assert L1 < 0.066 < L2
    # a joint's arc: chord geometry l2 − l1 = 2 d_c sin(θ/2) (eq 33)
    assert (L2 - L1) / 7 == pytest.approx(2 * P.cable_spacing_m * math.sin(0.05), rel=1e-12)
    # PCC vs the static model at a small force: beams under a near-pure moment are arcs
    r = nm.solve_static(0.2, mu=0.0)
    pcc = nm.pcc_from_cable_lengths(*nm.pcc_cable_lengths(float(r.joint_angles_rad.mean())))
    assert pcc.tip_m == pytest.approx(r.tip_m, abs=2e-6)
    with pytest.raises(ValueError, match="2 d_c"):
        nm.pcc_joint_angle(0.0, 0.05)


def test_inverse_kinematics_fit():
    fit = nm.fit_inverse_kinematics()
    assert fit.max_residual_x_m < 1e-4  # 002 §4.3: residual below 0.1 mm
    r = nm.solve_static(6.0)
    for phi in (0.0, 0.8, -2.0):
        T = nm.forward_kinematics(r.joint_angles_rad, r.beam_tips_m, twist_rad=phi)
        L, phi_back = fit.cable_length_m(T[:3, 3])
        assert L == pytest.approx(r.cable_length_m, abs=1e-6)
        assert phi_back == pytest.approx(phi, abs=1e-12)  # atan2, all quadrants (docs/errata.md#002-eq-42)
    with pytest.raises(ValueError, match="outside the fitted range"):
        fit.cable_length_m((0.05, 0.0, 0.03))


# --------------------------------------------------------------------------- friction rig


def _rig_numeric(F, W, a1, a2):
    """Solve eq 45–46 for (μ, T, N1, N2) with scipy, started near zero friction."""

    def eqs(v):
        mu, T, n1, n2 = v
        return [
            F * math.cos(a1 / 2) - mu * n1 - T * math.cos(a1 / 2),
            F * math.sin(a1 / 2) + T * math.sin(a1 / 2) - n1,
            T * math.cos(a2 / 2) - mu * n2 - W * math.cos(a2 / 2),
            W * math.sin(a2 / 2) + T * math.sin(a2 / 2) - n2,
        ]

    T0 = math.sqrt(F * W)
    sol = root(eqs, [0.0, T0, T0 * a1, T0 * a2], method="lm", options={"xtol": 1e-15, "ftol": 1e-15})
    assert np.max(np.abs(eqs(sol.x))) < 1e-12
    return sol.x[0]


@pytest.mark.parametrize("F,W", [(3.0, 2.0), (2.2, 2.0), (10.0, 4.0)])
@pytest.mark.parametrize("a1,a2", [(0.3, 0.3), (0.5, 0.9), (1.2, 0.4)])
def test_eq47_vs_numeric_solution_of_eq45_46(F, W, a1, a2):
    assert nm.friction_coefficient(F, W, a1, a2) == pytest.approx(_rig_numeric(F, W, a1, a2), rel=1e-9)


def test_eq47_closed_form_as_printed():
    """The printed eq 47 (with the sines) equals the stable small-root form."""
    F, W, a1, a2 = 3.0, 2.0, 0.5, 0.9
    s = math.sin((a1 + a2) / 2)
    printed = ((F + W) * s - math.sqrt((W + F) ** 2 * s * s - (F - W) ** 2 * math.sin(a1) * math.sin(a2))) / (
        2 * (F - W) * math.sin(a1 / 2) * math.sin(a2 / 2)
    )
    assert nm.friction_coefficient(F, W, a1, a2) == pytest.approx(printed, rel=1e-12)


@settings(max_examples=50, deadline=None)
@given(
    W=st.floats(0.5, 20.0),
    ratio=st.floats(1.0, 2.0),
    a1=st.floats(0.1, 1.5),
    a2=st.floats(0.1, 1.5),
    lam=st.floats(0.1, 10.0),
)
def test_friction_coefficient_properties(W, ratio, a1, a2, lam):
    F = W * ratio
    mu = nm.friction_coefficient(F, W, a1, a2)
    assert mu >= 0
    assert nm.friction_coefficient(F, W, a2, a1) == pytest.approx(mu, rel=1e-9, abs=1e-15)  # symmetric
    assert nm.friction_coefficient(W, F, a1, a2) == pytest.approx(mu, rel=1e-12, abs=1e-15)  # unloading
    assert nm.friction_coefficient(F * lam, W * lam, a1, a2) == pytest.approx(mu, rel=1e-9, abs=1e-15)
    # consistency with the node model: T = F·k(α1), mg = T·k(α2)
    k1, k2 = nm.tension_ratio(a1, mu), nm.tension_ratio(a2, mu)
    assert F * k1 * k2 == pytest.approx(W, rel=1e-9)


def test_friction_coefficient_edge_and_bad_input():
    assert nm.friction_coefficient(2.0, 2.0, 0.5, 0.5) == 0.0
    arr = nm.friction_coefficient(np.array([2.5, 3.0]), 2.0, 0.5, 0.5)
    assert arr.shape == (2,) and arr[1] > arr[0]
    bad = [(-1, 2, 0.5, 0.5), (2, 0, 0.5, 0.5), (2, 1, 0.0, 0.5), (2, 1, 0.5, 3.2), (float("nan"), 1, 1, 1)]
    for args in bad:
        with pytest.raises(ValueError):
            nm.friction_coefficient(*args)
    # extreme force ratios stay physical: 0 < μ tan(α/2) < 1 (both eq 45 factors positive)
    mu = nm.friction_coefficient(1000.0, 1.0, 0.2, 0.2)
    assert 0 < mu * math.tan(0.1) < 1
    assert nm.friction_force(3.0, 2.0) == 0.5


def test_rig_angles_eq44_vs_vector_geometry():
    rig = P.friction_rig
    ra = nm.rig_angles()
    assert ra.alpha_rad.shape == (13,) and np.all(np.diff(ra.alpha_rad) > 0)
    assert np.all((ra.alpha_rad > 0) & (ra.alpha_rad < math.pi))
    # independent: O = (0, 0), A = (L_a, 0), B = (d, H); α = ∠OAB − asin(r/|AB|)
    for H, alpha, lx, beta in zip(rig.heights_m, ra.alpha_rad, ra.lx_m, ra.beta_rad):
        A, B = np.array([rig.l_a_m, 0.0]), np.array([rig.d_m, H])
        assert beta == pytest.approx(math.atan2(H, rig.d_m), abs=1e-14)
        assert lx == pytest.approx(np.linalg.norm(B - A), rel=1e-12)
        u, v = -A, B - A
        ang_a = math.atan2(abs(u[0] * v[1] - u[1] * v[0]), u @ v)
        assert alpha == pytest.approx(ang_a - math.asin(rig.wheel_radius_m / lx), abs=1e-12)
    bad = dataclasses.replace(rig, heights_m=(0.1, 0.4))
    with pytest.raises(ValueError, match="H_a"):
        nm.rig_angles(bad)
