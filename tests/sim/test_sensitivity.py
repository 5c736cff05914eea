"""The plant-sensitivity tables (bench/experiments/NAME.sensitivity.json) describe the current plant.

A table is the plant's uncertainty of every compared figure (`bench.campaigns.sensitivity`): stale, it
would put a wrong u_plant on the report's rows. Each stored table must be of the plant's default truth and
READINGS, cover the experiment's published rows, and one of its rows is recomputed (the plant alone, the
7 g end mass at ±30 %)."""

from __future__ import annotations

import pytest

from bench import experiments
from bench.analysis.paper_compare import plant_uncertainty
from bench.campaigns.plant_only import run_on_plant
from bench.campaigns.sensitivity import check_current, plant_readings

GCCR = ["hysteresis", "sam-effect", "shape-vs-length", "stiffness"]


@pytest.mark.parametrize("name", GCCR)
def test_every_gccr_experiment_has_a_current_table(name):
    e = experiments.get(name)
    assert e.sensitivity is not None, f"bench plant-sensitivity {name} --write"
    assert check_current(e.sensitivity, e) == []
    assert set(e.sensitivity["readings"]) == set(plant_readings("gccr")) and len(plant_readings("gccr")) == 7
    for row in e.published:  # every published figure the plant gives has a plant uncertainty
        if row in e.sensitivity["rows"]:
            assert plant_uncertainty(e.sensitivity, row) is not None


def test_a_stored_row_is_what_the_plant_gives():
    e = experiments.get("sam-effect")
    t = e.sensitivity
    m = t["truth"]["tip_mass_kg"]
    for key, f in (("minus", 0.7), ("plus", 1.3)):
        s, _ = run_on_plant(e, truth={"tip_mass_kg": m * f})
        v = s.get("EE_d@0.75m_nosam").value
        assert v == pytest.approx(t["rows"]["EE_d@0.75m_nosam"][key]["tip_mass_kg"], rel=1e-6, abs=1e-9)
