"""GCCR models of paper 000 (docs/errata.md), checked against independent references: the
Bisshopp–Drucker table, scipy quadrature, the exact elastica of models.elastica (ODE
shooting), textbook small-deflection limits, the pure-moment circle and the paper's numbers."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from models import cantilever, gccr
from models.elastica import solve_cantilever
from models.params import ParamError, resolve_path

P = gccr.load_gccr_params()


def _with(**kw):
    return dataclasses.replace(P, **kw)


# ------------------------------------------------------------------ parameters

def test_bundled_parameters():
    assert P.n_rods == 3 and P.rod_radius_m == 0.05 and P.length_min_m == 0.20
    assert P.ei_rods_nm2 == pytest.approx(0.4565, rel=1e-3)  # eq 7: 3 E_i I_i
    assert P.ei_nm2 == 0.4565 and P.spring_k_n_per_m == 43.8 and P.mu == 0.128
    assert P.weight_n_per_m == pytest.approx(0.17 * 9.81)


def test_bad_parameter_files_name_the_key():
    data = {f.name: getattr(P, f.name) for f in dataclasses.fields(P)}
    with pytest.raises(ParamError, match="ei_nm2"):
        gccr.load_gccr_params({**data, "ei_nm2": -1.0})
    missing = dict(data)
    del missing["mu"]
    with pytest.raises(ParamError, match="mu: missing"):
        gccr.load_gccr_params(missing)
    with pytest.raises(ParamError, match="sam_dls"):
        gccr.load_gccr_params({**data, "sam_dls": "quadratic"})
    with pytest.raises(ValueError, match="length_max_m"):
        gccr.load_gccr_params({**data, "length_max_m": 0.1})


def test_swapped_lengths_in_a_file_name_the_file_and_key(tmp_path):
    text = resolve_path("gccr").read_text()
    swapped = text.replace("length_min_m = 0.20", "length_min_m = 0.75").replace(
        "length_max_m = 0.75", "length_max_m = 0.20")
    assert swapped != text
    path = tmp_path / "swapped.toml"
    path.write_text(swapped)
    with pytest.raises(ParamError) as ei:
        gccr.load_gccr_params(path)
    msg = str(ei.value)
    assert str(path) in msg and "length_max_m:" in msg and "length_min_m" in msg, msg


# ------------------------------------------------------------------ SAM force chain (eq 3–5)

@pytest.mark.parametrize("L", [100.0, 0.9, 0.15, [0.3, 0.76]])
def test_sam_moment_refuses_lengths_outside_the_robot(L):
    for f in (gccr.sam_moment_nm, gccr.spring_extension_m, gccr.spring_force_n, gccr.normal_force_n,
              gccr.friction_force_n):
        with pytest.raises(ValueError, match=r"outside the robot's range \[0.2, 0.75\] m.*check_range=False"):
            f(L)
    # on purpose: the formula (eq 4 grows as L²; slack below L0)
    expect = 3 * 0.05 * 0.128 * 43.8 * max(np.max(L) ** 2 - 0.04, 0.0) / 3
    assert np.max(gccr.sam_moment_nm(L, check_range=False)) == pytest.approx(expect)


def test_sam_moment_range_ends_are_inside():
    assert gccr.sam_moment_nm([0.2, 0.75]).tolist() == pytest.approx([0.0, 0.14647], abs=1e-5)
    with pytest.raises(ValueError, match="length_m"):
        gccr.sam_moment_nm(-0.5, check_range=False)
    with pytest.raises(ValueError, match="finite"):
        gccr.sam_moment_nm(float("nan"), check_range=False)


@pytest.mark.parametrize("F,dx", [(0.5, -0.01), (-0.5, 0.01),
                                  (np.array([0.1, 0.2]), np.array([0.01, -0.02]))])
def test_stiffness_kr_refuses_a_deflection_against_the_load(F, dx):
    with pytest.raises(ValueError, match="not a stiffness"):
        gccr.stiffness_kr(F, dx)


def test_stiffness_kr_zero_load_and_both_negative():
    with pytest.raises(ValueError, match="zero load"):
        gccr.stiffness_kr(0.0, 0.01)
    assert gccr.stiffness_kr(-0.5, -0.25) == 2.0   # pushing up, moving up: same k

def test_sam_chain_default_reading_numbers():
    # Δl_s = (0.75² − 0.2²)/3, F_c = k_s Δl_s, F_f = μ F_c, M_s = 3 F_f r (hand arithmetic)
    dls = (0.75**2 - 0.2**2) / 3
    assert gccr.spring_extension_m(0.75) == pytest.approx(dls)
    assert gccr.spring_force_n(0.75) == pytest.approx(43.8 * dls)
    assert gccr.friction_force_n(0.75) == pytest.approx(0.128 * 43.8 * dls)
    assert gccr.sam_moment_nm(0.75) == pytest.approx(3 * 0.05 * 0.128 * 43.8 * dls)
    assert gccr.sam_moment_nm(0.75) == pytest.approx(0.14647, abs=1e-5)
    assert gccr.sam_moment_nm(0.20) == 0.0
    assert gccr.sam_moment_nm(0.15, check_range=False) == 0.0  # slack spring below L0


def test_sam_chain_options():
    L = 0.6
    assert gccr.spring_extension_m(L, dls="linear") == pytest.approx((L - 0.2) / 3)
    d = P.cable_d_m
    lc = lambda x: 2 * math.sqrt((x / 4) ** 2 + 4 * d * d) + 2 * math.sqrt((x / 4) ** 2 + d * d)  # noqa: E731
    assert gccr.spring_extension_m(L, dls="cable") == pytest.approx(lc(L) - lc(0.2))
    fc = gccr.spring_force_n(L)
    dd = P.cable_d2_m - P.cable_d1_m
    fn = dd * fc / (3 * math.sqrt((L / 4) ** 2 + dd**2))  # eq 3 with (L/4)²
    assert gccr.normal_force_n(L) == pytest.approx(fn)
    assert gccr.friction_force_n(L, friction="mu_fn") == pytest.approx(P.mu * fn)
    with pytest.raises(ValueError, match="dls"):
        gccr.sam_moment_nm(L, dls="square")


@settings(max_examples=30, deadline=None)
@given(L=st.floats(0.05, 1.5), dls=st.sampled_from(["printed", "linear", "cable"]),
       fr=st.sampled_from(["mu_fc", "mu_fn"]))
def test_sam_scalar_path_equals_vectorised(L, dls, fr):
    vec = gccr.sam_moment_nm(np.array([L, L]), dls=dls, friction=fr, check_range=False)
    assert vec.shape == (2,)
    assert gccr.paper_shape(L, dls=dls, friction=fr, n_points=2).moment_nm == pytest.approx(vec[0], rel=1e-12)


def test_sam_moment_monotone_in_length():
    L = np.linspace(0.2, 0.75, 56)
    m = gccr.sam_moment_nm(L)
    assert np.all(np.diff(m) > 0)


# ------------------------------------------------------------------ cable lengths (eq 23–25)

def test_paper_rate_87_1_percent_stretching():
    assert 100 * gccr.cable_stretch_rate(0.0399, 0.3) == pytest.approx(87.1, abs=0.05)


def test_paper_rate_10_4_percent_horizontal_bending():
    assert 100 * gccr.cable_bend_rate(math.pi / 4) == pytest.approx(10.4, abs=0.05)
    # docs/errata.md#000-eq-25: 2.45 %, not the quoted 2.1 %
    assert 100 * gccr.cable_bend_rate(math.pi / 8) == pytest.approx(2.45, abs=0.01)
    # eq 25 at θ0 → 0 is the straight length; it is the chord sum of 4 segments of the arc
    assert gccr.cable_length_bend_horizontal_m(0.3, 0.0) == pytest.approx(0.3)


def test_eq24_as_printed_does_not_depend_on_length():
    short = gccr.cable_length_bend_vertical_m(0.3, 0.5)
    assert short == pytest.approx(gccr.cable_length_bend_vertical_m(0.7, 0.5))


# ------------------------------------------------------------------ the paper static model

BISSHOPP_DRUCKER = [(1, 0.302), (2, 0.494), (3, 0.603), (4, 0.670), (5, 0.714), (10, 0.811)]


@pytest.mark.parametrize("lam,a_ref", BISSHOPP_DRUCKER)
def test_sigma0_reproduces_bisshopp_drucker(lam, a_ref):
    s = gccr.tip_load_solution(lam, 0.0)
    assert s.a_over_l == pytest.approx(a_ref, abs=6e-4)
    assert s.case == "monotone"


@pytest.mark.parametrize("lam,a_ref", BISSHOPP_DRUCKER[:4])
def test_paper_shape_sigma0_bisshopp_drucker(lam, a_ref):
    # no SAM, weightless rod, only the end load: PL²/EI = lam
    p = _with(xi_kg_per_m=0.0)
    L = 0.5
    F = lam * p.ei_nm2 / L**2
    s = gccr.paper_shape(L, p, tip_load_n=F, sam=False)
    assert s.a_m / L == pytest.approx(a_ref, abs=6e-4)


def _quad_ref(theta_star, lo, hi, f):
    """∫ f dθ/√(sin θ* − sin θ) by QUADPACK with the algebraic endpoint weight."""
    D = lambda th: 2 * math.cos((theta_star + th) / 2) * math.sin((theta_star - th) / 2)  # noqa: E731
    if hi < theta_star:
        return quad(lambda th: f(th) / math.sqrt(D(th)), lo, hi, epsabs=1e-13, epsrel=1e-12)[0]

    def g(th):
        if theta_star - th > 1e-13:
            return f(th) * math.sqrt((theta_star - th) / D(th))
        return f(th) / math.sqrt(math.cos(theta_star))

    return quad(g, lo, hi, weight="alg", wvar=(0, -0.5), epsabs=1e-13, epsrel=1e-12)[0]


@pytest.mark.parametrize("ts,lo,hi", [(0.3, 0.0, 0.3), (1.2, 0.0, 1.2), (1.5, -0.5, 1.5), (1.0, -1.5, -0.2),
                                      (1.5707, 0.0, 1.5707), (0.05, -0.2, 0.05)])
def test_quadrature_against_quadpack(ts, lo, hi):
    j0, js, jc = cantilever._gl_star(math.pi / 2 - ts, [(ts - hi, ts - lo)])
    assert j0 == pytest.approx(_quad_ref(ts, lo, hi, lambda t: 1.0), rel=1e-9)
    assert js == pytest.approx(_quad_ref(ts, lo, hi, math.sin), rel=1e-8, abs=1e-10)
    assert jc == pytest.approx(_quad_ref(ts, lo, hi, math.cos), rel=1e-8, abs=1e-10)


def _elastica_tip(lam, m, sense):
    r = solve_cantilever(1.0, 1.0, tip_force_n=(0.0, -lam), tip_moment_nm=m if sense == "resisting" else -m,
                         n_points=11)
    return -r.y_m[-1], r.x_m[-1], -r.theta_rad[-1]


@pytest.mark.parametrize("lam,m,sense,case", [
    (0.5, 0.0, "resisting", "monotone"),
    (2.0, 0.3, "resisting", "turning"),      # curvature changes sign along the beam
    (5.0, 2.5, "resisting", "turning"),      # θ0 < 0: sags first, tip curls up
    (4.0, 2.7, "resisting", "turning"),      # σ ≈ 0.91
    (1.0, 1.0, "resisting", "reversed"),     # moment beats the load everywhere
    (0.3, 1.2, "resisting", "reversed"),     # σ > 1, plain-quadrature branch
    (10.0, 5.0, "resisting", "turning"),     # σ > 1 on the turning branch
    (2.0, 0.8, "aiding", "monotone"),
    (3.0, 2.5, "aiding", "monotone"),        # c > 1: tip beyond 90°
])
def test_all_moment_sense_cases_against_the_exact_elastica(lam, m, sense, case):
    s = gccr.tip_load_solution(lam, m, sense=sense)
    assert s.case == case
    a, b, th = _elastica_tip(lam, m, sense)
    assert (s.a_over_l, s.b_over_l, s.theta0_rad) == pytest.approx((a, b, th), abs=1e-7)
    if case == "turning":
        assert s.theta_max_rad == pytest.approx(math.asin(math.sin(s.theta0_rad) + m * m / (2 * lam)))
        assert s.theta_max_rad > s.theta0_rad


@settings(max_examples=25, deadline=None)
@given(lam=st.floats(0.01, 20.0), m=st.floats(0.0, 3.0), sense=st.sampled_from(["resisting", "aiding"]))
def test_random_loads_against_the_exact_elastica(lam, m, sense):
    try:
        s = gccr.tip_load_solution(lam, m, sense=sense)
    except ValueError as exc:  # only the documented out-of-range cases may refuse
        assert "outside the paper model" in str(exc)
        moment = m if sense == "resisting" else -m
        r = solve_cantilever(1.0, 1.0, tip_force_n=(0.0, -lam), tip_moment_nm=moment, n_points=401)
        th = -r.theta_rad
        beyond = th.min() < -math.pi / 2 + 1e-3 or th.max() > math.pi - 1e-3
        assert beyond or ("several equilibria" in str(exc) and m * m / (2 * lam) > 1)
        return
    a, b, th = _elastica_tip(lam, m, sense)
    assert (s.a_over_l, s.b_over_l, s.theta0_rad) == pytest.approx((a, b, th), abs=1e-7)


def test_small_deflection_limits():
    lam = 1e-4
    s = gccr.tip_load_solution(lam, 0.0)
    assert s.a_over_l == pytest.approx(lam / 3, rel=1e-3)        # PL³/3EI
    assert s.theta0_rad == pytest.approx(lam / 2, rel=1e-3)      # PL²/2EI
    s = gccr.tip_load_solution(1e-9, 1e-4, sense="aiding")
    assert s.a_over_l == pytest.approx(1e-4 / 2, rel=1e-3)       # ML²/2EI
    s = gccr.tip_load_solution(1e-4, 3e-5, sense="resisting")
    assert s.a_over_l == pytest.approx(1e-4 / 3 - 3e-5 / 2, rel=2e-3)  # superposition


@pytest.mark.parametrize("m", [0.3, 1.0, 2.5])
def test_pure_moment_circle(m):
    # through the general integrals (tiny load) and the closed form (no load)
    for lam in (0.0, 1e-8):
        s = gccr.tip_load_solution(lam, m, sense="aiding")
        assert s.theta0_rad == pytest.approx(m, rel=1e-6)
        assert s.a_over_l == pytest.approx((1 - math.cos(m)) / m, rel=1e-6)
        assert s.b_over_l == pytest.approx(math.sin(m) / m, rel=1e-6)
    s = gccr.tip_load_solution(0.0, 1.0, sense="resisting")
    assert s.theta0_rad == -1.0 and s.a_over_l == pytest.approx(-(1 - math.cos(1.0)))


@settings(max_examples=30, deadline=None)
@given(lam=st.floats(0.05, 20.0), dl=st.floats(0.01, 2.0), m=st.floats(0.0, 0.5))
def test_monotone_in_load(lam, dl, m):
    a1 = gccr.tip_load_solution(lam, m).a_over_l
    a2 = gccr.tip_load_solution(lam + dl, m).a_over_l
    assert a2 > a1
    # a resisting moment lowers the sag, an aiding one raises it
    assert gccr.tip_load_solution(lam, m, sense="aiding").a_over_l >= a1 - 1e-9  # solver tol 1e-10


@settings(max_examples=30, deadline=None)
@given(L=st.floats(0.1, 1.0), scale=st.floats(0.2, 5.0), F=st.floats(0.0, 0.5))
def test_scaling_invariance(L, scale, F):
    # the shape depends on PL²/EI and M_s L/EI only: scale EI, the weight, the load and the spring
    base = gccr.paper_shape(L, P, tip_load_n=F)
    p2 = _with(ei_nm2=P.ei_nm2 * scale, xi_kg_per_m=P.xi_kg_per_m * scale,
               spring_k_n_per_m=P.spring_k_n_per_m * scale)
    s2 = gccr.paper_shape(L, p2, tip_load_n=F * scale)
    assert (s2.a_m, s2.b_m, s2.theta0_rad) == pytest.approx((base.a_m, base.b_m, base.theta0_rad), rel=1e-8,
                                                               abs=1e-12)


def test_senses_agree_without_moment():
    for lam in (0.5, 3.0):
        r = gccr.tip_load_solution(lam, 0.0, sense="resisting")
        a = gccr.tip_load_solution(lam, 0.0, sense="aiding")
        assert (r.a_over_l, r.theta0_rad) == pytest.approx((a.a_over_l, a.theta0_rad), abs=1e-10)


# ------------------------------------------------------------------ shapes of the prototype

@pytest.mark.parametrize("L", [0.2, 0.35, 0.45, 0.6, 0.75])
def test_paper_shape_circle(L):
    s = gccr.paper_shape(L, n_points=51)
    pts = s.points_m
    assert pts.shape == (51, 2)
    assert np.allclose(pts[0], 0.0) and np.allclose(pts[-1], [s.a_m, s.b_m])
    R = (s.a_m**2 + s.b_m**2) / (2 * s.a_m)  # docs/errata.md#000-eq-21
    assert np.allclose((pts[:, 0] - R) ** 2 + pts[:, 1] ** 2, R**2, rtol=1e-9)
    seg = np.diff(pts, axis=0)
    assert np.allclose(np.linalg.norm(seg, axis=1), np.linalg.norm(seg[0]), rtol=1e-9)  # equal arc steps
    assert seg[0][0] / seg[0][1] < 0.05  # tangent to the base axis
    assert s.load_n == pytest.approx(0.5 * P.weight_n_per_m * L)


def test_circle_points_straight_and_upward():
    assert np.allclose(gccr.circle_points(0.0, 0.5, 3), [[0, 0], [0, 0.25], [0, 0.5]])
    up = gccr.circle_points(-0.1, 0.4, 11)
    assert np.all(up[1:, 0] < 0) and np.allclose(up[-1], [-0.1, 0.4])


def test_sam_reduces_the_sag_and_the_paper_numbers():
    s, n = gccr.paper_shape(0.75), gccr.paper_shape(0.75, sam=False)
    assert s.a_m < n.a_m and s.case == "turning"
    assert gccr.paper_shape(0.75, sense="aiding").a_m > n.a_m
    # Table 4 CD_p = 0.097 m; the corrected model with the nominal EI gives 0.081 m, the
    # distributed-weight elastica 0.087 m (plausible EI 0.19–0.46 spans 0.08–0.14 m)
    assert 0.07 < gccr.compensation_distance_m(0.75) < 0.1


def test_paper_model_overpredicts_the_sag_by_4_3_in_linear_theory():
    p = _with(ei_nm2=50.0)  # small deflection
    paper = gccr.paper_shape(0.6, p, sam=False).a_m
    exact = gccr.exact_shape(0.6, p, sam=False).a_m
    assert paper / exact == pytest.approx(4 / 3, rel=2e-3)


def test_exact_shape_small_deflection_superposition():
    p = _with(ei_nm2=80.0)
    L, F = 0.7, 0.4
    s = gccr.exact_shape(L, p, tip_load_n=F)
    w, M, EI = p.weight_n_per_m, gccr.sam_moment_nm(L, p), p.ei_nm2
    lin = w * L**4 / (8 * EI) + F * L**3 / (3 * EI) - M * L**2 / (2 * EI)
    assert s.a_m == pytest.approx(lin, rel=1e-3)
    assert s.points_m.shape == (101, 2) and np.allclose(s.points_m[-1], [s.a_m, s.b_m])
    assert s.case == "exact" and s.load_n == F


def test_exact_shape_end_load_matches_paper_model_without_weight():
    # weightless rod + end load + SAM moment: the paper model IS exact there
    p = _with(xi_kg_per_m=0.0)
    for L, F in ((0.5, 0.8), (0.75, 0.5)):
        e = gccr.exact_shape(L, p, tip_load_n=F)
        m = gccr.paper_shape(L, p, tip_load_n=F)
        assert (m.a_m, m.b_m, m.theta0_rad) == pytest.approx((e.a_m, e.b_m, e.theta0_rad), abs=1e-8)


# ------------------------------------------------------------------ stiffness (eq 22)

def test_paper_stiffness_enhancement_79_6_percent():
    assert 100 * gccr.stiffness_enhancement(3.18, 1.77) == pytest.approx(79.6, abs=0.1)
    assert gccr.stiffness_kr(0.5, 0.25) == 2.0


def test_model_stiffness_and_errata_claims():
    k_sam = gccr.model_stiffness(0.75, sam=True)
    k_no = gccr.model_stiffness(0.75, sam=False)
    assert k_sam < k_no  # docs/errata.md#000-stiffness: a resisting end moment lowers k_r
    # docs/errata.md#000-stiffness: with Ξ = 0.17 kg/m no EI gives 1.77 N/m; the minimum is near EI ≈ 0.25
    ks = [gccr.model_stiffness(0.75, _with(ei_nm2=ei), sam=False, model="exact") for ei in (0.2, 0.25, 0.32)]
    assert min(ks) > 3.0


# ------------------------------------------------------------------ bad input

@pytest.mark.parametrize("call,match", [
    (lambda: gccr.paper_shape(-0.3), "length_m"),
    (lambda: gccr.paper_shape(float("nan")), "length_m"),
    (lambda: gccr.paper_shape(0.5, tip_load_n=-1.0), "tip_load_n"),
    (lambda: gccr.paper_shape(0.5, tip_load_n=float("inf")), "tip_load_n"),
    (lambda: gccr.paper_shape(0.5, sense="sideways"), "sense"),
    (lambda: gccr.paper_shape(0.5, params={"ei_nm2": 1.0}), "GccrParams"),
    (lambda: gccr.exact_shape(0.0), "length_m"),
    (lambda: gccr.sam_moment_nm(-1.0), "length_m"),
    (lambda: gccr.sam_moment_nm([0.5, float("nan")]), "finite"),
    (lambda: gccr.tip_load_solution(1e6), "beyond"),
    (lambda: gccr.tip_load_solution(-1.0), ">= 0"),
    (lambda: gccr.tip_load_solution(0.5, 4.0), "curls the tip past vertical"),
    (lambda: gccr.tip_load_solution(0.5, 4.0, sense="aiding"), "past"),
    (lambda: gccr.tip_load_solution(float("nan")), "finite"),
    (lambda: gccr.cable_stretch_rate(-0.1), "d_m"),
    (lambda: gccr.cable_bend_rate(4.0), "theta0_rad"),
    (lambda: gccr.stiffness_enhancement(3.0, 0.0), "> 0"),
    (lambda: gccr.stiffness_kr(0.5, 0.0), "zero deflection"),
])
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_ei_must_be_positive_in_params():
    data = {f.name: getattr(P, f.name) for f in dataclasses.fields(P)}
    with pytest.raises(ValueError, match="ei_nm2"):
        gccr.paper_shape(0.5, gccr.load_gccr_params({**data, "ei_nm2": 0.0}))


# ------------------------------------------------------------------ the predictions printout (bench demo)

def test_predictions_printout_has_the_three_prototypes():
    import io

    from bench.analysis.predictions import predictions_text, print_predictions

    buf = io.StringIO()
    print_predictions(buf)
    text = buf.getvalue()
    assert "GCCR" in text and "Notched" in text and "cylinder" in text
    a_mm = 1e3 * gccr.paper_shape(0.75).a_m
    assert f"{a_mm:.1f}" in text  # the table shows the model's number
    assert "87.1 %" in text and "10.4 %" in text
    assert predictions_text() == text.rstrip("\n")


def test_params_built_in_code_are_checked_too():
    with pytest.raises(ValueError, match="ei_nm2"):
        _with(ei_nm2=-0.4)
    with pytest.raises(ValueError, match="mu"):
        _with(mu=float("nan"))


@pytest.mark.parametrize("sam", [True, False])
def test_sag_grows_with_length(sam):
    L = np.linspace(0.2, 0.75, 12)
    paper = [gccr.paper_shape(x, sam=sam, n_points=2).a_m for x in L]
    exact = [gccr.exact_shape(x, sam=sam, n_points=2).a_m for x in L[::3]]
    assert np.all(np.diff(paper) > 0) and np.all(np.diff(exact) > 0)


def test_loads_beyond_the_range_are_refused():
    with pytest.raises(ValueError, match="beyond"):
        gccr.paper_shape(0.75, tip_load_n=1e4)
    with pytest.raises(ValueError):
        gccr.exact_shape(0.75, tip_load_n=1e4)
