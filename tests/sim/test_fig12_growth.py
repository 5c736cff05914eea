"""000 Fig 12's protocol carries the load through the growth: what it shows of the SAM depends on how
the disks move while growing (docs/paper-consistency.md §2.2). With the SAM's disks clamped (the default
plant) the growth locks the friction into the sagging shape: a gain. With the disks sliding along the
rods as it grows (`growth_slides`, the `miscalibrated` preset's plant) the friction carries no moment:
no gain under Fig 12's protocol, while the bench's protocol (loaded after the growth) keeps one."""

from __future__ import annotations

import pytest

from bench import experiments
from bench.campaigns.plant_only import run_on_plant

PARAMS = {"protocols": ["fig12", "bench"]}


@pytest.fixture(scope="module")
def stiffness():
    return experiments.get("stiffness")


def _gains(e, truth):
    s, _ = run_on_plant(e, PARAMS, truth=truth)
    return {n: s.get(n).value for n in ("enhancement_fig12@0.75m", "enhancement_total_fig12@0.75m",
                                        "enhancement@0.75m", "enhancement_total@0.75m")}


def test_clamped_disks_keep_a_gain_under_fig12(stiffness):
    g = _gains(stiffness, {})
    assert g["enhancement_total_fig12@0.75m"] > 20.0 and g["enhancement_fig12@0.75m"] > 2.0
    assert g["enhancement@0.75m"] > 50.0


def test_sliding_disks_lose_it_under_fig12_but_not_under_the_bench_protocol(stiffness):
    g = _gains(stiffness, {"growth_slides": True})
    assert abs(g["enhancement_total_fig12@0.75m"]) < 1e-6 and abs(g["enhancement_fig12@0.75m"]) < 1e-6
    assert g["enhancement@0.75m"] > 50.0 and g["enhancement_total@0.75m"] > 10.0
