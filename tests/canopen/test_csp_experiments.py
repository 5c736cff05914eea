"""Experiments run unchanged on CiA 402 drives in cyclic synchronous position: the CANopen sim config with
every drive in ``mode = "csp"`` on a 250 Hz SYNC gives profile position's verdicts, scores within the
sensors' noise."""

from __future__ import annotations

import math
import re

import pytest

from bench.record import open_log
from bench.running.runner import run_experiment
from drivers.config import DRIVERS_DIR, load_config

CANOPEN = DRIVERS_DIR / "bench.cia402.sim.toml"
SHORT = {
    "spring-calibration": {"points": 4, "settle_s": 0.1, "capture_s": 0.1},
    # the experiment's own captures: shortened, the cylinder's resolution (2 × its relative uncertainty
    # through the fixture) sat at its limit, so two runs sampling the noise at other instants fell on
    # either side of it (16.0 % and 9.0 %); at full length both resolve it (7.0 % and 6.6 %, limit 10 %)
    "cylinder-stiffness": {},
}
#: scores compared: relative tolerance; None: within 3 combined standard errors (`<name>_stderr`: the two
#: runs sample the sensors' noise at other instants, so their fits differ by that noise)
COMPARED = {
    "spring-calibration": {"k_s": None, "r2": 1e-4},
    "cylinder-stiffness": {"stiffness": 0.02},
}


def csp_config(tmp_path, period_ms: float = 4.0):
    """The CANopen sim config, its bus with a SYNC and every CiA 402 drive in CSP."""
    text = CANOPEN.read_text()
    text = text.replace('[buses.can0]\n', f'[buses.can0]\nsync_period_ms = {period_ms}\n', 1)
    text = re.sub(r'(protocol = "cia402"\n)', r'\1mode = "csp"\n', text)
    p = tmp_path / "bench.csp.toml"
    p.write_text(text)
    cfg = load_config(p)
    assert {a.mode for a in cfg.actuators.values()} == {"csp"}
    return p


@pytest.mark.parametrize("name", list(SHORT))
def test_same_verdicts_as_profile_position(name, tmp_path):
    runs = {}
    for mode, config in (("csp", csp_config(tmp_path)), ("pp", CANOPEN)):
        runs[mode] = run_experiment(name, sim=True, config=str(config), seed=7, out_dir=tmp_path / mode,
                                    overrides=SHORT[name], progress=False, print_fn=lambda *a: None)
    csp, pp = runs["csp"].scores, runs["pp"].scores
    mc = {m.name: m for m in csp.measurements}
    mp = {m.name: m for m in pp.measurements}
    assert mc.keys() == mp.keys()
    assert {n: m.verdict for n, m in mc.items()} == {n: m.verdict for n, m in mp.items()}
    assert csp.verdict == pp.verdict
    for key, rel in COMPARED[name].items():
        if rel is None:
            se = math.hypot(mc[f"{key}_stderr"].value, mp[f"{key}_stderr"].value)
            assert abs(mc[key].value - mp[key].value) <= 3.0 * se, key
        else:
            assert mc[key].value == pytest.approx(mp[key].value, rel=rel), key
    # the drives stood where profile position put them at every capture (within one count)
    held = {}
    for mode, run in runs.items():
        log = open_log(run.log_path)
        try:
            held[mode] = [{k: v for k, v in m.data["mean"].items() if k.endswith("position_mm")}
                          for m in log.messages("/capture")]
        finally:
            log.close()
    assert len(held["csp"]) == len(held["pp"]) > 0
    for c, p in zip(held["csp"], held["pp"], strict=True):
        assert c.keys() == p.keys() and all(c[k] == pytest.approx(p[k], abs=1e-3) for k in c)
    # the CSP run was one: the host's SYNC every 4 ms is in its log, with the targets streamed after it
    log = open_log(runs["csp"].log_path)
    try:
        ids = (0x080, 0x200 + 7, 0x200 + 8)   # SYNC, RPDO 1 of the cylinder and the spring drives
        tx = [m for m in log.can_frames(directions=("tx",)) if m.arbitration_id in ids]
    finally:
        log.close()
    sync_t = [m.timestamp for m in tx if m.arbitration_id == 0x080]
    assert len(sync_t) > 500 and max(b - a for a, b in zip(sync_t, sync_t[1:], strict=False)) < 0.0041
    assert len(tx) - len(sync_t) > 100
