"""Physics checks of the simulated bench's plants against independent references."""

import math

import numpy as np
import pytest

from drivers.sim.plants import make_plant
from models.elastica import solve_cantilever

G = 9.81


def rods(length_m, l0=0.2, bend_mm=0.0):
    p = (length_m - l0) * 1000.0
    return {"rod_1": p + bend_mm, "rod_2": p - 2 * bend_mm, "rod_3": p + bend_mm}


# ---------------------------------------------------------------- GCCR

def loop(plant, loads):
    up, dn = [], []
    for f in loads:
        plant.operator("hang_load", load_n=f)
        up.append(-plant.tip_m()[1])
    for f in loads[::-1]:
        plant.operator("hang_load", load_n=f)
        dn.append(-plant.tip_m()[1])
    return np.array(up), np.array(dn[::-1])


def test_gccr_sam_disengaged_is_the_exact_elastica():
    p = make_plant("gccr", {"sam_engaged": False, "ei_nm2": 0.25})
    p.step(0.0, 0.01, rods(0.6))
    p.operator("hang_load", load_n=0.3)
    r = solve_cantilever(0.6, 0.25, weight_n_per_m=0.17 * G, tip_force_n=(0.0, -0.3), n_points=41)
    np.testing.assert_allclose(p.centerline_robot_m(), np.column_stack([r.x_m, r.y_m]), atol=1e-12)
    assert p.forces_n() == {"tip": 0.3}
    assert p.tip_rpy_rad()[1] == pytest.approx(r.theta_rad[-1])


def test_gccr_friction_free_sam_matches_elastica_within_discretisation():
    p = make_plant("gccr", {"mu": 0.0})
    p.step(0.0, 0.01, rods(0.75))
    p.operator("hang_load", load_n=0.5)
    r = solve_cantilever(0.75, 0.30, weight_n_per_m=0.17 * G, tip_force_n=(0.0, -0.5))
    assert p.tip_m() == pytest.approx((r.x_m[-1], r.y_m[-1]), abs=5e-4)


def test_gccr_hysteresis_grows_with_spring_tension_and_vanishes_without_friction():
    loads = np.linspace(0.0, 0.5, 6)
    gaps = []
    for k_s in (0.0, 20.0, 43.8, 80.0):
        p = make_plant("gccr", {"spring_k_n_per_m": k_s, "sam_engaged": False})
        p.step(0.0, 0.01, rods(0.75))
        p.operator("sam", engaged=True)
        up, dn = loop(p, loads)
        gaps.append(np.max(np.abs(up - dn)))
    assert gaps[0] < 1e-8
    assert gaps[1] < gaps[2] < gaps[3]
    assert 0.010 < gaps[2] < 0.040        # the paper's order: 26.3 mm at 0.75 m, 0.5 N


def test_gccr_sam_stiffens_the_load_response():
    loads = np.linspace(0.0, 0.5, 6)
    k = {}
    for sam in (False, True):
        p = make_plant("gccr", {"sam_engaged": False})
        p.step(0.0, 0.01, rods(0.75))
        p.operator("sam", engaged=sam)
        up, _ = loop(p, loads)
        k[sam] = 0.5 / (up[-1] - up[0])
    assert k[True] > 1.02 * k[False]


def test_gccr_rod_difference_bends_the_robot():
    p = make_plant("gccr", {"sam_engaged": False, "xi_kg_per_m": 0.0})
    p.step(0.0, 0.01, rods(0.5, bend_mm=-5.0))
    # ΔL_i = −r θ0 cos ψ_i: rods 1, 3 (cos ψ = 1/2) shorter by 5 mm, rod 2 (cos π = −1) longer by 10 mm
    # θ_up = −(2/(3r)) Σ ΔL_i cos ψ_i = −(2/0.15)(−0.0025 − 0.010 − 0.0025) = 0.2 rad: a circle
    th = p.tip_rpy_rad()[1]
    assert th == pytest.approx(0.2, rel=1e-9)
    x, y = p.tip_m()
    assert (x, y) == pytest.approx((0.5 / 0.2 * math.sin(0.2), 0.5 / 0.2 * (1 - math.cos(0.2))), abs=1e-9)
    assert p.markers_robot_m().shape[1] == 3


def test_gccr_markers_equal_arc_spacing():
    p = make_plant("gccr")
    p.step(0.0, 0.01, rods(0.45))
    m = p.markers_robot_m()
    d = np.hypot(*np.diff(m[:, :2], axis=0).T)
    assert len(m) == 10 and np.all(m[:, 2] == 0.05)
    assert np.allclose(d, 0.05, atol=2e-4)
    assert np.allclose(m[0, :2], 0.0)


def test_gccr_bad_input():
    with pytest.raises(ValueError, match="unknown truth key"):
        make_plant("gccr", {"bogus": 1})
    p = make_plant("gccr")
    with pytest.raises(ValueError, match="hang_load"):
        p.operator("hang_load", load_n=-1)
    with pytest.raises(ValueError, match="unknown operator action"):
        p.operator("dance")


# ---------------------------------------------------------------- friction rig

def test_friction_slip_tensions_and_eq47_recovers_mu():
    from models.notched import friction_coefficient

    p = make_plant("friction")
    p.step(0.0, 0.01, {"friction": 20.0})
    p.operator("hang_weight", mass_kg=0.2)
    for h in (0.09, 0.18, 0.27):
        p.operator("set_height", height_m=h)
        mg = 0.2 * G
        k = p.ratio()
        x = 20.0
        for x in np.arange(20.0, 26.0, 0.05):   # pull
            p.step(0.0, 0.01, {"friction": x})
        f1 = p.forces_n()["tension"]
        assert f1 == pytest.approx(mg / k, rel=1e-12)
        for x in np.arange(26.0, 20.0, -0.05):  # release
            p.step(0.0, 0.01, {"friction": x})
        f2 = p.forces_n()["tension"]
        assert f2 == pytest.approx(mg * k, rel=1e-12)
        a = p.alpha_rad
        assert friction_coefficient(f1, mg, a, a) == pytest.approx(p.mu(), rel=1e-9)
        assert friction_coefficient(f2, mg, a, a) == pytest.approx(p.mu(), rel=1e-9)
    # true μ rises with the angle
    assert p.mu(0.7) > p.mu(0.3)


def test_friction_sticks_between_slip_values():
    p = make_plant("friction")
    p.step(0.0, 0.01, {"friction": 20.0})
    p.operator("hang_weight", mass_kg=0.2)
    for x in np.arange(20.0, 24.0, 0.05):
        p.step(0.0, 0.01, {"friction": x})
    hi = p.forces_n()["tension"]
    p.step(0.0, 0.01, {"friction": x - 0.01})      # small reversal: the cable sticks
    t = p.forces_n()["tension"]
    assert hi - t == pytest.approx(20000.0 * 1e-5, rel=1e-6)


# ---------------------------------------------------------------- cylinder, spring

def test_cylinder_slope_is_series_stiffness_and_dead_band_is_backlash():
    from models.stiffness import series_stiffness

    p = make_plant("cylinder")
    tr = p.truth()
    xs = np.arange(0.0, 3.2, 0.002)
    up = []
    for x in xs:
        p.step(0.0, 0.01, {"cylinder": x})
        up.append(p.forces_n()["cylinder"])
    dn = []
    for x in xs[::-1]:
        p.step(0.0, 0.01, {"cylinder": x})
        dn.append(p.forces_n()["cylinder"])
    up, dn = np.array(up), np.array(dn[::-1])
    sel = up > 20.0
    slope = np.polyfit(xs[sel] * 1000, up[sel], 1)[0]
    k = series_stiffness(tr["k_rod_n_per_um"], tr["k_nut_n_per_um"], tr["k_bearing_n_per_um"],
                         tr["k_screw_n_per_um"], tr["contact_stiffness_n_per_um"])
    assert slope == pytest.approx(k, rel=1e-3)
    assert tr["stiffness_n_per_um"] == pytest.approx(k, rel=1e-9)
    # loading and unloading branches offset by the backlash
    for f in (50.0, 150.0):
        x_up = np.interp(f, up[sel], xs[sel])
        x_dn = np.interp(f, dn[dn > 20.0], xs[dn > 20.0])
        assert (x_up - x_dn) * 1000 == pytest.approx(tr["backlash_um"], abs=0.05)


def test_spring_slope_is_k_s_and_seeded():
    p = make_plant("spring", seed=3)
    k_true = p.truth()["k_n_per_m"]
    assert k_true != 43.8 and abs(k_true / 43.8 - 1) < 0.1
    assert make_plant("spring", seed=3).truth() == p.truth()
    xs = np.linspace(5.0, 60.0, 12)
    f = []
    for x in xs:
        p.step(0.0, 0.01, {"spring": x})
        f.append(p.forces_n()["spring"])
    assert np.polyfit(xs / 1000, f, 1)[0] == pytest.approx(k_true, rel=1e-9)
    p.step(0.0, 0.01, {"spring": 1.0})
    assert p.forces_n()["spring"] == 0.0


# ---------------------------------------------------------------- notched

def test_notched_loading_and_unloading_differ_and_bend_toward_the_cable():
    p = make_plant("notched")
    ang_up = {}
    for x in np.arange(0.0, 9.0, 0.25):
        p.step(0.0, 0.01, {"notched_drive": x})
        ang_up[round(x, 2)] = p.joint_angles_rad().sum()
    tip_loaded = p.markers_robot_m()[-1]
    assert tip_loaded[1] > 0 and p.forces_n()["tension"] == pytest.approx(6.75)
    for x in np.arange(9.0, 4.0, -0.25):
        p.step(0.0, 0.01, {"notched_drive": x})
    assert p.joint_angles_rad().sum() > ang_up[4.0] + 1e-4   # unloading keeps more bend
    # distal joints see less tension on loading (friction): smaller angles
    p2 = make_plant("notched")
    p2.step(0.0, 0.01, {"notched_drive": 7.0})
    th = p2.joint_angles_rad()
    assert np.all(np.diff(th) < 0)
    assert len(p2.markers_robot_m()) == 8


def test_notched_flexure_is_the_exact_elastica_pure_moment_limit():
    """Without friction and axial force the joint angle is the circle M l/EI per strip."""
    p = make_plant("notched", {"mu": 0.0})
    p.step(0.0, 0.01, {"notched_drive": 3.0})
    f = 1.0
    ei = p.ei_strip_nm2
    # the axial compression changes the angle only at second order: compare to 1 %
    assert p.joint_angles_rad()[0] == pytest.approx(0.5 * f * 0.0045 * 0.006 / ei, rel=1e-2)


def test_registry_rejects_unknown_fixture():
    with pytest.raises(ValueError, match="unknown fixture"):
        make_plant("teapot")
    for fx in ("gccr", "notched", "friction", "cylinder", "spring"):
        pl = make_plant(fx, seed=1)
        assert pl.fixture == fx
        import json

        json.dumps(pl.truth())
        assert math.isfinite(sum(pl.forces_n().values()))
