"""Physics checks of the simulated bench's plants against independent references."""

import math

import numpy as np
import pytest

from drivers.sim.plants import make_plant

G = 9.81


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
        up.append(p.forces_n()["cylinder_cell"])
    dn = []
    for x in xs[::-1]:
        p.step(0.0, 0.01, {"cylinder": x})
        dn.append(p.forces_n()["cylinder_cell"])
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
    k_true = p.truth()["spring_k_n_per_m"]
    assert k_true != 43.8 and abs(k_true / 43.8 - 1) < 0.1
    assert make_plant("spring", seed=3).truth() == p.truth()
    xs = np.linspace(5.0, 60.0, 12)
    f = []
    for x in xs:
        p.step(0.0, 0.01, {"spring": x})
        f.append(p.forces_n()["spring_cell"])
    assert np.polyfit(xs / 1000, f, 1)[0] == pytest.approx(k_true, rel=1e-9)
    p.step(0.0, 0.01, {"spring": 1.0})
    assert p.forces_n()["spring_cell"] == 0.0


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
