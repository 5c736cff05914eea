"""Experiments on the CANopen sim config give the bench protocol's verdicts, scores within sensor noise;
the log records the CANopen traffic and attaches the EDS of every node (node ids in the names)."""

from __future__ import annotations

import pytest

from bench.record import open_log
from bench.running.runner import run_experiment
from drivers.config import DRIVERS_DIR

CANOPEN = str(DRIVERS_DIR / "bench.cia402.sim.toml")
SHORT = {
    "spring-calibration": {"points": 4, "settle_s": 0.1, "capture_s": 0.1},
    # the cylinder behind the 2 N/µm fixture is resolved to the tolerance (stiffness_cylinder_resolution)
    # with the default force range and 0.1 s captures; shorter ones leave it borderline on one protocol
    "cylinder-stiffness": {"settle_s": 0.05, "capture_s": 0.1},
}
#: scores compared: relative tolerance (a few times the sensors' noise over the captures)
COMPARED = {
    "spring-calibration": {"k_s": 0.005, "k_s_vs_truth": None, "r2": 1e-4},
    "cylinder-stiffness": {"stiffness_vs_truth": None, "backlash_error": None},
}


def _scores(out):
    return {m.name: m for m in out.scores.measurements}


@pytest.mark.parametrize("name", list(SHORT))
def test_same_verdicts_as_the_bench_protocol(name, tmp_path):
    co = run_experiment(
        name,
        sim=True,
        config=CANOPEN,
        seed=7,
        out_dir=tmp_path / "co",
        overrides=SHORT[name],
        progress=False,
        print_fn=lambda *a: None,
    )
    bp = run_experiment(
        name,
        sim=True,
        seed=7,
        out_dir=tmp_path / "bp",
        overrides=SHORT[name],
        progress=False,
        print_fn=lambda *a: None,
    )
    assert co.scores.verdict == bp.scores.verdict
    mc, mb = _scores(co), _scores(bp)
    assert {n: m.verdict for n, m in mc.items()} == {n: m.verdict for n, m in mb.items()}
    for key, rel in COMPARED[name].items():
        if rel is not None:
            assert mc[key].value == pytest.approx(mb[key].value, rel=rel), key
    log = open_log(co.log_path)
    assert log.complete
    eds = sorted(n for n in log.attachments if n.startswith("canopen/"))
    assert eds and all(n.endswith(".eds") and "-node" in n for n in eds)
    assert log.attachments[eds[0]].startswith(b"; Generic CiA")
    cfg = log.metadata["bench_config"]
    assert {a["protocol"] for a in cfg["actuators"].values()} == {"cia402"}
    assert any(t.startswith("/can/") for t in log.topics)
