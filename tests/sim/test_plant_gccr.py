"""GCCR plant (paper 000): the elastica with rod–disk friction (SAM), against independent
references (models.elastica, the friction-free limits) and the paper's qualitative §5.4 results."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from drivers.sim.plants import make_plant
from models.elastica import solve_cantilever
from models.metrics import hysteresis, linear_stiffness

G = 9.81
EI = 0.4565      # 000 Table 2 with docs/errata.md#000-table-2: the plant's true EI
TIP_KG = 0.007   # the plant's guided-end mass
LOADS = np.linspace(0.0, 0.5, 6)


def rods(length_m, l0=0.2, bend_mm=0.0):
    p = (length_m - l0) * 1000.0
    return {"rod_1": p + bend_mm, "rod_2": p - 2 * bend_mm, "rod_3": p + bend_mm}


def grown(truth=None, sam=True, length_m=0.75):
    """As the experiments do: SAM set at L0, the rods grow the robot in 10 mm ticks, stop."""
    p = make_plant("gccr", {**(truth or {}), "sam_engaged": False})
    p.step(0.0, 0.01, rods(0.2))
    p.operator("sam", engaged=sam)
    for L in np.arange(0.2, length_m, 0.01)[1:]:
        p.step(0.0, 0.01, rods(L))
    for _ in range(2):
        p.step(0.0, 0.01, rods(length_m))
    return p


def sag(p):
    return -p.tip_m()[1]


def cycle(p):
    """Tip deflection ΔX on loading and unloading (0 → 0.5 N → 0), as in Fig 13."""
    a0 = sag(p)
    up, dn = [], []
    for f in LOADS:
        p.operator("hang_load", load_n=float(f))
        up.append(sag(p) - a0)
    for f in LOADS[::-1]:
        p.operator("hang_load", load_n=float(f))
        dn.append(sag(p) - a0)
    return np.array(up), np.array(dn[::-1])


def gap_and_k(p):
    up, dn = cycle(p)
    return hysteresis(LOADS, up, LOADS, dn)["max_gap"], linear_stiffness(LOADS, up, min_load=0.1)[0]


def test_sam_disengaged_without_residual_friction_is_the_exact_elastica():
    p = make_plant("gccr", {"sam_engaged": False, "ei_nm2": 0.25, "residual_friction_n": 0.0,
                            "tip_mass_kg": 0.0})
    p.step(0.0, 0.01, rods(0.6))
    p.operator("hang_load", load_n=0.3)
    r = solve_cantilever(0.6, 0.25, weight_n_per_m=0.17 * G, tip_force_n=(0.0, -0.3), n_points=41)
    np.testing.assert_allclose(p.centerline_robot_m(), np.column_stack([r.x_m, r.y_m]), atol=1e-12)
    assert p.forces_n() == {"tip": 0.3}
    assert p.tip_rpy_rad()[1] == pytest.approx(r.theta_rad[-1])


def _elastica(length_m=0.75, ei=EI, load_n=0.0, tip_mass_kg=TIP_KG):
    return solve_cantilever(length_m, ei, weight_n_per_m=0.17 * G,
                            tip_force_n=(0.0, -load_n - tip_mass_kg * G))


def test_disks_sliding_along_the_rods_give_the_friction_free_grown_shape():
    """SAM off (or growth_slides): growth pushes every rod through the disks, the friction
    slides axially with no net moment (Σ y_i = 0): the grown shape is the elastica."""
    r = _elastica()
    for truth, sam in (({}, False), ({"growth_slides": True}, True)):
        p = grown(truth, sam=sam)
        assert p.tip_m() == pytest.approx((r.x_m[-1], r.y_m[-1]), abs=5e-4)


def test_friction_free_sam_matches_the_elastica_within_discretisation():
    p = grown({"mu": 0.0, "residual_friction_n": 0.0})
    p.operator("hang_load", load_n=0.5)
    r = _elastica(load_n=0.5)
    assert p.tip_m() == pytest.approx((r.x_m[-1], r.y_m[-1]), abs=5e-4)
    up, dn = cycle(p)
    assert np.max(np.abs(up - dn)) < 1e-8          # no friction, no hysteresis


def test_fig13_loop_at_075m_sam_stiffens_and_adds_hysteresis():
    g_sam, k_sam = gap_and_k(grown(sam=True))
    g_off, k_off = gap_and_k(grown(sam=False))
    # paper 000 §5.4, Fig 13: 26.3 mm with SAM, 5.2 mm without (±25 %); +79.6 % linear stiffness
    # above 0.1 N (±25 %)
    assert 0.75 * 26.3e-3 < g_sam < 1.25 * 26.3e-3
    assert 0.75 * 5.2e-3 < g_off < 1.25 * 5.2e-3
    assert 0.75 * 1.796 < k_sam / k_off < 1.25 * 1.796
    # without SAM: the elastica's own slope (the residual friction changes it by < 5 %)
    r0, r = _elastica(), [_elastica(load_n=f) for f in LOADS]
    k_el = linear_stiffness(LOADS, np.array([r0.y_m[-1] - x.y_m[-1] for x in r]), min_load=0.1)[0]
    assert k_off == pytest.approx(k_el, rel=0.05)


def compensation(truth=None, free=None):
    """CD_e: tip sag grown without SAM − grown with SAM (000 Table 4)."""
    return (sag(grown(truth, sam=False)) if free is None else free) - sag(grown(truth, sam=True))


def test_sam_holds_back_the_sag_while_growing_like_table_4():
    """The clamped disks ride on the rods: the friction resists the bending slide while the robot
    grows (CD_e = 69 mm in 000 Table 4, ±25 %); with the disks sliding along the rods
    (growth_slides, the pre-issue-14 kinematics) the growth saturates every rod in the same
    sense, the friction carries no moment and the compensation vanishes."""
    assert 0.75 * 0.069 < compensation() < 1.25 * 0.069
    assert compensation({"growth_slides": True}) == pytest.approx(0.0, abs=1e-9)


def test_compensation_grows_with_the_spring_constant_and_vanishes_with_mu():
    off = grown(sam=False)        # SAM off: neither k_s nor μ acts (slack cables)
    free = sag(off)
    cd = [compensation({"spring_k_n_per_m": ks}, free) for ks in (0.0, 10.0, 25.0, 43.8)]
    assert cd[0] == pytest.approx(0.0, abs=1e-9)              # no tension, no SAM friction
    assert np.all(np.diff(cd) > 1e-3)
    cm = [compensation({"mu": mu}, free) for mu in (0.0, 1e-4, 0.03)]
    assert cm[0] == pytest.approx(0.0, abs=1e-9) and cm[1] == pytest.approx(0.0, abs=1e-9)
    assert 0.0 < cm[2] < cd[3]
    # the stiffening follows the tension too; k_s = 0 leaves only the residual friction
    k = [gap_and_k(grown({"spring_k_n_per_m": ks}))[1] for ks in (0.0, 20.0, 43.8)]
    _, k_off = gap_and_k(off)
    assert k[0] == pytest.approx(k_off, rel=1e-9) and k[0] < k[1] < k[2]


def test_miscalibrated_preset_is_the_pre_issue_14_plant():
    """drivers/sim/presets.py "miscalibrated": EI 0.30, no compensation, gaps ≈ 18 / 5 mm."""
    from drivers.sim.presets import PRESETS

    t = PRESETS["miscalibrated"].sim["plants"]["gccr"]
    assert compensation(t) == pytest.approx(0.0, abs=1e-9)
    r = _elastica(ei=0.30)
    assert grown(t).tip_m() == pytest.approx((r.x_m[-1], r.y_m[-1]), abs=5e-4)
    g_sam, k_sam = gap_and_k(grown(t, sam=True))
    g_off, k_off = gap_and_k(grown(t, sam=False))
    assert 0.015 < g_sam < 0.02 and 0.004 < g_off < 0.006 and 1.3 < k_sam / k_off < 1.6


def test_sam_is_never_less_stiff_and_gains_with_length():
    """000 Fig 12b: the spring tension F_c grows with L − L0, so does the SAM's gain."""
    enh = []
    for length_m in (0.2, 0.35, 0.55):
        k = {}
        for sam in (True, False):
            p = grown(sam=sam, length_m=length_m)
            a0 = sag(p)
            p.operator("hang_load", load_n=0.5)
            k[sam] = 0.5 / (sag(p) - a0)
        enh.append(k[True] / k[False] - 1)
    assert 0 < enh[0] < enh[1] < enh[2]


def test_clamp_force_and_friction_follow_eq_3_to_5():
    p = grown(length_m=0.75)
    fc = 43.8 * (0.871 * 0.55 + 0.005)
    assert p.clamp_force_n() == pytest.approx(fc, rel=1e-12)
    t = p.truth()
    assert t["rod_friction_now_n"] == pytest.approx(t["friction_efficiency"] * 0.128 * fc, rel=1e-12)
    # section slip moment Σ|y_i| f_max = 2 r f_max (+ residual)
    m_f = 2 * 0.05 * (t["rod_friction_now_n"] + t["residual_friction_n"])
    assert t["friction_moment_now_nm"] == pytest.approx(m_f, rel=1e-12)
    p.operator("sam", engaged=False)
    assert p.truth()["rod_friction_now_n"] == 0.0


def test_rod_difference_bends_the_robot():
    p = make_plant("gccr", {"sam_engaged": False, "xi_kg_per_m": 0.0, "tip_mass_kg": 0.0,
                            "residual_friction_n": 0.0})
    p.step(0.0, 0.01, rods(0.5, bend_mm=-5.0))
    # ΔL_i = −r θ0 cos ψ_i: rods 1, 3 (cos ψ = 1/2) shorter by 5 mm, rod 2 (cos π = −1) longer by 10 mm
    # θ_up = −(2/(3r)) Σ ΔL_i cos ψ_i = −(2/0.15)(−0.0025 − 0.010 − 0.0025) = 0.2 rad: a circle
    th = p.tip_rpy_rad()[1]
    assert th == pytest.approx(0.2, rel=1e-9)
    x, y = p.tip_m()
    assert (x, y) == pytest.approx((0.5 / 0.2 * math.sin(0.2), 0.5 / 0.2 * (1 - math.cos(0.2))), abs=1e-9)
    assert p.markers_robot_m().shape[1] == 3


def test_friction_resists_bending_by_the_rods():
    """Rods 1, 3 pulled in and rod 2 pushed out slide in opposite senses: their friction
    gives a net moment against the imposed bend (less bend than friction-free)."""
    th = {}
    for mu in (0.0, 0.128):
        p = make_plant("gccr", {"xi_kg_per_m": 0.0, "tip_mass_kg": 0.0, "mu": mu, "residual_friction_n": 0.0})
        for b in np.linspace(0.0, -5.0, 11)[1:]:
            p.step(0.0, 0.01, rods(0.5, bend_mm=b))
        th[mu] = p.tip_rpy_rad()[1]
    assert th[0.0] == pytest.approx(0.2, rel=0.02)          # discrete rod: last segment angle
    assert 0.0 < th[0.128] < th[0.0]


def test_deterministic():
    a, b = grown(), grown()
    for p in (a, b):
        cycle(p)
    np.testing.assert_array_equal(a.markers_robot_m(), b.markers_robot_m())


def test_markers_equal_arc_spacing():
    p = make_plant("gccr")
    p.step(0.0, 0.01, rods(0.45))
    m = p.markers_robot_m()
    d = np.hypot(*np.diff(m[:, :2], axis=0).T)
    assert len(m) == 10 and np.all(m[:, 2] == 0.05)
    assert np.allclose(d, 0.05, atol=2e-4)
    assert np.allclose(m[0, :2], 0.0)


def test_bad_input():
    with pytest.raises(ValueError, match=r"\[sim.plants.gccr\] unknown key"):
        make_plant("gccr", {"bogus": 1})
    with pytest.raises(ValueError, match="presliding_strain"):
        make_plant("gccr", {"presliding_strain": 0.0})
    with pytest.raises(ValueError, match="stop_relaxation"):
        make_plant("gccr", {"stop_relaxation": 1.5})
    p = make_plant("gccr")
    with pytest.raises(ValueError, match="hang_load"):
        p.operator("hang_load", load_n=-1)
    with pytest.raises(ValueError, match="engaged"):
        p.operator("sam")
    with pytest.raises(ValueError, match="unknown operator action"):
        p.operator("dance")


@pytest.mark.parametrize("action,kw,match", [
    ("sam", {"engaged": "maybe"}, "engaged=True or False"),
    ("sam", {"engaged": 1}, "engaged=True or False"),
    ("sam", {"engaged": None}, "engaged=True or False"),
    ("sam", {"engaged": True, "force": 2}, "unknown: force"),
    ("hang_load", {"load_n": "0.3"}, "finite number"),
    ("hang_load", {"load_n": True}, "finite number"),
    ("hang_load", {"load_n": None}, "finite number"),
    ("hang_load", {}, "finite number"),
    ("hang_load", {"load_n": float("nan")}, "finite number"),
    ("hang_load", {"load_n": float("inf")}, "finite number"),
    ("hang_load", {"load_n": 0.3, "mass_kg": 1}, "unknown: mass_kg"),
])
def test_operator_refuses_values_that_are_not_real(action, kw, match):
    p = make_plant("gccr")
    before = (p.sam, p.load_n)
    with pytest.raises(ValueError, match=match):
        p.operator(action, **kw)
    assert (p.sam, p.load_n) == before


def test_operator_accepts_real_values():
    p = make_plant("gccr")
    p.operator("sam", engaged=np.bool_(False))
    p.operator("hang_load", load_n=np.float64(0.2))
    p.operator("hang_load", load_n=0)
    assert p.sam is False and p.load_n == 0.0 and isinstance(p.load_n, float)


def test_paper_consistency_numbers_in_docs():
    """docs/paper-consistency.md: every number quoted there, recomputed."""
    import dataclasses

    from bench.experiments import _gccr as g
    from bench.experiments.sam_effect import TABLE4
    from bench.experiments.shape_vs_length import TABLE3
    from models.gccr import (
        compensation_distance_m,
        kr_of_reading,
        load_gccr_params,
        paper_shape,
        spring_force_n,
    )

    doc = (Path(__file__).parents[2] / "docs" / "paper-consistency.md").read_text(encoding="utf-8")
    # 1: the maximum error ratio, 5.65 % (abstract) is neither table row over 0.75 m
    assert round(0.042 / 0.75 * 100, 2) == 5.60 and round(0.051 / 0.75 * 100, 2) == 6.80
    assert round(5 / 0.018 / 1000, 3) == 0.278
    # 2.1: eq 22 under its two readings
    k_min, ei_min = g.kr_secant_minimum()
    assert round(k_min, 2) == 3.14 and round(ei_min, 3) == 0.218
    for ei, k, kt in ((0.19, 3.17, 1.09), (0.2177, 3.14, 1.16), (0.30, 3.30, 1.40), (0.4565, 4.03, 1.89),
                      (1.0, 7.48, 3.78)):
        assert round(g.kr_secant_nosam(ei), 2) == k and round(g.kr_secant_nosam(ei, reading="total"), 2) == kt
    p = load_gccr_params()
    assert round(kr_of_reading(0.75, p, reading="total", model="paper", sam=False), 2) == 1.71
    assert round(kr_of_reading(0.75, p, reading="total", model="exact", sam=False), 2) == 1.89
    assert round(g.ei_for_total_kr(1.77), 2) == 0.42
    assert round(g.ei_for_total_kr(1.77, model="paper"), 2) == 0.48
    assert round(g.ei_for_total_kr(1.77, tip_mass_kg=0.007), 2) == 0.45
    # 2.3: the setup offset at 0.20 m, Table 4 with a common offset
    assert round(paper_shape(0.20, p, tip_load_n=0.0, sam=True, n_points=11).a_m * 1000, 2) == 0.97
    o, a_s = g.table4_common_offset_mm()
    assert round(o, 1) == 16.9 and round(a_s, 1) == 12.4
    # 2.4: the misprinted "%" cells (and only those)
    bad_pct = {L for L, (ee, eel, _, _) in TABLE3.items() if g.pct_note(ee, eel).startswith("misprint")}
    assert bad_pct == {0.20, 0.35, 0.75}
    assert not any(g.pct_note(ae, ael).startswith("misprint") for _, _, ae, ael in TABLE3.values())
    assert [g.pct_note(*TABLE4[s][0.75][:2]).startswith("misprint") for s in (True, False)] == [True, False]
    # 2.5: eq 4 under its two readings
    assert round(float(spring_force_n(0.75, p, dls="printed")), 2) == 7.63
    assert round(float(spring_force_n(0.75, p, dls="cable")), 1) == 20.8
    cds = [compensation_distance_m(0.75, dataclasses.replace(p, sam_dls=d)) * 1000
           for d in ("printed", "cable")]
    assert [round(c) for c in cds] == [81, 236]
    for s in ("**3.14 N/m**", "EI = 0.218", "**1.71 N/m**", "**1.89 N/m**", "EI = **0.42**", "**0.48** N m²",
              "o = **16.9 mm**", "Δa_s = 12.4 mm", "**7.63 N**", "**20.8 N**", "0.042 / 0.75 = 5.60 %",
              "0.278 N/mm", "0.97 mm"):
        assert s in doc, s


def test_only_genuine_contradictions_are_paper_inconsistent():
    """The published tables mark "paper inconsistent" only where docs/paper-consistency.md §1 computes a
    genuine internal contradiction; every other published row has a reading or is a plain number."""
    from bench import experiments

    marked = {(n, k) for n in experiments.names() for k, pub in (experiments.get(n).published or {}).items()
              if pub.inconsistent}
    assert marked == {("shape-vs-length", "AE_L_max")}


def test_report_marks_paper_inconsistent_rows(tmp_path):
    from bench.analysis.report import write_report
    from bench.analysis.score import Scores
    from bench.experiments import _gccr as g

    s = Scores("shape-vs-length")
    s.add("AE_L_max", 0.66, "%", paper=5.65, paper_consistent=False, paper_note=g.AE_L_MAX_NOTE)
    s.add("k_r_total@0.75m_nosam", 1.8, "N/m", paper=1.77, u_run=0.02, reading=g.READING_TOTAL)
    d = s.as_dict()
    first = d["measurements"][0]
    assert first["paper_consistent"] is False and "6.82 %" in first["paper_note"]
    assert "paper_consistent" not in d["measurements"][1]      # consistent rows keep their JSON shape
    (tmp_path / "shape-vs-length.scores.json").write_text(json.dumps(d), encoding="utf-8")
    text = write_report(tmp_path).read_text(encoding="utf-8")
    row = [ln for ln in text.splitlines() if ln.startswith("| shape-vs-length | AE_L_max |")][0]
    assert "**paper inconsistent**" in row and "5.65 %" in row
    row = [ln for ln in text.splitlines() if ln.startswith("| shape-vs-length | k_r_total@0.75m_nosam |")][0]
    assert "inconsistent" not in row and "agrees" in row and "total tip deflection" in row


def test_sam_effect_diagnostic_shows_the_friction_holding_the_sag(tmp_path):
    """The sam-effect report's diagnostic: the plant's rod–disk state along the robot after growth."""
    from bench.experiments.sam_effect import plot_friction_state
    from drivers.sim.plants.gccr import friction_after_growth

    st = friction_after_growth(make_plant("gccr").truth(), 0.2, 0.75)
    on, off = st["sam"], st["nosam"]
    assert on["rides"] and not off["rides"]
    u = np.asarray(on["utilisation"])
    assert u.shape == (3, 40) and np.all(np.abs(u) <= on["static_ratio"] + 1e-9)
    assert np.all(u[[0, 2]] > 0.99)               # rods above the neutral axis slip against the sag
    assert np.all(np.asarray(off["utilisation"]) == 0.0)      # slack cables: no SAM friction
    assert 0.75 * 0.069 < off["tip_sag_m"] - on["tip_sag_m"] < 1.25 * 0.069
    assert friction_after_growth({}, 0.2, 0.75) == {}           # a real bench's log: no plant truth
    rec = {"fixture": "gccr", "plant": make_plant("gccr").truth(), "seed": 1}   # as the sim bench records it
    assert friction_after_growth(rec, 0.2, 0.75)["sam"]["utilisation"] == on["utilisation"]
    assert Path(plot_friction_state(st, tmp_path, "sam-effect")).exists()


def test_sim_presets_and_one_spelling():
    from common.errors import ConfigError
    from drivers.config import load_sim_config
    from drivers.sim.presets import apply_preset, names

    assert names() == ["nominal", "miscalibrated"]
    base = load_sim_config()
    assert apply_preset(base, None) is base
    mis = apply_preset(base, "miscalibrated")
    assert mis.sim["plants"]["gccr"]["ei_nm2"] == 0.30 and mis.sim["seed"] == base.sim["seed"]
    assert apply_preset(base, "nominal").sim == base.sim
    with pytest.raises(ConfigError, match="unknown sim preset 'bogus'.*miscalibrated"):
        apply_preset(base, "bogus")
    # one spelling per quantity: another one is an unknown key that names the plant's own
    p = make_plant("gccr", {"spring_k_n_per_m": 20.0, "mu": 0.1, "ei_nm2": 0.4})
    assert (p.t.spring_k_n_per_m, p.t.mu, p.t.ei_nm2) == (20.0, 0.1, 0.4)
    with pytest.raises(ValueError, match=r"\[sim.plants.gccr\] unknown key 'spring_k_n_m' \(did you mean "
                                         r"'spring_k_n_per_m'\?\)"):
        make_plant("gccr", {"spring_k_n_m": 20.0})
