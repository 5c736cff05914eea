"""cylinder-stiffness can fail: a cylinder 30 % softer than 004 eq 13 fails, the nominal one passes.

The load cell's fixture (2 N/µm) is in series with the cylinder (≈ 500 N/µm): the chain's slope hardly
sees the cylinder, so the experiment calibrates the fixture out with a reference cylinder first and scores
the cylinder alone (issue 21)."""

from __future__ import annotations

import pytest

from bench.running.runner import run_experiment

#: every compliance of 004 eq 13 scaled so the cylinder is 30 % softer (1/K scales by 1/0.7)
SOFT = {"k_rod_n_per_um": 0.7, "k_nut_n_per_um": 0.7, "k_bearing_n_per_um": 0.7, "screw_modulus_pa": 0.7}


def _run(tmp_path, truth=None, **over):
    from drivers.sim.plants.cylinder import CylinderTruth

    base = CylinderTruth()
    plant = {k: getattr(base, k) * f for k, f in (truth or {}).items()}
    ov = [f"{k}={v}" for k, v in over.items()]
    out = run_experiment("cylinder-stiffness", sim=True, seed=3, demo=True, out_dir=tmp_path, overrides=ov,
                         print_fn=lambda *_: None, sim_plants={"cylinder": plant} if plant else None)
    return {m.name: m for m in out.scores.measurements}, out.scores


@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("nominal"))


@pytest.fixture(scope="module")
def softer(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("softer"), SOFT)


def test_nominal_cylinder_passes_and_is_recovered(nominal):
    m, s = nominal
    assert m["stiffness_cylinder_vs_model"].verdict == "pass"
    assert m["stiffness_cylinder_resolution"].verdict == "pass"        # the bench resolves the cylinder
    assert m["stiffness_cylinder_vs_truth"].verdict == "pass"          # within 2σ of the plant's truth
    # on the simulated bench the plant is eq 13 itself: the model check holds by construction there
    assert m["stiffness_cylinder_vs_model"].by_construction


def test_softer_cylinder_fails(softer):
    m, s = softer
    truth = s.truth["cylinder_stiffness_n_per_um"] if "cylinder_stiffness_n_per_um" in s.truth else \
        s.truth["plant"]["cylinder_stiffness_n_per_um"]
    assert m["stiffness_cylinder_vs_model"].value == pytest.approx(30.0, abs=6.0)
    assert m["stiffness_cylinder_vs_model"].verdict == "fail" and s.verdict == "fail"
    assert abs(m["stiffness_cylinder"].value - truth) <= 2 * m["stiffness_cylinder"].u_run
    # the chain (fixture in series) moves by well under the tolerance: it alone could not fail
    assert m["stiffness_vs_model"].value < 2.0


def test_a_fixture_known_to_1_pct_cannot_resolve_the_cylinder(tmp_path):
    """fixture_calibration = given with the pad known to 1 %: the bench says it cannot resolve the cylinder
    (its 2σ is far above the tolerance) instead of passing it."""
    m, _ = _run(tmp_path, fixture_calibration="given", step_um=20.0)
    assert "measured separately" in m["fixture_stiffness"].doc
    res = m["stiffness_cylinder_resolution"]
    assert res.verdict == "fail" and res.value > 100
